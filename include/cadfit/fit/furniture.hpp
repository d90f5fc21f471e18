#pragma once
/// \file
/// Fitting furniture models to rule-based hypotheses (Günther et al., "Matching CAD Object
/// Models in Semantic Mapping"): `fit_hypothesis` crops the scan to a hypothesis's box, runs
/// coarse-to-fine ICP from each candidate pose (PCA yaws, yaw offsets, poses squared to the
/// room's walls), refines on the samples the sensor should see, and verifies by cube coverage
/// (`metrics/cube_coverage.hpp`) less a free-space penalty; `fit_hypotheses` fits every
/// hypothesis against each model of its class; `resolve_overlaps` keeps one object per floor
/// area and class.
///
/// Frames: the scan frame ("scene") is the cloud's; model frames are canonical
/// (fit/furniture_model.hpp). Poses are T_scene_model (x_scene = R·x_model + t, scale 1).
/// Units: metres for the defaults.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/normals.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/fit/furniture_model.hpp"
#include "cadfit/icp/convergence.hpp"
#include "cadfit/icp/gate_schedule.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/icp/yaw_point_to_point.hpp"
#include "cadfit/metrics/cube_coverage.hpp"
#include "cadfit/metrics/free_space.hpp"
#include "cadfit/scene/footprint.hpp"
#include "cadfit/scene/hypotheses.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

// ---------------------------------------------------------------------------------------------
// Free space seen by a single sensor (`FreeSpace`, `make_free_space`: metrics/free_space.hpp)

/// `free_space_violation` (metrics/free_space.hpp) of `model`'s samples posed by `T_scene_model`.
[[nodiscard]] inline double free_space_violation(const FreeSpace& free, const FurnitureModel& model,
                                                 const Similarity3d& T_scene_model,
                                                 double margin = 0.03, double noise_per_m2 = 0.0) {
  return free_space_violation(free, model.samples.points, T_scene_model, margin, noise_per_m2);
}

/// `visible_samples` (metrics/free_space.hpp) of `model`'s samples posed by `T_scene_model`.
[[nodiscard]] inline Eigen::Matrix3Xd visible_samples(const FreeSpace& free,
                                                      const FurnitureModel& model,
                                                      const Similarity3d& T_scene_model,
                                                      double margin = 0.03,
                                                      double noise_per_m2 = 0.0) {
  return visible_samples(free, model.samples.points, T_scene_model, margin, noise_per_m2);
}

// ---------------------------------------------------------------------------------------------
// Fitting one hypothesis

/// Which cloud ICP moves. Chosen by measurement on the simulated office (3 stations, 0.5°,
/// σ = 5 mm; 10 objects; yaw-constrained fits; tests/pipeline_planes):
/// * scan_to_model: worst position error 2.7 cm (one chair behind the conference table, 2.4–2.9 cm
///   in every variant tried; all others ≤ 3.3 mm), worst yaw error 0.11°, 2.9 s for all fits;
/// * model_to_scan, trimmed to 60 %: desks 7–13 mm off (the model's underside and hidden legs
///   pull the trimmed set), worst yaw 0.52°, 7.9 s (a kd-tree per crop, and more source points);
///   trimmed to 40 %: ≤ 4 mm on tables but 2.6–2.9 cm on two chairs, 6.6 s.
/// Hence scan_to_model is the default.
enum class FitDirection {
  /// Source = the cropped scan points, target = the model samples (indexed once, shared): every
  /// scan point of the object has a model counterpart, while the model's unseen sides (the
  /// underside of a top, legs hidden behind others) attract nothing, so the plain distance gate
  /// suffices. ICP gives T_model_scan; the pose is its inverse.
  scan_to_model,
  /// Source = the model samples, target = the cropped scan (a kd-tree per crop) with trimming
  /// (`FurnitureFitOptions::trim_overlap`) so the unseen model sides are dropped.
  model_to_scan
};

/// Degrees of freedom of the fit. Measured on the simulated office (scan_to_model): full 6-DoF
/// ICP finds the same objects with the same coverage but tilts them by up to 0.72° (model_to_scan:
/// 1.4°), which the upright constraint removes by construction.
enum class FitDof {
  yaw_translation,  ///< rotation about up plus translation (`YawPointToPoint`); the default
  full              ///< full 6-DoF point-to-point ICP (as in the paper)
};

