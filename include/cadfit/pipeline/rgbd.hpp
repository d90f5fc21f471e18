#pragma once
/// \file
/// The detection-to-cloud RGB-D pipeline as library stages (the figure of the RGB-D CAD paper:
/// depth + detection mask → object cloud → multi-start alignment against every model of the
/// detected class → ranked fits → placed CAD models), so that a user composes their own pipeline
/// from the same parts:
///
///   1. `object_cloud(depth, mask, K, ObjectCloudOptions)`: back-projection under the eroded
///      mask, statistical outlier removal, voxel down-sampling to about `target_points` points.
///   2. `fit_detection(cloud, library, solver, FitOptions)`: any `Registration` solver from the
///      multi-start driver against every model of a `ModelLibrary`, ranked; each fit carries the
///      model's pose in the camera frame.
///   2b. `depth_consistency(depth, mask, K, mesh, T_camera_model)`: render-and-compare check of a
///      pose against the depth image, used through `FitOptions::rescore` to re-rank the starts.
///   3. `draw_models(picture, K, placed)` and `scene_mesh(placed, scans)`: a picture of the
///      best models projected onto the image and a merged virtual reconstruction.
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
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/backproject.hpp"
#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/filter/outliers.hpp"
#include "cadfit/filter/voxel_grid.hpp"
#include "cadfit/image/draw.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

// ---------------------------------------------------------------------------------------------
// Stage 1: the object cloud
// ---------------------------------------------------------------------------------------------

/// Settings of `object_cloud`.
struct ObjectCloudOptions {
  DepthOptions depth{};  ///< depth scale (metres per raw unit) and the kept depth range
  /// Mask border erosion (pixels) before back-projection: detector masks overlap the background
  /// by a few pixels and depth at object borders mixes both sides. Masks too small to survive
  /// the erosion are eroded less (halving the radius until at least `min_points` pixels stay).
  int erode_px = 3;
  /// Statistical outlier removal (mean distance to the k nearest neighbours); off when
  /// `outliers.neighbors` is 0.
  StatisticalOutlierOptions outliers{16, 1.5};
  /// Points to keep after voxel down-sampling (about; the voxel edge is searched so that the
  /// count lands within ±30%). 0 keeps every point.
  std::size_t target_points = 1500;
  /// Keep only points within this distance (depth units after scaling) of the median depth of
  /// the detection (removes background seen through a loose mask); infinity = off.
  double max_depth_from_median = std::numeric_limits<double>::infinity();
  /// Fewer valid points than this after cleaning: status `too_few_points`.
  std::size_t min_points = 30;
};

/// What `object_cloud` returns: the cleaned camera-frame cloud and the counts of each step, so
/// a caller can say why a detection gave few or no points.
template <std::floating_point S>
struct ObjectCloud {
  Cloud<S> cloud;                    ///< cleaned points, camera frame
  std::size_t mask_pixels = 0;       ///< pixels of the mask
  std::size_t eroded_pixels = 0;     ///< pixels left after erosion
  int erode_px = 0;                  ///< erosion radius actually used
  std::size_t depth_points = 0;      ///< back-projected points (valid depth under the eroded mask)
  std::size_t inlier_points = 0;     ///< after the depth band and the outlier filter
  double voxel_size = 0.0;           ///< voxel edge used (0: no down-sampling)
  /// `ok`; `empty_input` when the mask is empty or no pixel under it has valid depth;
  /// `too_few_points` when fewer than `min_points` remain. `cloud` may be empty unless `ok`.
  Status status = Status::ok;
  std::string message;               ///< why, when not ok
};

