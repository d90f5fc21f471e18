// Applying a similarity to a 3xN matrix of points: the one-line helper most tests need.
#pragma once
#include <cmath>
#include <numbers>

#include <Eigen/Core>

#include <cadfit/core/similarity.hpp>

namespace cadfit_test {

/// T applied to every column of `x`: s·R·x + t.
inline Eigen::Matrix3Xd apply(const cadfit::Similarity3d& T, const Eigen::Matrix3Xd& x) {
  return ((T.scale * T.rotation) * x).colwise() + T.translation;
}

/// The yaw of R about +z in degrees, (-180, 180]: atan2 of its first column's y and x.
inline double yaw_deg(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0)) * 180.0 / std::numbers::pi;
}

}  // namespace cadfit_test
