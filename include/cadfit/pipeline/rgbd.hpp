#pragma once
/// \file
/// The detection-to-cloud RGB-D pipeline as library stages (the figure of the RGB-D CAD paper:
/// depth + detection mask → object cloud → multi-start alignment against every model of the
/// detected class → ranked fits → placed CAD models), so that a user composes their own pipeline
/// from the same parts. The algorithms live in their layers; this header names the stages and
/// includes them:
///
///   1. `object_cloud(depth, mask, K, ObjectCloudOptions)` (camera/object_cloud.hpp):
///      back-projection under the eroded mask, statistical outlier removal, voxel down-sampling
///      to about `target_points` points.
///   2. `fit_detection(cloud, library, solver, FitOptions)` (here): any `Registration` solver
///      from the multi-start driver against every model of a `ModelLibrary`, ranked; each fit
///      carries the model's pose in the camera frame.
///   2b. `depth_consistency` (metrics/depth_consistency.hpp) and `view_evidence`
///      (metrics/view_evidence.hpp, through `view_evidence_scorer` here): render-and-compare
///      checks of a pose against the depth image, used through `FitOptions::rescore` and
///      `FitOptions::evidence` to re-rank the starts; `other_detections` (camera/object_cloud.hpp)
///      gives them the frame's known occluders.
///   3. `draw_models(picture, K, placed)` and `scene_mesh(placed, scans)` (viz/models.hpp): a
///      picture of the best models projected onto the image and a merged virtual reconstruction.
///
/// Frames: the object cloud is in the camera frame (x right, y down, z forward, metres or
/// whatever unit `DepthOptions::depth_scale` gives). In the alignment the scan is the *source*
/// and the model the *target*, so solvers return T_model_scan (scan → model, scale ≈ model units
/// per metre); the pose reported is its inverse, T_camera_model (model → camera, scale ≈ metres
/// per model unit, 0.001 for millimetre models).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/object_cloud.hpp"
#include "cadfit/camera/occlusion.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/init/scale_window.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/metrics/depth_consistency.hpp"
#include "cadfit/metrics/view_evidence.hpp"
#include "cadfit/viz/models.hpp"

