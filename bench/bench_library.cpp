// Libraries of hundreds of models (issue 17): the global shape descriptor, the saved index
// (build and load), and whole queries against 200 and 1,000 models, at 1 and 2 threads.
// The model folders are generated at run time into a temporary folder (never committed): the
// real mesh sweethome3d/cups/coffee-mug among stretched (1.3-1.8x along a random axis) and turned
// copies of all the real meshes of ../shared/data (the mug's own stretched copies included).
// A query: a rendered partial view (640x480, f = 525, 1 mm noise, the object 0.24 m across) ->
// descriptor -> the 10 nearest models -> 24-start scale-ICP on 1,000 scan points (the
// cadfit-retrieve defaults; "halving" args: 1 = MultiStartOptions::halving at its defaults,
// 2 = that and the model race RetrievalOptions::race).
// Counters: "right_first" (1 when the real mesh ranks first), "real_candidate_rank" (its rank
// among the descriptor's candidates, 0 = pruned) and "real_final_rank" (after registration).
// BM_Recall prints the recall@k table of the descriptor variants on the real meshes.
// Run with OMP_WAIT_POLICY=passive; the CPU column is the process's (all threads).
#include <benchmark/benchmark.h>

#include <cadfit/icp/icp.hpp>
#include <cadfit/init/descriptor.hpp>
#include <cadfit/init/library_index.hpp>
#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>

#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <random>

#include <unistd.h>

#include "library/library_fixtures.hpp"

namespace fs = std::filesystem;

namespace {

const fs::path data_root = fs::path(CADFIT_DATA_DIR) / "meshes";
const fs::path real_mesh_path = data_root / "sweethome3d/cups/coffee-mug/coffee-mug.obj";
constexpr const char* real_name = "distractor_0137b.ply";

/// The real meshes that have triangles.
const std::vector<cadfit::TriangleMeshD>& real_meshes() {
  static const auto meshes = [] {
    std::vector<cadfit::TriangleMeshD> out;
    for (const auto& f : cadfit_test::mesh_files_under(data_root)) {
      auto m = cadfit::read_mesh<double>(f);
      if (!m.empty()) out.push_back(std::move(m));
    }
    return out;
  }();
  return meshes;
}

/// Removes the generated folders and index files when the process ends.
struct Scratch {
  std::vector<fs::path> paths;
  ~Scratch() {
    std::error_code ec;
    for (const auto& p : paths) fs::remove_all(p, ec);
  }
};
Scratch& scratch() {
  static Scratch s;
  return s;
}

/// A folder of `n` models (n - 1 distractors and the real mug), made once per process.
const fs::path& library_folder(int n) {
  scratch();  // constructed first, so destroyed after the maps below
  static std::map<int, fs::path> made;
  auto it = made.find(n);
  if (it != made.end()) return it->second;
  const fs::path dir = fs::temp_directory_path() / ("cadfit_bench_library_" + std::to_string(n) +
                                                    "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  cadfit_test::write_distractors(dir, real_meshes(), n - 1, 11);
  cadfit::write_mesh(dir / real_name, cadfit::read_mesh<double>(real_mesh_path));
  scratch().paths.push_back(dir);
  return made.emplace(n, dir).first->second;
}

/// The saved index of `library_folder(n)`, built once (2 threads) per process.
const fs::path& index_file(int n) {
  static std::map<int, fs::path> made;
  auto it = made.find(n);
  if (it != made.end()) return it->second;
  const fs::path file = library_folder(n).string() + ".cfidx";
  cadfit::LibraryIndex::build(library_folder(n), {}, {}, nullptr, 2).save(file);
  scratch().paths.push_back(file);
  return made.emplace(n, file).first->second;
}

const Eigen::Matrix3Xd& query_scan() {
  static const Eigen::Matrix3Xd scan = [] {
    std::mt19937_64 rng(4);
    return cadfit_test::render_partial_view(cadfit::read_mesh<double>(real_mesh_path), rng);
  }();
  return scan;
}

/// Where the real mesh came out of one query: its rank among the descriptor's candidates and
/// in the registration's ranking (1 = first; 0 = not among the candidates).
struct QueryOutcome {
  std::size_t candidate_rank = 0, final_rank = 0;
  [[nodiscard]] bool right_first() const { return final_rank == 1; }
  void report(benchmark::State& state) const {
    state.counters["right_first"] = right_first() ? 1 : 0;
    state.counters["real_candidate_rank"] = static_cast<double>(candidate_rank);
    state.counters["real_final_rank"] = static_cast<double>(final_rank);
  }
};

/// Descriptor pruning to `top_k`, then 24-start scale-ICP of a 1,000-point scan subset against
/// the kept models (halving 1: MultiStartOptions::halving at its defaults; 2: that and the
/// model race, RetrievalOptions::race at its defaults).
QueryOutcome query(const cadfit::LibraryIndex& index, const Eigen::Matrix3Xd& scan,
                   std::size_t top_k, int threads, long halving = 0) {
  const auto keep = index.candidates(scan, top_k);
  const auto lib = index.library(keep);
  QueryOutcome out;
  const Eigen::Index n = std::min<Eigen::Index>(scan.cols(), 1000);
  Eigen::Matrix3Xd sub(3, n);
  for (Eigen::Index i = 0; i < n; ++i) sub.col(i) = scan.col((i * scan.cols()) / n);
  cadfit::ScaleIcp sicp;
  cadfit::MultiStartOptions ms;
  ms.score_epsilon = 2.0 * cadfit::scan_spacing(scan);
  ms.threads = threads;
  if (halving != 0) ms.halving = cadfit::HalvingSchedule{};
  cadfit::RetrievalOptions ro;
  ro.starts = ms;
  if (halving == 2) ro.race = cadfit::ModelRace{};
  const auto ranking = cadfit::retrieve(sub, lib, sicp, ro);
  for (std::size_t k = 0; k < lib.size(); ++k)
    if (lib[k].name == real_name) out.candidate_rank = k + 1;
  for (std::size_t k = 0; k < ranking.size(); ++k)
    if (lib[ranking[k].model_index].name == real_name) out.final_rank = k + 1;
  return out;
}

bool have_data(benchmark::State& state) {
  if (fs::exists(real_mesh_path)) return true;
  state.SkipWithError("shared data absent (../shared/data/meshes)");
  return false;
}

void BM_DescribePoints(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& scan = query_scan();
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::describe_points(scan));
  state.counters["points"] = static_cast<double>(scan.cols());
}
BENCHMARK(BM_DescribePoints)->Unit(benchmark::kMillisecond);

void BM_DescribeMeshViews(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto mesh = cadfit::read_mesh<double>(real_mesh_path);
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::describe_mesh_views(mesh));
  state.counters["triangles"] = static_cast<double>(mesh.triangles.cols());
}
BENCHMARK(BM_DescribeMeshViews)->Unit(benchmark::kMillisecond);

