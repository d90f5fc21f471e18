#pragma once
/// \file
/// `Similarity3<S>`: x ↦ s·R·x + t, the transform every cadfit solver returns.

#include <algorithm>
#include <cmath>
#include <concepts>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// A 3-D similarity transform `x ↦ s·R·x + t` with R ∈ SO(3), s > 0. A rigid transform is the
/// case s = 1. Solvers return `Similarity3<double>` named `T_target_source`: it maps source
/// points into the target frame. Invariant (not enforced on direct member writes): R is a
/// rotation and s > 0.
template <std::floating_point S>
struct Similarity3 {
  using Scalar = S;                        ///< float or double
  using Matrix3 = Eigen::Matrix<S, 3, 3>;  ///< the rotation's type
  using Matrix4 = Eigen::Matrix<S, 4, 4>;  ///< the homogeneous form's type
  using Vector3 = Eigen::Matrix<S, 3, 1>;  ///< a point or translation

  Matrix3 rotation = Matrix3::Identity();  ///< R ∈ SO(3); identity by default (no motion)
  Vector3 translation = Vector3::Zero();   ///< t, in the destination frame's units; zero default
  S scale = S(1);                          ///< s > 0, destination per source unit; 1 (rigid)

  /// The identity.
  [[nodiscard]] static Similarity3 identity() { return {}; }
  /// A rigid transform (s = 1).
  [[nodiscard]] static Similarity3 rigid(const Matrix3& R, const Vector3& t) {
    return {R, t, S(1)};
  }
  /// A pure translation.
  [[nodiscard]] static Similarity3 translation_only(const Vector3& t) {
    return {Matrix3::Identity(), t, S(1)};
  }

  /// Splits a homogeneous 4×4 `[sR t; 0 1]` into its parts; s = det(sR)^(1/3). Throws
  /// `Error(invalid_argument)` when the matrix is not a similarity (non-finite, bottom row not
  /// [0 0 0 1], det ≤ 0, or sR/s not orthonormal within `tolerance`).
  [[nodiscard]] static Similarity3 from_matrix(const Matrix4& m, S tolerance = S(1e-4)) {
    if (!m.allFinite())
      throw Error(Status::invalid_argument, "Similarity3::from_matrix: non-finite entry");
    if (std::abs(m(3, 0)) + std::abs(m(3, 1)) + std::abs(m(3, 2)) + std::abs(m(3, 3) - S(1)) >
        tolerance)
      throw Error(Status::invalid_argument,
                  "Similarity3::from_matrix: bottom row is not [0 0 0 1]");
    const Matrix3 sR = m.template topLeftCorner<3, 3>();
    const S det = sR.determinant();
    if (!(det > S(0)))
      throw Error(Status::invalid_argument,
                  "Similarity3::from_matrix: determinant is not positive");
    const S s = std::cbrt(det);
    const Matrix3 R = sR / s;
    if ((R.transpose() * R - Matrix3::Identity()).norm() > tolerance)
      throw Error(Status::invalid_argument, "Similarity3::from_matrix: the 3×3 block is not s·R");
    return {R, m.template topRightCorner<3, 1>(), s};
  }

  /// s·R·x + t.
  [[nodiscard]] Vector3 operator*(const Vector3& x) const {
    return scale * (rotation * x) + translation;
  }
  /// Same as `operator*`.
  [[nodiscard]] Vector3 apply(const Vector3& x) const { return *this * x; }

  /// Composition: `(a * b)(x) = a(b(x))`.
  [[nodiscard]] Similarity3 operator*(const Similarity3& b) const {
    return {rotation * b.rotation, scale * (rotation * b.translation) + translation,
            scale * b.scale};
  }

  /// The inverse: x ↦ (1/s)·Rᵀ·(x − t).
  [[nodiscard]] Similarity3 inverse() const {
    const Matrix3 Rt = rotation.transpose();
    return {Rt, -(Rt * translation) / scale, S(1) / scale};
  }

  /// The homogeneous 4×4 matrix `[sR t; 0 0 0 1]`.
  [[nodiscard]] Matrix4 matrix() const {
    Matrix4 m = Matrix4::Identity();
    m.template topLeftCorner<3, 3>() = scale * rotation;
    m.template topRightCorner<3, 1>() = translation;
    return m;
  }

  /// Converts the scalar type.
  template <std::floating_point T>
  [[nodiscard]] Similarity3<T> cast() const {
    return {rotation.template cast<T>(), translation.template cast<T>(), static_cast<T>(scale)};
  }

  /// Angle of R in radians, in [0, π].
  [[nodiscard]] S rotation_angle() const {
    const S c = (rotation.trace() - S(1)) / S(2);
    return std::acos(std::clamp(c, S(-1), S(1)));
  }
};

using Similarity3d = Similarity3<double>;  ///< what every solver returns
using Similarity3f = Similarity3<float>;   ///< for float pipelines

/// Angle in radians of the relative rotation between two rotation matrices.
template <class Derived1, class Derived2>
[[nodiscard]] double rotation_distance(const Eigen::MatrixBase<Derived1>& a,
                                       const Eigen::MatrixBase<Derived2>& b) {
  const double c =
      ((a.template cast<double>().transpose() * b.template cast<double>()).trace() - 1.0) / 2.0;
  return std::acos(std::clamp(c, -1.0, 1.0));
}

}  // namespace cadfit
