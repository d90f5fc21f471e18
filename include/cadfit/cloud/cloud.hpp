#pragma once
/// \file
/// `cadfit::Cloud<S>`: the owned point cloud (points plus optional normals) that cadfit's
/// readers, samplers and filters return, and helpers that work on any `PointCloud`.

#include <cmath>
#include <cstddef>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// An owned cloud: `points` holds one point per column; `normals` is either empty (0 columns)
/// or holds one unit normal per point. Models `NormalCloud`; `has_normals()` tells at run time.
template <std::floating_point S>
struct Cloud {
  using Scalar = S;                                      ///< float or double
  using Vector3 = Eigen::Matrix<S, 3, 1>;                ///< one point or normal
  using Matrix3X = Eigen::Matrix<S, 3, Eigen::Dynamic>;  ///< one point per column

  Matrix3X points;   ///< 3×N, the cloud's own frame and units
  Matrix3X normals;  ///< 3×N unit normals, or 3×0 when the cloud has none

  /// An empty cloud.
  Cloud() = default;
  /// A cloud of `p` (3×N, taken over) without normals.
  explicit Cloud(Matrix3X p) : points(std::move(p)) {}
  /// A cloud of `p` with normals `n` (3×N or 3×0; both taken over).
  Cloud(Matrix3X p, Matrix3X n) : points(std::move(p)), normals(std::move(n)) {}

  /// Number of points N.
  [[nodiscard]] std::size_t size() const noexcept {
    return static_cast<std::size_t>(points.cols());
  }
  /// Whether N = 0.
  [[nodiscard]] bool empty() const noexcept { return points.cols() == 0; }
  /// Whether there is one normal per point (and at least one point).
  [[nodiscard]] bool has_normals() const noexcept {
    return normals.cols() == points.cols() && points.cols() > 0;
  }
  /// Point i (precondition: i < N).
  [[nodiscard]] Vector3 point(std::size_t i) const {
    return points.col(static_cast<Eigen::Index>(i));
  }
  /// Normal i (precondition: `has_normals()` and i < N).
  [[nodiscard]] Vector3 normal(std::size_t i) const {
    return normals.col(static_cast<Eigen::Index>(i));
  }
};

using CloudF = Cloud<float>;   ///< float cloud (half the memory; readers of float files)
using CloudD = Cloud<double>;  ///< double cloud (what the solvers compute in)

/// `Cloud<S>` as a `NormalCloud`: points and normals are views of its columns (no copy).
template <class S>
struct cloud_traits<Cloud<S>> {
  using scalar_type = S;  ///< the cloud's scalar
  /// Number of points.
  static std::size_t size(const Cloud<S>& c) { return c.size(); }
  /// Point i, a column view.
  static auto point(const Cloud<S>& c, std::size_t i) {
    return c.points.col(static_cast<Eigen::Index>(i));
  }
  /// Normal i, a column view.
  static auto normal(const Cloud<S>& c, std::size_t i) {
    return c.normals.col(static_cast<Eigen::Index>(i));
  }
  /// Whether this cloud holds normals (run-time).
  static bool has_normals(const Cloud<S>& c) { return c.has_normals(); }
};

/// Copies any `PointCloud` (and its normals, when it has them) into an owned `Cloud<S>`,
/// converting the scalar type. O(N).
template <std::floating_point S, PointCloud C>
[[nodiscard]] Cloud<S> to_cloud(const C& c) {
  const auto n = static_cast<Eigen::Index>(point_count(c));
  Cloud<S> out;
  out.points.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i)
    out.points.col(i) = point_at(c, static_cast<std::size_t>(i)).template cast<S>();
  if constexpr (NormalCloud<C>) {
    if (has_normals(c)) {
      out.normals.resize(3, n);
      for (Eigen::Index i = 0; i < n; ++i)
        out.normals.col(i) = normal_at(c, static_cast<std::size_t>(i)).template cast<S>();
    }
  }
  return out;
}

/// Copies the points of any `PointCloud` into a 3×N matrix of scalar `S`. O(N).
template <std::floating_point S, PointCloud C>
[[nodiscard]] Eigen::Matrix<S, 3, Eigen::Dynamic> to_matrix(const C& c) {
  const auto n = static_cast<Eigen::Index>(point_count(c));
  Eigen::Matrix<S, 3, Eigen::Dynamic> m(3, n);
  for (Eigen::Index i = 0; i < n; ++i)
    m.col(i) = point_at(c, static_cast<std::size_t>(i)).template cast<S>();
  return m;
}

/// Throws `Error` (empty_input / non_finite_input) naming `what` when the cloud is empty or
/// holds a NaN/Inf coordinate. O(N).
template <PointCloud C>
void require_valid_cloud(const C& c, const std::string& what) {
  const std::size_t n = point_count(c);
  if (n == 0) throw Error(Status::empty_input, what + " is empty");
  for (std::size_t i = 0; i < n; ++i) {
    if (!point_at(c, i).allFinite())
      throw Error(Status::non_finite_input,
                  what + " has a non-finite coordinate at point " + std::to_string(i));
  }
}

/// Centroid of a non-empty cloud, accumulated in double.
template <PointCloud C>
[[nodiscard]] Eigen::Vector3d centroid(const C& c) {
  const std::size_t n = point_count(c);
  if (n == 0) throw Error(Status::empty_input, "centroid: cloud is empty");
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) sum += point_at(c, i).template cast<double>();
  return sum / static_cast<double>(n);
}

}  // namespace cadfit