/// The distance a yaw + translation scan→model fit minimises (`FitDof::yaw_translation`,
/// `FitDirection::scan_to_model`; the other combinations are point-to-point).
enum class FitMetric {
  point_to_point,  ///< `YawPointToPoint`
  /// `YawPointToPlane` along the model's face normals: a scan top longer than the model's
  /// slides along it instead of pulling the model diagonally across it.
  point_to_plane
};

/// Options of `fit_hypothesis` (lengths in scan units, metres for the defaults).
struct FurnitureFitOptions {
  FitDirection direction = FitDirection::scan_to_model;  ///< which cloud moves (see `FitDirection`)
  FitDof dof = FitDof::yaw_translation;  ///< the pose parameters fitted (see `FitDof`)
  /// Coarse-to-fine correspondence gates: ICP runs to convergence under each in turn (the first
  /// absorbs the initial pose's error, the last rejects neighbouring clutter in the crop box).
  std::vector<double> gates{0.25, 0.1, 0.04};
  int iterations_per_gate = 40;  ///< ICP iteration budget per gate
  /// The ICP stopping test under every gate (`GateSchedule::convergence`'s reason).
  Convergence convergence = GateSchedule{}.convergence;
  FitMetric metric = FitMetric::point_to_point;  ///< see `FitMetric`
  /// > 0: scan→model yaw fits weight pairs by Tukey's biweight with scale = this × the current
  /// gate (`Robust<Tukey>`), so a pair's pull fades smoothly to 0 at the gate instead of
  /// dropping there; 0: plain gate.
  double tukey_per_gate = 0.0;
  /// Yaw candidates: each initial pose is also tried turned about up by each of these (degrees,
  /// about the pose's origin). A PCA axis of a partly seen or cluttered top can be the short
  /// side; {0, 90} with PCA's θ and θ + π tries all four sides, and coverage picks.
  std::vector<double> yaw_offsets_deg{0.0, 90.0};
  /// ICP runs on at most this many crop points (an even stride through the crop; 0: all);
  /// coverage is scored on the whole crop. A 250k-point RGB-D frame crops 20–40k points per
  /// hypothesis, more than a 2 cm model grid needs. 1500, measured against 2000 (1 thread, the
  /// machine shared): CPU of the whole pipeline on pcl/office1.pcd 4.8 s against 5.8 s; every
  /// object of office1, room_scan1 and room_scan2 within 3 cm and 1.7° of its pose at 2000.
  /// 1000 saves 21% but turns room_scan1's chair into another model 4.3 cm off; 2000 had the
  /// same poses as 4000 within 0.4° and 5 mm at 30% less CPU. A 2 cm voxel grid before the
  /// stride (points spread evenly instead of dense near the camera) was tried and lost office1's
  /// desk (0.36 coverage at 88.7°, 18° off).
  std::size_t max_fit_points = 1500;
  /// A fit whose origin ends more than this along up from every level the scan shows (its
  /// initial pose's height, and the other horizontal planes in the crop box,
  /// `Hypothesis::level_heights`) is not accepted: the plane stage measured the top's / seat's
  /// height, so a model that had to climb or sink to match explains some other object (a chair
  /// model on a soft bag rose 0.29 m on pcl/office1.pcd). Infinite: no check.
  double max_height_change = 0.1;
  double trim_overlap = 0.6;         ///< model_to_scan: fraction of model points kept
  std::size_t min_crop_points = 30;  ///< fewer cropped points: rejected without a fit
  /// Verification: cubes of 5 cm, a scan point within 3 cm supports a cube (noise plus half the
  /// sample spacing), accepted at 35 % coverage. The threshold sits between the coverages
  /// measured for right models (0.59–0.96 on the simulated office, where part of every model is
  /// unseen) and wrong ones (a desk model on a chair: 0.12–0.24; a conference-table model on a
  /// desk: about 0.2).
  CoverageOptions coverage{0.05, 0.03, 1, 0.35};
  /// When set (one sensor's scan, `make_free_space`): each candidate's score is its coverage
  /// minus `free_space_weight` × its `free_space_violation`, and a fit violating more than
  /// `max_free_space_violation` is not accepted.
  std::shared_ptr<const FreeSpace> free_space;
  double free_space_weight = 1.0;          ///< see `free_space`
  double max_free_space_violation = 0.25;  ///< see `free_space`
  double free_space_noise_per_m2 = 0.0;    ///< range noise of the sensor (see free_space_violation)
  /// With `free_space` set: after each candidate's scan→model fit, refine it model→scan with
  /// only the model samples the sensor should see from where they are (`visible_samples`: not
  /// behind an observed surface, in the sensor's view), one ICP run per gate of
  /// `visible_gates`. Scan→model alone leaves a model that is longer or deeper than the object
  /// free to overhang into the room (nothing in the scan pulls it back); its visible samples
  /// there have no scan point and are pulled back onto the object's edge. Samples hidden behind
  /// clutter on the top or out of view attract nothing.
  bool visible_refinement = true;
  /// The refinement's gates (scan units). Measured on pcl/office1.pcd (desk front edge 3.7 cm,
  /// yaw 2.1° from the hand measurement): {0.25, 0.1, 0.04} gives 3.4 cm and 3.9° at 0.4 s
  /// more CPU.
  std::vector<double> visible_gates{0.1, 0.04};
  std::size_t min_visible_samples = 50;  ///< fewer visible samples: no refinement
  /// Square to the room (a Manhattan-world prior: furniture mostly stands square to the walls):
  /// for a hypothesis with `Hypothesis::room_directions`, the model is also fitted from the
  /// first initial pose's origin turned along each of ±d, ±up × d for every room direction d,
  /// with the yaw kept (translation only, `YawPointToPoint::fixed_yaw`); the best of these
  /// replaces the free fit unless its score is more than `snap_score_per_deg` × (the free fit's
  /// yaw off square, degrees) below the free fit's (or it is rejected where the free fit was
  /// accepted): a yaw off the room's axes has to earn its coverage. Measured on
  /// pcl_data_repo/room_scan1.pcd: the free fits of the two partly seen tables end 20° and 7°
  /// off the measured yaw (monitors on one top, an L-shaped visible top on the other pull the
  /// yaw), the squared ones within 1.5°. Only scan→model point-to-point yaw fits
  /// (`FitDirection::scan_to_model`, `FitDof::yaw_translation`, `FitMetric::point_to_point`,
  /// the defaults) are squared. Snapped candidates are numbered after the free ones.
  bool snap_to_room = true;
  /// Score the squared fit may lose per degree the free fit is off square. 0.005: on
  /// room_scan1.pcd the free fits 20° off the walls beat the squared ones by 0.07 and 0.02 (the
  /// squared fits are within 1.5° of the measured yaws); a free fit 2° off needs a 0.01 lead.
  double snap_score_per_deg = 0.005;
  /// The most score the squared fit may lose, however far off square the free fit is: a table
  /// that really stands at 45° to the walls keeps its free fit unless the squared one comes
  /// within 0.1 of its coverage.
  double snap_max_margin = 0.1;
  /// The visible refinement's gates for squared fits (`visible_gates` for free ones). Wider:
  /// with the yaw fixed only the translation moves, and a model deeper than the visible top
  /// overhangs its front edge by up to 0.22 m on room_scan1.pcd, beyond a 0.1 gate.
  std::vector<double> snap_visible_gates{0.25, 0.1, 0.04};
};

