#pragma once
/// \file
/// The support plane of a detection: the plane the object rests on (a table, a shelf), found in
/// the depth frame around the detection. Every object of a table-top scene stands on something;
/// a partial view leaves a model's size and height weakly pinned by the scan, but a model that
/// floats above its support, or sinks into it, is contradicted by the frame (see
/// `ViewEvidenceOptions::support_plane`).
///
/// Frames and units: camera frame (x right, y down, z forward), depth units after
/// `SupportPlaneOptions::depth_scale` (metres for the usual scales).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/pca.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// A plane {x : normal · x + offset = 0} with a unit `normal`; `signed_distance` is positive on
/// the side the normal points to.
struct PlaneEquation {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< unit normal
  double offset = 0.0;                                ///< d of n · x + d = 0 (units of x)
  /// n · x + d: the signed distance of `x` from the plane (precondition: unit `normal`).
  [[nodiscard]] double signed_distance(const Eigen::Vector3d& x) const noexcept {
    return normal.dot(x) + offset;
  }
};

/// Settings of `support_plane`.
struct SupportPlaneOptions {
  double depth_scale = 0.001;  ///< camera units (metres) per raw depth unit, as `DepthOptions`
  /// The region searched: the detection mask's bounding box grown by max(margin_px,
  /// margin_fraction × its longer side) on every side (as `mask_window`).
  int margin_px = 24;
  double margin_fraction = 0.75;  ///< see `margin_px`
  /// Pixels of any detection's mask, grown by this (pixels), are not support: depth at an
  /// object's border mixes it with what lies behind.
  int exclude_px = 3;
  int stride_px = 2;  ///< every stride-th pixel of the region in each direction is a candidate
  /// Inlier distance of a point at depth z from a plane: `inlier_distance` +
  /// `inlier_distance_z2` · z² (camera units; depth noise grows with z²).
  double inlier_distance = 0.003;
  double inlier_distance_z2 = 0.003;  ///< see `inlier_distance` (per camera unit squared)
  int iterations = 300;               ///< RANSAC hypotheses per plane
  std::uint64_t seed = 1;             ///< RANSAC's sampling seed (deterministic)
  /// Fewer candidate points in the region than this: no plane (`too_few_points`).
  std::size_t min_points = 60;
  std::size_t min_inliers = 40;  ///< a plane needs at least this many inliers
  int max_planes = 3;  ///< planes tried in turn (each next one without the last's inliers)
  /// The object rests on the plane when its lowest points (the `contact_quantile` quantile of
  /// the object points' signed distances) lie within `max_gap` of it (camera units)...
  double max_gap = 0.03;
  double contact_quantile = 0.02;  ///< see `max_gap`
  /// The gap allowed instead of `max_gap` when another detection in front borders this one
  /// (`SupportPlane::occluded`): an object standing behind another shows only its top, so its
  /// lowest visible points are well above its support.
  double max_occluded_gap = 0.15;
  /// ... and at most this fraction of its points lie more than the inlier distance below it.
  double max_below_fraction = 0.05;
};

/// What `support_plane` returns.
struct SupportPlane {
  /// The plane, its normal pointing away from the support (to the object's side, where the
  /// camera also is); meaningful only when `found()`.
  PlaneEquation plane{};
  std::size_t candidates = 0;  ///< candidate points of the region (outside every mask)
  std::size_t inliers = 0;     ///< of those, within the inlier distance of `plane`
  double rms = 0.0;            ///< RMS distance of the inliers from `plane` (camera units)
  /// The `contact_quantile` quantile of the object points' signed distances from `plane`: how
  /// far its lowest points are above it (camera units).
  double gap = 0.0;
  double below_fraction = 0.0;  ///< object points more than the inlier distance below `plane`
  /// Whether another detection's mask, nearer to the camera than the object, borders the
  /// detection (within `exclude_px` + 2 pixels; at least 8 such pixels): the object may be hidden
  /// down to its support, and `max_occluded_gap` applies.
  bool occluded = false;
  /// `ok` when a plane was found that the object rests on; `too_few_points` when the region
  /// holds too few candidates; `degenerate_input` when no plane of enough inliers has the object
  /// resting on it (`message` says why).
  Status status = Status::ok;
  std::string message;  ///< why, when not ok
  /// Whether the object rests on `plane`.
  [[nodiscard]] bool found() const noexcept { return status == Status::ok; }
};