/// Reading, sampling and describing the 200-model folder (threads = arg).
void BM_IndexBuild200(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& dir = library_folder(200);
  for (auto _ : state)
    benchmark::DoNotOptimize(
        cadfit::LibraryIndex::build(dir, {}, {}, nullptr, static_cast<int>(state.range(0))));
}
BENCHMARK(BM_IndexBuild200)
    ->Arg(1)
    ->Arg(2)
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);

void BM_IndexLoad(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& file = index_file(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::LibraryIndex::load(file));
  state.counters["bytes"] = static_cast<double>(fs::file_size(file));
}
BENCHMARK(BM_IndexLoad)->Arg(200)->Arg(1000)->Unit(benchmark::kMillisecond)->Iterations(3);

/// 200 models, no index: read every mesh, describe it, prune, register (loading included).
/// Args: threads; halving (1: MultiStartOptions::halving at its defaults; 2: and the model
/// race, RetrievalOptions::race).
void BM_Query200FromFolder(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& dir = library_folder(200);
  const int threads = static_cast<int>(state.range(0));
  QueryOutcome outcome;
  for (auto _ : state) {
    const auto index = cadfit::LibraryIndex::build(dir, {}, {}, nullptr, threads);
    outcome = query(index, query_scan(), 10, threads, state.range(1));
  }
  outcome.report(state);
}
BENCHMARK(BM_Query200FromFolder)
    ->Args({1, 0})
    ->Args({2, 0})
    ->Args({1, 1})
    ->Args({1, 2})
    ->ArgNames({"threads", "halving"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);

/// Once indexed: load the index file, prune, register (models = first arg, threads = second).
void BM_QueryIndexed(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& file = index_file(static_cast<int>(state.range(0)));
  const int threads = static_cast<int>(state.range(1));
  QueryOutcome outcome;
  for (auto _ : state) {
    const auto index = cadfit::LibraryIndex::load(file);
    outcome = query(index, query_scan(), 10, threads);
  }
  outcome.report(state);
}
BENCHMARK(BM_QueryIndexed)
    ->Args({200, 1})
    ->Args({200, 2})
    ->Args({1000, 1})
    ->Args({1000, 2})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(2);

/// Once indexed and loaded (a process serving many detections): prune + register only. Args:
/// models, top_k (descriptor candidates kept), halving (as BM_Query200FromFolder's).
void BM_DetectionIndexedLoaded(benchmark::State& state) {
  if (!have_data(state)) return;
  static std::map<int, std::unique_ptr<cadfit::LibraryIndex>> loaded;
  const int n = static_cast<int>(state.range(0));
  if (!loaded[n])
    loaded[n] = std::make_unique<cadfit::LibraryIndex>(cadfit::LibraryIndex::load(index_file(n)));
  const std::size_t top_k = static_cast<std::size_t>(state.range(1));
  QueryOutcome outcome;
  for (auto _ : state) outcome = query(*loaded[n], query_scan(), top_k, 1, state.range(2));
  outcome.report(state);
}
BENCHMARK(BM_DetectionIndexedLoaded)
    ->Args({1000, 10, 0})
    ->Args({1000, 5, 0})
    ->Args({1000, 10, 1})
    ->Args({1000, 20, 1})
    ->Args({1000, 40, 1})
    ->Args({1000, 20, 2})
    ->Args({1000, 40, 2})
    ->ArgNames({"models", "top_k", "halving"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(2);

/// recall@k of descriptor variants on the real meshes, 6 rendered partial views each.
void BM_Recall(benchmark::State& state) {
  if (!have_data(state)) return;
  const auto& meshes = real_meshes();
  std::mt19937_64 rng(7);
  std::vector<std::pair<Eigen::Matrix3Xd, std::size_t>> queries;
  for (std::size_t m = 0; m < meshes.size(); ++m)
    for (int q = 0; q < 6; ++q)
      queries.emplace_back(cadfit_test::render_partial_view(meshes[m], rng), m);
  struct Variant {
    const char* name;
    double wd, wr, wp;
    int views;
  };
  const Variant variants[] = {{"D2 only", 1, 0, 0, 12},         {"radial only", 0, 1, 0, 12},
                              {"PCA ratios only", 0, 0, 1, 12}, {"D2+radial", 1, 1, 0, 12},
                              {"all (default)", 1, 1, 1, 12},   {"all, 1 view", 1, 1, 1, 1},
                              {"all, 20 views", 1, 1, 1, 20}};
  for (auto _ : state) {
    std::fprintf(stderr, "descriptor recall: %zu real meshes, %zu partial views\n", meshes.size(),
                 queries.size());
    std::fprintf(stderr, "%-18s %6s %6s %6s %6s\n", "variant", "@1", "@3", "@5", "@10");
    for (const auto& v : variants) {
      cadfit::DescriptorOptions o;
      o.weight_d2 = v.wd;
      o.weight_radial = v.wr;
      o.weight_pca = v.wp;
      o.view_count = v.views;
      std::vector<std::vector<float>> views;
      for (const auto& m : meshes) views.push_back(cadfit::describe_mesh_views(m, o));
      const auto ranks = cadfit_test::descriptor_ranks(views, queries, o);
      std::fprintf(stderr, "%-18s %6.3f %6.3f %6.3f %6.3f\n", v.name,
                   cadfit_test::recall_at(ranks, 1), cadfit_test::recall_at(ranks, 3),
                   cadfit_test::recall_at(ranks, 5), cadfit_test::recall_at(ranks, 10));
      if (v.views == 12 && v.wp > 0 && v.wd > 0 && v.wr > 0) {
        state.counters["recall@1"] = cadfit_test::recall_at(ranks, 1);
        state.counters["recall@3"] = cadfit_test::recall_at(ranks, 3);
        state.counters["recall@5"] = cadfit_test::recall_at(ranks, 5);
        state.counters["recall@10"] = cadfit_test::recall_at(ranks, 10);
      }
    }
  }
}
BENCHMARK(BM_Recall)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
