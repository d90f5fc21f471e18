#pragma once
/// \file
/// Model retrieval (Table 2 of the RGB-D CAD paper): a scan is aligned to every model of a
/// library with the multi-start driver and the models are ranked by their best score.
///
/// A `ModelLibrary` holds each CAD model once: its mesh, its surface samples and a kd-tree of
/// them, built at load time and shared (immutable) by every later solve on any thread.

#include <algorithm>
#include <cctype>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/filter/voxel_grid.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/search/cell_index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// How a library samples its meshes: a fixed grid spacing (model units) when `spacing` > 0,
/// else the spacing d = sqrt(area / target_points). That spacing is not a count: the grid
/// sampler gives every triangle at least its own samples, so a mesh of many small triangles
/// gets several times `target_points` (cadfit-demo's cups and bottles, seeds 1-12: 930-2,000
/// samples at target 150, 1,800-4,700 at 800). `max_points` > 0 thins them to at most that many
/// (`thin_to_count`: the grid sample nearest each occupied voxel's centre, normals kept).
struct SamplingSpec {
  double spacing = 0.0;              ///< grid spacing, model units (0: from `target_points`)
  std::size_t target_points = 3000;  ///< samples aimed at when `spacing` is 0
  /// At most this many samples per model (0: off, the default; else at least 3): the grid
  /// samples thinned by `thin_to_count`, so each lies within √3 voxel edges of a kept one.
  std::size_t max_points = 0;
};

namespace detail {
/// A model's cell index, built at the first ask (`LibraryModel::cell_index`).
struct LazyCellIndex {
  std::once_flag once;                             ///< builds `index` once
  std::shared_ptr<const CellIndex<double>> index;  ///< null until then
};

/// A model's deviation from a body of revolution about its z axis, measured at the first ask
/// (`LibraryModel::is_revolution_about_z`).
struct LazyRevolution {
  std::once_flag once;  ///< measures `squared_deviation` once
  /// The largest squared distance (model units²) from a sample turned by 45°, 90° or 180° about
  /// the model's z axis to its nearest sample; NaN until measured.
  double squared_deviation = std::numeric_limits<double>::quiet_NaN();
};
}  // namespace detail

/// One model of a library.
struct LibraryModel {
  std::string name;                            ///< e.g. the file path relative to the library root
  TriangleMeshD mesh;                          ///< in the model's own frame and units
  CloudD samples;                              ///< grid samples of the surface, with face normals
  std::shared_ptr<const KdTree<double>> tree;  ///< kd-tree of `samples`
  double spacing = 0.0;                        ///< the grid spacing used (model units)
  /// The cell index of `cell_index()`, shared by the copies of this model (made anew, e.g.
  /// `std::make_shared<detail::LazyCellIndex>()`, by one that changes `tree` or `samples`).
  std::shared_ptr<detail::LazyCellIndex> cells = std::make_shared<detail::LazyCellIndex>();
  /// The measure of `is_revolution_about_z`, shared by the copies of this model as `cells` is
  /// (made anew by one that changes `tree` or `samples`).
  std::shared_ptr<detail::LazyRevolution> revolution = std::make_shared<detail::LazyRevolution>();

  /// An exact nearest-point index of `samples` (`CellIndex` over `tree`, or over a kd-tree of
  /// `samples` when `tree` is null), built at the first call and kept: the library's solves
  /// search the model through it (the same answers as `tree`, faster). Thread-safe. Memory: a
  /// 1.9 MB for a model of 3,100 samples (`CellIndex::memory_bytes`), only for the
  /// models asked for. Throws `Error` as `KdTree` does for samples it cannot index.
  [[nodiscard]] const std::shared_ptr<const CellIndex<double>>& cell_index() const {
    if (!cells) throw Error(Status::invalid_argument, "LibraryModel " + name + ": null cells");
    std::call_once(cells->once, [&] {
      cells->index = std::make_shared<const CellIndex<double>>(
          tree ? tree : std::make_shared<const KdTree<double>>(samples.points));
    });
    return cells->index;
  }

