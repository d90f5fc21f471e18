// The simulated office scan shared by the scene tests: built once per test executable.
#pragma once
#include <cadfit/scene/planes.hpp>
#include <cadfit/sim/office.hpp>

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <numbers>
#include <vector>

#include "support/transform.hpp"

namespace scene_test {

struct OfficeFixture {
  cadfit::sim::OfficeScene scene = cadfit::sim::make_office();
  cadfit::sim::Scan scan = cadfit::sim::scan_scene(scene);  // 3 stations, 0.5°, σ = 5 mm
  cadfit::PlaneSegmentation seg = cadfit::extract_planes(scan.cloud);
};

inline const OfficeFixture& office() {
  static const OfficeFixture f;
  return f;
}

/// The ground-truth object most inliers of `plane` belong to, and that share.
inline std::pair<std::uint32_t, double> majority_object(const cadfit::Plane& plane,
                                                        const std::vector<std::uint32_t>& ids) {
  std::map<std::uint32_t, std::size_t> count;
  for (const auto i : plane.inliers) ++count[ids[i]];
  std::uint32_t best = 0;
  std::size_t n = 0;
  for (const auto& [id, c] : count)
    if (c > n) {
      best = id;
      n = c;
    }
  return {best, static_cast<double>(n) / static_cast<double>(plane.inliers.size())};
}

/// Angle in degrees between two directions, ignoring sign.
inline double axis_angle_deg(const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  return std::acos(std::min(1.0, std::abs(a.normalized().dot(b.normalized())))) * 180.0 /
         std::numbers::pi;
}

/// Yaw (rotation about z) of a rotation matrix, degrees in (−180, 180].
using cadfit_test::yaw_deg;

/// |a − b| wrapped to [0, period/2].
inline double angle_diff_deg(double a, double b, double period = 360.0) {
  double d = std::fmod(std::abs(a - b), period);
  return std::min(d, period - d);
}

/// The paper's Table I scene: one desk at `yaw_deg` degrees in a 5 × 5 m room, scanned from one
/// off-axis station (0.25° steps: a partial, density-varying view), cropped to the desk and the
/// floor around it (walls add nothing but time). `pose` is the desk's true pose.
struct Table1Scan {
  cadfit::Similarity3d pose;  ///< scene ← desk model
  Eigen::Matrix3Xd points;    ///< the kept scan points
};

inline Table1Scan table1_scan(double yaw_deg) {
  cadfit::sim::Room room;
  room.length = 5.0;
  room.width = 5.0;
  Table1Scan out;
  out.pose = cadfit::sim::pose_xyz_yaw(2.5, 2.5, 0.72, yaw_deg * std::numbers::pi / 180.0);
  const cadfit::sim::OfficeScene scene = cadfit::sim::make_scene(
      room, {{"desk", out.pose, cadfit::sim::make_table(cadfit::sim::desk_size())}});
  cadfit::sim::ScannerOptions opt;
  opt.stations = {{0.9, 1.2, 1.2}};
  opt.azimuth_step_deg = 0.25;
  opt.elevation_step_deg = 0.25;
  opt.min_elevation_deg = -60;
  opt.max_elevation_deg = 0;
  const cadfit::sim::Scan scan = cadfit::sim::scan_scene(scene, opt);
  std::vector<Eigen::Index> keep;
  for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
    const Eigen::Vector3d p = scan.cloud.point(i);
    if (scan.object_ids[i] == 5 ||
        (scan.object_ids[i] == 0 && std::hypot(p.x() - 2.5, p.y() - 2.5) < 1.5))
      keep.push_back(static_cast<Eigen::Index>(i));
  }
  out.points.resize(3, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t i = 0; i < keep.size(); ++i)
    out.points.col(static_cast<Eigen::Index>(i)) = scan.cloud.points.col(keep[i]);
  return out;
}

}  // namespace scene_test