namespace cadfit {

// ---------------------------------------------------------------------------------------------
// Stage 2: fitting every model of the class
// ---------------------------------------------------------------------------------------------

/// One model's fit to a detection.
struct ModelFit {
  std::size_t model_index = 0;  ///< index into the library
  std::string model;            ///< the model's name in the library
  /// Best start's score: the inlier rate of the scan at `score_epsilon`, or, with
  /// `FitOptions::rescore`, what that returns (e.g. inlier rate × `depth_consistency`).
  double score = 0.0;
  double inlier_rate = 0.0;     ///< the best start's inlier rate of the scan
  double rmse = 0.0;            ///< best start's RMSE, scan units
  Similarity3d T_model_scan;    ///< the solver's transform (scan → model)
  Similarity3d T_camera_model;  ///< the pose: model → camera (the inverse), scale included
  Status status = Status::ok;   ///< the best start's solver status
  bool refined = false;         ///< the pose comes from the visible-surface refinement
  bool scale_searched = false;  ///< the pose comes from the view-evidence scale search
  bool polished = false;        ///< the pose comes from the scale-ICP polish (`polish_starts`)
  /// The parts of the view evidence at the pose (`FitOptions::evidence`; all 0 without it):
  /// silhouette IoU with the mask, free-space agreement, depth support of the visible surface
  /// (see `ViewEvidence`); `score` = inlier_rate × silhouette × free_space × visibility then.
  double silhouette = 0.0;
  double free_space = 0.0;
  double visibility = 0.0;  ///< see `silhouette`
  /// Model → camera scale (camera units per model unit, ≈ 0.001 for mm models seen in metres).
  [[nodiscard]] double scale() const noexcept { return T_camera_model.scale; }
};

/// The ranked fits of one detection (best first).
struct DetectionFit {
  std::vector<ModelFit> ranking;  ///< one per model, by score (desc), ties by RMSE then index
  /// (best score − second score) / best score, in [0, 1]; 1 with a single model (or a best
  /// score of 0 with a single model), 0 for a tie.
  double margin = 1.0;
  /// margin < `FitOptions::ambiguity_margin`: the two best models explain the view about equally
  /// well (e.g. a can and a glass of the same size seen from the side), so the choice between
  /// them is not evidence.
  bool ambiguous = false;
  /// The best fit; throws `Error(empty_input)` when nothing was fitted.
  [[nodiscard]] const ModelFit& best() const {
    if (ranking.empty()) throw Error(Status::empty_input, "DetectionFit: no model was fitted");
    return ranking.front();
  }
};

/// Settings of `refine_visible`.
struct VisibleRefineOptions {
  int max_iterations = 40;  ///< at most this many match-and-solve rounds
  /// Fraction of the visible-model → scan pairs kept (the nearest ones): the rest are model
  /// surface the scan does not see (hidden by another object, outside the eroded mask). The
  /// default keeps all: on a partial view every visible sample must find scan support, which is
  /// what pins the scale; an occluded object keeps its unrefined fit when that scores higher.
  double model_keep = 1.0;
  double scan_keep = 0.95;  ///< fraction of the scan → visible-model pairs kept
  /// A sample is visible when cos(angle between its normal and the ray to the camera) exceeds
  /// this: grazing samples at the silhouette are left out, because depth cameras lose those
  /// pixels (mixed depth, mask erosion) and unsupported rim samples would shrink the model.
  double min_facing = 0.3;
  double epsilon = 1e-6;  ///< stop once an update moves no model point by more than ε × extent
  /// Model → camera scale bounds (camera units per model unit); lo == hi: scale fixed.
  ScaleBounds scale{};
  /// Optional occlusion test: true when a camera-frame point is hidden behind a nearer observed
  /// surface (another object in front). Hidden samples are not visible. `occlusion_test` makes
  /// one from a depth image; empty: only back-facing samples are culled.
  std::function<bool(const Eigen::Vector3d&)> hidden{};
};

/// Settings of `fit_detection`.
struct FitOptions {
  /// Starts (rotations; the cube group's 24 by default), score ε, threads over starts.
  /// `score_epsilon` is in scan units (metres); ≤ 0 there means "automatic" here:
  /// `auto_epsilon_factor` × the cloud's point spacing.
  MultiStartOptions multi_start{};
  double auto_epsilon_factor = 2.0;  ///< see `multi_start`
  /// Per-model scale window for scale-estimating solvers, relative to the size ratio
  /// ρ = diag(model samples) / diag(scan) (model units per scan unit): the scan → model scale is
  /// bounded to [lo·ρ, hi·ρ]. A partial view makes the scan smaller than the object, so the true
  /// scale lies below ρ; `lo` allows heavy occlusion, `hi` a scan with some background. Applied
  /// to solvers that expose bounds (`Icp<ScaledPointToPoint, ...>::estimator.bounds`,
  /// `Cpd<RigidTransform, ...>::transform.scale_min/max`) and to the first scale guess.
  /// Set `use_scale_window = false` to keep the solver's own bounds.
  bool use_scale_window = true;
  double scale_window_lo = 0.3;  ///< see above
  double scale_window_hi = 2.0;  ///< see above
  /// Optional re-scoring of every start: `rescore(model, T_camera_model, inlier_rate)` → score
  /// (higher is better). Starts and models are then ranked by it. Called on the calling thread.
  /// Typical: `inlier_rate * depth_consistency(...).score`, which rejects poses whose rendering
  /// disagrees with the depth image (upside-down cups, wrong proportions) that the scan-only
  /// inlier rate cannot tell apart.
  std::function<double(const LibraryModel&, const Similarity3d&, double)> rescore{};
  /// Visible-surface refinement (`refine_visible`, symmetric scale-ICP on the model's
  /// camera-facing samples) of each model's `refine_starts` best starts (by score); a refined
  /// pose replaces the start's when it scores higher. 0 turns it off. Its scale bounds come from
  /// the scale window (a rigid solver's scale stays fixed); `refine.scale` is ignored.
  int refine_starts = 3;
  /// When in (0, 1] (0: off): each of those starts is refined a second time with this `model_keep`
  /// (for views where other objects hide part of the model), and the better-scoring one counts.
  double refine_occluded_keep = 0.7;
  VisibleRefineOptions refine{};  ///< see `refine_starts`
  /// Optional view evidence of a pose (`view_evidence_scorer` makes one from the depth image
  /// and the detection mask). When set, every start's score (the inlier rate, or what `rescore`
  /// returns) is multiplied by its `ViewEvidence::score`, the parts are reported in each
  /// `ModelFit`, and the scale search below runs.
  std::function<ViewEvidence(const LibraryModel&, const Similarity3d&)> evidence{};
  /// View-evidence scale search (with `evidence` and a scale-estimating solver): each model's
  /// `scale_search_starts` best poses are re-fitted by fixed-scale ICP (scan → model, the scale
  /// held at s·(1 + k·`scale_search_step`), k = −`scale_search_steps`..`scale_search_steps`,
  /// inside the scale window) and scored; then around the best, at a quarter of the step. The
  /// best-scoring pose counts. A partial view leaves the scale weakly pinned by scan → model
  /// distances; the silhouette and free space pin it. 0 turns it off.
  /// Scale-ICP polish (scale-estimating solvers only; 0 turns it off): the fit so far and each
  /// model's `polish_starts` best starts (by score) are re-fitted by scan → model scale-ICP
  /// (`Icp<ScaledPointToPoint>`, scale inside the scale window, `polish_iterations` rounds) and
  /// re-scored; a polished pose replaces the fit when it scores higher. CPD's wide basin finds
  /// the orientation, but on a partial view its mixture pulls the scan toward the model's unseen
  /// back and the scale comes out small (0.66 on the YCB mustard bottle); scale-ICP from its pose
  /// removes that bias. For scale-ICP itself it re-runs converged starts (a few rounds each).
  int polish_starts = 3;
  int polish_iterations = 40;  ///< see `polish_starts`
  int scale_search_starts = 2;
  double scale_search_step = 0.03;   ///< see `scale_search_starts` (relative)
  int scale_search_steps = 3;        ///< see `scale_search_starts`
  int scale_search_iterations = 15;  ///< ICP iterations per scale
  /// `DetectionFit::ambiguous` when the relative margin of the best over the second model is
  /// below this.
  double ambiguity_margin = 0.03;
  /// Called after each model (on the calling thread): (models done, model count, that fit).
  std::function<void(std::size_t, std::size_t, const ModelFit&)> progress{};
};

namespace detail {
inline double diagonal_of(const Eigen::Matrix3Xd& p) {
  return p.cols() ? (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).norm() : 0.0;
}
}  // namespace detail

/// What `refine_visible` returns.
struct VisibleRefinement {
  Similarity3d T_camera_model;  ///< the refined pose
  int iterations = 0;           ///< rounds run
  std::size_t visible = 0;      ///< model samples facing the camera at the final pose
  double rmse = 0.0;  ///< RMS distance of the kept pairs at the final round (camera units)
};

/// Refines a model pose against an object cloud by *symmetric* scale-ICP on the model's visible
/// surface. A scan → model fit alone (what scale-ICP minimises) cannot see model surface that
/// has no scan support, so on a partial view it can shrink the scan into a narrower part of the
/// model (a bottle's neck) or slide it along a cylinder; matching the model's camera-facing
/// samples back to the scan as well penalises exactly that. Each round: the model samples are
/// moved to the camera frame, those whose normal faces the camera (−n·p/‖p‖ > `min_facing`,
/// camera at the origin) are the visible set; every scan point is paired with its nearest visible
/// sample and every visible sample with its nearest scan point (each set trimmed to its `keep`
/// fraction of nearest pairs); one similarity (Umeyama, scale clamped to `options.scale`) moves the
/// model.
///
/// `scan` is in the camera frame, `scan_tree` its kd-tree (built once by the caller and shared),
/// `samples` the model's samples with outward normals (model frame). Throws `Error` for samples
/// without normals, empty inputs or options out of range. Returns the start pose unchanged when
/// fewer than 3 samples are visible. O(iterations × (N + M) log(N + M)). Pure.
template <PointCloud Scan>
[[nodiscard]] VisibleRefinement refine_visible(const Scan& scan, const KdTree<double>& scan_tree,
                                               const CloudD& samples,
                                               const Similarity3d& T_camera_model,
                                               const VisibleRefineOptions& options = {}) {
  if (!samples.has_normals())
    throw Error(Status::invalid_argument, "refine_visible: the model samples have no normals");
  if (point_count(scan) < 3 || samples.size() < 3)
    throw Error(Status::too_few_points,
                "refine_visible: scan and model need at least 3 points each");
  if (!(options.min_facing >= 0.0 && options.min_facing < 1.0))
    throw Error(Status::invalid_argument, "refine_visible: min_facing must be in [0, 1)");
  if (!(options.model_keep > 0.0 && options.model_keep <= 1.0) ||
      !(options.scan_keep > 0.0 && options.scan_keep <= 1.0))
    throw Error(Status::invalid_argument,
                "refine_visible: model_keep and scan_keep must be in (0, 1]");
  if (!(options.scale.lo > 0.0 && options.scale.lo <= options.scale.hi) &&
      !(options.scale.lo == 0.0 && options.scale.hi > 0.0))
    throw Error(Status::invalid_argument,
                "refine_visible: scale bounds need 0 <= lo <= hi, hi > 0");
  const Eigen::Matrix3Xd q = to_matrix<double>(scan);
  const Eigen::Index n = q.cols(), m = samples.points.cols();
  VisibleRefinement out;
  out.T_camera_model = T_camera_model;
  Eigen::Matrix3Xd visible(3, m);
  std::vector<std::pair<double, Eigen::Index>> scan_pairs(static_cast<std::size_t>(n));
  std::vector<std::pair<double, Eigen::Index>> model_pairs(static_cast<std::size_t>(m));
  std::vector<std::uint32_t> scan_match(static_cast<std::size_t>(n)),
      model_match(static_cast<std::size_t>(m));
  const double extent = detail::diagonal_of(q);
  const Eigen::Vector3d centre = q.rowwise().mean();
  Similarity3d T = T_camera_model;
  for (int it = 0; it < options.max_iterations; ++it) {
    // Visible samples at the current pose.
    const Eigen::Matrix3d sR = T.scale * T.rotation;
    Eigen::Index v = 0;
    for (Eigen::Index j = 0; j < m; ++j) {
      const Eigen::Vector3d p = sR * samples.points.col(j) + T.translation;
      if (-(T.rotation * samples.normals.col(j)).dot(p) > options.min_facing * p.norm() &&
          !(options.hidden && options.hidden(p)))
        visible.col(v++) = p;
    }
    out.visible = static_cast<std::size_t>(v);
    if (v < 3) break;
    const Eigen::Matrix3Xd vis = visible.leftCols(v);
    const KdTree<double> vis_tree(vis);
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto nb = vis_tree.nearest(Eigen::Vector3d(q.col(i)));
      scan_pairs[static_cast<std::size_t>(i)] = {nb.squared_distance, i};
      scan_match[static_cast<std::size_t>(i)] = nb.index;
    }
    model_pairs.resize(static_cast<std::size_t>(v));
    for (Eigen::Index j = 0; j < v; ++j) {
      const auto nb = scan_tree.nearest(Eigen::Vector3d(vis.col(j)));
      model_pairs[static_cast<std::size_t>(j)] = {nb.squared_distance, j};
      model_match[static_cast<std::size_t>(j)] = nb.index;
    }
    const auto keep = [](std::vector<std::pair<double, Eigen::Index>>& pairs, double fraction) {
      const auto k = std::max<std::size_t>(
          1, static_cast<std::size_t>(std::ceil(fraction * static_cast<double>(pairs.size()))));
      if (k < pairs.size())
        std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(k - 1),
                         pairs.end());
      return std::min(k, pairs.size());
    };
    const std::size_t ks = keep(scan_pairs, options.scan_keep),
                      km = keep(model_pairs, options.model_keep);
    // Pairs model point (camera frame, current pose) → scan point; one similarity for both sets.
    CorrespondenceSums sums(centre, centre);
    double sq = 0.0;
    for (std::size_t a = 0; a < ks; ++a) {
      const Eigen::Index i = scan_pairs[a].second;
      sums.add(vis.col(scan_match[static_cast<std::size_t>(i)]), q.col(i));
      sq += scan_pairs[a].first;
    }
    for (std::size_t a = 0; a < km; ++a) {
      const Eigen::Index j = model_pairs[a].second;
      sums.add(vis.col(j), q.col(model_match[static_cast<std::size_t>(j)]));
      sq += model_pairs[a].first;
    }
    out.rmse = std::sqrt(sq / static_cast<double>(ks + km));
    const ScaleBounds b{options.scale.lo / T.scale, options.scale.hi / T.scale};
    Similarity3d delta;
    try {
      delta = umeyama(sums, b);
    } catch (const Error&) {
      break;  // degenerate pairs: keep the last good pose
    }
    T = delta * T;
    out.iterations = it + 1;
    // Bound on how far the update moves a point within the scan's extent of its centre.
    const double move =
        (delta.scale * delta.rotation - Eigen::Matrix3d::Identity()).norm() * extent +
        (delta * centre - centre).norm();
    if (move <= options.epsilon * extent) break;
  }
  out.T_camera_model = T;
  return out;
}