  /// Whether the model is a body of revolution about its z axis (through its origin) up to
  /// `tolerance` × `spacing`: every sample turned by 45°, 90° and 180° about the axis lies within
  /// that distance of a sample (through `cell_index`). The largest such distance is measured at
  /// the first call (3 nearest-point queries per sample) and kept, so later calls, with any
  /// tolerance, cost nothing. False for a model without samples or spacing, or for a tolerance
  /// that is not positive. Thread-safe.
  [[nodiscard]] bool is_revolution_about_z(double tolerance) const {
    const double bound = tolerance * spacing;
    if (!(bound > 0.0) || samples.points.cols() == 0) return false;
    if (!revolution)
      throw Error(Status::invalid_argument, "LibraryModel " + name + ": null revolution");
    std::call_once(revolution->once, [&] {
      const CellIndex<double>& index = *cell_index();
      double worst = 0.0;
      for (const double deg : {45.0, 90.0, 180.0}) {
        const Eigen::Matrix3d R =
            Eigen::AngleAxisd(deg * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).matrix();
        for (Eigen::Index k = 0; k < samples.points.cols(); ++k)
          worst = std::max(worst, index.nearest(R * samples.points.col(k)).squared_distance);
      }
      revolution->squared_deviation = worst;
    });
    return !(revolution->squared_deviation > bound * bound);
  }
};

/// A set of CAD models, each sampled and indexed once. Not thread-safe to modify; once built,
/// concurrent reads (and solves against its trees) are safe.
class ModelLibrary {
 public:
  /// Adds a model, sampled as `spec` says. Throws `Error` for a mesh with no faces, bad indices
  /// or non-finite vertices, and for a spec with neither spacing nor target, or `max_points` 1-2.
  void add(std::string name, TriangleMeshD mesh, const SamplingSpec& spec = {}) {
    mesh.validate(name);
    if (mesh.empty()) throw Error(Status::empty_input, "model " + name + " has no triangles");
    const double area = mesh.surface_area();
    if (!(area > 0.0))
      throw Error(Status::degenerate_input, "model " + name + " has zero surface area");
    if (!(spec.spacing >= 0.0) || (spec.spacing == 0.0 && spec.target_points == 0))
      throw Error(Status::invalid_argument,
                  "ModelLibrary: sampling needs a positive spacing or target_points");
    if (spec.max_points > 0 && spec.max_points < 3)
      throw Error(Status::invalid_argument,
                  "ModelLibrary: max_points must be 0 (off) or at least 3, got " +
                      std::to_string(spec.max_points));
    LibraryModel m;
    m.name = std::move(name);
    m.spacing = spec.spacing > 0.0 ? spec.spacing
                                   : std::sqrt(area / static_cast<double>(spec.target_points));
    m.samples = sample_mesh_grid(mesh, m.spacing);
    if (m.samples.size() <
        3) {  // a very coarse spacing on a tiny model: fall back to random samples
      m.samples = sample_mesh_random(mesh, std::max<std::size_t>(spec.target_points, 100), 1);
    }
    if (spec.max_points > 0) m.samples = thin_to_count(m.samples, spec.max_points);
    m.tree = std::make_shared<const KdTree<double>>(m.samples.points);
    m.mesh = std::move(mesh);
    models_.push_back(std::move(m));
  }

  /// Adds a model from samples already made (e.g. read from a `LibraryIndex`) with the grid
  /// `spacing` they were made at; its `mesh` stays empty. Throws `Error` for fewer than 3
  /// samples, non-finite samples, normals of another count, or a spacing that is not positive.
  void add_samples(std::string name, CloudD samples, double spacing) {
    if (samples.size() < 3)
      throw Error(Status::empty_input, "model " + name + " has fewer than 3 samples");
    if (!samples.points.allFinite())
      throw Error(Status::degenerate_input, "model " + name + " has a non-finite sample");
    if (samples.normals.cols() != 0 && samples.normals.cols() != samples.points.cols())
      throw Error(Status::invalid_argument,
                  "model " + name + ": normals and samples differ in count");
    if (!(spacing > 0.0) || !std::isfinite(spacing))
      throw Error(Status::invalid_argument, "model " + name + ": spacing must be positive");
    LibraryModel m;
    m.name = std::move(name);
    m.spacing = spacing;
    m.samples = std::move(samples);
    m.tree = std::make_shared<const KdTree<double>>(m.samples.points);
    models_.push_back(std::move(m));
  }

