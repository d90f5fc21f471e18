#pragma once
/// \file
/// Rotation sets for multi-start initialisation: the 24 rotations of the cube (the initial
/// orientations tried when a model's principal axes are known only up to sign and order), and
/// near-uniform sets of SO(3) of any size from a super-Fibonacci spiral (M. Alexa,
/// "Super-Fibonacci Spirals: Fast, Low-Discrepancy Sampling of SO(3)", CVPR 2022).
///
/// Convention for every set: a rotation is a 3×3 matrix acting on column vectors, x' = R·x
/// (Eigen's convention, the same as `Similarity3::rotation`); its columns are the images of the
/// coordinate axes. Sets are deterministic (the same n gives the same matrices, in the same
/// order, on every platform up to floating-point rounding of sin/cos).

#include <cmath>
#include <cstddef>
#include <numbers>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// The 24 proper rotations of the cube (the rotation group of the octahedron): every signed
/// permutation matrix with determinant +1. Entries are exactly 0 and ±1; the set is closed under
/// composition and inversion. The identity comes first; the others follow in a fixed order
/// (permutations in lexicographic order, then sign patterns). O(1). Pure.
[[nodiscard]] inline std::vector<Eigen::Matrix3d> cube_rotations() {
  std::vector<Eigen::Matrix3d> out;
  out.reserve(24);
  const int perms[6][3] = {{0, 1, 2}, {0, 2, 1}, {1, 0, 2}, {1, 2, 0}, {2, 0, 1}, {2, 1, 0}};
  for (const auto& perm : perms) {
    for (int signs = 0; signs < 8; ++signs) {
      Eigen::Matrix3d R = Eigen::Matrix3d::Zero();
      for (int row = 0; row < 3; ++row) R(row, perm[row]) = (signs >> row) & 1 ? -1.0 : 1.0;
      if (R.determinant() > 0.0) out.push_back(R);
    }
  }
  return out;
}

/// `n` rotations spread nearly uniformly over SO(3): the super-Fibonacci spiral of Alexa
/// (CVPR 2022). For i = 0..n−1, with s = i + ½, φ = √2 and ψ = 1.53375116875520…, the unit
/// quaternion (w, x, y, z) = (√(1−s/n)·cos β, √(s/n)·sin α, √(s/n)·cos α, √(1−s/n)·sin β) with
/// α = 2πs/φ, β = 2πs/ψ. Because q and −q give the same rotation, the spiral covers SO(3) once.
///
/// Covering, measured on 20 000 uniformly random rotations (tests/init_rotations): every one is
/// within 57.5° of the set for n = 64, 27.8° for n = 512 and 13.3° for n = 4096, i.e. about
/// 1.4–1.5·(6π/n)^(1/3) rad, where (6π/n)^(1/3) is the radius at which n balls would fill
/// SO(3)'s volume; the smallest pairwise angle is about 0.98·(6π/n)^(1/3). Throws
/// `Error(invalid_argument)` for n = 0. O(n). Pure.
[[nodiscard]] inline std::vector<Eigen::Matrix3d> near_uniform_rotations(std::size_t n) {
  if (n == 0) throw Error(Status::invalid_argument, "near_uniform_rotations: n must be positive");
  constexpr double phi = std::numbers::sqrt2;
  constexpr double psi = 1.533751168755204288118041;  // the real root of ψ⁴ = ψ + 4
  std::vector<Eigen::Matrix3d> out;
  out.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    const double s = static_cast<double>(i) + 0.5;
    const double t = s / static_cast<double>(n);
    const double r = std::sqrt(t), R = std::sqrt(1.0 - t);
    const double alpha = 2.0 * std::numbers::pi * s / phi;
    const double beta = 2.0 * std::numbers::pi * s / psi;
    const Eigen::Quaterniond q(R * std::cos(beta), r * std::sin(alpha), r * std::cos(alpha),
                               R * std::sin(beta));
    out.push_back(q.normalized().toRotationMatrix());
  }
  return out;
}

}  // namespace cadfit
