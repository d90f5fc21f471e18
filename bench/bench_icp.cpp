// ICP iteration and full-solve cost (issue #4), against the floor of N raw nanoflann nearest
// queries of the same query points.
//
// Data: the Stanford bunny's 35,947 vertices (bun_zipper.ply), and 200,000 points drawn
// uniformly over the bunny's mesh (sample_mesh_random, seed 1). Target = those points (no
// normals: point-to-plane estimates them in `prepare`, k = 10). Source = the target moved by a
// known similarity: 10° about a fixed axis and 2 cm, so the solve must return its inverse.
//
// BM_IcpSolve/N/iters: `solve` on a prepared target with max_iterations = iters and zero
//   convergence tolerances (so exactly `iters` iterations run, then the final-statistics pass). One
//   iteration (match + estimate) = t(iters=2) − t(iters=1); the mean over 30 = (t(30) − t(1)) / 29.
// BM_IcpAlign/N: `align` = prepare (kd-tree build, normals for point-to-plane) + 30 iterations.
// BM_IcpPrepare/N: prepare alone.
// BM_FloorRawSequence<E>/N/threads: the floor of the 30-iteration solve: N raw nanoflann
//   single-nearest queries (KNNResultSet(1), leaf 10, double, no warm start) of the source under
//   each of the 31 poses that solve queries at (recorded with its observer).
// BM_FloorRawPose<E>/N/k/threads: N raw queries at pose T_k alone (0: initial, 2, 30: converged).
// BM_IcpScanPair<E, anderson>/start/budget: the real scan pair bun045 -> bun000 (Stanford
//   scans, 40,097 -> 40,256 points), started 10° (random axis) and 1 cm (random direction) off
//   the bun.conf truth (start k of a seeded sequence), gate 5 mm, the default stopping test, a
//   budget of 50 (the default) or 300 iterations; anderson = 0 plain, 1 Anderson-accelerated
//   (m = 5). Counters: icp_iterations, converged (1/0), deg (rotation error to bun.conf).
// BM_Cube24ScanPair/halving: the same pair from the 24 centred cube rotations (multi_start,
//   point-to-plane, one thread), every start to the end (0) or by successive halving (1).
//   Counters: icp_iterations (all starts), best_score, deg.
// Times: wall ("Time") and the CPU time of the whole process, all threads ("CPU").
// Thread counts: Serial policy with OpenMP's default set to 1 (so `prepare`'s normal estimation,
// which uses OpenMP's default team, is serial too), and OpenMP{thread_count = 2} with the default
// set to 2.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <fstream>
#include <map>
#include <memory>
#include <numbers>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nanoflann.hpp>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/sample.hpp"
#include "support/bun_conf.hpp"

namespace {

const std::string bunny_path =
    std::string(CADFIT_DATA_DIR) + "/stanford_bunny/reconstruction/bun_zipper.ply";

struct RawCloud {
  std::vector<std::array<double, 3>> pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts.size(); }
  [[nodiscard]] double kdtree_get_pt(std::size_t idx, std::size_t dim) const {
    return pts[idx][dim];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};
using RawIndex = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<double, RawCloud>,
                                                     RawCloud, 3>;

template <class Estimator, class Parallel>
using IcpOf = cadfit::Icp<Estimator, cadfit::KdTreeMatcher, cadfit::MaxDistance, Parallel>;

/// The known motion: source = T_true · target.
cadfit::Similarity3d true_motion() {
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(10.0 * std::numbers::pi / 180.0,
                                 Eigen::Vector3d(0.3, 1.0, 0.2).normalized())
                   .toRotationMatrix();
  T.translation = 0.02 * Eigen::Vector3d(1.0, -1.0, 0.5).normalized();
  return T;
}

template <class Estimator, class Parallel>
IcpOf<Estimator, Parallel> make_icp(int iterations) {
  IcpOf<Estimator, Parallel> icp;
  icp.options.max_iterations = iterations;
  icp.options.convergence = {0.0, 0.0, 0.0, 0.0, 1};  // zero tolerances: never converged
  if constexpr (std::is_same_v<Parallel, cadfit::OpenMP>) icp.parallel.thread_count = 2;
  return icp;
}

struct Fixture {
  Eigen::Matrix3Xd target;
  Eigen::Matrix3Xd source;
  RawCloud raw_cloud;
  std::unique_ptr<RawIndex> raw;
  Eigen::Matrix3Xd queries_initial;  ///< source under the identity (the first iteration's queries)
  Eigen::Matrix3Xd
      queries_converged;  ///< source under T_true⁻¹ (the converged iterations' queries)
  cadfit::IcpTarget prepared_point, prepared_plane;
  /// The poses a 30-iteration solve queries at: T_0 = identity, then T_k after iteration k
  /// (T_30 is where the final-statistics pass queries). 31 entries.
  std::vector<cadfit::Similarity3d> poses_point, poses_plane;