  /// Loads every .off .ply .obj .stl under `root` (recursively; case-insensitive extensions),
  /// sorted by relative path, which is also each model's name. Throws `Error(io_error)` when
  /// `root` is not a directory, `Error(empty_input)` when it holds no mesh, and the reader's
  /// error (naming the file) for a bad file. With `skipped` given, a bad file is skipped
  /// instead and its error message appended there; it throws only when every file is bad.
  [[nodiscard]] static ModelLibrary load_directory(const std::filesystem::path& root,
                                                   const SamplingSpec& spec = {},
                                                   std::vector<std::string>* skipped = nullptr) {
    std::error_code ec;
    if (!std::filesystem::is_directory(root, ec))
      throw Error(Status::io_error,
                  "model directory " + root.string() + " does not exist or is not a directory");
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::recursive_directory_iterator(root, ec)) {
      if (!entry.is_regular_file()) continue;
      if (is_mesh_file(entry.path())) files.push_back(entry.path());
    }
    if (ec) throw Error(Status::io_error, "cannot list " + root.string() + ": " + ec.message());
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw Error(Status::empty_input,
                  "model directory " + root.string() + " holds no .off/.ply/.obj/.stl mesh");
    ModelLibrary lib;
    for (const auto& f : files) {
      try {
        lib.add(std::filesystem::relative(f, root).generic_string(), read_mesh<double>(f), spec);
      } catch (const Error& e) {
        if (!skipped) throw;
        skipped->push_back(e.what());
      }
    }
    if (lib.empty())
      throw Error(Status::parse_error, "model directory " + root.string() + ": none of its " +
                                           std::to_string(files.size()) +
                                           " meshes could be read (" + skipped->front() + ")");
    return lib;
  }

  /// Whether a path has a mesh extension the library loads.
  [[nodiscard]] static bool is_mesh_file(const std::filesystem::path& p) {
    std::string ext = p.extension().string();
    std::transform(ext.begin(), ext.end(), ext.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    return ext == ".off" || ext == ".ply" || ext == ".obj" || ext == ".stl";
  }

  /// The models, in load order.
  [[nodiscard]] const std::vector<LibraryModel>& models() const noexcept { return models_; }
  /// How many models.
  [[nodiscard]] std::size_t size() const noexcept { return models_.size(); }
  /// No model.
  [[nodiscard]] bool empty() const noexcept { return models_.empty(); }
  /// Model `i` (throws std::out_of_range past the end).
  [[nodiscard]] const LibraryModel& operator[](std::size_t i) const { return models_.at(i); }

 private:
  std::vector<LibraryModel> models_;
};

/// One row of a retrieval ranking.
struct RetrievalEntry {
  std::size_t model_index = 0;  ///< index into the library
  double score = 0.0;           ///< best start's score
  MultiStartResult fits;        ///< every start against this model, ranked
  /// False for a model the race (`RetrievalOptions::race`) dropped after its first round: `fits`
  /// and `score` are then those of that round (short solves on a subsample of the scan).
  bool finished = true;
  /// T_model_scan of the best start (scan → model); invert for the model's pose in the scan.
  [[nodiscard]] const Similarity3d& transform() const { return fits.best().result.transform; }
};

namespace detail {
/// Whether `Solver` is an ICP whose target index is a library model's `CellIndex<double>`.
template <class Solver>
inline constexpr bool searches_cells = requires {
  typename Solver::Target::IndexType;
  requires std::same_as<typename Solver::Target::IndexType, CellIndex<double>>;
};

/// The solver a library model is fitted with: an ICP over a `KdTree<double>` becomes the same
/// ICP over the model's `CellIndex<double>` (`with_index`: the same answers, faster queries);
/// any other solver is returned as it is.
template <Registration Solver>
[[nodiscard]] auto library_solver(const Solver& solver) {
  if constexpr (requires {
                  typename Solver::Target::IndexType;
                  requires std::same_as<typename Solver::Target::IndexType, KdTree<double>>;
                  with_index<CellIndex<double>>(solver);
                }) {
    return with_index<CellIndex<double>>(solver);
  } else {
    return solver;
  }
}

/// `solver`'s target for `model`: its cell index (`LibraryModel::cell_index`) for a solver over
/// one (with the samples' face normals when the solver takes them: exact, none estimated), its
/// kd-tree for a solver that takes it, else its samples.
template <Registration Solver>
typename Solver::Target prepare_library_model(const Solver& solver, const LibraryModel& model) {
  if constexpr (searches_cells<Solver> &&
                requires { solver.prepare(model.cell_index(), model.samples.normals); }) {
    if (model.samples.has_normals())
      return solver.prepare(model.cell_index(), model.samples.normals);
    return solver.prepare(model.cell_index());
  } else if constexpr (searches_cells<Solver>) {
    return solver.prepare(model.cell_index());
  } else if constexpr (requires { solver.prepare(model.tree); }) {
    return solver.prepare(model.tree);
  } else {
    return solver.prepare(model.samples);
  }
}
}  // namespace detail

/// Successive halving over the models of a retrieval (one round): every model's starts first
/// run `iterations` solver iterations on `points` strided scan points; the models whose best
/// start scores in the best ⌈keep_fraction · models⌉ (at least `min_models`; ties by index) go
/// on to the full `multi_start`. The first round costs about |rotations| · iterations · points
/// queries per model, a small share of a full multi-start, and the wrong models of a library
/// mostly lose there (successive halving, Jamieson & Talwalkar, AISTATS 2016, over models).
struct ModelRace {
  std::size_t points = 128;    ///< scan points of the first round (all when the scan has fewer)
  int iterations = 15;         ///< solver iterations per start there (capped by the solver's)
  double keep_fraction = 0.3;  ///< share of the models kept, in (0, 1]
  std::size_t min_models = 3;  ///< models kept at least (≥ 1)
};

