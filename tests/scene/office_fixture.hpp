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

}  // namespace scene_test
