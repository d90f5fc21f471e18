// cadfit-retrieve SCAN MODEL_DIR [options]: samples and indexes every mesh under MODEL_DIR once,
// aligns the scan to each with the multi-start driver, and prints
// {"ranking": [{"model", "score", "transform", "scale", "rmse"}, ...]} best first (transform:
// scan -> model, the scan being the source), with a readable table on stderr.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>

#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/mesh/sample.hpp>

#include "cli.hpp"
#include "inputs.hpp"
#include "json.hpp"
#include "methods.hpp"
#include "solve.hpp"

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

namespace {

const char* usage =
    "usage: cadfit-retrieve SCAN MODEL_DIR [options]\n"
    "Ranks every mesh (.off .ply .obj .stl, recursively) under MODEL_DIR by how well SCAN fits "
    "it.\n"
    "options (method flags as cadfit-align; default --method sicp --init cube24):\n";
const char* own_flags =
    "  --sample-spacing S      grid spacing of the model samples, in model units\n"
    "                          (default: 0.8 x the scan's point spacing, converted by the size "
    "ratio;\n"
    "                          at most 5e6 samples a model)\n"
    "  --help                  this text\n";

/// The most grid samples a model may get (a tiny --sample-spacing could exhaust the memory).
constexpr double max_model_samples = 5e6;

double diagonal(const Eigen::Matrix3Xd& pts) {
  return (pts.rowwise().maxCoeff() - pts.rowwise().minCoeff()).norm();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::set<std::string> value_flags{"--sample-spacing"};
    for (const auto& f : ex::method_value_flags()) value_flags.insert(f);
    const ex::Args args(argc, argv, value_flags, {"--help", "--no-scale", "--anderson"});
    if (args.has("--help")) {
      std::cout << usage << ex::method_flags_help() << own_flags;
      return 0;
    }
    if (args.positional().size() != 2)
      throw ex::UsageError("expected SCAN and MODEL_DIR (see --help)");
    ex::MethodConfig config = ex::parse_method(args, "sicp");
    if (!args.has("--init")) config.init = "cube24";
    // CAD units are unknown: without --scale-min/--scale-max the scale is bounded by the relative
    // window around each model's size ratio (multi_start_options).
    if (config.threads > 0) cadfit::set_threads(config.threads);
    const double spacing_flag = args.number("--sample-spacing", 0.0);
    if (args.has("--sample-spacing") && !(spacing_flag > 0.0))
      throw ex::UsageError("--sample-spacing must be positive");

    const auto t0 = std::chrono::steady_clock::now();
    const auto scan = ex::read_input_cloud("cadfit-retrieve", args.positional()[0], "scan");
    const fs::path root = args.positional()[1];
    if (!fs::is_directory(root))
      throw ex::UsageError("MODEL_DIR " + root.string() + " is not a directory");
    std::vector<fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(root))
      if (e.is_regular_file() && cadfit::ModelLibrary::is_mesh_file(e.path()))
        files.push_back(e.path());
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw ex::UsageError("MODEL_DIR " + root.string() + " holds no .off/.ply/.obj/.stl mesh");
    const double scan_spacing = cadfit::scan_spacing(scan.points);
    const double scan_diag = diagonal(scan.points);
    cadfit::ModelLibrary library;
    std::vector<std::string> skipped;  // a corrupt mesh is skipped; the others are ranked
    for (const auto& f : files) {
      try {
        auto mesh = cadfit::read_mesh<double>(f);
        cadfit::SamplingSpec spec;
        spec.spacing = spacing_flag > 0.0
                           ? spacing_flag
                           : 0.8 * scan_spacing * diagonal(mesh.vertices) / scan_diag;
        const double samples = mesh.surface_area() / (spec.spacing * spec.spacing);
        if (samples > max_model_samples)
          throw ex::UsageError("a sampling spacing of " + std::to_string(spec.spacing) +
                               " (--sample-spacing or 0.8 x the scan's) gives " +
                               std::to_string(static_cast<long long>(samples)) + " samples on " +
                               f.string() + ", more than the cap of " +
                               std::to_string(static_cast<long long>(max_model_samples)));
        library.add(fs::relative(f, root).generic_string(), std::move(mesh), spec);
      } catch (const cadfit::Error& e) {
        skipped.push_back(e.what());
      }
    }
    if (library.empty())
      throw ex::UsageError("MODEL_DIR " + root.string() + ": none of its " +
                           std::to_string(files.size()) + " meshes could be read (" +
                           skipped.front() + ")");
    for (const auto& why : skipped)
      std::fprintf(stderr, "cadfit-retrieve: warning: skipped a model: %s\n", why.c_str());
    cadfit::MultiStartOptions ms = ex::multi_start_options(config);
    ms.score_epsilon = config.score_epsilon > 0.0 ? config.score_epsilon : 2.0 * scan_spacing;
    const auto ranking = ex::retrieve_models(config, scan.points, library, ms);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();

    std::fprintf(stderr, "%-4s %-40s %8s %10s %10s\n", "rank", "model", "score", "scale", "rmse");
    ex::Json j;
    j.begin_object().key("ranking").begin_array();
    for (std::size_t r = 0; r < ranking.size(); ++r) {
      const auto& e = ranking[r];
      const auto& best = e.fits.best().result;
      const auto& name = library[e.model_index].name;
      std::fprintf(stderr, "%-4zu %-40s %8.4f %10.5g %10.4g\n", r + 1, name.c_str(), e.score,
                   best.transform.scale, best.rmse);
      j.begin_object();
      j.key("model").value(name);
      j.key("score").value(e.score);
      j.key("transform").matrix(best.transform.matrix());
      j.key("scale").value(best.transform.scale);
      j.key("rmse").value(best.rmse);
      j.key("model_to_scan").matrix(best.transform.inverse().matrix());
      j.end_object();
    }
    j.end_array();
    const auto scale_window =
        ranking.empty() || config.method != "sicp"
            ? std::pair{0.0, 0.0}
            : ex::scale_window_of(ranking.front().fits, config.scale_min, config.scale_max);
    const ex::FitVerdict verdict =
        ranking.empty()
            ? ex::FitVerdict{1, "no model was ranked"}
            : ex::judge_result("best model " + library[ranking.front().model_index].name,
                               ranking.front().fits.best().result, ranking.front().score,
                               scale_window.first, scale_window.second);
    j.key("status").value(ranking.empty() ? std::string("empty_input")
                                          : std::string(cadfit::to_string(
                                                ranking.front().fits.best().result.status)));
    j.key("message").value(verdict.message);
    j.key("method").value(config.method);
    j.key("init").value(config.init);
    j.key("score_epsilon").value(ms.score_epsilon);
    j.key("seconds").value(seconds);
    j.end_object();
    std::cout << j.str() << "\n";
    return ex::report_verdict("cadfit-retrieve", verdict);
  } catch (const std::exception& e) {
    std::cerr << "cadfit-retrieve: " << e.what() << "\n";
    return 2;
  }
}