/// Down-samples `cloud` on a voxel grid whose edge is searched so that about `target_points`
/// centroids remain (within ±30%, at most 6 tries; the edge starts from the bounding box and is
/// rescaled by √(count / target) — points on a surface). Returns the cloud unchanged when it
/// already has at most `target_points` points or `target_points` is 0, and writes the edge used
/// (0 for none) to `voxel_size`. Deterministic. O(tries · N log N). Thread safety: pure.
template <std::floating_point S>
[[nodiscard]] Cloud<S> downsample_to_count(const Cloud<S>& cloud, std::size_t target_points, double* voxel_size = nullptr) {
  if (voxel_size) *voxel_size = 0.0;
  const std::size_t n = cloud.size();
  if (target_points == 0 || n <= target_points) return cloud;
  const Eigen::Matrix<S, 3, 1> extent = cloud.points.rowwise().maxCoeff() - cloud.points.rowwise().minCoeff();
  // A surface patch of the bounding box's two largest sides holding target_points samples.
  Eigen::Vector3d e = extent.template cast<double>();
  std::sort(e.data(), e.data() + 3);
  double v = std::sqrt(std::max(e[2] * e[1], e[2] * e[2] * 1e-4) / static_cast<double>(target_points));
  Cloud<S> best = cloud;
  double best_v = 0.0, best_err = std::numeric_limits<double>::infinity();
  for (int attempt = 0; attempt < 6 && v > 0.0; ++attempt) {
    Cloud<S> d = voxel_downsample(cloud, v);
    const double ratio = static_cast<double>(d.size()) / static_cast<double>(target_points);
    const double err = std::abs(std::log(ratio));
    if (err < best_err) best = std::move(d), best_v = v, best_err = err;
    if (ratio > 0.7 && ratio < 1.3) break;
    v *= std::sqrt(ratio);
  }
  if (voxel_size) *voxel_size = best_v;
  return best;
}

/// Stage 1: the cleaned cloud of one detection. Erodes `mask` by `erode_px`, back-projects the
/// depth under it with `K` (see `backproject`), keeps points within `max_depth_from_median` of
/// the median depth, removes statistical outliers and down-samples to about `target_points`.
///
/// Throws `Error(invalid_argument)` for invalid intrinsics (fx ≤ 0, ...), a multi-channel depth
/// image, or a depth image, intrinsics and mask of different sizes (bad input). A mask with no
/// valid depth, or too few points left, is *not* an exception: the result carries that status
/// and a message, so a pipeline can report the detection and go on.
/// Complexity O(pixels·erode_px + N log N). Thread safety: pure.
template <std::floating_point S = double, class T>
[[nodiscard]] ObjectCloud<S> object_cloud(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                                          const ObjectCloudOptions& options = {}) {
  K.validate("object_cloud: intrinsics");
  depth.validate("object_cloud: depth image");
  mask.validate("object_cloud: mask");
  if (mask.width != depth.width || mask.height != depth.height)
    throw Error(Status::invalid_argument, "object_cloud: mask is " + std::to_string(mask.width) + "x" +
                                              std::to_string(mask.height) + " but the depth image is " +
                                              std::to_string(depth.width) + "x" + std::to_string(depth.height));
  if (options.erode_px < 0) throw Error(Status::invalid_argument, "object_cloud: erode_px must be >= 0");
  if (!(options.max_depth_from_median > 0))
    throw Error(Status::invalid_argument, "object_cloud: max_depth_from_median must be positive");
  ObjectCloud<S> out;
  out.mask_pixels = mask.count();
  if (out.mask_pixels == 0) {
    out.status = Status::empty_input;
    out.message = "the detection mask is empty";
    return out;
  }
  int r = options.erode_px;
  Mask eroded = erode_mask(mask, r);
  while (r > 0 && eroded.count() < options.min_points) {
    r /= 2;
    eroded = erode_mask(mask, r);
  }
  out.erode_px = r;
  out.eroded_pixels = eroded.count();
  DepthCloud<S> raw = backproject<S>(depth, K, eroded, options.depth);
  out.depth_points = raw.cloud.size();
  if (raw.status != Status::ok) {
    out.status = Status::empty_input;
    out.message = "no valid depth under the mask (" + std::to_string(raw.selected_pixels) + " pixels, " +
                  std::to_string(raw.invalid_depth) + " with zero or invalid depth, " +
                  std::to_string(raw.out_of_range) + " out of range)";
    return out;
  }
  Cloud<S> pts = std::move(raw.cloud);
  if (std::isfinite(options.max_depth_from_median)) {
    std::vector<S> z(pts.size());
    for (std::size_t i = 0; i < z.size(); ++i) z[i] = pts.points(2, static_cast<Eigen::Index>(i));
    std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
    const double median = static_cast<double>(z[z.size() / 2]);
    std::vector<std::uint32_t> keep;
    keep.reserve(pts.size());
    for (std::size_t i = 0; i < pts.size(); ++i)
      if (std::abs(static_cast<double>(pts.points(2, static_cast<Eigen::Index>(i))) - median) <=
          options.max_depth_from_median)
        keep.push_back(static_cast<std::uint32_t>(i));
    pts = select_points(pts, keep);
  }
  if (options.outliers.neighbors > 0 && pts.size() > static_cast<std::size_t>(options.outliers.neighbors))
    pts = remove_statistical_outliers(pts, options.outliers);
  out.inlier_points = pts.size();
  out.cloud = downsample_to_count(pts, options.target_points, &out.voxel_size);
  if (out.cloud.size() < std::max<std::size_t>(options.min_points, 3)) {
    out.status = Status::too_few_points;
    out.message = "only " + std::to_string(out.cloud.size()) + " points left after cleaning (need " +
                  std::to_string(std::max<std::size_t>(options.min_points, 3)) + ")";
  }
  return out;
}