/// Settings of `retrieve`.
struct RetrievalOptions {
  MultiStartOptions starts{};  ///< the multi-start of every (kept) model
  /// When set, the models race first (see `ModelRace`); off by default (every model solved).
  std::optional<ModelRace> race{};
};

/// Aligns `scan` (source) to every model of `library` (target) with `multi_start` and ranks the
/// models by best score (descending; ties by the best start's RMSE in scan units, then index);
/// with `options.race`, the models the race dropped follow the finished ones, ranked the same
/// way. Throws `Error` for an empty library, an invalid scan or bad race settings. Thread
/// safety as `multi_start`; the result does not depend on the thread count.
template <Registration Solver, PointCloud Scan>
[[nodiscard]] std::vector<RetrievalEntry> retrieve(const Scan& scan, const ModelLibrary& library,
                                                   const Solver& solver,
                                                   const RetrievalOptions& options) {
  if (library.empty()) throw Error(Status::empty_input, "retrieve: the model library is empty");
  require_valid_cloud(scan, "retrieve scan");
  std::vector<RetrievalEntry> out(library.size());
  std::vector<std::size_t> go_on(library.size());
  for (std::size_t i = 0; i < library.size(); ++i) go_on[i] = i;
  if (options.race) {
    const ModelRace& race = *options.race;
    if (race.points < 3 || race.iterations < 1 ||
        !(race.keep_fraction > 0.0 && race.keep_fraction <= 1.0) || race.min_models < 1)
      throw Error(Status::invalid_argument,
                  "retrieve: race needs points >= 3, iterations >= 1, keep_fraction in (0, 1] "
                  "and min_models >= 1");
  }
  if (options.race && library.size() > options.race->min_models) {
    const ModelRace& race = *options.race;
    const Eigen::Matrix3Xd full = to_matrix<double>(scan);
    const Eigen::Matrix3Xd sub = static_cast<std::size_t>(full.cols()) > race.points
                                     ? detail::strided_columns(full, race.points)
                                     : full;
    Solver quick = solver;
    if constexpr (requires { quick.options.max_iterations; })
      quick.options.max_iterations = std::min(quick.options.max_iterations, race.iterations);
    MultiStartOptions first = options.starts;
    first.halving.reset();
    first.stop_at_score.reset();
    for (std::size_t i = 0; i < library.size(); ++i) {
      const LibraryModel& model = library[i];
      const auto prepared = detail::prepare_library_model(quick, model);
      out[i].model_index = i;
      out[i].fits = multi_start(quick, sub, prepared, *model.tree, first);
      out[i].score = out[i].fits.best().score;
      out[i].finished = false;
    }
    std::stable_sort(go_on.begin(), go_on.end(),
                     [&](std::size_t a, std::size_t b) { return out[a].score > out[b].score; });
    const auto share = static_cast<std::size_t>(
        std::ceil(race.keep_fraction * static_cast<double>(library.size())));
    go_on.resize(std::min(library.size(), std::max(race.min_models, share)));
  }
  for (const std::size_t i : go_on) {
    const LibraryModel& model = library[i];
    const auto prepared = detail::prepare_library_model(solver, model);
    RetrievalEntry& e = out[i];
    e.model_index = i;
    e.fits = multi_start(solver, scan, prepared, *model.tree, options.starts);
    e.score = e.fits.best().score;
    e.finished = true;
  }
  auto rmse_scan = [](const RetrievalEntry& e) {
    const auto& r = e.fits.best().result;
    return r.rmse / r.transform.scale;
  };
  std::stable_sort(out.begin(), out.end(), [&](const RetrievalEntry& a, const RetrievalEntry& b) {
    if (a.finished != b.finished) return a.finished;
    if (a.score != b.score) return a.score > b.score;
    return rmse_scan(a) < rmse_scan(b);
  });
  return out;
}

/// `retrieve` with every model solved (no race): `options` is every model's multi-start.
template <Registration Solver, PointCloud Scan>
[[nodiscard]] std::vector<RetrievalEntry> retrieve(const Scan& scan, const ModelLibrary& library,
                                                   const Solver& solver,
                                                   const MultiStartOptions& options = {}) {
  RetrievalOptions all;
  all.starts = options;
  return retrieve(scan, library, solver, all);
}

}  // namespace cadfit