  explicit Fixture(std::size_t n) {
    if (n == 35'947) {
      target = cadfit::read_cloud<double>(bunny_path).points;
    } else {
      target = cadfit::sample_mesh_random(cadfit::read_mesh<double>(bunny_path), n, 1).points;
    }
    const cadfit::Similarity3d T = true_motion();
    source.resize(3, target.cols());
    for (Eigen::Index i = 0; i < target.cols(); ++i)
      source.col(i) = T * Eigen::Vector3d(target.col(i));
    raw_cloud.pts.resize(static_cast<std::size_t>(target.cols()));
    for (Eigen::Index i = 0; i < target.cols(); ++i)
      raw_cloud.pts[static_cast<std::size_t>(i)] = {target(0, i), target(1, i), target(2, i)};
    raw = std::make_unique<RawIndex>(3, raw_cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    raw->buildIndex();
    queries_initial = source;
    const cadfit::Similarity3d Ti = T.inverse();
    queries_converged.resize(3, source.cols());
    for (Eigen::Index i = 0; i < source.cols(); ++i)
      queries_converged.col(i) = Ti * Eigen::Vector3d(source.col(i));
    prepared_point = IcpOf<cadfit::PointToPoint, cadfit::Serial>{}.prepare(target);
    prepared_plane = IcpOf<cadfit::PointToPlane, cadfit::Serial>{}.prepare(target);
    poses_point = record_poses<cadfit::PointToPoint>(prepared_point);
    poses_plane = record_poses<cadfit::PointToPlane>(prepared_plane);
  }

  template <class Estimator>
  std::vector<cadfit::Similarity3d> record_poses(const cadfit::IcpTarget& t) const;
};

template <class Estimator>
std::vector<cadfit::Similarity3d> Fixture::record_poses(const cadfit::IcpTarget& t) const {
  auto icp = make_icp<Estimator, cadfit::Serial>(30);
  std::vector<cadfit::Similarity3d> poses{cadfit::Similarity3d{}};
  icp.options.observer = [&](const cadfit::IterationInfo& info) {
    poses.push_back(info.transform);
  };
  (void)icp.solve(source, t);
  return poses;
}

const Fixture& fixture(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<Fixture>> cache;
  auto& slot = cache[n];
  if (!slot) slot = std::make_unique<Fixture>(n);
  return *slot;
}

template <class Parallel>
int thread_count() {
  return std::is_same_v<Parallel, cadfit::OpenMP> ? 2 : 1;
}

/// Error of a result against the known motion: rotation (degrees) and translation (mm).
void report_error(benchmark::State& state, const cadfit::Result& r) {
  const cadfit::Similarity3d E = r.transform * true_motion();  // identity when exact
  state.counters["rot_err_deg"] = E.rotation_angle() * 180.0 / std::numbers::pi;
  state.counters["trans_err_mm"] = E.translation.norm() * 1000.0;
  state.counters["iters"] = r.iterations;
}

template <class Estimator>
const cadfit::IcpTarget& prepared_of(const Fixture& f) {
  if constexpr (Estimator::needs_target_normals)
    return f.prepared_plane;
  else
    return f.prepared_point;
}

// Args: N, iterations.
template <class Estimator, class Parallel>
void BM_IcpSolve(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  cadfit::set_threads(thread_count<Parallel>());
  const auto icp = make_icp<Estimator, Parallel>(static_cast<int>(state.range(1)));
  const cadfit::IcpTarget& target = prepared_of<Estimator>(f);
  cadfit::Result r;
  for (auto _ : state) {
    r = icp.solve(f.source, target);
    benchmark::DoNotOptimize(r.rmse);
  }
  report_error(state, r);
}

// Args: N. Thirty iterations, kd-tree build (and normals) included.
template <class Estimator, class Parallel>
void BM_IcpAlign(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  cadfit::set_threads(thread_count<Parallel>());
  const auto icp = make_icp<Estimator, Parallel>(30);
  cadfit::Result r;
  for (auto _ : state) {
    r = icp.align(f.source, f.target);
    benchmark::DoNotOptimize(r.rmse);
  }
  report_error(state, r);
}

template <class Estimator, class Parallel>
void BM_IcpPrepare(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  cadfit::set_threads(thread_count<Parallel>());
  const auto icp = make_icp<Estimator, Parallel>(30);
  for (auto _ : state) {
    const cadfit::IcpTarget t = icp.prepare(f.target);
    benchmark::DoNotOptimize(t.tree.get());
  }
}

template <class Estimator>
const std::vector<cadfit::Similarity3d>& poses_of(const Fixture& f) {
  if constexpr (Estimator::needs_target_normals)
    return f.poses_plane;
  else
    return f.poses_point;
}

/// N raw queries of the source under pose T, on `threads` threads, into index/d2.
void raw_pass(const Fixture& f, const cadfit::Similarity3d& T, int threads,
              std::vector<std::uint32_t>& index, std::vector<double>& d2) {
  const nanoflann::SearchParams params(32, 0.0f, false);
  const Eigen::Matrix3d sR = T.scale * T.rotation;
  cadfit::detail::parallel_for(threads, f.source.cols(), [&](std::ptrdiff_t i) {
    const auto k = static_cast<std::size_t>(i);
    const Eigen::Vector3d p = sR * f.source.col(i) + T.translation;
    nanoflann::KNNResultSet<double, std::uint32_t, std::size_t> rs(1);
    rs.init(&index[k], &d2[k]);
    f.raw->findNeighbors(rs, p.data(), params);
  });
}

// Args: N, threads. The floor of a 30-iteration solve: N raw queries at each of the 31 poses
// that solve queries at (30 iterations + the final-statistics pass).
template <class Estimator>
void BM_FloorRawSequence(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  const int threads = static_cast<int>(state.range(1));
  const auto& poses = poses_of<Estimator>(f);
  std::vector<std::uint32_t> index(static_cast<std::size_t>(f.source.cols()));
  std::vector<double> d2(index.size());
  for (auto _ : state) {
    for (const auto& T : poses) raw_pass(f, T, threads, index, d2);
    benchmark::DoNotOptimize(index.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * f.source.cols() *
                          static_cast<std::int64_t>(poses.size()));
}

// Args: N, pose k, threads. N raw queries at T_k: k = 0 is the first iteration's query set,
// k = 2 the one that t(iters=2) − t(iters=1) adds (see BM_IcpSolve), k = 30 the converged pose.
template <class Estimator>
void BM_FloorRawPose(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  const auto& T = poses_of<Estimator>(f)[static_cast<std::size_t>(state.range(1))];
  const int threads = static_cast<int>(state.range(2));
  std::vector<std::uint32_t> index(static_cast<std::size_t>(f.source.cols()));
  std::vector<double> d2(index.size());
  for (auto _ : state) {
    raw_pass(f, T, threads, index, d2);
    benchmark::DoNotOptimize(index.data());
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * f.source.cols());
}

/// Raw nanoflann build over the target (the floor of the build part of `align`).
void BM_FloorRawBuild(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    RawIndex idx(3, f.raw_cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
    idx.buildIndex();
    benchmark::DoNotOptimize(idx.root_node);
  }
}

// ---------------------------------------------------------------------------------------------
// Prototype of a proposed change to icp.hpp (not library code): matching and accumulation fused
// into one pass per 256-point block, so an iteration has one parallel region instead of two and
// no serial pass that collects the gated distances (which MaxDistance/NoRejection/Robust never
// read). Same operations in the same order as Icp::run, so it returns the library's transform
// bit for bit (counter `same_as_library`). Valid for rejectors whose `prepare` ignores the
// distances; Trimmed needs them all before weighting and would keep the two-pass loop.

template <class Estimator>
cadfit::Similarity3d fused_icp(const Estimator& estimator, const Eigen::Matrix3Xd& src,
                               const cadfit::IcpTarget& target, int iterations, int threads) {
  constexpr Eigen::Index block_size = 256;
  const Eigen::Index n = src.cols();
  const Eigen::Index blocks = (n + block_size - 1) / block_size;
  const Eigen::Vector3d source_centroid = src.rowwise().mean();
  std::vector<cadfit::Neighbor<double>> match(static_cast<std::size_t>(n), {cadfit::no_match, 0.0});
  using Sums = typename Estimator::Sums;
  std::vector<Sums> block_sums(static_cast<std::size_t>(blocks));
  std::vector<Eigen::Vector2d> block_stats(static_cast<std::size_t>(blocks));
  const cadfit::KdTree<double>& tree = *target.tree;
  auto pass = [&](const cadfit::Similarity3d& T) {
    const Eigen::Matrix3d sR = T.scale * T.rotation;
    cadfit::detail::parallel_for(threads, blocks, [&](std::ptrdiff_t b) {
      Sums sums = estimator.make_sums(source_centroid, target.centroid, T);
      Eigen::Vector2d stats = Eigen::Vector2d::Zero();
      const Eigen::Index end = std::min<Eigen::Index>(n, (b + 1) * block_size);
      for (Eigen::Index i = b * block_size; i < end; ++i) {
        auto& m = match[static_cast<std::size_t>(i)];
        const Eigen::Vector3d p = src.col(i);
        const Eigen::Vector3d pt = sR * p + T.translation;
        m = cadfit::detail::nearest_from(tree, pt, m.index);
        const Eigen::Vector3d q = tree.point(m.index);
        if constexpr (Estimator::needs_target_normals) {
          estimator.add(sums, p, pt, q, target.normals.col(m.index), 1.0);
        } else {
          estimator.add(sums, p, pt, q, Eigen::Vector3d::Zero(), 1.0);
        }
        stats(0) += m.squared_distance;
        stats(1) += 1.0;
      }
      block_sums[static_cast<std::size_t>(b)] = sums;
      block_stats[static_cast<std::size_t>(b)] = stats;
    });
    Sums total = estimator.make_sums(source_centroid, target.centroid, T);
    Eigen::Vector2d stats = Eigen::Vector2d::Zero();
    for (Eigen::Index b = 0; b < blocks; ++b) {
      total.merge(block_sums[static_cast<std::size_t>(b)]);
      stats += block_stats[static_cast<std::size_t>(b)];
    }
    return std::pair<Sums, double>(std::move(total), std::sqrt(stats(0) / stats(1)));
  };
  cadfit::Similarity3d T;
  for (int it = 0; it < iterations; ++it) T = estimator.update(pass(T).first, T);
  benchmark::DoNotOptimize(pass(T).second);  // the final-statistics pass, as the library does
  return T;
}

// Args: N. Thirty iterations on the prepared target, like BM_IcpSolve/iters:30.
template <class Estimator, class Parallel>
void BM_FusedIcpSolve(benchmark::State& state) {
  const Fixture& f = fixture(static_cast<std::size_t>(state.range(0)));
  cadfit::set_threads(thread_count<Parallel>());
  const cadfit::IcpTarget& target = prepared_of<Estimator>(f);
  cadfit::Similarity3d T;
  for (auto _ : state) {
    T = fused_icp(Estimator{}, f.source, target, 30, thread_count<Parallel>());
    benchmark::DoNotOptimize(T.translation.data());
  }
  const cadfit::Result lib = make_icp<Estimator, cadfit::Serial>(30).solve(f.source, target);
  state.counters["same_as_library"] =
      (lib.transform.rotation == T.rotation && lib.transform.translation == T.translation) ? 1.0
                                                                                           : 0.0;
}

/// The Stanford scan pair and its bun.conf truth T_000_045 (ORACLES.md J).
struct ScanPair {
  Eigen::Matrix3Xd bun000, bun045;
  cadfit::Similarity3d truth;
  std::vector<cadfit::Similarity3d> starts;
  cadfit::IcpTarget point_target, plane_target;

  ScanPair() {
    const std::string dir = std::string(CADFIT_DATA_DIR) + "/stanford_bunny/scans/";
    bun000 = cadfit::read_cloud<double>(dir + "bun000.ply").points;
    bun045 = cadfit::read_cloud<double>(dir + "bun045.ply").points;
    truth = pose(dir + "bun.conf", "bun000.ply").inverse() * pose(dir + "bun.conf", "bun045.ply");
    std::mt19937_64 rng(42);  // the same starts as tests/icp_oracles
    std::normal_distribution<double> g;
    for (int k = 0; k < 10; ++k) {
      const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
      const Eigen::Vector3d dir3 = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
      starts.push_back(
          cadfit::Similarity3d::rigid(
              Eigen::AngleAxisd(10.0 * std::numbers::pi / 180.0, axis).toRotationMatrix(),
              0.01 * dir3) *
          truth);
    }
    point_target = cadfit::PointToPointIcp{}.prepare(bun000);
    plane_target = cadfit::PointToPlaneIcp{}.prepare(bun000);
  }

  /// bun.conf pose of one scan as scan → world (tests/support/bun_conf.hpp).
  static cadfit::Similarity3d pose(const std::string& conf, const std::string& file) {
    const auto p = cadfit_test::bun_conf_pose(conf, file);
    if (!p) throw std::runtime_error("bench_icp: no pose for " + file + " in " + conf);
    return *p;
  }
};

const ScanPair& scan_pair() {
  static const ScanPair pair;
  return pair;
}

template <class Estimator, bool Accelerate>
void BM_IcpScanPair(benchmark::State& state) {
  const ScanPair& pair = scan_pair();
  cadfit::Icp<Estimator> icp;
  icp.options.max_correspondence_distance = 0.005;
  icp.options.max_iterations = static_cast<int>(state.range(1));
  icp.options.anderson.enabled = Accelerate;
  const auto& start = pair.starts[static_cast<std::size_t>(state.range(0))];
  const auto& target = Estimator::needs_target_normals ? pair.plane_target : pair.point_target;
  cadfit::Result r;
  for (auto _ : state) {
    r = icp.solve(pair.bun045, target, start);
    benchmark::DoNotOptimize(r);
  }
  state.counters["icp_iterations"] = r.iterations;
  state.counters["converged"] = r.converged ? 1.0 : 0.0;
  state.counters["deg"] = cadfit::rotation_distance(r.transform.rotation, pair.truth.rotation) *
                          180.0 / std::numbers::pi;
}

void scan_pair_args(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{0, 1, 2, 3, 4}, {50, 300}})->ArgNames({"start", "budget"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime()->Iterations(1);
}
BENCHMARK_TEMPLATE(BM_IcpScanPair, cadfit::PointToPoint, false)->Apply(scan_pair_args);
BENCHMARK_TEMPLATE(BM_IcpScanPair, cadfit::PointToPoint, true)->Apply(scan_pair_args);
BENCHMARK_TEMPLATE(BM_IcpScanPair, cadfit::PointToPlane, false)->Apply(scan_pair_args);
BENCHMARK_TEMPLATE(BM_IcpScanPair, cadfit::PointToPlane, true)->Apply(scan_pair_args);

/// cube24 on the scan pair: 24-start point-to-plane ICP of bun045 onto bun000 from the centred
/// cube rotations (what `cadfit-align --init cube24 --method icp-plane` runs, without its
/// coarse phase), one thread; arg halving = MultiStartOptions::halving at its defaults.
void BM_Cube24ScanPair(benchmark::State& state) {
  const ScanPair& pair = scan_pair();
  cadfit::PointToPlaneIcp icp;
  cadfit::MultiStartOptions ms;
  ms.threads = 1;
  ms.score_epsilon = 2.0 * cadfit::scan_spacing(*pair.plane_target.tree);
  if (state.range(0) != 0) ms.halving = cadfit::HalvingSchedule{};
  cadfit::MultiStartResult r;
  for (auto _ : state) {
    r = cadfit::multi_start(icp, pair.bun045, pair.plane_target, ms);
    benchmark::DoNotOptimize(r.starts.data());
  }
  long iterations = 0;
  for (const auto& s : r.starts) iterations += s.result.iterations;
  state.counters["icp_iterations"] = static_cast<double>(iterations);
  state.counters["best_score"] = r.best().score;
  state.counters["deg"] =
      cadfit::rotation_distance(r.best().result.transform.rotation, pair.truth.rotation) * 180.0 /
      std::numbers::pi;
}
BENCHMARK(BM_Cube24ScanPair)
    ->Arg(0)
    ->Arg(1)
    ->ArgName("halving")
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);

void solve_args(benchmark::internal::Benchmark* b) {
  for (long n : {35'947L, 200'000L})
    for (long it : {1L, 2L, 30L}) b->Args({n, it});
  b->ArgNames({"N", "iters"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
void sizes(benchmark::internal::Benchmark* b) {
  b->Arg(35'947)
      ->Arg(200'000)
      ->ArgName("N")
      ->Unit(benchmark::kMillisecond)
      ->MeasureProcessCPUTime()
      ->UseRealTime();
}

using cadfit::OpenMP;
using cadfit::PointToPlane;
using cadfit::PointToPoint;
using cadfit::Serial;

BENCHMARK(BM_FloorRawBuild)->Apply(sizes);
void floor_args(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{35'947, 200'000}, {1, 2}})->ArgNames({"N", "threads"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
void pose_args(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{35'947, 200'000}, {0, 2, 30}, {1, 2}})->ArgNames({"N", "pose", "threads"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
BENCHMARK_TEMPLATE(BM_FloorRawSequence, PointToPoint)->Apply(floor_args);
BENCHMARK_TEMPLATE(BM_FloorRawSequence, PointToPlane)->Apply(floor_args);
BENCHMARK_TEMPLATE(BM_FloorRawPose, PointToPoint)->Apply(pose_args);
BENCHMARK_TEMPLATE(BM_FloorRawPose, PointToPlane)->Apply(pose_args);

BENCHMARK_TEMPLATE(BM_IcpSolve, PointToPoint, Serial)->Apply(solve_args);
BENCHMARK_TEMPLATE(BM_IcpSolve, PointToPoint, OpenMP)->Apply(solve_args);
BENCHMARK_TEMPLATE(BM_IcpSolve, PointToPlane, Serial)->Apply(solve_args);
BENCHMARK_TEMPLATE(BM_IcpSolve, PointToPlane, OpenMP)->Apply(solve_args);

BENCHMARK_TEMPLATE(BM_FusedIcpSolve, PointToPoint, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_FusedIcpSolve, PointToPoint, OpenMP)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_FusedIcpSolve, PointToPlane, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_FusedIcpSolve, PointToPlane, OpenMP)->Apply(sizes);

BENCHMARK_TEMPLATE(BM_IcpPrepare, PointToPoint, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_IcpPrepare, PointToPlane, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_IcpPrepare, PointToPlane, OpenMP)->Apply(sizes);

BENCHMARK_TEMPLATE(BM_IcpAlign, PointToPoint, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_IcpAlign, PointToPoint, OpenMP)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_IcpAlign, PointToPlane, Serial)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_IcpAlign, PointToPlane, OpenMP)->Apply(sizes);

}  // namespace

BENCHMARK_MAIN();
