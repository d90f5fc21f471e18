#pragma once
/// \file
/// The planes-to-hypotheses pipeline of semantic mapping with CAD models (Günther et al.,
/// "Matching CAD Object Models in Semantic Mapping"), as named stages: planar patches
/// (`scene/planes.hpp`) → rule-based furniture hypotheses (`scene/hypotheses.hpp`) → the fit stage
/// (`fit_stage`: the fits of fit/furniture.hpp against the models of fit/furniture_model.hpp,
/// with the sensor's free space, and overlap resolution) → a hybrid map made of the placed CAD
/// meshes and the scan points no accepted object explains (`make_hybrid_map`).
/// `run_planes_pipeline` chains them all; cadfit-planes (examples/planes_to_hypotheses) chains
/// them itself, one call per stage.
///
/// This header includes fit/furniture.hpp (and so fit/furniture_model.hpp), so code that
/// includes only it keeps seeing `FurnitureModel`, `load_furniture_models`, `fit_hypothesis`,
/// `fit_hypotheses` and `resolve_overlaps`.
///
/// Frames: the scan frame ("scene") is the cloud's; model frames are the canonical frames of
/// `sim/office.hpp` (z up, x along the long side; see `scene/hypotheses.hpp`). Poses are
/// T_scene_model (x_scene = R·x_model + t, scale 1). Units: metres for the defaults.

#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/fit/furniture.hpp"
#include "cadfit/fit/furniture_model.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/metrics/free_space.hpp"
#include "cadfit/scene/hypotheses.hpp"
#include "cadfit/scene/planes.hpp"
#include "cadfit/scene/rules.hpp"

namespace cadfit {

// ---------------------------------------------------------------------------------------------
// Hybrid map

/// A hybrid semantic map: the accepted objects as placed CAD meshes, plus the scan points that
/// none of them explains (walls, floor, clutter, objects without a model).
struct HybridMap {
  CloudD residual;                              ///< unexplained scan points (scan frame)
  std::vector<std::uint32_t> residual_indices;  ///< their indices in the scan, ascending
  TriangleMeshD objects;                        ///< every accepted model, posed, in one mesh
  std::vector<std::uint32_t> triangle_fit;      ///< per triangle of `objects`: index into the fits
  std::vector<std::size_t> explained;  ///< per fit: scan points it explains (0 if rejected)
};

/// Builds the hybrid map: a scan point is explained when it lies within `explain_distance` of
/// the samples of some accepted fit's posed model (nearest-sample distance; a model-frame box
/// test first skips the far ones); the rest form `residual`. The accepted models are posed into
/// the scan frame and concatenated in fit order. Throws `Error(invalid_argument)` for a
/// non-positive distance or a fit whose model index is out of range. O(N · accepted · log M);
/// points run in parallel under OpenMP, each into its own slot (deterministic).
template <PointCloud C>
[[nodiscard]] HybridMap make_hybrid_map(const C& scan, const std::vector<FurnitureFit>& fits,
                                        const std::vector<FurnitureModel>& models,
                                        double explain_distance = 0.05) {
  if (!(explain_distance > 0.0) || !std::isfinite(explain_distance))
    throw Error(Status::invalid_argument,
                "make_hybrid_map: explain_distance must be positive and finite");
  std::vector<std::size_t> accepted;
  for (std::size_t f = 0; f < fits.size(); ++f) {
    if (fits[f].model >= models.size())
      throw Error(Status::invalid_argument, "make_hybrid_map: model index out of range");
    if (fits[f].accepted) accepted.push_back(f);
  }
  const auto n = static_cast<std::ptrdiff_t>(point_count(scan));
  std::vector<std::int32_t> owner(static_cast<std::size_t>(n), -1);
  std::vector<Similarity3d> T_model_scene;
  for (const auto f : accepted) T_model_scene.push_back(fits[f].T_scene_model.inverse());
  const double d2 = explain_distance * explain_distance;
  CADFIT_OMP(parallel for schedule(static))
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x = point_at(scan, static_cast<std::size_t>(i)).template cast<double>();
    for (std::size_t a = 0; a < accepted.size(); ++a) {
      const FurnitureModel& m = models[fits[accepted[a]].model];
      const Eigen::Vector3d y = T_model_scene[a] * x;
      if ((y.array() < m.box_min.array() - explain_distance).any() ||
          (y.array() > m.box_max.array() + explain_distance).any())
        continue;
      if (m.tree->nearest(y).squared_distance <= d2) {
        owner[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(accepted[a]);
        break;
      }
    }
  }
  HybridMap map;  ///< the accepted models and the unexplained points
  map.explained.assign(fits.size(), 0);
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    const std::int32_t o = owner[static_cast<std::size_t>(i)];
    if (o < 0)
      map.residual_indices.push_back(static_cast<std::uint32_t>(i));
    else
      ++map.explained[static_cast<std::size_t>(o)];
  }
  map.residual.points.resize(3, static_cast<Eigen::Index>(map.residual_indices.size()));
  for (std::size_t k = 0; k < map.residual_indices.size(); ++k)
    map.residual.points.col(static_cast<Eigen::Index>(k)) =
        point_at(scan, map.residual_indices[k]).template cast<double>();
  map.objects.vertices.resize(3, 0);
  map.objects.triangles.resize(3, 0);
  for (const auto f : accepted) {
    const TriangleMeshD placed = models[fits[f].model].mesh.transformed(fits[f].T_scene_model);
    const Eigen::Index v0 = map.objects.vertices.cols(), t0 = map.objects.triangles.cols();
    map.objects.vertices.conservativeResize(3, v0 + placed.vertices.cols());
    map.objects.vertices.rightCols(placed.vertices.cols()) = placed.vertices;
    map.objects.triangles.conservativeResize(3, t0 + placed.triangles.cols());
    map.objects.triangles.rightCols(placed.triangles.cols()) =
        placed.triangles.array() + static_cast<std::uint32_t>(v0);
    map.triangle_fit.resize(static_cast<std::size_t>(map.objects.triangles.cols()),
                            static_cast<std::uint32_t>(f));
  }
  return map;
}