/// The outcome of fitting one model to one hypothesis.
struct FurnitureFit {
  std::size_t hypothesis = 0;  ///< index into the hypotheses
  std::size_t model = 0;       ///< index into the models
  /// Which candidate gave the best score: initial pose k turned by yaw offset j is candidate
  /// k·yaw_offsets_deg.size() + j.
  std::size_t candidate = 0;
  /// When `resolve_overlaps` rejected the fit: the index of the fit that took its floor space.
  std::optional<std::size_t> suppressed_by;
  Similarity3d T_scene_model;  ///< the fitted pose (the initial pose when no fit ran)
  double rmse =
      std::numeric_limits<double>::infinity();  ///< of the last gate's inliers (scan units)
  double fitness = 0.0;                         ///< share of ICP source points within the last gate
  int iterations = 0;           ///< ICP iterations over all gates of the best candidate
  Status status = Status::ok;   ///< the ICP status of the best candidate (too_few_points: no fit)
  CoverageResult coverage;      ///< cube coverage of the fitted model by the cropped scan
  std::size_t crop_points = 0;  ///< scan points in the hypothesis's crop box
  bool accepted = false;        ///< coverage.accepted and the ICP did not fail
  /// The pose was turned onto a wall direction and refitted with its yaw kept
  /// (`FurnitureFitOptions::snap_to_room`); `candidate` then counts on after the free ones.
  bool snapped_to_room = false;

