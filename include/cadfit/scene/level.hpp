#pragma once
/// \file
/// Levelling a scan: the transform that turns it z-up with the floor at z = 0, found from its
/// planes (an RGB-D frame comes in the camera frame, y down; a laser scan in the scanner's).
///
/// Method: planes are extracted about a rough up direction (`extract_planes` with a wide
/// orientation tolerance); the up direction is then refined by least squares over every large
/// plane at once: the unit u minimising Σ_vertical w (u·n)² + Σ_horizontal w ‖u × n‖² (w = the
/// occupied area), i.e. the eigenvector of the smallest eigenvalue of Σ_v w n nᵀ + Σ_h w (I − n
/// nᵀ). Walls and cabinet fronts constrain the roll that a floor seen only far away and at a
/// grazing angle leaves uncertain (on pcl/office1.pcd the floor patch alone leaves a 5° roll,
/// visible as a 5° tilt of the desk top and the wardrobe fronts). The floor is then the lowest
/// horizontal plane of at least `min_floor_area` along u; its height is the median of its
/// inliers' heights.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <optional>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/scene/planes.hpp"

namespace cadfit {

/// Options of `level_scan`.
struct LevelOptions {
  Eigen::Vector3d rough_up = -Eigen::Vector3d::UnitY();  ///< camera frames: −y (image rows down)
  double rough_tolerance_deg = 30.0;  ///< planes within this of horizontal / vertical count
  double min_plane_area = 0.1;        ///< smaller planes do not vote on up (m²)
  double min_floor_area = 0.3;        ///< the floor plane's least occupied area (m²)
  /// Plane extraction (its `up` is ignored: the rough up is applied by rotating the cloud).
  PlaneExtractionOptions planes{};
};

/// The result of `level_scan`.
struct LevelResult {
  Similarity3d T_level_scan;                      ///< x_level = R·x_scan + t: z up, floor at z = 0
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  ///< refined up in the scan frame (unit)
  double floor_offset = 0.0;                      ///< up·x of the floor in the scan frame
  std::size_t floor_points = 0;                   ///< inliers of the floor plane
  double roll_pitch_change_deg = 0.0;             ///< angle between the floor's own normal and `up`
};

/// Levels `scan` (see the file comment). The level frame's x is the scan's x made horizontal
/// (the camera's right), y = z × x (for a camera: forward), so a top view looks as the image
/// does. Throws `Error(degenerate_input)` when no horizontal plane of `min_floor_area` is found
/// (no floor in view, or a wrong rough up), `Error(invalid_argument)` for a zero rough up, and
/// what `extract_planes` throws. O(extract_planes).
template <PointCloud C>
[[nodiscard]] LevelResult level_scan(const C& scan, const LevelOptions& options = {}) {
  if (!(options.rough_up.norm() > 0.0))
    throw Error(Status::invalid_argument, "level_scan: rough_up must be non-zero");
  const Eigen::Vector3d u0 = options.rough_up.normalized();
  // Rotate so that the rough up is +z, extract, and come back.
  const Eigen::Matrix3d R0 =
      Eigen::Quaterniond::FromTwoVectors(u0, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const std::size_t n = point_count(scan);
  Eigen::Matrix3Xd P(3, static_cast<Eigen::Index>(n));
  for (std::size_t i = 0; i < n; ++i)
    P.col(static_cast<Eigen::Index>(i)) = R0 * point_at(scan, i).template cast<double>();
  PlaneExtractionOptions po = options.planes;
  po.up = Axis::z;
  po.orientation_tolerance_deg = options.rough_tolerance_deg;
  if (po.sensor) po.sensor = R0 * *po.sensor;
  if (po.viewpoint) po.viewpoint = R0 * *po.viewpoint;
  const PlaneSegmentation seg = extract_planes(P, po);
  Eigen::Matrix3d M = Eigen::Matrix3d::Zero();
  for (const Plane& p : seg.planes) {
    if (p.area < options.min_plane_area) continue;
    if (p.orientation == PlaneOrientation::vertical)
      M += p.area * p.normal * p.normal.transpose();
    else if (p.orientation == PlaneOrientation::horizontal)
      M += p.area * (Eigen::Matrix3d::Identity() - p.normal * p.normal.transpose());
  }
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();
  if (M.norm() > 0.0) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(M);
    up = eig.eigenvectors().col(0).normalized();
    if (up.z() < 0.0) up = -up;
  }
  // The floor: the lowest large horizontal plane along the refined up.
  const Plane* floor = nullptr;
  double floor_h = 0.0;
  for (const Plane& p : seg.planes) {
    if (p.orientation != PlaneOrientation::horizontal || p.area < options.min_floor_area) continue;
    const double h = up.dot(p.centroid);
    if (!floor || h < floor_h) {
      floor = &p;
      floor_h = h;
    }
  }
  if (!floor)
    throw Error(Status::degenerate_input,
                "level_scan: no horizontal plane large enough for a floor (is rough_up right?)");
  std::vector<double> hs;
  hs.reserve(floor->inliers.size());
  for (const auto i : floor->inliers) hs.push_back(up.dot(P.col(static_cast<Eigen::Index>(i))));
  std::nth_element(hs.begin(), hs.begin() + static_cast<std::ptrdiff_t>(hs.size() / 2), hs.end());
  const double offset = hs[hs.size() / 2];

  LevelResult r;
  r.up = R0.transpose() * up;
  r.floor_offset = offset;
  r.floor_points = floor->inliers.size();
  r.roll_pitch_change_deg =
      std::acos(std::clamp(std::abs(floor->normal.dot(up)), 0.0, 1.0)) * 180.0 / std::numbers::pi;
  Eigen::Vector3d x = Eigen::Vector3d::UnitX() - r.up.x() * r.up;
  if (x.norm() < 1e-6) x = Eigen::Vector3d::UnitY() - r.up.y() * r.up;
  x.normalize();
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = r.up.cross(x).transpose();
  R.row(2) = r.up.transpose();
  r.T_level_scan = Similarity3d::rigid(R, Eigen::Vector3d(0.0, 0.0, -offset));
  return r;
}

}  // namespace cadfit