// ---------------------------------------------------------------------------------------------
// Stage 2: fitting every model of the class
// ---------------------------------------------------------------------------------------------

/// One model's fit to a detection.
struct ModelFit {
  std::size_t model_index = 0;    ///< index into the library
  std::string model;              ///< the model's name in the library
  /// Best start's score: the inlier rate of the scan at `score_epsilon`, or, with
  /// `FitOptions::rescore`, what that returns (e.g. inlier rate × `depth_consistency`).
  double score = 0.0;
  double inlier_rate = 0.0;       ///< the best start's inlier rate of the scan
  double rmse = 0.0;              ///< best start's RMSE, scan units
  Similarity3d T_model_scan;      ///< the solver's transform (scan → model)
  Similarity3d T_camera_model;    ///< the pose: model → camera (the inverse), scale included
  Status status = Status::ok;     ///< the best start's solver status
  /// Model → camera scale (camera units per model unit, ≈ 0.001 for mm models seen in metres).
  [[nodiscard]] double scale() const noexcept { return T_camera_model.scale; }
};

/// The ranked fits of one detection (best first).
struct DetectionFit {
  std::vector<ModelFit> ranking;  ///< one per model, by score (desc), ties by RMSE then index
  /// The best fit; throws `Error(empty_input)` when nothing was fitted.
  [[nodiscard]] const ModelFit& best() const {
    if (ranking.empty()) throw Error(Status::empty_input, "DetectionFit: no model was fitted");
    return ranking.front();
  }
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
  /// Called after each model (on the calling thread): (models done, model count, that fit).
  std::function<void(std::size_t, std::size_t, const ModelFit&)> progress{};
};