  /// Share of the posed model's samples in space the sensor saw as free (0 without a
  /// `FurnitureFitOptions::free_space`).
  double free_space_violation = 0.0;
  double penalty = 0.0;  ///< free_space_weight × free_space_violation
  /// The score that ranks candidates and models: the coverage less `penalty`.
  [[nodiscard]] double score() const { return coverage.coverage - penalty; }
  /// Why the fit was accepted or rejected, in one line for people ("accepted: coverage 0.49 ≥
  /// 0.35", "rejected: rose 0.29 m above the plane's height", ...).
  std::string message;
};

namespace detail::planes {

inline void require_fit_options(const FurnitureFitOptions& o) {
  if (o.gates.empty())
    throw Error(Status::invalid_argument, "fit_hypothesis: at least one gate is needed");
  for (const double g : o.gates)
    if (!(g > 0.0) || !std::isfinite(g))
      throw Error(Status::invalid_argument, "fit_hypothesis: gates must be positive and finite");
  for (const double g : o.visible_gates)
    if (!(g > 0.0) || !std::isfinite(g))
      throw Error(Status::invalid_argument,
                  "fit_hypothesis: visible_gates must be positive and finite");
  for (const double g : o.snap_visible_gates)
    if (!(g > 0.0) || !std::isfinite(g))
      throw Error(Status::invalid_argument,
                  "fit_hypothesis: snap_visible_gates must be positive and finite");
  if (!(o.snap_score_per_deg >= 0.0) || !std::isfinite(o.snap_score_per_deg) ||
      !(o.snap_max_margin >= 0.0) || !std::isfinite(o.snap_max_margin))
    throw Error(Status::invalid_argument,
                "fit_hypothesis: snap_score_per_deg and snap_max_margin must be non-negative and "
                "finite");
  if (o.iterations_per_gate < 1)
    throw Error(Status::invalid_argument, "fit_hypothesis: iterations_per_gate must be at least 1");
  if (!(o.trim_overlap > 0.0 && o.trim_overlap <= 1.0))
    throw Error(Status::invalid_argument, "fit_hypothesis: trim_overlap must lie in (0, 1]");
  if (!(o.max_height_change >= 0.0))
    throw Error(Status::invalid_argument, "fit_hypothesis: max_height_change must be >= 0");
  if (o.yaw_offsets_deg.empty())
    throw Error(Status::invalid_argument, "fit_hypothesis: at least one yaw offset (0) is needed");
  for (const double y : o.yaw_offsets_deg)
    if (!std::isfinite(y))
      throw Error(Status::invalid_argument, "fit_hypothesis: yaw offsets must be finite");
}

/// `x` with `digits` decimals.
inline std::string fixed(double x, int digits) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", digits, x);
  return buf;
}

/// The one-line reason of a candidate's verdict (`FurnitureFit::message`).
inline std::string fit_message(const FurnitureFit& f, bool failed, double climb,
                               const FurnitureFitOptions& o) {
  const std::string cov = "coverage " + fixed(f.coverage.coverage, 3);
  const std::string bar = fixed(o.coverage.accept_threshold, 2);
  if (failed) return std::string("rejected: the fit ended ") + std::string(to_string(f.status));
  if (!f.coverage.accepted) return "rejected: " + cov + " < " + bar;
  if (climb > o.max_height_change)
    return "rejected: moved " + fixed(climb, 2) +
           " m along up from the plane's height and every level in the crop (max " +
           fixed(o.max_height_change, 2) + ")";
  if (f.free_space_violation > o.max_free_space_violation)
    return "rejected: " + fixed(100.0 * f.free_space_violation, 0) +
           "% of the model in space the sensor saw as free";
  return "accepted: " + cov + " >= " + bar;
}

