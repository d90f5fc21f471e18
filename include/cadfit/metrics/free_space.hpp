#pragma once
/// \file
/// Free space seen by a single sensor: per viewing direction the nearest range it observed, and
/// two measures of a posed model against it (the share of the model in space the sensor saw
/// through; the model points the sensor should have seen). Used by the planes pipeline to
/// penalise and refine furniture fits (fit/furniture.hpp); valid for one viewpoint (an RGB-D
/// frame, one laser station), not for merged multi-station scans.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/similarity.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// What one sensor saw: per direction bin (azimuth, elevation about `sensor`, `bin_deg` square),
/// the nearest observed range. Space nearer than that along the bin's rays is free: a model
/// surface placed there contradicts the scan (the sensor looked through it). Valid for one
/// viewpoint (an RGB-D frame, one laser station), not for merged multi-station scans.
/// Immutable after `make_free_space`; safe to share across threads.
struct FreeSpace {
  Eigen::Vector3d sensor = Eigen::Vector3d::Zero();  ///< the viewpoint (scan frame)
  double bin_rad = 0.0;                              ///< bin edge, radians
  std::ptrdiff_t na = 0, ne = 0;                     ///< azimuth × elevation bins
  std::vector<float> nearest;                        ///< per bin; +inf where nothing was seen
  /// The nearest observed range in the direction of `p`, +inf when none.
  [[nodiscard]] double observed_range(const Eigen::Vector3d& p) const {
    const Eigen::Vector3d d = p - sensor;
    const double az = std::atan2(d.y(), d.x()) + std::numbers::pi;
    const double el = std::atan2(d.z(), std::hypot(d.x(), d.y())) + 0.5 * std::numbers::pi;
    const auto a = std::min(na - 1, static_cast<std::ptrdiff_t>(az / bin_rad));
    const auto e = std::min(ne - 1, static_cast<std::ptrdiff_t>(el / bin_rad));
    return nearest[static_cast<std::size_t>(a * ne + e)];
  }
};

/// Bins `scan` by direction from `sensor` (see `FreeSpace`). Throws `Error(invalid_argument)`
/// for bin_deg outside (0, 10]. O(N + bins).
template <PointCloud C>
[[nodiscard]] FreeSpace make_free_space(const C& scan, const Eigen::Vector3d& sensor,
                                        double bin_deg = 0.3) {
  if (!(bin_deg > 0.0 && bin_deg <= 10.0))
    throw Error(Status::invalid_argument, "make_free_space: bin_deg must lie in (0, 10]");
  FreeSpace f;
  f.sensor = sensor;
  f.bin_rad = bin_deg * std::numbers::pi / 180.0;
  f.na = static_cast<std::ptrdiff_t>(std::ceil(2.0 * std::numbers::pi / f.bin_rad));
  f.ne = static_cast<std::ptrdiff_t>(std::ceil(std::numbers::pi / f.bin_rad)) + 1;
  f.nearest.assign(static_cast<std::size_t>(f.na * f.ne), std::numeric_limits<float>::infinity());
  const std::size_t n = point_count(scan);
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d p = point_at(scan, i).template cast<double>();
    const Eigen::Vector3d d = p - sensor;
    const double az = std::atan2(d.y(), d.x()) + std::numbers::pi;
    const double el = std::atan2(d.z(), std::hypot(d.x(), d.y())) + 0.5 * std::numbers::pi;
    const auto a = std::min(f.na - 1, static_cast<std::ptrdiff_t>(az / f.bin_rad));
    const auto e = std::min(f.ne - 1, static_cast<std::ptrdiff_t>(el / f.bin_rad));
    float& r = f.nearest[static_cast<std::size_t>(a * f.ne + e)];
    r = std::min(r, static_cast<float>(d.norm()));
  }
  return f;
}

/// Share of the model points `samples` (model frame), posed by `T_scene_model`, that lie in
/// space the sensor saw as free: nearer than the observed range of their direction by more than
/// `margin` (+ the range noise `noise_per_m2`·r²·3); directions the sensor saw nothing in are no
/// evidence. A model overhanging a visible table edge into the room, where the sensor sees the
/// floor behind, scores high. 0 for no samples. O(samples).
[[nodiscard]] inline double free_space_violation(const FreeSpace& free,
                                                 const Eigen::Matrix3Xd& samples,
                                                 const Similarity3d& T_scene_model,
                                                 double margin = 0.03, double noise_per_m2 = 0.0) {
  const auto& S = samples;
  if (S.cols() == 0) return 0.0;
  std::size_t bad = 0;
  for (Eigen::Index i = 0; i < S.cols(); ++i) {
    const Eigen::Vector3d p = T_scene_model * Eigen::Vector3d(S.col(i));
    const double r = (p - free.sensor).norm(), seen = free.observed_range(p);
    if (std::isfinite(seen) && r + margin + 3.0 * noise_per_m2 * r * r < seen) ++bad;
  }
  return static_cast<double>(bad) / static_cast<double>(S.cols());
}

/// The model points of `samples` (model frame) that the sensor should see with the model posed
/// by `T_scene_model`: in a direction the sensor observed, and not behind the observed surface
/// there by more than `margin` (+ 3 × the range noise `noise_per_m2`·r²). Points in seen-free
/// space count as visible (they should have been seen); points hidden behind nearer surfaces
/// (clutter on a top, the top above its own underside) or out of view do not. O(samples).
[[nodiscard]] inline Eigen::Matrix3Xd visible_samples(const FreeSpace& free,
                                                      const Eigen::Matrix3Xd& samples,
                                                      const Similarity3d& T_scene_model,
                                                      double margin = 0.03,
                                                      double noise_per_m2 = 0.0) {
  const auto& S = samples;
  Eigen::Matrix3Xd out(3, S.cols());
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < S.cols(); ++i) {
    const Eigen::Vector3d p = T_scene_model * Eigen::Vector3d(S.col(i));
    const double r = (p - free.sensor).norm(), seen = free.observed_range(p);
    if (std::isfinite(seen) && seen >= r - margin - 3.0 * noise_per_m2 * r * r)
      out.col(k++) = S.col(i);
  }
  out.conservativeResize(3, k);
  return out;
}

}  // namespace cadfit
