// cadfit-retrieve SCAN MODEL_DIR [options]: reads every mesh under MODEL_DIR (or a saved index of
// them, --index), keeps the --top-k whose rendered views are nearest the scan by the global shape
// descriptor (init/descriptor.hpp; --exhaustive keeps all), aligns the scan to each kept model
// with the multi-start driver, and prints
// {"ranking": [{"model", "score", "transform", "scale", "rmse"}, ...]} best first (transform:
// scan -> model, the scan being the source), with a readable table on stderr.
// cadfit-retrieve MODEL_DIR --build-index --index FILE only builds and saves the index.
//
// Stages (stages.hpp): flags -> library index -> read the scan -> candidates (descriptor
// pruning, model samples) -> register every candidate from multiple starts -> ranking.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include "app.hpp"
#include "inputs.hpp"
#include "method_flags.hpp"
#include "solve.hpp"
#include "stages.hpp"

namespace ex = cadfit_examples;
namespace rt = cadfit_retrieve;
namespace fs = std::filesystem;

namespace {

/// Flags into a `Config`; false when --help was printed.
bool parse_flags(int argc, char** argv, rt::Config& c) {
  ex::CommandLine cl(rt::tool,
                     "usage: cadfit-retrieve SCAN MODEL_DIR [options]\n"
                     "       cadfit-retrieve MODEL_DIR --build-index --index FILE "
                     "[--model-points N]\n"
                     "Ranks every mesh (.off .ply .obj .stl, recursively) under MODEL_DIR by how "
                     "well SCAN fits it.\n"
                     "Method flags as cadfit-align; default --method sicp --init cube24.");
  cl.positional("SCAN", c.scan, "the scan (any cloud format); with --build-index alone: MODEL_DIR");
  cl.positional("MODEL_DIR", c.model_dir, "the folder of CAD meshes");
  cl.optional_positionals();
  c.method.method = "sicp";
  c.method.init = "cube24";
  ex::add_method_flags(cl, c.method);
  cl.option("--sample-spacing", c.sample_spacing, "S",
            "grid spacing of the model samples, in model units (default: 0.8 x the scan's point "
            "spacing, converted by the size ratio; at most 5e6 samples a model)")
      .require([](double s) { return s > 0.0; }, "--sample-spacing must be positive");
  cl.option("--top-k", c.top_k, "K",
            "register only the K models (default 10) whose rendered views are nearest the scan "
            "by the global shape descriptor")
      .require([](int k) { return k >= 1; }, "--top-k must be at least 1");
  cl.flag("--exhaustive", c.exhaustive, "register every model (no descriptor pruning)");
  cl.flag("--model-race", c.model_race,
          "race the kept models: all run a short first round, the best 30% (at least 3) are "
          "registered in full (--top-k then defaults to 20)");
  cl.option("--index", c.index, "FILE",
            "read the library from FILE, a saved index of MODEL_DIR (samples and descriptors); "
            "built and saved there when missing, stale (a mesh added, removed or changed) or "
            "unreadable, with a note");
  cl.flag("--build-index", c.build_index,
          "(re)build the index of --index FILE even when it is current; with MODEL_DIR alone, "
          "only build it");
  cl.option("--scan-points", c.scan_points, "N",
            "register an evenly strided subset of at most N scan points (default 1000; 0: all)")
      .require([](int n) { return n >= 0; }, "--scan-points must be >= 0");
  cl.option("--model-points", c.model_points, "N",
            "with --index: about N grid samples a model (default 3000), unless --sample-spacing "
            "fixes the spacing")
      .require([](int n) { return n >= 10 && n <= 1000000; },
               "--model-points must lie in [10, 1000000]");
  cl.check([&c] { return !c.build_index || !c.index.empty(); }, "--build-index needs --index FILE");
  cl.check([&] { return c.build_only() || cl.positional_count() == 2; },
           "expected SCAN and MODEL_DIR (see --help)");
  if (!cl.parse(argc, argv)) return false;
  if (c.model_race && !cl.given("--top-k")) c.top_k = 20;
  return true;
}

/// The JSON of --build-index with MODEL_DIR alone.
ex::JsonValue index_json(const rt::Config& c, const rt::IndexStage& s, double seconds) {
  return {{"index", c.index},
          {"index_status", s.note},
          {"models", s.index->models.size()},
          {"skipped", s.skipped.size()},
          {"bytes", fs::file_size(c.index)},
          {"seconds", seconds}};
}

/// The exit code and stderr line of the best model: a failed status, a score near 0, a scale
/// pinned at a bound of its window (sicp).
ex::FitVerdict judge(const rt::Config& c, const rt::Candidates& k,
                     const std::vector<cadfit::RetrievalEntry>& ranking) {
  if (ranking.empty()) return {1, "no model was ranked"};
  const auto& top = ranking.front();
  const auto [lo, hi] = c.method.method != "sicp"
                            ? std::pair{0.0, 0.0}
                            : ex::scale_window_of(top.fits, c.method.scale_min, c.method.scale_max);
  return ex::judge_result("best model " + k.library[top.model_index].name, top.fits.best().result,
                          top.score, lo, hi);
}

/// The ranking as JSON (and as a table on stderr), with the run's settings.
ex::JsonValue ranking_json(const rt::Config& c, const rt::Candidates& k,
                           const std::vector<cadfit::RetrievalEntry>& ranking,
                           const cadfit::MultiStartOptions& ms, const ex::FitVerdict& verdict,
                           const std::string& index_note, double seconds) {
  std::fprintf(stderr, "%-4s %-40s %8s %10s %10s\n", "rank", "model", "score", "scale", "rmse");
  ex::JsonValue list = ex::JsonValue::array();
  for (std::size_t r = 0; r < ranking.size(); ++r) {
    const auto& e = ranking[r];
    const auto& best = e.fits.best().result;
    const auto& name = k.library[e.model_index].name;
    std::fprintf(stderr, "%-4zu %-40s %8.4f %10.5g %10.4g\n", r + 1, name.c_str(), e.score,
                 best.transform.scale, best.rmse);
    ex::JsonValue m = {{"model", name},
                       {"score", e.score},
                       {"transform", ex::json_rows(best.transform.matrix())},
                       {"scale", best.transform.scale},
                       {"rmse", best.rmse},
                       {"model_to_scan", ex::json_rows(best.transform.inverse().matrix())}};
    if (k.distance[e.model_index] >= 0.0) m["descriptor_distance"] = k.distance[e.model_index];
    if (c.model_race) m["finished"] = e.finished;  // false: dropped by the race's first round
    list.push_back(std::move(m));
  }
  ex::JsonValue j = {
      {"ranking", std::move(list)},
      {"status", ranking.empty()
                     ? std::string("empty_input")
                     : std::string(cadfit::to_string(ranking.front().fits.best().result.status))},
      {"message", verdict.message},
      {"method", c.method.method},
      {"init", c.method.init},
      {"score_epsilon", ms.score_epsilon},
      {"seconds", seconds},
      {"library_size", k.library_size},
      {"registered", k.library.size()},
      {"pruning", k.library.size() < k.library_size ? "descriptor" : "none"},
      {"halving", c.method.halving},
      {"model_race", c.model_race}};
  if (!c.index.empty()) j["index_status"] = index_note;
  return j;
}

double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
  return ex::run_tool(rt::tool, [&] {
    rt::Config c;
    if (!parse_flags(argc, argv, c)) return 0;
    if (c.method.threads > 0) cadfit::set_threads(c.method.threads);
    const auto t0 = std::chrono::steady_clock::now();
    if (!fs::is_directory(c.root()))
      throw ex::UsageError("MODEL_DIR " + c.root().string() + " is not a directory");
    const cadfit::DescriptorOptions descriptor;  // the defaults chosen by measured recall
    const rt::IndexStage index = rt::load_index(c, descriptor);
    if (c.build_only()) {
      ex::print_json(index_json(c, index, seconds_since(t0)));
      return 0;
    }
    const auto scan = ex::read_input_cloud(rt::tool, c.scan, "scan");
    const rt::Candidates k = rt::select_candidates(c, index, scan.points, descriptor);
    const cadfit::MultiStartOptions ms = rt::start_options(c, scan.points);
    const auto ranking =
        ex::retrieve_models(c.method, rt::registration_subset(c, scan.points), k.library, ms,
                            c.model_race ? std::optional{cadfit::ModelRace{}} : std::nullopt);
    const double seconds = seconds_since(t0);
    const ex::FitVerdict verdict = judge(c, k, ranking);
    ex::print_json(ranking_json(c, k, ranking, ms, verdict, index.note, seconds));
    return ex::report_verdict(rt::tool, verdict);
  });
}