/// The hybrid map as one mesh for a PLY file: the placed models' vertices and triangles, then
/// the residual scan points as vertices no triangle uses (viewers show them as points).
[[nodiscard]] inline TriangleMeshD hybrid_map_mesh(const HybridMap& map) {
  TriangleMeshD m = map.objects;
  const Eigen::Index v0 = m.vertices.cols();
  m.vertices.conservativeResize(3, v0 + map.residual.points.cols());
  m.vertices.rightCols(map.residual.points.cols()) = map.residual.points;
  return m;
}

// ---------------------------------------------------------------------------------------------
// The whole pipeline

/// Options of `run_planes_pipeline`.
struct PlanesPipelineOptions {
  PlaneExtractionOptions planes{};  ///< `planes.up` is the scene's up axis
  HypothesisOptions hypotheses{};   ///< `make_hypotheses`' options (wall-aligned yaw candidates)
  FurnitureFitOptions fit{};        ///< `fit_hypotheses`' options
  double explain_distance =
      0.05;  ///< hybrid map: a point within this of an accepted model is explained
  bool resolve_overlaps = true;  ///< run `resolve_overlaps` on the fits
  /// With `planes.sensor` set (a single-viewpoint scan): use the free space the sensor saw
  /// (`make_free_space`, `FurnitureFitOptions::free_space`): each fit is refined on its visible
  /// samples (`FurnitureFitOptions::visible_refinement`) and penalised for the share of its
  /// samples in seen-free space. On pcl/office1.pcd this takes the desk from 7.5° and 18 cm
  /// (front edge) off to 2.1° and 3.7 cm. Ignored without `planes.sensor` (merged
  /// multi-station scans such as the simulated office have no single viewpoint).
  bool free_space = true;
  double max_footprint_overlap = 0.3;  ///< its `max_overlap`
};