namespace detail {
inline double diagonal_of(const Eigen::Matrix3Xd& p) {
  return p.cols() ? (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).norm() : 0.0;
}

/// A copy of `solver` whose scale bounds (when it has any) are [lo, hi] (source → target).
template <class Solver>
Solver with_scale_bounds(const Solver& solver, double lo, double hi) {
  Solver s = solver;
  if constexpr (requires { s.estimator.bounds.lo; s.estimator.bounds.hi; }) {
    s.estimator.bounds.lo = lo;
    s.estimator.bounds.hi = hi;
  }
  if constexpr (requires { s.transform.scale_min; s.transform.scale_max; }) {
    s.transform.scale_min = lo;
    s.transform.scale_max = hi;
  }
  return s;
}
}  // namespace detail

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
[[nodiscard]] DetectionFit fit_detection(const Scan& cloud, const ModelLibrary& library, const Solver& solver,
                                         const FitOptions& options = {}) {
  if (library.empty()) throw Error(Status::empty_input, "fit_detection: the model library is empty");
  require_valid_cloud(cloud, "fit_detection: object cloud");
  if (point_count(cloud) < 3) throw Error(Status::too_few_points, "fit_detection: the object cloud has fewer than 3 points");
  const Eigen::Matrix3Xd scan = to_matrix<double>(cloud);
  MultiStartOptions ms = options.multi_start;
  if (!(ms.score_epsilon > 0.0)) ms.score_epsilon = options.auto_epsilon_factor * scan_spacing(scan);
  if (!(ms.score_epsilon > 0.0)) throw Error(Status::degenerate_input, "fit_detection: the object cloud has zero point spacing");
  const double scan_diag = detail::diagonal_of(scan);
  DetectionFit out;
  out.ranking.reserve(library.size());
  for (std::size_t i = 0; i < library.size(); ++i) {
    const LibraryModel& model = library[i];
    MultiStartOptions msi = ms;
    Solver s = solver;
    if (Solver::estimates_scale && options.use_scale_window && scan_diag > 0.0) {
      const double rho = detail::diagonal_of(model.samples.points) / scan_diag;
      const double lo = options.scale_window_lo * rho, hi = options.scale_window_hi * rho;
      s = detail::with_scale_bounds(solver, lo, hi);
      msi.scale_guess_bounds = {lo, hi};
    }
    const auto prepared = detail::prepare_library_model(s, model);
    const MultiStartResult fits = multi_start(s, scan, prepared, *model.tree, msi);
    std::size_t b = 0;
    double best_score = fits.best().score;
    if (options.rescore) {
      best_score = -std::numeric_limits<double>::infinity();
      for (std::size_t k = 0; k < fits.starts.size(); ++k) {
        const double sc = options.rescore(model, fits.starts[k].result.transform.inverse(), fits.starts[k].score);
        if (sc > best_score) best_score = sc, b = k;  // ties: the better inlier rate (earlier)
      }
    }
    const Start& best = fits.starts[b];
    ModelFit f;
    f.model_index = i;
    f.model = model.name;
    f.score = best_score;
    f.inlier_rate = best.score;
    f.T_model_scan = best.result.transform;
    f.T_camera_model = f.T_model_scan.inverse();
    f.rmse = best.result.rmse / f.T_model_scan.scale;
    f.status = best.result.status;
    out.ranking.push_back(f);
    if (options.progress) options.progress(i + 1, library.size(), out.ranking.back());
  }
  std::stable_sort(out.ranking.begin(), out.ranking.end(), [](const ModelFit& a, const ModelFit& b) {
    if (a.score != b.score) return a.score > b.score;
    return a.rmse < b.rmse;
  });
  return out;
}

// ---------------------------------------------------------------------------------------------
// Stage 2b: checking a pose against the depth image
// ---------------------------------------------------------------------------------------------

/// Settings of `depth_consistency`.
struct ConsistencyOptions {
  double depth_scale = 0.001;     ///< metres (camera units) per raw depth unit, as `DepthOptions`
  double depth_tolerance = 0.01;  ///< |rendered − observed| within this agrees (camera units)
  /// The region checked: the mask's bounding box grown by max(margin_px, margin_fraction × its
  /// larger side) on every side.
  int margin_px = 16;
  double margin_fraction = 0.5;
  /// Weight of a model pixel hidden behind a nearer observed surface, as a fraction of a
  /// disagreement: 0 trusts every occluder; the default 0.5 keeps the table from hiding a model
  /// pushed through it (a bottle too large and too low) at half the cost of a visible error.
  double occluded_weight = 0.5;
};

/// Pixel counts of `depth_consistency` and the score they give.
struct Consistency {
  std::size_t agree = 0;     ///< model pixel in the mask, depth within tolerance
  std::size_t disagree = 0;  ///< model pixel in the mask with other depth, or outside the mask over visible background
  std::size_t occluded = 0;  ///< model pixel outside the mask behind a nearer observed surface (not counted)
  std::size_t missed = 0;    ///< mask pixel with valid depth that the model does not cover
  /// agree / (agree + disagree + missed + occluded_weight·occluded), in [0, 1]; 0 when nothing
  /// is counted.
  double score = 0.0;
};