/// One ICP fit of `model` to `crop` from the initial T_scene_model `pose`; returns the ICP
/// result with its transform expressed as T_scene_model.
/// `fixed_yaw` (scan→model point-to-point yaw fits only, see `snap_supported`): translation
/// only, the yaw of `pose` kept.
inline Result fit_once(const Eigen::Matrix3Xd& crop, const IcpTarget* crop_target,
                       const FurnitureModel& model, const IcpTarget& model_target,
                       const Similarity3d& pose, const Eigen::Vector3d& up,
                       const FurnitureFitOptions& o, bool fixed_yaw = false) {
  GateSchedule schedule{o.gates, o.iterations_per_gate, o.convergence};
  if (o.direction == FitDirection::scan_to_model) {
    const Similarity3d start = pose.inverse();
    Result r;
    auto yaw = [&](auto estimator) {
      if (o.tukey_per_gate > 0.0) {
        Icp<decltype(estimator), KdTreeMatcher, Robust<Tukey>> icp;
        icp.estimator = estimator;
        schedule.kernel_scale_per_gate = o.tukey_per_gate;
        return run_gates(icp, crop, model_target, start, schedule);
      }
      Icp<decltype(estimator)> icp;
      icp.estimator = estimator;
      return run_gates(icp, crop, model_target, start, schedule);
    };
    YawPointToPoint p2p;
    p2p.fixed_yaw = fixed_yaw;
    if (o.dof == FitDof::full)
      r = run_gates(Icp<PointToPoint>{}, crop, model_target, start, schedule);
    else if (o.metric == FitMetric::point_to_plane)
      r = yaw(YawPointToPlane{});
    else
      r = yaw(p2p);
    r.transform = r.transform.inverse();
    return r;
  }
  if (o.dof == FitDof::yaw_translation) {
    Icp<YawPointToPoint, KdTreeMatcher, Trimmed> icp;
    icp.estimator.axis = up;
    icp.rejector.overlap = o.trim_overlap;
    return run_gates(icp, model.samples.points, *crop_target, pose, schedule);
  }
  Icp<PointToPoint, KdTreeMatcher, Trimmed> icp;
  icp.rejector.overlap = o.trim_overlap;
  return run_gates(icp, model.samples.points, *crop_target, pose, schedule);
}

/// Whether `o` fits with `YawPointToPoint` scan→model, the one fit that can keep a yaw fixed
/// (`FurnitureFitOptions::snap_to_room`).
inline bool snap_supported(const FurnitureFitOptions& o) {
  return o.direction == FitDirection::scan_to_model && o.dof == FitDof::yaw_translation &&
         o.metric == FitMetric::point_to_point;
}

}  // namespace detail::planes