/// Everything the pipeline produced, with the wall-clock seconds of each stage.
struct PlanesPipelineResult {
  PlaneSegmentation segmentation;      ///< `extract_planes`' planes and labels
  std::vector<Hypothesis> hypotheses;  ///< `make_hypotheses`' output
  std::vector<FurnitureFit> fits;   ///< one per hypothesis of a class with models, hypothesis order
  HybridMap map;                    ///< the accepted models and the unexplained points
  double seconds_planes = 0.0;      ///< wall time of plane extraction
  double seconds_hypotheses = 0.0;  ///< wall time of the rules
  double seconds_fits = 0.0;        ///< wall time of the fit stage
  double seconds_map = 0.0;         ///< wall time of the hybrid map
};

/// The fit stage of the pipeline: with `options.free_space` and `options.planes.sensor` set (and
/// no `options.fit.free_space` given), the free space the sensor saw (`make_free_space`) and its
/// range noise go into the fit options; then `fit_hypotheses` against `models`, and
/// `resolve_overlaps` when `options.resolve_overlaps`. `up`: the segmentation's up vector.
/// Throws what `fit_hypotheses` throws.
template <PointCloud C>
[[nodiscard]] std::vector<FurnitureFit> fit_stage(const C& scan,
                                                  const std::vector<Hypothesis>& hypotheses,
                                                  const std::vector<FurnitureModel>& models,
                                                  const PlanesPipelineOptions& options,
                                                  const Eigen::Vector3d& up) {
  FurnitureFitOptions fit = options.fit;
  if (options.free_space && options.planes.sensor && !fit.free_space) {
    fit.free_space =
        std::make_shared<const FreeSpace>(make_free_space(scan, *options.planes.sensor));
    fit.free_space_noise_per_m2 = options.planes.range_noise_per_m2;
  }
  std::vector<FurnitureFit> fits = fit_hypotheses(scan, hypotheses, models, fit, up);
  if (options.resolve_overlaps) resolve_overlaps(fits, models, options.max_footprint_overlap);
  return fits;
}

/// Scan → planes (`extract_planes`) → hypotheses (`make_hypotheses` with `rules`) → fits
/// (`fit_stage`: `fit_hypotheses` against `models`, then `resolve_overlaps`) → hybrid map
/// (`make_hybrid_map`), with each stage's wall-clock seconds. Throws
/// `Error(empty_input)` for an empty scan or an empty model list, and what the stages throw.
template <PointCloud C>
[[nodiscard]] PlanesPipelineResult run_planes_pipeline(const C& scan,
                                                       const std::vector<FurnitureModel>& models,
                                                       const RuleSet& rules = default_rules(),
                                                       const PlanesPipelineOptions& options = {}) {
  if (point_count(scan) == 0)
    throw Error(Status::empty_input, "planes pipeline: the scan has no points");
  if (models.empty()) throw Error(Status::empty_input, "planes pipeline: no model to fit");
  using clock = std::chrono::steady_clock;
  auto since = [](clock::time_point t0) {
    return std::chrono::duration<double>(clock::now() - t0).count();
  };
  PlanesPipelineResult r;
  auto t0 = clock::now();
  r.segmentation = extract_planes(scan, options.planes);
  r.seconds_planes = since(t0);
  t0 = clock::now();
  r.hypotheses = make_hypotheses(r.segmentation, rules, options.hypotheses);
  r.seconds_hypotheses = since(t0);
  t0 = clock::now();
  r.fits = fit_stage(scan, r.hypotheses, models, options, r.segmentation.up);
  r.seconds_fits = since(t0);
  t0 = clock::now();
  r.map = make_hybrid_map(scan, r.fits, models, options.explain_distance);
  r.seconds_map = since(t0);
  return r;
}

}  // namespace cadfit
