// Deterministic random data for tests: rotations, transforms and clouds from a fixed seed.
#pragma once
#include <cmath>
#include <cstdint>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace cadfit_test {

/// A uniform double in [0, 1) from a 64-bit engine (independent of the standard library's
/// distributions, so results are identical on every platform).
inline double uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}
inline double uniform(std::mt19937_64& rng, double lo, double hi) {
  return lo + (hi - lo) * uniform01(rng);
}
inline double gaussian(std::mt19937_64& rng) {
  const double u1 = std::max(uniform01(rng), 1e-300), u2 = uniform01(rng);
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * 3.14159265358979323846 * u2);
}
inline Eigen::Vector3d random_unit(std::mt19937_64& rng) {
  Eigen::Vector3d v(gaussian(rng), gaussian(rng), gaussian(rng));
  return v.normalized();
}
/// A rotation of exactly `angle` radians about a random axis.
inline Eigen::Matrix3d random_rotation(std::mt19937_64& rng, double angle) {
  return Eigen::AngleAxisd(angle, random_unit(rng)).toRotationMatrix();
}
/// A uniformly random rotation (random unit quaternion).
inline Eigen::Matrix3d uniform_rotation(std::mt19937_64& rng) {
  Eigen::Quaterniond q(gaussian(rng), gaussian(rng), gaussian(rng), gaussian(rng));
  return q.normalized().toRotationMatrix();
}
/// N points uniform in the box [-1,1]^3 scaled by `extent`.
inline Eigen::Matrix3Xd random_cloud(std::mt19937_64& rng, int n,
                                     Eigen::Vector3d extent = Eigen::Vector3d::Ones()) {
  Eigen::Matrix3Xd m(3, n);
  for (int i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k) m(k, i) = extent(k) * uniform(rng, -1.0, 1.0);
  return m;
}
/// N points on the surface of an asymmetric shape: an ellipsoid-like blob with a bump, so that
/// no rotation maps it onto itself (registration has one right answer).
inline Eigen::Matrix3Xd asymmetric_surface(std::mt19937_64& rng, int n) {
  Eigen::Matrix3Xd m(3, n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = random_unit(rng);
    const double bump =
        0.35 * std::exp(-8.0 * (u - Eigen::Vector3d(0.6, 0.5, 0.62).normalized()).squaredNorm());
    const double r = 1.0 + bump + 0.15 * u.x() * u.y();
    m.col(i) = Eigen::Vector3d(1.0 * u.x(), 0.6 * u.y(), 0.4 * u.z()) * r +
               Eigen::Vector3d(0.2 * u.y() * u.y(), 0, 0);
  }
  return m;
}

}  // namespace cadfit_test
