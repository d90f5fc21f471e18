#pragma once
/// \file
/// The object cloud of one detection in a depth frame (stage 1 of the RGB-D pipeline): the
/// depth under the eroded detection mask back-projected to the camera frame, cleaned (depth band
/// around the median, statistical outliers) and voxel down-sampled to about a target count; and
/// `other_detections`, the union of a frame's other detection masks (the known occluders of one
/// detection, for the view evidence).
///
/// Frames and units: camera frame (x right, y down, z forward), depth units after
/// `DepthOptions::depth_scale` (metres for the usual scales).

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/backproject.hpp"
#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/filter/outliers.hpp"
#include "cadfit/filter/select.hpp"
#include "cadfit/filter/voxel_grid.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// Settings of `object_cloud`.
struct ObjectCloudOptions {
  DepthOptions depth{};  ///< depth scale (metres per raw unit) and the kept depth range
  /// Mask border erosion (pixels) before back-projection: detector masks overlap the background
  /// by a few pixels and depth at object borders mixes both sides. Masks too small to survive
  /// the erosion are eroded less (halving the radius until at least `min_points` pixels stay).
  int erode_px = 3;
  /// Statistical outlier removal (mean distance to the k nearest neighbours); off when
  /// `outliers.neighbors` is 0. k = 16 and 1.5 σ are milder than the filter's own (20, 1σ): an
  /// eroded object cloud has few true outliers left, and its border points must stay.
  StatisticalOutlierOptions outliers{16, 1.5};
  /// Points to keep after voxel down-sampling (about; the voxel edge is searched so that the
  /// count lands within ±30%). 0 keeps every point. 1500 bounds the cost of the fits that follow
  /// (a multi-start fit runs each start over every point) whatever the mask's size.
  std::size_t target_points = 1500;
  /// Keep only points within this distance (depth units after scaling) of the median depth of
  /// the detection (removes background seen through a loose mask); infinity = off.
  double max_depth_from_median = std::numeric_limits<double>::infinity();
  /// Fewer valid points than this after cleaning: status `too_few_points` (30: well above the 7
  /// unknowns of a similarity, so a fit is not decided by a handful of pixels).
  std::size_t min_points = 30;
};

/// What `object_cloud` returns: the cleaned camera-frame cloud and the counts of each step, so
/// a caller can say why a detection gave few or no points.
template <std::floating_point S>
struct ObjectCloud {
  Cloud<S> cloud;                 ///< cleaned points, camera frame
  std::size_t mask_pixels = 0;    ///< pixels of the mask
  std::size_t eroded_pixels = 0;  ///< pixels left after erosion
  int erode_px = 0;               ///< erosion radius actually used
  std::size_t depth_points = 0;   ///< back-projected points (valid depth under the eroded mask)
  std::size_t inlier_points = 0;  ///< after the depth band and the outlier filter
  double voxel_size = 0.0;        ///< voxel edge used (0: no down-sampling)
  /// `ok`; `empty_input` when the mask is empty or no pixel under it has valid depth;
  /// `too_few_points` when fewer than `min_points` remain. `cloud` may be empty unless `ok`.
  Status status = Status::ok;
  std::string message;  ///< why, when not ok
};

/// Down-samples `cloud` on a voxel grid whose edge is searched so that about `target_points`
/// centroids remain (within ±30%, at most 6 tries; the edge starts from the bounding box and is
/// rescaled by √(count / target) — points on a surface). Returns the cloud unchanged when it
/// already has at most `target_points` points or `target_points` is 0, and writes the edge used
/// (0 for none) to `voxel_size`. Deterministic. O(tries · N log N). Thread safety: pure.
template <std::floating_point S>
[[nodiscard]] Cloud<S> downsample_to_count(const Cloud<S>& cloud, std::size_t target_points,
                                           double* voxel_size = nullptr) {
  if (voxel_size) *voxel_size = 0.0;
  const std::size_t n = cloud.size();
  if (target_points == 0 || n <= target_points) return cloud;
  const Eigen::Matrix<S, 3, 1> extent =
      cloud.points.rowwise().maxCoeff() - cloud.points.rowwise().minCoeff();
  // A surface patch of the bounding box's two largest sides holding target_points samples.
  Eigen::Vector3d e = extent.template cast<double>();
  std::sort(e.data(), e.data() + 3);
  double v =
      std::sqrt(std::max(e[2] * e[1], e[2] * e[2] * 1e-4) / static_cast<double>(target_points));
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
[[nodiscard]] ObjectCloud<S> object_cloud(const Image<T>& depth, const Mask& mask,
                                          const PinholeIntrinsics& K,
                                          const ObjectCloudOptions& options = {}) {
  K.validate("object_cloud: intrinsics");
  depth.validate("object_cloud: depth image");
  detail::check_mask_fits(mask, depth, "object_cloud");
  if (options.erode_px < 0)
    throw Error(Status::invalid_argument, "object_cloud: erode_px must be >= 0");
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
    out.message = "no valid depth under the mask (" + std::to_string(raw.selected_pixels) +
                  " pixels, " + std::to_string(raw.invalid_depth) +
                  " with zero or invalid depth, " + std::to_string(raw.out_of_range) +
                  " out of range)";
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
  if (options.outliers.neighbors > 0 &&
      pts.size() > static_cast<std::size_t>(options.outliers.neighbors))
    pts = remove_statistical_outliers(pts, options.outliers);
  out.inlier_points = pts.size();
  out.cloud = downsample_to_count(pts, options.target_points, &out.voxel_size);
  if (out.cloud.size() < std::max<std::size_t>(options.min_points, 3)) {
    out.status = Status::too_few_points;
    out.message = "only " + std::to_string(out.cloud.size()) +
                  " points left after cleaning (need " +
                  std::to_string(std::max<std::size_t>(options.min_points, 3)) + ")";
  }
  return out;
}

/// The union of every detection mask of a frame except the `self`-th: the known occluders of
/// detection `self` (for `view_evidence_scorer` and `depth_consistency`). Throws `Error` when
/// the masks differ in size. O(masks × pixels).
[[nodiscard]] inline Mask other_detections(const std::vector<Mask>& masks, std::size_t self) {
  Mask out;
  for (std::size_t i = 0; i < masks.size(); ++i) {
    if (i == self) continue;
    const Mask& m = masks[i];
    m.validate("other_detections: mask");
    if (out.data.empty()) out = Mask(m.width, m.height);
    if (m.width != out.width || m.height != out.height)
      throw Error(Status::invalid_argument, "other_detections: the masks differ in size");
    for (std::size_t k = 0; k < m.data.size(); ++k)
      if (m.data[k]) out.data[k] = 1;
  }
  return out;
}

}  // namespace cadfit