/// Fits `model` to hypothesis `h` of `scan` and verifies the fit.
///
/// Crops the scan to `h.crop_box` (`points_in_box`), runs coarse-to-fine ICP (`options.gates`)
/// from each of `h.initial_poses` (PCA yaw leaves a 180° ambiguity, so there are two), each
/// also turned by `options.yaw_offsets_deg` (a partly seen top's PCA axis may be its short side),
/// on at most `max_fit_points` of the crop, scores
/// each result by the cube coverage of the posed model by the cropped points (the paper's
/// verification) and keeps the best (ties: lower RMSE, then the earlier candidate). The fit is
/// accepted when its coverage reaches `options.coverage.accept_threshold` and ICP did not lose
/// its correspondences. A crop with fewer than `min_crop_points` gives an unaccepted fit with
/// status too_few_points and the first initial pose.
///
/// `up` is the scene's up vector (used by model_to_scan yaw fits). Throws `Error` for bad options,
/// a hypothesis without initial poses or a model without samples. O(crop · iterations · log M).
/// Thread safety: reads everything; concurrent calls on shared models are safe.
template <PointCloud C>
[[nodiscard]] FurnitureFit fit_hypothesis(const C& scan, const Hypothesis& h,
                                          const FurnitureModel& model,
                                          const FurnitureFitOptions& options = {},
                                          const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ()) {
  detail::planes::require_fit_options(options);
  if (h.initial_poses.empty())
    throw Error(Status::invalid_argument, "fit_hypothesis: the hypothesis has no initial pose");
  if (!model.tree)
    throw Error(Status::invalid_argument,
                "fit_hypothesis: model " + model.name + " is not indexed");
  const std::vector<std::uint32_t> inside = points_in_box(scan, h.crop_box);
  FurnitureFit best;
  best.T_scene_model = h.initial_poses.front();
  best.crop_points = inside.size();
  if (inside.size() < std::max<std::size_t>(options.min_crop_points, 3)) {
    best.status = Status::too_few_points;
    best.message = "rejected: " + std::to_string(inside.size()) +
                   " scan points in the crop box, fewer than min_crop_points";
    return best;
  }
  Eigen::Matrix3Xd crop(3, static_cast<Eigen::Index>(inside.size()));
  for (std::size_t k = 0; k < inside.size(); ++k)
    crop.col(static_cast<Eigen::Index>(k)) = point_at(scan, inside[k]).template cast<double>();
  // The ICP's share of the crop: an even stride (deterministic, keeps the spatial spread).
  Eigen::Matrix3Xd thin;
  const bool thinned = options.max_fit_points > 0 && inside.size() > options.max_fit_points;
  if (thinned) {
    const std::size_t m = std::max<std::size_t>(options.max_fit_points, 3);
    thin.resize(3, static_cast<Eigen::Index>(m));
    for (std::size_t k = 0; k < m; ++k)
      thin.col(static_cast<Eigen::Index>(k)) =
          crop.col(static_cast<Eigen::Index>(k * inside.size() / m));
  }
  const Eigen::Matrix3Xd& fit_points = thinned ? thin : crop;
  IcpTarget model_target;
  model_target.tree = model.tree;
  model_target.centroid = model.tree->points().rowwise().mean();
  // The face normals of the grid samples, for point-to-plane fits.
  if (options.metric == FitMetric::point_to_plane)
    model_target.normals = model.samples.normals.cols() == model.samples.points.cols()
                               ? model.samples.normals
                               : estimate_normals(*model.tree, NormalOptions{});
  IcpTarget crop_target;
  const bool refine = options.free_space && options.visible_refinement &&
                      options.direction == FitDirection::scan_to_model &&
                      !options.visible_gates.empty();
  if (options.direction == FitDirection::model_to_scan || refine)
    crop_target = PointToPointIcp{}.prepare(fit_points);
  bool have = false;
  const std::size_t offsets = options.yaw_offsets_deg.size();
  // One candidate: fit from `start` (yaw kept when `fixed`), refine, score, verify.
  auto run_candidate = [&](const Similarity3d& start, std::size_t c, bool fixed) {
    const std::vector<double>& visible_gates =
        fixed ? options.snap_visible_gates : options.visible_gates;
    Result r = detail::planes::fit_once(fit_points, &crop_target, model, model_target, start, up,
                                        options, fixed);
    if (refine && r.status != Status::no_correspondences && r.status != Status::numerical_failure) {
      Icp<YawPointToPoint> icp;
      icp.estimator.axis = up.normalized();
      icp.estimator.fixed_yaw = fixed;
      for (const double g : visible_gates) {
        const Eigen::Matrix3Xd vis = visible_samples(*options.free_space, model, r.transform, 0.03,
                                                     options.free_space_noise_per_m2);
        if (static_cast<std::size_t>(vis.cols()) < options.min_visible_samples) break;
        const GateSchedule one{{g}, options.iterations_per_gate, options.convergence};
        const Result v = run_gates(icp, vis, crop_target, r.transform, one);
        if (v.status == Status::no_correspondences || v.status == Status::numerical_failure) break;
        r.iterations += v.iterations;
        r.transform = v.transform;
        r.status = v.status;
      }
    }
    FurnitureFit f;
    f.candidate = c;
    f.snapped_to_room = fixed;
    f.T_scene_model = r.transform;
    f.rmse = r.rmse;
    f.fitness = r.fitness;
    f.iterations = r.iterations;
    f.status = r.status;
    f.crop_points = inside.size();
    f.coverage = cube_coverage(crop, *model.tree, r.transform, options.coverage);
    if (options.free_space) {
      f.free_space_violation = free_space_violation(*options.free_space, model, r.transform, 0.03,
                                                    options.free_space_noise_per_m2);
      f.penalty = options.free_space_weight * f.free_space_violation;
    }
    const bool failed =
        r.status == Status::no_correspondences || r.status == Status::numerical_failure;
    // Along up from the nearest level the scan shows: the anchor's height or another
    // horizontal plane inside the object (`Hypothesis::level_heights`).
    const double height = up.normalized().dot(r.transform.translation);
    double climb = std::abs(height - up.normalized().dot(start.translation));
    for (const double level : h.level_heights) climb = std::min(climb, std::abs(height - level));
    f.accepted = f.coverage.accepted && !failed && !(climb > options.max_height_change) &&
                 !(f.free_space_violation > options.max_free_space_violation);
    f.message = detail::planes::fit_message(f, failed, climb, options);
    return f;
  };
  for (std::size_t c = 0; c < h.initial_poses.size() * offsets; ++c) {
    Similarity3d start = h.initial_poses[c / offsets];
    const double turn = options.yaw_offsets_deg[c % offsets] * std::numbers::pi / 180.0;
    if (turn != 0.0)
      start.rotation = Eigen::AngleAxisd(turn, up.normalized()).toRotationMatrix() * start.rotation;
    const FurnitureFit f = run_candidate(start, c, false);
    const bool better =
        !have || f.score() > best.score() || (f.score() == best.score() && f.rmse < best.rmse);
    if (better) {
      best = f;
      have = true;
    }
  }
  // Square to the room: from the first initial pose's origin, the four poses along ±d, ±up × d
  // of every room direction d, each fitted with its yaw kept; the best of them replaces the free
  // fit unless it scores clearly worse.
  if (have && options.snap_to_room && !h.room_directions.empty() &&
      detail::planes::snap_supported(options)) {
    const Eigen::Vector3d u = up.normalized();
    bool have_snap = false;
    FurnitureFit snap;
    std::size_t c = h.initial_poses.size() * offsets;
    for (const Eigen::Vector3d& d : h.room_directions)
      for (const Eigen::Vector3d& x : {Eigen::Vector3d(d), Eigen::Vector3d(u.cross(d)),
                                       Eigen::Vector3d(-d), Eigen::Vector3d(-u.cross(d))}) {
        Similarity3d start = h.initial_poses.front();
        start.rotation.col(0) = x;
        start.rotation.col(1) = u.cross(x);
        start.rotation.col(2) = u;
        const FurnitureFit f = run_candidate(start, c++, true);
        if (!have_snap || f.score() > snap.score() ||
            (f.score() == snap.score() && f.rmse < snap.rmse)) {
          snap = f;
          have_snap = true;
        }
      }
    // How far the free fit is from square: the smallest turn onto ±d, ±up × d.
    const Eigen::Vector3d x = best.T_scene_model.rotation.col(0);
    double off = std::numbers::pi;
    for (const Eigen::Vector3d& d : h.room_directions) {
      const double a = std::atan2(u.dot(d.cross(x)), d.dot(x));  // (−π, π]
      const double m = std::fmod(std::abs(a), 0.5 * std::numbers::pi);
      off = std::min({off, m, 0.5 * std::numbers::pi - m});
    }
    const double margin = std::min(options.snap_max_margin,
                                   options.snap_score_per_deg * off * 180.0 / std::numbers::pi);
    if (have_snap && snap.score() >= best.score() - margin && (snap.accepted || !best.accepted))
      best = snap;
  }
  return best;
}