/// Stage 2: aligns `cloud` (source: the object cloud, camera frame) to every model of `library`
/// (target: each model's samples) with `solver` from the multi-start driver, and ranks the
/// models by their best start's score (the inlier rate of the scan; ties by RMSE in scan units,
/// then by index) — Table 2 of the RGB-D CAD paper. Each fit carries T_model_scan and the pose
/// T_camera_model = T_model_scan⁻¹. Generic over the solver (any `Registration`: ICP,
/// scale-ICP, CPD). See `FitOptions` for the per-model scale window and the automatic ε.
///
/// Throws `Error` for an empty library or an invalid cloud (fewer than 3 points, non-finite).
/// Complexity: |library| × |rotations| solves. Thread safety: pure; starts run on
/// `multi_start.threads` threads, and the result does not depend on their number.
template <Registration Solver, PointCloud Scan>
[[nodiscard]] DetectionFit fit_detection(const Scan& cloud, const ModelLibrary& library,
                                         const Solver& solver, const FitOptions& options = {}) {
  if (library.empty())
    throw Error(Status::empty_input, "fit_detection: the model library is empty");
  require_valid_cloud(cloud, "fit_detection: object cloud");
  if (point_count(cloud) < 3)
    throw Error(Status::too_few_points, "fit_detection: the object cloud has fewer than 3 points");
  const Eigen::Matrix3Xd scan = to_matrix<double>(cloud);
  MultiStartOptions ms = options.multi_start;
  if (!(ms.score_epsilon > 0.0))
    ms.score_epsilon = options.auto_epsilon_factor * scan_spacing(scan);
  if (!(ms.score_epsilon > 0.0))
    throw Error(Status::degenerate_input, "fit_detection: the object cloud has zero point spacing");
  const double scan_diag = detail::diagonal_of(scan);
  if (options.refine_starts < 0)
    throw Error(Status::invalid_argument, "fit_detection: refine_starts must be >= 0");
  if (options.polish_starts < 0 || options.polish_iterations < 1)
    throw Error(Status::invalid_argument,
                "fit_detection: polish_starts must be >= 0 and polish_iterations >= 1");
  if (options.scale_search_starts < 0 || options.scale_search_steps < 0 ||
      options.scale_search_iterations < 1 ||
      !(options.scale_search_step > 0.0 &&
        options.scale_search_step < 0.5 / std::max(1, options.scale_search_steps)))
    throw Error(Status::invalid_argument,
                "fit_detection: scale search needs starts >= 0, steps >= 0, iterations >= 1 and "
                "0 < step < 0.5 / steps");
  if (!(options.ambiguity_margin >= 0.0))
    throw Error(Status::invalid_argument, "fit_detection: ambiguity_margin must be >= 0");
  const Eigen::Vector3d scan_centroid = scan.rowwise().mean();
  DetectionFit out;
  out.ranking.reserve(library.size());
  std::optional<KdTree<double>> scan_tree;  // built on first use, shared by every model
  for (std::size_t i = 0; i < library.size(); ++i) {
    const LibraryModel& model = library[i];
    MultiStartOptions msi = ms;
    Solver s = solver;
    std::optional<ScaleBounds> window;  // scan → model
    if (Solver::estimates_scale && options.use_scale_window && scan_diag > 0.0) {
      const double rho = detail::diagonal_of(model.samples.points) / scan_diag;
      const double lo = options.scale_window_lo * rho, hi = options.scale_window_hi * rho;
      s = with_scale_bounds(solver, ScaleBounds{lo, hi});
      msi.scale_guess_bounds = {lo, hi};
      window = ScaleBounds{lo, hi};
    }
    const auto prepared = detail::prepare_library_model(s, model);
    const MultiStartResult fits = multi_start(s, scan, prepared, *model.tree, msi);
    const auto score_of = [&](const Similarity3d& T_camera_model, double inlier) {
      const double base = options.rescore ? options.rescore(model, T_camera_model, inlier) : inlier;
      return options.evidence ? base * options.evidence(model, T_camera_model).score : base;
    };
    std::vector<double> scores(fits.starts.size());
    for (std::size_t k = 0; k < fits.starts.size(); ++k)
      scores[k] = score_of(fits.starts[k].result.transform.inverse(), fits.starts[k].score);
    std::vector<std::size_t> order(fits.starts.size());
    for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
    std::stable_sort(order.begin(), order.end(),
                     [&](std::size_t a, std::size_t b) { return scores[a] > scores[b]; });
    const Start& best = fits.starts[order.front()];
    ModelFit f;
    f.model_index = i;
    f.model = model.name;
    f.score = scores[order.front()];
    f.inlier_rate = best.score;
    f.T_model_scan = best.result.transform;
    f.T_camera_model = f.T_model_scan.inverse();
    f.rmse = best.result.rmse / f.T_model_scan.scale;
    f.status = best.result.status;
    // Visible-surface refinement of the best few starts; a refined pose replaces the fit when it
    // scores higher.
    if (options.refine_starts > 0 && model.samples.has_normals()) {
      if (!scan_tree) scan_tree.emplace(scan);
      for (std::size_t r = 0;
           r < std::min<std::size_t>(static_cast<std::size_t>(options.refine_starts), order.size());
           ++r) {
        const Start& st = fits.starts[order[r]];
        if (st.result.status != Status::ok && st.result.status != Status::not_converged) continue;
        const Similarity3d T0 = st.result.transform.inverse();
        VisibleRefineOptions ro = options.refine;
        if (!Solver::estimates_scale)
          ro.scale = {T0.scale, T0.scale};
        else if (window)
          ro.scale = {1.0 / window->hi, 1.0 / window->lo};
        for (const double keep : {options.refine.model_keep, options.refine_occluded_keep}) {
          if (!(keep > 0.0)) continue;
          ro.model_keep = keep;
          const VisibleRefinement ref = refine_visible(scan, *scan_tree, model.samples, T0, ro);
          const Similarity3d T_model_scan = ref.T_camera_model.inverse();
          const double inlier =
              detail::source_inlier_rate(scan, *model.tree, T_model_scan, msi.score_epsilon);
          const double sc = score_of(ref.T_camera_model, inlier);
          if (sc > f.score) {
            f.score = sc;
            f.inlier_rate = inlier;
            f.T_model_scan = T_model_scan;
            f.T_camera_model = ref.T_camera_model;
            f.rmse = ref.rmse;
            f.refined = true;
          }
        }
      }
    }
    // Scale-ICP polish of the fit and of the best starts.
    if (Solver::estimates_scale && options.polish_starts > 0) {
      using PolishIcp = Icp<ScaledPointToPoint, KdTreeMatcher, Trimmed>;
      PolishIcp icp;
      icp.rejector.overlap = 1.0;
      icp.options.max_iterations = options.polish_iterations;
      icp.options.rotation_epsilon = icp.options.translation_epsilon = 1e-5;
      icp.options.scale_epsilon = 1e-5;
      if (window) icp.estimator.bounds = *window;
      const PolishIcp::Target target = icp.prepare(model.tree);
      std::vector<Similarity3d> seeds{f.T_model_scan};
      for (std::size_t r = 0;
           r < std::min<std::size_t>(static_cast<std::size_t>(options.polish_starts), order.size());
           ++r) {
        const Start& st = fits.starts[order[r]];
        if (st.result.status == Status::ok || st.result.status == Status::not_converged)
          seeds.push_back(st.result.transform);
      }
      for (const Similarity3d& seed : seeds) {
        const Result res = icp.solve(scan, target, seed);
        if (res.status != Status::ok && res.status != Status::not_converged) continue;
        const double inlier =
            detail::source_inlier_rate(scan, *model.tree, res.transform, msi.score_epsilon);
        const Similarity3d T_camera_model = res.transform.inverse();
        const double sc = score_of(T_camera_model, inlier);
        if (!(sc > f.score)) continue;
        f.score = sc;
        f.inlier_rate = inlier;
        f.T_model_scan = res.transform;
        f.T_camera_model = T_camera_model;
        f.rmse = res.rmse / res.transform.scale;
        f.status = res.status;
        f.polished = true;
      }
    }
    // View-evidence scale search: fixed-scale ICP at a ladder of scales around the best poses.
    if (options.evidence && Solver::estimates_scale && options.scale_search_starts > 0 &&
        options.scale_search_steps > 0) {
      using FixedScaleIcp = Icp<ScaledPointToPoint, KdTreeMatcher, Trimmed>;
      FixedScaleIcp icp;
      icp.rejector.overlap = 0.9;  // mixed pixels and background at the mask border
      icp.options.max_iterations = options.scale_search_iterations;
      const FixedScaleIcp::Target target = icp.prepare(model.tree);
      const double s_lo = window ? 1.0 / window->hi : 0.0,
                   s_hi = window ? 1.0 / window->lo : std::numeric_limits<double>::infinity();
      std::vector<Similarity3d> seeds{f.T_camera_model};
      for (std::size_t r = 0;
           r < order.size() && static_cast<int>(seeds.size()) < options.scale_search_starts; ++r)
        if (f.refined || f.polished || r > 0)
          seeds.push_back(fits.starts[order[r]].result.transform.inverse());
      Similarity3d best_seed = f.T_camera_model;
      // One ICP at a fixed model → camera scale from `seed` (rescaled about the scan centroid).
      const auto try_scale = [&](const Similarity3d& seed, double scale) {
        if (!(scale >= s_lo && scale <= s_hi)) return false;
        Similarity3d init = seed;
        init.scale = scale;
        init.translation =
            scan_centroid - scale * (seed.rotation * (seed.inverse() * scan_centroid));
        FixedScaleIcp solver = icp;
        solver.estimator.bounds = {1.0 / scale, 1.0 / scale};
        const Result res = solver.solve(scan, target, init.inverse());
        if (res.status != Status::ok && res.status != Status::not_converged) return false;
        const double inlier =
            detail::source_inlier_rate(scan, *model.tree, res.transform, msi.score_epsilon);
        const Similarity3d T_camera_model = res.transform.inverse();
        const double sc = score_of(T_camera_model, inlier);
        if (!(sc > f.score)) return false;
        f.score = sc;
        f.inlier_rate = inlier;
        f.T_model_scan = res.transform;
        f.T_camera_model = T_camera_model;
        f.rmse = res.rmse / res.transform.scale;
        f.status = res.status;
        f.scale_searched = true;
        best_seed = T_camera_model;
        return true;
      };
      const int n = options.scale_search_steps;
      const double step = options.scale_search_step;
      for (const Similarity3d& seed : seeds)
        for (int k = -n; k <= n; ++k) try_scale(seed, seed.scale * (1.0 + k * step));
      const Similarity3d centre = best_seed;
      for (int k = -3; k <= 3; ++k)
        if (k != 0) try_scale(centre, centre.scale * (1.0 + k * step / 4.0));
    }
    if (options.evidence) {
      const ViewEvidence ev = options.evidence(model, f.T_camera_model);
      f.silhouette = ev.silhouette;
      f.free_space = ev.free_space;
      f.visibility = ev.visibility;
    }
    out.ranking.push_back(f);
    if (options.progress) options.progress(i + 1, library.size(), out.ranking.back());
  }
  std::stable_sort(out.ranking.begin(), out.ranking.end(),
                   [](const ModelFit& a, const ModelFit& b) {
                     if (a.score != b.score) return a.score > b.score;
                     return a.rmse < b.rmse;
                   });
  if (out.ranking.size() > 1) {
    const double s1 = out.ranking[0].score, s2 = out.ranking[1].score;
    out.margin = s1 > 0.0 ? std::clamp((s1 - s2) / s1, 0.0, 1.0) : 0.0;
  }
  out.ambiguous = out.margin < options.ambiguity_margin;
  return out;
}