/// How well a model at a pose explains a detection in the depth image (a render-and-compare
/// check, as the verification step of model-based detection): the model is rendered with `K`
/// at `T_camera_model` in a region around the mask; each model pixel inside the mask agrees
/// when its depth matches the observed depth within `depth_tolerance` (pixels without depth are
/// skipped), a model pixel outside the mask is free-space violation unless the observed surface
/// there is nearer (an occluder); each mask pixel with valid depth that the model leaves
/// uncovered is a miss. Upside-down poses, wrong proportions and wrong scales score low; partial
/// occlusion does not. Throws `Error` for invalid intrinsics or a mask/depth/intrinsics size
/// mismatch. O(region pixels + triangles). Thread safety: pure.
template <class T>
[[nodiscard]] Consistency depth_consistency(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                                            const TriangleMeshD& mesh, const Similarity3d& T_camera_model,
                                            const ConsistencyOptions& options = {}) {
  K.validate("depth_consistency: intrinsics");
  if (depth.width != K.width || depth.height != K.height || mask.width != K.width || mask.height != K.height)
    throw Error(Status::invalid_argument, "depth_consistency: depth, mask and intrinsics differ in size");
  Consistency c;
  const auto box = mask_bounding_box(mask);
  if (!box) return c;
  const double side = std::max(box->x2 - box->x1, box->y2 - box->y1);
  const double margin = std::max(static_cast<double>(options.margin_px), options.margin_fraction * side);
  const int u0 = std::max(0, static_cast<int>(box->x1 - margin)), v0 = std::max(0, static_cast<int>(box->y1 - margin));
  const int u1 = std::min(K.width, static_cast<int>(box->x2 + margin)), v1 = std::min(K.height, static_cast<int>(box->y2 + margin));
  PinholeIntrinsics roi = K;
  roi.distortion = {};
  roi.cx -= u0;
  roi.cy -= v0;
  roi.width = u1 - u0;
  roi.height = v1 - v0;
  DepthRenderer renderer(roi, 1e-3);
  renderer.draw(mesh, T_camera_model, 1);
  const Image<float>& rendered = renderer.depth();
  const double tol = options.depth_tolerance, scale = options.depth_scale;
  for (int v = v0; v < v1; ++v)
    for (int u = u0; u < u1; ++u) {
      const double zr = rendered(u - u0, v - v0);
      const double zo = static_cast<double>(depth(u, v, 0)) * scale;
      const bool observed = std::isfinite(zo) && zo > 0;
      const bool in_mask = mask.at(u, v);
      if (zr > 0) {
        if (in_mask) {
          if (!observed) continue;
          if (std::abs(zr - zo) <= tol) ++c.agree;
          else ++c.disagree;
        } else if (observed && zo < zr - tol) {
          ++c.occluded;
        } else {
          ++c.disagree;
        }
      } else if (in_mask && observed) {
        ++c.missed;
      }
    }
  const double total = static_cast<double>(c.agree + c.disagree + c.missed) +
                       options.occluded_weight * static_cast<double>(c.occluded);
  c.score = total > 0 ? static_cast<double>(c.agree) / total : 0.0;
  return c;
}

// ---------------------------------------------------------------------------------------------
// Stage 3: outputs
// ---------------------------------------------------------------------------------------------

/// A CAD model placed in the camera frame, for the picture and the scene.
struct PlacedModel {
  const TriangleMeshD* mesh = nullptr;  ///< the model (not owned; must outlive the call)
  Similarity3d T_camera_model;          ///< model → camera
  Rgb colour{0, 255, 0};                ///< fill and outline colour
};

