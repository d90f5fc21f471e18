// cadfit-retrieve's stages, in the order main runs them: the model library (a saved index, or
// the meshes of MODEL_DIR), the scan's shape descriptor, descriptor pruning to the --top-k
// nearest models, the library of the kept models sampled for registration, and the strided scan
// subset the registration sees. The registration itself is `retrieve_models` (solve.hpp).
#pragma once
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <cadfit/init/descriptor.hpp>
#include <cadfit/init/library_index.hpp>
#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/mesh/sample.hpp>

#include "method_flags.hpp"
#include "usage_error.hpp"

namespace cadfit_retrieve {

namespace fs = std::filesystem;
namespace ex = cadfit_examples;

inline constexpr const char* tool = "cadfit-retrieve";

/// The most grid samples a model may get (a tiny --sample-spacing could exhaust the memory).
inline constexpr double max_model_samples = 5e6;

/// What the command line asks for.
struct Config {
  std::string scan;       ///< SCAN (with --build-index and one positional: MODEL_DIR)
  std::string model_dir;  ///< MODEL_DIR
  ex::MethodConfig method;
  double sample_spacing = 0.0;  ///< --sample-spacing, model units (0: from the scan's spacing)
  int top_k = 10;               ///< --top-k: models kept by the descriptor
  bool exhaustive = false;      ///< --exhaustive: no descriptor pruning
  /// --model-race: every kept model runs a short first round, the best fraction goes on
  /// (RetrievalOptions::race at its defaults); --top-k then defaults to 20.
  bool model_race = false;
  std::string index;         ///< --index FILE ("": none)
  bool build_index = false;  ///< --build-index
  int scan_points = 1000;    ///< --scan-points: registered scan subset (0: all)
  int model_points = 3000;   ///< --model-points: samples a model in the index
  /// --build-index with MODEL_DIR alone: only build the index.
  [[nodiscard]] bool build_only() const {
    return build_index && !scan.empty() && model_dir.empty();
  }
  /// The model folder, whichever positional holds it.
  [[nodiscard]] fs::path root() const { return fs::path(build_only() ? scan : model_dir); }
};

inline double diagonal(const Eigen::Matrix3Xd& pts) {
  return (pts.rowwise().maxCoeff() - pts.rowwise().minCoeff()).norm();
}

/// The saved index of --index, read, or (re)built and saved when missing, stale, unreadable or
/// --build-index asks; `note` says which ("read", "built", "rebuilt", "rebuilt (stale)", ...).
struct IndexStage {
  std::optional<cadfit::LibraryIndex> index;
  std::string note = "read";
  std::vector<std::string> skipped;  ///< models the build skipped (warned about already)
};

inline IndexStage load_index(const Config& c, const cadfit::DescriptorOptions& descriptor) {
  IndexStage s;
  if (c.index.empty()) return s;
  const fs::path path = c.index;
  if (fs::is_directory(path))
    throw ex::UsageError("--index: " + path.string() + " is a directory, not a file");
  cadfit::SamplingSpec spec;
  spec.spacing = c.sample_spacing;
  spec.target_points = static_cast<std::size_t>(c.model_points);
  if (!c.build_index && fs::exists(path)) {
    try {
      s.index = cadfit::LibraryIndex::load(path);
      const std::string why = s.index->stale_reason(c.root(), spec, descriptor);
      if (!why.empty()) {
        std::fprintf(stderr, "%s: note: rebuilding the index %s: %s\n", tool, path.string().c_str(),
                     why.c_str());
        s.index.reset();
        s.note = "rebuilt (stale)";
      }
    } catch (const cadfit::Error& e) {
      std::fprintf(stderr, "%s: note: rebuilding the index: %s\n", tool, e.what());
      s.index.reset();
      s.note = "rebuilt (unreadable)";
    }
  } else {
    s.note = fs::exists(path) ? "rebuilt" : "built";
  }
  if (!s.index) {
    s.index = cadfit::LibraryIndex::build(c.root(), spec, descriptor, &s.skipped, c.method.threads);
    s.index->save(path);
    for (const auto& why : s.skipped)
      std::fprintf(stderr, "%s: warning: skipped a model: %s\n", tool, why.c_str());
  }
  return s;
}

/// The scan's descriptor; none (every model is registered) with --exhaustive or for a scan too
/// small to describe (with a warning).
inline std::optional<cadfit::ShapeDescriptor> describe_scan(
    const Config& c, const Eigen::Matrix3Xd& scan, const cadfit::DescriptorOptions& descriptor) {
  if (c.exhaustive) return std::nullopt;
  try {
    return cadfit::describe_points(scan, descriptor);
  } catch (const cadfit::Error& e) {
    std::fprintf(stderr,
                 "%s: warning: no shape descriptor for the scan (%s); every model is registered\n",
                 tool, e.what());
    return std::nullopt;
  }
}

/// The models the registration sees, and what pruning left out.
struct Candidates {
  cadfit::ModelLibrary library;      ///< the kept models, sampled
  std::size_t library_size = 0;      ///< models in the index or MODEL_DIR
  std::vector<double> distance;      ///< descriptor distance of each kept model (-1: none)
  std::vector<std::string> skipped;  ///< models that could not be read or sampled
};

/// From a saved index: the --top-k nearest by descriptor (all without a scan descriptor).
inline Candidates candidates_from_index(const Config& c, const cadfit::LibraryIndex& index,
                                        const Eigen::Matrix3Xd& scan, bool have_descriptor) {
  Candidates k;
  k.library_size = index.models.size();
  std::vector<std::size_t> keep;
  std::vector<double> dist;
  if (have_descriptor) {
    keep = index.candidates(scan, static_cast<std::size_t>(c.top_k), &dist);
  } else {
    for (std::size_t i = 0; i < k.library_size; ++i) keep.push_back(i);
  }
  k.library = index.library(keep);
  for (const std::size_t i : keep) k.distance.push_back(dist.empty() ? -1.0 : dist[i]);
  return k;
}

/// Every readable mesh under MODEL_DIR (sorted by path); a corrupt one is skipped.
inline std::vector<std::pair<fs::path, cadfit::TriangleMeshD>> read_meshes(
    const fs::path& root, std::vector<std::string>& skipped) {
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
  return meshes;
}

/// The descriptor distance of each mesh's rendered views to the scan's (infinite when a mesh
/// cannot be described: ranked last).
inline std::vector<double> view_distances(
    const Config& c, const std::vector<std::pair<fs::path, cadfit::TriangleMeshD>>& meshes,
    const cadfit::ShapeDescriptor& scan, const cadfit::DescriptorOptions& descriptor) {
  std::vector<double> dist(meshes.size(), -1.0);
  cadfit::detail::parallel_for_dynamic(
      cadfit::OpenMP{c.method.threads}.threads(), static_cast<std::ptrdiff_t>(meshes.size()),
      [&](std::ptrdiff_t i) {
        const auto k = static_cast<std::size_t>(i);
        try {
          dist[k] = cadfit::view_set_distance(
              scan, cadfit::describe_mesh_views(meshes[k].second, descriptor), descriptor);
        } catch (const cadfit::Error&) {
          dist[k] = std::numeric_limits<double>::infinity();
        }
      });
  return dist;
}

/// From MODEL_DIR: the meshes read, the --top-k nearest kept (all when there are no more than
/// that or no descriptor), each sampled at --sample-spacing or 0.8 x the scan's point spacing
/// converted by the size ratio (at most `max_model_samples` a model).
inline Candidates candidates_from_folder(const Config& c, const Eigen::Matrix3Xd& scan,
                                         const std::optional<cadfit::ShapeDescriptor>& described,
                                         const cadfit::DescriptorOptions& descriptor) {
  Candidates k;
  const fs::path root = c.root();
  auto meshes = read_meshes(root, k.skipped);
  k.library_size = meshes.size();
  std::vector<std::size_t> keep;
  std::vector<double> dist(meshes.size(), -1.0);
  if (described && meshes.size() > static_cast<std::size_t>(c.top_k)) {
    dist = view_distances(c, meshes, *described, descriptor);
    keep = cadfit::smallest_k(dist, static_cast<std::size_t>(c.top_k));
  } else {
    for (std::size_t i = 0; i < meshes.size(); ++i) keep.push_back(i);
  }
  const double scan_spacing = cadfit::scan_spacing(scan);
  const double scan_diag = diagonal(scan);
  for (const std::size_t i : keep) {
    const fs::path& f = meshes[i].first;
    try {
      auto mesh = std::move(meshes[i].second);
      cadfit::SamplingSpec spec;
      spec.spacing = c.sample_spacing > 0.0
                         ? c.sample_spacing
                         : 0.8 * scan_spacing * diagonal(mesh.vertices) / scan_diag;
      const double samples = mesh.surface_area() / (spec.spacing * spec.spacing);
      if (samples > max_model_samples)
        throw ex::UsageError("a sampling spacing of " + std::to_string(spec.spacing) +
                             " (--sample-spacing or 0.8 x the scan's) gives " +
                             std::to_string(static_cast<long long>(samples)) + " samples on " +
                             f.string() + ", more than the cap of " +
                             std::to_string(static_cast<long long>(max_model_samples)));
      k.library.add(fs::relative(f, root).generic_string(), std::move(mesh), spec);
      k.distance.push_back(dist[i]);
    } catch (const cadfit::Error& e) {
      k.skipped.push_back(e.what());
    }
  }
  return k;
}

/// Every model that may fit the scan: from the index when there is one, else from MODEL_DIR.
/// Throws `UsageError` when none is left.
inline Candidates select_candidates(const Config& c, const IndexStage& index,
                                    const Eigen::Matrix3Xd& scan,
                                    const cadfit::DescriptorOptions& descriptor) {
  const auto described = describe_scan(c, scan, descriptor);
  Candidates k = index.index ? candidates_from_index(c, *index.index, scan, described.has_value())
                             : candidates_from_folder(c, scan, described, descriptor);
  if (k.library.empty())
    throw ex::UsageError("MODEL_DIR " + c.root().string() + ": none of its meshes could be read (" +
                         (k.skipped.empty() ? std::string("no model kept") : k.skipped.front()) +
                         ")");
  if (!index.index)  // after the check: an error stays one line
    for (const auto& why : k.skipped)
      std::fprintf(stderr, "%s: warning: skipped a model: %s\n", tool, why.c_str());
  return k;
}

/// The multi-start settings of the registration: the method flags' rotations and scale window,
/// scored at --score-epsilon or twice the scan's point spacing.
inline cadfit::MultiStartOptions start_options(const Config& c, const Eigen::Matrix3Xd& scan) {
  cadfit::MultiStartOptions ms = ex::multi_start_options(c.method);
  ms.score_epsilon =
      c.method.score_epsilon > 0.0 ? c.method.score_epsilon : 2.0 * cadfit::scan_spacing(scan);
  return ms;
}

/// An evenly strided subset of at most --scan-points scan points (the score is a fraction, so a
/// subset estimates it; the cost falls with the point count).
inline Eigen::Matrix3Xd registration_subset(const Config& c, const Eigen::Matrix3Xd& scan) {
  const Eigen::Index n = scan.cols();
  const Eigen::Index m = c.scan_points > 0 ? std::min<Eigen::Index>(n, c.scan_points) : n;
  Eigen::Matrix3Xd out(3, m);
  for (Eigen::Index i = 0; i < m; ++i) out.col(i) = scan.col((i * n) / m);
  return out;
}

}  // namespace cadfit_retrieve