/// A `FitOptions::evidence` callable: `view_evidence` of a model at a pose against `depth`
/// under `mask` with `K`. The mask border is uncertain by `border_px` pixels either way
/// (detector masks overlap the background by a few pixels, hand-drawn ones miss by one or two):
/// the mask eroded by `border_px` is the object for sure and outside the mask dilated by it is
/// not (see the two-mask `view_evidence`); both are made once here. The callable keeps a
/// reference to `depth`, which must outlive it. Throws `Error` for a negative `border_px` or,
/// at the call, as `view_evidence` does.
///
/// `occluders` (empty: none) is the union of the *other* detections' masks of the frame: model
/// pixels there, behind the observed surface, are hidden by another object and weigh
/// `ViewEvidenceOptions::known_occluder_weight` (see `view_evidence`). It is dilated by
/// `border_px` as the mask is.
template <class T>
[[nodiscard]] std::function<ViewEvidence(const LibraryModel&, const Similarity3d&)>
view_evidence_scorer(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                     const ViewEvidenceOptions& options = {}, int border_px = 2,
                     const Mask& occluders = {}) {
  if (border_px < 0) throw Error(Status::invalid_argument, "view_evidence_scorer: border_px < 0");
  mask.validate("view_evidence_scorer: mask");
  if (!occluders.data.empty()) occluders.validate("view_evidence_scorer: occluders");
  auto inner = std::make_shared<const Mask>(border_px ? erode_mask(mask, border_px) : mask);
  auto outer = std::make_shared<const Mask>(border_px ? dilate_mask(mask, border_px) : mask);
  auto occ = std::make_shared<const Mask>(
      border_px && !occluders.data.empty() ? dilate_mask(occluders, border_px) : occluders);
  return [&depth, inner, outer, occ, K, options](const LibraryModel& model,
                                                 const Similarity3d& T_camera_model) {
    return view_evidence(depth, *inner, *outer, K, model.mesh, T_camera_model, options,
                         occ->data.empty() ? nullptr : occ.get());
  };
}

}  // namespace cadfit