/// Draws `models` onto `picture` (8-bit RGB/RGBA of the intrinsics' size, e.g. the colour image
/// or `colorize_depth`): each model is rendered with the z-buffer renderer (so models occlude
/// each other correctly; the real scene does not occlude them), its silhouette blended with
/// its colour at `alpha` and its outline (silhouette border pixels) drawn solid. Returns the
/// number of pixels covered per model. Throws `Error` for a picture/intrinsics size mismatch,
/// invalid intrinsics or a null mesh. O(pixels + triangles).
inline std::vector<std::size_t> draw_models(Image<std::uint8_t>& picture, const PinholeIntrinsics& K,
                                            const std::vector<PlacedModel>& models, double alpha = 0.35) {
  detail::require_rgb(picture, "draw_models: picture");
  K.validate("draw_models: intrinsics");
  if (picture.width != K.width || picture.height != K.height)
    throw Error(Status::invalid_argument, "draw_models: picture and intrinsics differ in size");
  if (!(alpha >= 0 && alpha <= 1)) throw Error(Status::invalid_argument, "draw_models: alpha must be in [0, 1]");
  PinholeIntrinsics Kr = K;
  Kr.distortion = {};
  DepthRenderer renderer(Kr, 1e-3);
  for (std::size_t i = 0; i < models.size(); ++i) {
    if (!models[i].mesh) throw Error(Status::invalid_argument, "draw_models: null mesh");
    renderer.draw(*models[i].mesh, models[i].T_camera_model, static_cast<std::int32_t>(i + 1));
  }
  const Image<std::int32_t>& labels = renderer.labels();
  std::vector<std::size_t> covered(models.size(), 0);
  for (int y = 0; y < picture.height; ++y)
    for (int x = 0; x < picture.width; ++x) {
      const std::int32_t l = labels(x, y);
      if (l <= 0) continue;
      const Rgb& c = models[static_cast<std::size_t>(l - 1)].colour;
      ++covered[static_cast<std::size_t>(l - 1)];
      bool border = false;
      for (int dy = -1; dy <= 1 && !border; ++dy)
        for (int dx = -1; dx <= 1 && !border; ++dx)
          border = !labels.contains(x + dx, y + dy) || labels(x + dx, y + dy) != l;
      for (int k = 0; k < 3; ++k) {
        const double in = picture(x, y, k), col = c[static_cast<std::size_t>(k)];
        picture(x, y, k) = static_cast<std::uint8_t>(std::lround(border ? col : (1 - alpha) * in + alpha * col));
      }
    }
  return covered;
}

/// A virtual reconstruction in the camera frame: every placed model's mesh transformed by its
/// pose, merged into one mesh, followed by the points of `scans` as extra vertices that no face
/// uses (so a PLY viewer shows the scan beside the models). Throws for a null mesh.
/// O(total vertices + faces).
template <std::floating_point S>
[[nodiscard]] TriangleMeshD scene_mesh(const std::vector<PlacedModel>& models, const std::vector<Cloud<S>>& scans = {}) {
  Eigen::Index nv = 0, nf = 0;
  for (const auto& m : models) {
    if (!m.mesh) throw Error(Status::invalid_argument, "scene_mesh: null mesh");
    nv += m.mesh->vertices.cols();
    nf += m.mesh->triangles.cols();
  }
  for (const auto& s : scans) nv += s.points.cols();
  TriangleMeshD out;
  out.vertices.resize(3, nv);
  out.triangles.resize(3, nf);
  Eigen::Index v = 0, f = 0;
  for (const auto& m : models) {
    const auto offset = static_cast<std::uint32_t>(v);
    for (Eigen::Index i = 0; i < m.mesh->vertices.cols(); ++i)
      out.vertices.col(v++) = m.T_camera_model * Eigen::Vector3d(m.mesh->vertices.col(i));
    for (Eigen::Index j = 0; j < m.mesh->triangles.cols(); ++j) out.triangles.col(f++) = m.mesh->triangles.col(j).array() + offset;
  }
  for (const auto& s : scans)
    for (Eigen::Index i = 0; i < s.points.cols(); ++i) out.vertices.col(v++) = s.points.col(i).template cast<double>();
  return out;
}

}  // namespace cadfit
