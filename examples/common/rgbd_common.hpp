// Shared by cadfit-rgbd and cadfit-demo: the two solvers of the RGB-D pipeline (one scale-ICP
// type and one rigid-CPD type, so each program instantiates the heavy solver templates once),
// their settings, the re-scoring and the picture labels (the JSON of a detection: rgbd_json.hpp).
#pragma once
#include <cstdio>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/viz/text.hpp>

#include "usage_error.hpp"

namespace cadfit_examples {

/// Scale-ICP with trimmed correspondences (scan outliers: mixed pixels, table).
using RgbdScaleIcp =
    cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed>;
/// The same with the scaled point-to-plane step (`RgbdSolverConfig::sicp_metric` "plane"): the
/// residuals along the model's face normals.
using RgbdScalePlaneIcp =
    cadfit::Icp<cadfit::ScaledPointToPlane, cadfit::KdTreeMatcher, cadfit::Trimmed>;
/// Rigid CPD with scale (the auto Gauss back end).
using RgbdCpd = cadfit::RigidCpd;

/// Run-time settings of the pipeline's solvers.
struct RgbdSolverConfig {
  std::string method = "sicp";  ///< sicp | cpd
  int max_iterations = 0;       ///< 0: 60 for sicp and cpd
  /// Scale-ICP: kept fraction of correspondences. 1 (no trimming) measured best on the demo's
  /// frames: trimming drops the points that pin a partial view's pose and scale.
  double trim = 1.0;
  double w = 0.9;  ///< CPD outlier weight (the unseen back of the model is "outliers")
  /// Scale-ICP: Anderson acceleration of every start's solve (IcpOptions::anderson,
  /// icp/anderson.hpp; the mixed iterates kept inside the model's scale window). Off by default.
  bool anderson = false;
  /// CPD: stop when the relative change of the negative log-likelihood is at most this
  /// (`CpdOptions::tolerance`); 0: 1e-4 (cadfit-demo's `--cpd-tolerance`).
  double tolerance = 0.0;
  /// Scale-ICP's metric for the solver handed to `fit_detection` (its first-pass and flip
  /// starts; the library's own polish, settle and search stay point-to-point): "point"
  /// (`ScaledPointToPoint`, Umeyama) or "plane" (`ScaledPointToPlane`, the model's face normals).
  /// Only cadfit-demo fits with "plane" (its `fit_scan`; `fit_with` takes "point" only, so the
  /// other tools compile `fit_detection` for one scale-ICP type).
  std::string sicp_metric = "point";
  /// With "plane": `ScaledPointToPlane::point_weight`, the point-to-point term's weight (0: none).
  double plane_point_weight = 0.0;
};

/// Scale-ICP's settings of the pipeline (trim, iterations, step tolerances 1e-5, Anderson) on
/// either of its two estimators.
template <class Solver>
Solver make_scale_icp_as(const RgbdSolverConfig& c) {
  Solver s;
  s.rejector.overlap = c.trim;
  s.options.max_iterations = c.max_iterations > 0 ? c.max_iterations : 60;
  s.options.rotation_epsilon = 1e-5;
  s.options.translation_epsilon = 1e-5;
  s.options.scale_epsilon = 1e-5;
  s.options.anderson.enabled = c.anderson;
  return s;
}

/// The pipeline's scale-ICP (point-to-point).
inline RgbdScaleIcp make_scale_icp(const RgbdSolverConfig& c) {
  return make_scale_icp_as<RgbdScaleIcp>(c);
}

/// Scale-ICP with the scaled point-to-plane step (`sicp_metric` "plane").
inline RgbdScalePlaneIcp make_scale_plane_icp(const RgbdSolverConfig& c) {
  RgbdScalePlaneIcp s = make_scale_icp_as<RgbdScalePlaneIcp>(c);
  s.estimator.point_weight = c.plane_point_weight;
  return s;
}

inline RgbdCpd make_cpd(const RgbdSolverConfig& c) {
  RgbdCpd s;
  s.options.w = c.w;
  s.options.max_iterations = c.max_iterations > 0 ? c.max_iterations : 60;
  s.options.tolerance = c.tolerance > 0.0 ? c.tolerance : 1e-4;
  return s;
}

/// Stage 2 with the configured solver.
inline cadfit::DetectionFit fit_with(const RgbdSolverConfig& c, const cadfit::CloudD& cloud,
                                     const cadfit::ModelLibrary& library,
                                     const cadfit::FitOptions& options) {
  if (c.method == "sicp" && c.sicp_metric != "point")  // cadfit-demo's `fit_scan` takes "plane"
    throw UsageError("fit_with: scale-ICP's metric must be point, got '" + c.sicp_metric + "'");
  if (c.method == "sicp") return cadfit::fit_detection(cloud, library, make_scale_icp(c), options);
  if (c.method == "cpd") return cadfit::fit_detection(cloud, library, make_cpd(c), options);
  throw UsageError("--method must be sicp or cpd, got '" + c.method + "'");
}

/// The re-scoring of the pipeline: inlier rate × depth consistency of the rendered model with
/// the depth image under the detection mask (see `cadfit::depth_consistency`).
/// `occluders`: the other detections' masks (`cadfit::other_detections`; empty: none), where a
/// model pixel behind the observed surface weighs `occluder_weight` (0: hidden by that object;
/// 0.5: as any nearer surface, the behaviour before occluders were known).
/// `spill_depth_agree_px`: `ConsistencyOptions::spill_depth_agree_px` (0: off); `support` (none:
/// off) and `table_band` (metres; 0: off): `ConsistencyOptions::support_plane` and `table_band`;
/// `grazing_deg` (0: off): `ConsistencyOptions::grazing_deg`.
template <class T>
auto depth_rescore(const cadfit::Image<T>& depth, const cadfit::Mask& mask,
                   const cadfit::PinholeIntrinsics& K, double depth_scale,
                   const cadfit::Mask& occluders = {}, double occluder_weight = 0.0,
                   int spill_depth_agree_px = 0,
                   const std::optional<cadfit::PlaneEquation>& support = std::nullopt,
                   double table_band = 0.0, double grazing_deg = 0.0) {
  cadfit::ConsistencyOptions o;
  o.grazing_deg = grazing_deg;
  o.depth_scale = depth_scale;
  o.known_occluder_weight = occluder_weight;
  o.spill_depth_agree_px = spill_depth_agree_px;
  o.support_plane = support;
  o.table_band = table_band;
  auto consistency = cadfit::depth_consistency_scorer(depth, mask, K, o, occluders);
  return
      [consistency](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T_camera_model,
                    double inlier) { return inlier * consistency(m.mesh, T_camera_model).score; };
}

/// The pipeline's view-evidence options (`view_evidence_of`, `view_duel_of`): the frame's depth
/// scale and the weight of model pixels hidden by another detection.
inline cadfit::ViewEvidenceOptions evidence_options(double depth_scale, double occluder_weight) {
  cadfit::ViewEvidenceOptions o;
  o.depth_scale = depth_scale;
  o.known_occluder_weight = occluder_weight;
  return o;
}

/// The view evidence of the pipeline (silhouette, free space, visible-surface support against
/// the depth image under the detection mask; see `cadfit::view_evidence`), for
/// `FitOptions::evidence`.
/// `occluders` and `occluder_weight` as for `depth_rescore`; `support` (none: off) the plane the
/// object rests on (`support_plane_of`), with its `support_sigma`, `support_tolerance` and
/// `support_sink_tolerance` (metres; see `cadfit::ViewEvidenceOptions`);
/// `spill_depth_agree_px`: `ViewEvidenceOptions::spill_depth_agree_px` (0: off); `table_band`
/// (metres; 0: off): `ViewEvidenceOptions::table_band`, with `support`; `grazing_deg` (0: off):
/// `ViewEvidenceOptions::grazing_deg`.
template <class T>
auto view_evidence_of(
    const cadfit::Image<T>& depth, const cadfit::Mask& mask, const cadfit::PinholeIntrinsics& K,
    double depth_scale, const cadfit::Mask& occluders = {}, double occluder_weight = 0.0,
    const std::optional<cadfit::PlaneEquation>& support = std::nullopt,
    double support_sigma = cadfit::ViewEvidenceOptions{}.support_sigma,
    double support_tolerance = cadfit::ViewEvidenceOptions{}.support_tolerance,
    double support_sink_tolerance = cadfit::ViewEvidenceOptions{}.support_sink_tolerance,
    int spill_depth_agree_px = 0, double table_band = 0.0, double grazing_deg = 0.0) {
  cadfit::ViewEvidenceOptions o = evidence_options(depth_scale, occluder_weight);
  o.grazing_deg = grazing_deg;
  o.table_band = table_band;
  o.support_plane = support;
  o.support_sigma = support_sigma;
  o.support_tolerance = support_tolerance;
  o.support_sink_tolerance = support_sink_tolerance;
  o.spill_depth_agree_px = spill_depth_agree_px;
  return cadfit::view_evidence_scorer(depth, mask, K, o, 2, occluders);
}

/// The support plane of a detection for `view_evidence_of` (`cadfit::support_plane` with its
/// defaults and the frame's depth scale): the pixels around `mask` outside it and outside
/// `occluders` (the other detections' masks), against the detection's object cloud.
template <class T>
cadfit::SupportPlane support_plane_of(const cadfit::Image<T>& depth, const cadfit::Mask& mask,
                                      const cadfit::Mask& occluders,
                                      const cadfit::PinholeIntrinsics& K, double depth_scale,
                                      const cadfit::CloudD& object) {
  cadfit::SupportPlaneOptions o;
  o.depth_scale = depth_scale;
  return cadfit::support_plane(depth, mask, occluders, K, object, o);
}

/// The duel of the pipeline (`FitOptions::duel`): `cadfit::view_duel_scorer` with the masks,
/// tolerances and occluders of `view_evidence_of`.
template <class T>
auto view_duel_of(const cadfit::Image<T>& depth, const cadfit::Mask& mask,
                  const cadfit::PinholeIntrinsics& K, double depth_scale,
                  const cadfit::Mask& occluders = {}, double occluder_weight = 0.0) {
  return cadfit::view_duel_scorer(depth, mask, K, evidence_options(depth_scale, occluder_weight), 2,
                                  occluders);
}

/// A model name without its file extension ("cup/mug_03.off" -> "cup/mug_03").
inline std::string model_stem(const std::string& name) {
  const auto slash = name.find_last_of('/');
  const auto dot = name.find_last_of('.');
  if (dot == std::string::npos || (slash != std::string::npos && dot < slash)) return name;
  return name.substr(0, dot);
}

/// " TURN lo..hi" (degrees) for a fit whose turn about its up axis the frame cannot decide
/// (`ModelFit::turn_ambiguous`, a range short of the full turn: a hidden handle); "" otherwise.
inline std::string turn_note(const cadfit::ModelFit& fit) {
  if (!fit.turn_ambiguous || (fit.turn_lo_deg <= -180.0 && fit.turn_hi_deg >= 180.0)) return "";
  char note[48];
  std::snprintf(note, sizeof note, " TURN %.0f..%.0f", fit.turn_lo_deg, fit.turn_hi_deg);
  return note;
}

/// The picture label of a detection's best fit: "#index name s=score x=scale", " AMBIGUOUS"
/// when the two best models score within the ambiguity margin, then its `turn_note`.
inline std::string fit_label(int index, const cadfit::DetectionFit& fit,
                             const cadfit::ModelLibrary& library) {
  const auto& best = fit.best();
  std::string name = model_stem(library[best.model_index].name);
  if (const auto slash = name.find_last_of('/'); slash != std::string::npos)
    name = name.substr(slash + 1);
  char nums[64];
  std::snprintf(nums, sizeof nums, " s=%.2f x=%.3g", best.score, best.scale());
  return "#" + std::to_string(index) + " " + name + nums + (fit.ambiguous ? " AMBIGUOUS" : "") +
         turn_note(best);
}

/// A distinct colour per detection for pictures.
inline cadfit::Rgb palette(std::size_t i) {
  static const cadfit::Rgb colours[] = {{0, 230, 64},  {255, 64, 64}, {64, 128, 255},
                                        {255, 200, 0}, {230, 0, 230}, {0, 220, 220},
                                        {255, 128, 0}, {160, 255, 96}};
  return colours[i % (sizeof colours / sizeof colours[0])];
}

}  // namespace cadfit_examples