namespace detail {

/// Whether the observed point of pixel (u, v) at depth `z` (camera units, > 0; back-projected
/// with `K.unproject`, as `support_plane` finds the plane) lies within `band` of `plane`: the
/// table pixels of `ViewEvidenceOptions::table_band` and `ConsistencyOptions::table_band`.
[[nodiscard]] inline bool on_plane(const PinholeIntrinsics& K, const PlaneEquation& plane, int u,
                                   int v, double z, double band) {
  const Eigen::Vector3d X = K.unproject(static_cast<double>(u), static_cast<double>(v), z);
  return std::abs(plane.signed_distance(X)) <= band;
}
/// SplitMix64 (Steele, Lea, Flood 2014): a small deterministic generator, the same on every
/// platform (the standard distributions are not).
struct SplitMix64 {
  std::uint64_t state;  ///< the generator's state
  /// The next 64 random bits.
  std::uint64_t next() noexcept {
    std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  /// An index in [0, n) (precondition: n > 0; the modulo bias is below 2^-40 for n < 2^24).
  std::size_t below(std::size_t n) noexcept { return static_cast<std::size_t>(next() % n); }
};

/// The inliers of `plane` among `points` (columns), at distance τ(z) = a + b z².
inline std::vector<std::size_t> plane_inliers(const Eigen::Matrix3Xd& points,
                                              const PlaneEquation& plane, double a, double b) {
  std::vector<std::size_t> in;
  for (Eigen::Index i = 0; i < points.cols(); ++i) {
    const double z = points(2, i);
    if (std::abs(plane.signed_distance(points.col(i))) <= a + b * z * z)
      in.push_back(static_cast<std::size_t>(i));
  }
  return in;
}

/// The least-squares plane of `points` at `idx`: the normal of least variance of their PCA
/// frame (`pca_frame`), through their centroid.
inline PlaneEquation fit_plane(const Eigen::Matrix3Xd& points,
                               const std::vector<std::size_t>& idx) {
  const PcaFrame f = pca_frame(points, std::span<const std::size_t>(idx));
  PlaneEquation p;
  p.normal = f.axes.col(2).normalized();
  p.offset = -p.normal.dot(f.centroid);
  return p;
}

/// RANSAC (Fischler, Bolles 1981) over `points`: the plane through three samples with the most
/// inliers, then refitted by least squares to its inliers twice. Empty inliers when none has
/// `min_inliers`.
inline std::pair<PlaneEquation, std::vector<std::size_t>> ransac_plane(
    const Eigen::Matrix3Xd& points, const SupportPlaneOptions& o, SplitMix64& rng) {
  const auto n = static_cast<std::size_t>(points.cols());
  PlaneEquation best;
  std::size_t best_count = 0;
  const double a = o.inlier_distance, b = o.inlier_distance_z2;
  for (int it = 0; it < o.iterations && n >= 3; ++it) {
    const std::size_t i = rng.below(n), j = rng.below(n), k = rng.below(n);
    if (i == j || j == k || i == k) continue;
    const Eigen::Vector3d p = points.col(static_cast<Eigen::Index>(i));
    const Eigen::Vector3d e1 = points.col(static_cast<Eigen::Index>(j)) - p;
    const Eigen::Vector3d e2 = points.col(static_cast<Eigen::Index>(k)) - p;
    const Eigen::Vector3d c = e1.cross(e2);
    const double cn = c.norm();
    if (!(cn > 1e-12 * e1.squaredNorm() + 1e-300)) continue;  // collinear samples
    PlaneEquation h;
    h.normal = c / cn;
    h.offset = -h.normal.dot(p);
    std::size_t count = 0;
    for (Eigen::Index q = 0; q < points.cols(); ++q) {
      const double z = points(2, q);
      count += std::abs(h.signed_distance(points.col(q))) <= a + b * z * z;
    }
    if (count > best_count) best_count = count, best = h;
  }
  if (best_count < std::max<std::size_t>(o.min_inliers, 3)) return {best, {}};
  std::vector<std::size_t> in = plane_inliers(points, best, a, b);
  for (int refit = 0; refit < 2 && in.size() >= 3; ++refit) {
    const PlaneEquation p = fit_plane(points, in);
    std::vector<std::size_t> again = plane_inliers(points, p, a, b);
    if (again.size() < 3) break;
    best = p, in = std::move(again);
  }
  if (in.size() < o.min_inliers) in.clear();
  return {best, std::move(in)};
}
}  // namespace detail

/// The support plane of one detection: the plane its object rests on, estimated from the depth
/// frame. Candidates are the back-projected pixels (every `stride_px`-th, valid depth) of the
/// region around `detection` that lie in no detection's mask (`detections`, the union of the
/// frame's masks, `detection` included; empty: only `detection`), each mask grown by
/// `exclude_px`. RANSAC with a least-squares refit (seeded, so deterministic) finds the
/// plane of most inliers; it is the support when the object cloud `object` (camera frame,
/// the detection's points, e.g. `object_cloud`'s) rests on it: at most `max_below_fraction` of
/// the object's points below it and its lowest points (the `contact_quantile` quantile) within
/// `max_gap` above it (`max_occluded_gap` when a nearer detection borders it: `occluded`).
/// Otherwise its inliers are set aside and the next plane is tried, up to
/// `max_planes`. The normal is oriented toward the object. The camera must see the support
/// from the object's side, so a plane with the camera behind it is not one.
///
/// Returns the plane with status `ok`; `too_few_points` when the region has fewer than
/// `min_points` candidates; `degenerate_input` when no plane has the object resting on it.
/// Throws `Error(invalid_argument)` for invalid intrinsics, a depth / mask / intrinsics size
/// mismatch or options out of range, `Error(empty_input)` for an empty object cloud or mask,
/// `Error(non_finite_input)` for a non-finite object point.
/// Complexity O(region pixels · (exclude_px + iterations · max_planes / stride_px²) + object
/// points · log). Thread safety: pure.
template <PointCloud C, class T>
[[nodiscard]] SupportPlane support_plane(const Image<T>& depth, const Mask& detection,
                                         const Mask& detections, const PinholeIntrinsics& K,
                                         const C& object, const SupportPlaneOptions& options = {}) {
  const char* who = "support_plane";
  K.validate(std::string(who) + ": intrinsics");
  detection.validate(std::string(who) + ": detection mask");
  if (!detections.data.empty()) detections.validate(std::string(who) + ": detection masks");
  if (depth.width != K.width || depth.height != K.height || detection.width != K.width ||
      detection.height != K.height ||
      (!detections.data.empty() && (detections.width != K.width || detections.height != K.height)))
    throw Error(Status::invalid_argument,
                std::string(who) + ": depth, masks and intrinsics differ in size");
  const SupportPlaneOptions& o = options;
  if (!(o.depth_scale > 0) || o.margin_px < 0 || !(o.margin_fraction >= 0) || o.exclude_px < 0 ||
      o.stride_px < 1 || !(o.inlier_distance >= 0) || !(o.inlier_distance_z2 >= 0) ||
      !(o.inlier_distance + o.inlier_distance_z2 > 0) || o.iterations < 1 || o.max_planes < 1 ||
      !(o.max_gap >= 0) || !(o.max_occluded_gap >= 0) ||
      !(o.contact_quantile >= 0 && o.contact_quantile <= 1) ||
      !(o.max_below_fraction >= 0 && o.max_below_fraction <= 1))
    throw Error(Status::invalid_argument,
                std::string(who) +
                    ": need depth_scale > 0, margins, exclude_px >= 0, stride_px >= 1, inlier "
                    "distances >= 0 (not both 0), iterations, max_planes >= 1, gaps >= 0 and "
                    "contact_quantile, max_below_fraction in [0, 1]");
  const std::size_t n_object = point_count(object);
  if (n_object == 0) throw Error(Status::empty_input, std::string(who) + ": empty object cloud");
  std::vector<Eigen::Vector3d> obj(n_object);
  for (std::size_t i = 0; i < n_object; ++i) {
    obj[i] = point_at(object, i).template cast<double>();
    if (!obj[i].allFinite())
      throw Error(Status::non_finite_input,
                  std::string(who) + ": object point " + std::to_string(i) + " is not finite");
  }
  const auto window = mask_window(detection, K, o.margin_px, o.margin_fraction);
  if (!window) throw Error(Status::empty_input, std::string(who) + ": empty detection mask");
  SupportPlane out;
  const auto depth_at = [&](int u, int v) {
    const double z = static_cast<double>(depth(u, v, 0)) * o.depth_scale;
    return std::isfinite(z) && z > 0 ? z : 0.0;
  };
  // Occluded: pixels of another detection next to this one, nearer than the object's median.
  if (!detections.data.empty()) {
    std::vector<double> zs(n_object);
    for (std::size_t i = 0; i < n_object; ++i) zs[i] = obj[i].z();
    std::nth_element(zs.begin(), zs.begin() + static_cast<std::ptrdiff_t>(n_object / 2), zs.end());
    const double z_object = zs[n_object / 2];
    const Mask near = dilate_mask(detection, o.exclude_px + 2);
    std::size_t nearer = 0;
    for (int v = window->v0; v < window->v1; ++v)
      for (int u = window->u0; u < window->u1; ++u)
        if (near.at(u, v) && !detection.at(u, v) && detections.at(u, v)) {
          const double z = depth_at(u, v);
          nearer += z > 0 && z < z_object;
        }
    out.occluded = nearer >= 8;
  }

  // Candidates: the region's pixels outside every (grown) mask, back-projected.
  Mask excluded = detections.data.empty() ? detection : detections;
  if (!detections.data.empty())
    for (std::size_t i = 0; i < excluded.data.size(); ++i)
      excluded.data[i] = excluded.data[i] || detection.data[i];
  if (o.exclude_px > 0) excluded = dilate_mask(excluded, o.exclude_px);
  std::vector<Eigen::Vector3d> cand;
  for (int v = window->v0; v < window->v1; v += o.stride_px)
    for (int u = window->u0; u < window->u1; u += o.stride_px) {
      if (excluded.at(u, v)) continue;
      const double z = depth_at(u, v);
      if (!(z > 0)) continue;
      cand.push_back(K.unproject(u, v, z));
    }
  out.candidates = cand.size();
  if (cand.size() < std::max<std::size_t>(o.min_points, 3)) {
    out.status = Status::too_few_points;
    out.message = std::string(who) + ": " + std::to_string(cand.size()) +
                  " candidate points around the detection (need " +
                  std::to_string(std::max<std::size_t>(o.min_points, 3)) + ")";
    return out;
  }
  Eigen::Matrix3Xd points(3, static_cast<Eigen::Index>(cand.size()));
  for (std::size_t i = 0; i < cand.size(); ++i) points.col(static_cast<Eigen::Index>(i)) = cand[i];

  detail::SplitMix64 rng{o.seed};
  const auto tau = [&](double z) { return o.inlier_distance + o.inlier_distance_z2 * z * z; };
  std::string why;
  std::vector<double> dist(n_object);
  for (int round = 0; round < o.max_planes && points.cols() >= 3; ++round) {
    auto [plane, in] = detail::ransac_plane(points, o, rng);
    if (in.empty()) {
      why += (why.empty() ? "" : "; ") + std::string("no further plane of ") +
             std::to_string(o.min_inliers) + " inliers";
      break;
    }
    // The object's side: the median of its signed distances.
    for (std::size_t i = 0; i < n_object; ++i) dist[i] = plane.signed_distance(obj[i]);
    std::vector<double> sorted = dist;
    std::sort(sorted.begin(), sorted.end());
    if (sorted[n_object / 2] < 0) {
      plane.normal = -plane.normal, plane.offset = -plane.offset;
      for (double& d : sorted) d = -d;
      std::reverse(sorted.begin(), sorted.end());
      for (double& d : dist) d = -d;
    }
    std::size_t below = 0;
    for (std::size_t i = 0; i < n_object; ++i) below += dist[i] < -tau(obj[i].z());
    const double below_fraction = static_cast<double>(below) / static_cast<double>(n_object);
    const auto q = static_cast<std::size_t>(
        std::floor(o.contact_quantile * static_cast<double>(n_object - 1)));
    const double gap = sorted[q];
    const bool camera_side = plane.offset > 0;  // n · 0 + d: the camera on the object's side
    const double max_gap = out.occluded ? std::max(o.max_gap, o.max_occluded_gap) : o.max_gap;
    if (camera_side && below_fraction <= o.max_below_fraction && gap <= max_gap) {
      double ss = 0;
      for (const std::size_t i : in) {
        const double d = plane.signed_distance(points.col(static_cast<Eigen::Index>(i)));
        ss += d * d;
      }
      out.plane = plane;
      out.inliers = in.size();
      out.rms = std::sqrt(ss / static_cast<double>(in.size()));
      out.gap = gap;
      out.below_fraction = below_fraction;
      return out;
    }
    why +=
        (why.empty() ? "" : "; ") + std::string("plane ") + std::to_string(round + 1) + " (" +
        std::to_string(in.size()) + " inliers): " +
        (!camera_side ? std::string("the camera is behind it")
         : below_fraction > o.max_below_fraction
             ? "the object crosses it (" + std::to_string(below_fraction) + " of its points below)"
             : "the object is " + std::to_string(gap) + " above it (max gap " +
                   std::to_string(max_gap) + ")");
    // Set its inliers aside and try the next plane.
    Eigen::Matrix3Xd rest(3, points.cols() - static_cast<Eigen::Index>(in.size()));
    std::size_t k = 0, r = 0;
    for (Eigen::Index i = 0; i < points.cols(); ++i) {
      if (k < in.size() && in[k] == static_cast<std::size_t>(i)) {
        ++k;
        continue;
      }
      rest.col(static_cast<Eigen::Index>(r++)) = points.col(i);
    }
    points = std::move(rest);
  }
  out.status = Status::degenerate_input;
  out.message = std::string(who) + ": no plane the object rests on: " + why;
  return out;
}

}  // namespace cadfit
