// cadfit-retrieve SCAN MODEL_DIR [options]: reads every mesh under MODEL_DIR (or a saved index of
// them, --index), keeps the --top-k whose rendered views are nearest the scan by the global shape
// descriptor (init/descriptor.hpp; --exhaustive keeps all), aligns the scan to each kept model
// with the multi-start driver, and prints
// {"ranking": [{"model", "score", "transform", "scale", "rmse"}, ...]} best first (transform:
// scan -> model, the scan being the source), with a readable table on stderr.
// cadfit-retrieve MODEL_DIR --build-index --index FILE only builds and saves the index.
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <iostream>
#include <limits>
#include <optional>

#include <cadfit/init/descriptor.hpp>
#include <cadfit/init/library_index.hpp>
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
    "       cadfit-retrieve MODEL_DIR --build-index --index FILE [--model-points N]\n"
    "Ranks every mesh (.off .ply .obj .stl, recursively) under MODEL_DIR by how well SCAN fits "
    "it.\n"
    "options (method flags as cadfit-align; default --method sicp --init cube24):\n";
const char* own_flags =
    "  --sample-spacing S      grid spacing of the model samples, in model units\n"
    "                          (default: 0.8 x the scan's point spacing, converted by the size "
    "ratio;\n"
    "                          at most 5e6 samples a model)\n"
    "  --top-k K               register only the K models (default 10) whose rendered views are\n"
    "                          nearest the scan by the global shape descriptor\n"
    "  --exhaustive            register every model (no descriptor pruning)\n"
    "  --index FILE            read the library from FILE, a saved index of MODEL_DIR (samples\n"
    "                          and descriptors); built and saved there when missing, stale\n"
    "                          (a mesh added, removed or changed) or unreadable, with a note\n"
    "  --build-index           (re)build the index of --index FILE even when it is current;\n"
    "                          with MODEL_DIR alone, only build it\n"
    "  --scan-points N         register an evenly strided subset of at most N scan points\n"
    "                          (default 1000; 0: all)\n"
    "  --model-points N        with --index: about N grid samples a model (default 3000), unless\n"
    "                          --sample-spacing fixes the spacing\n"
    "  --help                  this text\n";

/// The most grid samples a model may get (a tiny --sample-spacing could exhaust the memory).
constexpr double max_model_samples = 5e6;