/// Fits every hypothesis whose class has models against each of its class's models
/// (`fit_hypothesis`) and keeps, per hypothesis, the best model (highest coverage; ties: lower
/// RMSE, then the earlier model). Hypotheses of classes without a model (floor, walls) are
/// skipped. Returns the fits in hypothesis order, with `hypothesis` and `model` filled in.
/// The (hypothesis, model) pairs run in parallel under OpenMP, each into its own slot, so the
/// result does not depend on the thread count. Throws what `fit_hypothesis` throws (the first
/// failing pair's message, in hypothesis then model order).
template <PointCloud C>
[[nodiscard]] std::vector<FurnitureFit> fit_hypotheses(
    const C& scan, const std::vector<Hypothesis>& hypotheses,
    const std::vector<FurnitureModel>& models, const FurnitureFitOptions& options = {},
    const Eigen::Vector3d& up = Eigen::Vector3d::UnitZ()) {
  detail::planes::require_fit_options(options);
  // One task per (hypothesis, model of its class), so that a few hypotheses still keep every
  // thread busy; each task writes its own slot and the best model per hypothesis is chosen
  // afterwards in model order, as a serial loop would.
  struct Task {
    std::size_t hypothesis, model;
  };
  std::vector<Task> tasks;
  std::vector<std::size_t> first_task;  // per hypothesis with models: its first task
  for (std::size_t k = 0; k < hypotheses.size(); ++k) {
    const std::size_t before = tasks.size();
    for (std::size_t m = 0; m < models.size(); ++m)
      if (models[m].class_name == hypotheses[k].class_name) tasks.push_back({k, m});
    if (tasks.size() > before) first_task.push_back(before);
  }
  first_task.push_back(tasks.size());
  std::vector<FurnitureFit> per_task(tasks.size());
  std::vector<std::string> errors(tasks.size());
  const auto n = static_cast<std::ptrdiff_t>(tasks.size());
  CADFIT_OMP(parallel for schedule(dynamic, 1))
  for (std::ptrdiff_t t = 0; t < n; ++t) {
    const Task& task = tasks[static_cast<std::size_t>(t)];
    try {
      FurnitureFit f =
          fit_hypothesis(scan, hypotheses[task.hypothesis], models[task.model], options, up);
      f.model = task.model;
      f.hypothesis = task.hypothesis;
      per_task[static_cast<std::size_t>(t)] = std::move(f);
    } catch (const std::exception& e) {
      errors[static_cast<std::size_t>(t)] = e.what();
    }
  }
  for (const auto& e : errors)
    if (!e.empty()) throw Error(Status::invalid_argument, e);
  std::vector<FurnitureFit> fits(first_task.size() - 1);
  for (std::size_t h = 0; h + 1 < first_task.size(); ++h) {
    FurnitureFit& best = fits[h];
    for (std::size_t t = first_task[h]; t < first_task[h + 1]; ++t) {
      const FurnitureFit& f = per_task[t];
      if (t == first_task[h] || f.score() > best.score() ||
          (f.score() == best.score() && f.rmse < best.rmse))
        best = f;
    }
  }
  return fits;
}