double diagonal(const Eigen::Matrix3Xd& pts) {
  return (pts.rowwise().maxCoeff() - pts.rowwise().minCoeff()).norm();
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::set<std::string> value_flags{"--sample-spacing", "--top-k", "--index", "--model-points",
                                      "--scan-points"};
    for (const auto& f : ex::method_value_flags()) value_flags.insert(f);
    const ex::Args args(argc, argv, value_flags,
                        {"--help", "--no-scale", "--anderson", "--exhaustive", "--build-index"});
    if (args.has("--help")) {
      std::cout << usage << ex::method_flags_help() << own_flags;
      return 0;
    }
    const bool build_only = args.has("--build-index") && args.positional().size() == 1;
    if (args.has("--build-index") && !args.has("--index"))
      throw ex::UsageError("--build-index needs --index FILE");
    if (!build_only && args.positional().size() != 2)
      throw ex::UsageError("expected SCAN and MODEL_DIR (see --help)");
    ex::MethodConfig config = ex::parse_method(args, "sicp");
    if (!args.has("--init")) config.init = "cube24";
    // CAD units are unknown: without --scale-min/--scale-max the scale is bounded by the relative
    // window around each model's size ratio (multi_start_options).
    if (config.threads > 0) cadfit::set_threads(config.threads);
    const double spacing_flag = args.number("--sample-spacing", 0.0);
    if (args.has("--sample-spacing") && !(spacing_flag > 0.0))
      throw ex::UsageError("--sample-spacing must be positive");
    const int top_k = args.integer("--top-k", 10);
    if (top_k < 1) throw ex::UsageError("--top-k must be at least 1");
    const bool exhaustive = args.has("--exhaustive");
    const int model_points = args.integer("--model-points", 3000);
    if (model_points < 10 || model_points > 1000000)
      throw ex::UsageError("--model-points must lie in [10, 1000000]");
    const int scan_points = args.integer("--scan-points", 1000);
    if (scan_points < 0) throw ex::UsageError("--scan-points must be >= 0");
    const cadfit::DescriptorOptions descriptor;  // the defaults chosen by measured recall

    const auto t0 = std::chrono::steady_clock::now();
    const fs::path root = args.positional()[build_only ? 0 : 1];
    if (!fs::is_directory(root))
      throw ex::UsageError("MODEL_DIR " + root.string() + " is not a directory");
    std::vector<std::string> skipped;  // a corrupt mesh is skipped; the others are ranked

    // --index: the saved samples and descriptors, rebuilt when missing, stale or unreadable.
    std::optional<cadfit::LibraryIndex> index;
    std::string index_note = "read";
    if (args.has("--index")) {
      const fs::path index_path = args.text("--index");
      if (fs::is_directory(index_path))
        throw ex::UsageError("--index: " + index_path.string() + " is a directory, not a file");
      cadfit::SamplingSpec spec;
      spec.spacing = spacing_flag;
      spec.target_points = static_cast<std::size_t>(model_points);
      if (!args.has("--build-index") && fs::exists(index_path)) {
        try {
          index = cadfit::LibraryIndex::load(index_path);
          const std::string why = index->stale_reason(root, spec, descriptor);
          if (!why.empty()) {
            std::fprintf(stderr, "cadfit-retrieve: note: rebuilding the index %s: %s\n",
                         index_path.string().c_str(), why.c_str());
            index.reset();
            index_note = "rebuilt (stale)";
          }
        } catch (const cadfit::Error& e) {
          std::fprintf(stderr, "cadfit-retrieve: note: rebuilding the index: %s\n", e.what());
          index.reset();
          index_note = "rebuilt (unreadable)";
        }
      } else {
        index_note = fs::exists(index_path) ? "rebuilt" : "built";
      }
      if (!index) {
        index = cadfit::LibraryIndex::build(root, spec, descriptor, &skipped, config.threads);
        index->save(index_path);
        for (const auto& why : skipped)
          std::fprintf(stderr, "cadfit-retrieve: warning: skipped a model: %s\n", why.c_str());
      }
      if (build_only) {
        const double seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        ex::Json j;
        j.begin_object();
        j.key("index").value(index_path.string());
        j.key("index_status").value(index_note);
        j.key("models").value(static_cast<double>(index->models.size()));
        j.key("skipped").value(static_cast<double>(skipped.size()));
        j.key("bytes").value(static_cast<double>(fs::file_size(index_path)));
        j.key("seconds").value(seconds);
        j.end_object();
        std::cout << j.str() << "\n";
        return 0;
      }
    }

    const auto scan = ex::read_input_cloud("cadfit-retrieve", args.positional()[0], "scan");
    const double scan_spacing = cadfit::scan_spacing(scan.points);
    const double scan_diag = diagonal(scan.points);
    // The scan's descriptor; a scan too small to describe is registered against every model.
    std::optional<cadfit::ShapeDescriptor> scan_descriptor;
    if (!exhaustive) {
      try {
        scan_descriptor = cadfit::describe_points(scan.points, descriptor);
      } catch (const cadfit::Error& e) {
        std::fprintf(stderr,
                     "cadfit-retrieve: warning: no shape descriptor for the scan (%s); every "
                     "model is registered\n",
                     e.what());
      }
    }
    cadfit::ModelLibrary library;
    std::size_t library_size = 0;
    std::vector<double> kept_distance;  // descriptor distance of each library model (-1: none)
    if (index) {
      library_size = index->models.size();
      std::vector<std::size_t> keep;
      std::vector<double> dist;
      if (scan_descriptor) {
        keep = index->candidates(scan.points, static_cast<std::size_t>(top_k), &dist);
      } else {
        for (std::size_t i = 0; i < library_size; ++i) keep.push_back(i);
      }
      library = index->library(keep);
      for (const std::size_t i : keep) kept_distance.push_back(dist.empty() ? -1.0 : dist[i]);
    } else {
      std::vector<fs::path> files;
      for (const auto& e : fs::recursive_directory_iterator(root))
        if (e.is_regular_file() && cadfit::ModelLibrary::is_mesh_file(e.path()))
          files.push_back(e.path());
      std::sort(files.begin(), files.end());
      if (files.empty())
        throw ex::UsageError("MODEL_DIR " + root.string() + " holds no .off/.ply/.obj/.stl mesh");
      std::vector<std::pair<fs::path, cadfit::TriangleMeshD>> meshes;
      for (const auto& f : files) {
        try {
          auto mesh = cadfit::read_mesh<double>(f);
          mesh.validate(f.string());
          if (mesh.empty())
            throw cadfit::Error(
                cadfit::Status::empty_input,
                "model " + fs::relative(f, root).generic_string() + " has no triangles");
          meshes.emplace_back(f, std::move(mesh));
        } catch (const cadfit::Error& e) {
          skipped.push_back(e.what());
        }
      }
      if (meshes.empty())
        throw ex::UsageError("MODEL_DIR " + root.string() + ": none of its " +
                             std::to_string(files.size()) + " meshes could be read (" +
                             skipped.front() + ")");
      library_size = meshes.size();
      std::vector<std::size_t> keep;
      std::vector<double> dist(meshes.size(), -1.0);
      if (scan_descriptor && meshes.size() > static_cast<std::size_t>(top_k)) {
        std::vector<std::string> errors(meshes.size());
        cadfit::detail::parallel_for_dynamic(
            cadfit::OpenMP{config.threads}.threads(), static_cast<std::ptrdiff_t>(meshes.size()),
            [&](std::ptrdiff_t i) {
              const auto k = static_cast<std::size_t>(i);
              try {
                dist[k] = cadfit::view_set_distance(
                    *scan_descriptor, cadfit::describe_mesh_views(meshes[k].second, descriptor),
                    descriptor);
              } catch (const cadfit::Error&) {
                dist[k] = std::numeric_limits<double>::infinity();  // ranked last
              }
            });
        keep = cadfit::smallest_k(dist, static_cast<std::size_t>(top_k));
      } else {
        for (std::size_t i = 0; i < meshes.size(); ++i) keep.push_back(i);
      }
      for (const std::size_t i : keep) {
        const fs::path& f = meshes[i].first;
        try {
          auto mesh = std::move(meshes[i].second);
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
          kept_distance.push_back(dist[i]);
        } catch (const cadfit::Error& e) {
          skipped.push_back(e.what());
        }
      }
    }
    if (library.empty())
      throw ex::UsageError("MODEL_DIR " + root.string() + ": none of its meshes could be read (" +
                           (skipped.empty() ? std::string("no model kept") : skipped.front()) +
                           ")");
    if (!index)
      for (const auto& why : skipped)
        std::fprintf(stderr, "cadfit-retrieve: warning: skipped a model: %s\n", why.c_str());
    cadfit::MultiStartOptions ms = ex::multi_start_options(config);
    ms.score_epsilon = config.score_epsilon > 0.0 ? config.score_epsilon : 2.0 * scan_spacing;
    // The registration sees an evenly strided subset of a large scan (its score is a fraction,
    // so a subset estimates it; the cost falls with the point count).
    const Eigen::Index n_scan = scan.points.cols();
    const Eigen::Index n_reg =
        scan_points > 0 ? std::min<Eigen::Index>(n_scan, scan_points) : n_scan;
    Eigen::Matrix3Xd scan_reg(3, n_reg);
    for (Eigen::Index i = 0; i < n_reg; ++i)
      scan_reg.col(i) = scan.points.col((i * n_scan) / n_reg);
    const auto ranking = ex::retrieve_models(config, scan_reg, library, ms);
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
      if (kept_distance[e.model_index] >= 0.0)
        j.key("descriptor_distance").value(kept_distance[e.model_index]);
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
    j.key("library_size").value(static_cast<double>(library_size));
    j.key("registered").value(static_cast<double>(library.size()));
    j.key("pruning").value(std::string(library.size() < library_size ? "descriptor" : "none"));
    if (args.has("--index")) j.key("index_status").value(index_note);
    j.end_object();
    std::cout << j.str() << "\n";
    return ex::report_verdict("cadfit-retrieve", verdict);
  } catch (const std::exception& e) {
    std::cerr << "cadfit-retrieve: " << e.what() << "\n";
    return 2;
  }
}