/// Share of the footprint of fit `a` (its model's bounding box in x, y, posed) that lies inside
/// the footprint of fit `b` (`footprint_overlap` of scene/footprint.hpp).
[[nodiscard]] inline double footprint_overlap(const FurnitureFit& a, const FurnitureModel& ma,
                                              const FurnitureFit& b, const FurnitureModel& mb) {
  return footprint_overlap(a.T_scene_model, ma.box_min, ma.box_max, b.T_scene_model, mb.box_min,
                           mb.box_max);
}

/// Two accepted objects of one class cannot occupy the same floor: when the footprints of two
/// accepted fits of the same class overlap by more than `max_overlap` (of either one's
/// footprint, `footprint_overlap`) and their origins (table tops, seats) lie within
/// `max_height_difference` of each other along z, the one with the lower coverage is rejected
/// (`accepted = false`, `suppressed_by` = the other). Objects of different classes may overlap
/// (a chair pushed under a desk: on room_scan1.pcd the seat fits 0.14 m below the desk top). Fits
/// are visited best coverage first (ties: lower index), so the result does not depend on their
/// order. O(accepted²).
inline void resolve_overlaps(std::vector<FurnitureFit>& fits,
                             const std::vector<FurnitureModel>& models, double max_overlap = 0.3,
                             double max_height_difference = 0.15) {
  std::vector<std::size_t> order;
  for (std::size_t f = 0; f < fits.size(); ++f)
    if (fits[f].accepted) order.push_back(f);
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return fits[a].score() > fits[b].score(); });
  std::vector<std::size_t> kept;
  for (const std::size_t f : order) {
    const FurnitureModel& mf = models.at(fits[f].model);
    for (const std::size_t k : kept) {
      const FurnitureModel& mk = models.at(fits[k].model);
      if (mk.class_name != mf.class_name) continue;
      if (std::abs(fits[f].T_scene_model.translation.z() - fits[k].T_scene_model.translation.z()) >
          max_height_difference)
        continue;
      if (footprint_overlap(fits[f], mf, fits[k], mk) > max_overlap ||
          footprint_overlap(fits[k], mk, fits[f], mf) > max_overlap) {
        fits[f].accepted = false;
        fits[f].suppressed_by = k;
        fits[f].message = "rejected: its footprint overlaps object " + std::to_string(k) +
                          " (same class, higher score)";
        break;
      }
    }
    if (fits[f].accepted) kept.push_back(f);
  }
}

}  // namespace cadfit
