#pragma once
/// \file
/// Closed-form rigid (Kabsch) and similarity (Umeyama) estimation from weighted correspondences,
/// with the similarity's scale clamped to bounds (the scale-ICP step).
///
/// Objective, for pairs (x_i → y_i) with weights w_i ≥ 0:
///   min_{R ∈ SO(3), t, s ∈ [lo, hi]}  Σ w_i ‖y_i − (s·R·x_i + t)‖²
/// Solution (Umeyama, "Least-squares estimation of transformation parameters between two point
/// patterns", TPAMI 1991): with weighted means μx, μy, the cross-covariance
/// Σxy = Σ w_i (y_i − μy)(x_i − μx)ᵀ / W = U D Vᵀ and S = diag(1, 1, det(U)·det(V)),
/// R = U S Vᵀ (never a reflection), s* = tr(D S) / σx² with σx² = Σ w_i ‖x_i − μx‖² / W, and
/// t = μy − s R μx. For a fixed R the objective is a convex quadratic in s and the optimal R does
/// not depend on s > 0, so clamping s* to [lo, hi] gives the exact constrained optimum (Du et al.,
/// "Scaling iterative closest point algorithm for registration of m-D point sets", 2010).
///
/// `CorrespondenceSums` gathers the sufficient statistics in double; sums merge, so callers can
/// accumulate per thread and reduce in a fixed order. Points are accumulated relative to a pivot
/// (e.g. a centroid) so that data far from the origin (UTM coordinates) keeps its precision.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <string>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// Weighted sufficient statistics of a correspondence set x_i → y_i, relative to pivots.
struct CorrespondenceSums {
  Eigen::Vector3d pivot_x = Eigen::Vector3d::Zero();  ///< subtracted from every x before summing
  Eigen::Vector3d pivot_y = Eigen::Vector3d::Zero();  ///< subtracted from every y before summing
  double weight = 0.0;                                ///< Σ w
  Eigen::Vector3d sum_x = Eigen::Vector3d::Zero();    ///< Σ w x'
  Eigen::Vector3d sum_y = Eigen::Vector3d::Zero();    ///< Σ w y'
  Eigen::Matrix3d sum_yx = Eigen::Matrix3d::Zero();   ///< Σ w y' x'ᵀ
  double sum_xx = 0.0;                                ///< Σ w ‖x'‖²
  double sum_yy = 0.0;                                ///< Σ w ‖y'‖²
  std::size_t count = 0;                              ///< pairs added (with any weight)

  /// Empty sums pivoted at the origin.
  CorrespondenceSums() = default;
  /// Empty sums pivoted at px (source side) and py (target side): the centroids keep the sums
  /// well conditioned far from the origin.
  CorrespondenceSums(const Eigen::Vector3d& px, const Eigen::Vector3d& py)
      : pivot_x(px), pivot_y(py) {}

  /// Adds the pair (x → y) with weight w.
  void add(const Eigen::Vector3d& x, const Eigen::Vector3d& y, double w = 1.0) {
    const Eigen::Vector3d a = x - pivot_x;
    const Eigen::Vector3d b = y - pivot_y;
    weight += w;
    sum_x += w * a;
    sum_y += w * b;
    sum_yx.noalias() += (w * b) * a.transpose();
    sum_xx += w * a.squaredNorm();
    sum_yy += w * b.squaredNorm();
    ++count;
  }

  /// Adds another set of sums with the same pivots (fixed-order reduction of per-thread sums).
  void merge(const CorrespondenceSums& o) {
    weight += o.weight;
    sum_x += o.sum_x;
    sum_y += o.sum_y;
    sum_yx += o.sum_yx;
    sum_xx += o.sum_xx;
    sum_yy += o.sum_yy;
    count += o.count;
  }
};

/// Bounds for the similarity's scale; `lo == hi == 1` is rigid.
struct ScaleBounds {
  double lo = 0.0;  ///< smallest scale allowed (≥ 0); 0 by default: unbounded below
  double hi = std::numeric_limits<double>::infinity();  ///< largest; ∞ by default: unbounded
};

namespace detail {

inline Similarity3d solve_sums(const CorrespondenceSums& c, bool with_scale, ScaleBounds bounds,
                               const char* who) {
  if (c.count < 3)
    throw Error(Status::too_few_points, std::string(who) + ": " + std::to_string(c.count) +
                                            " correspondences, at least 3 are needed");
  if (!(c.weight > 0.0) || !std::isfinite(c.weight))
    throw Error(Status::invalid_argument,
                std::string(who) + ": total weight is not positive and finite");
  if (with_scale && !(bounds.lo >= 0.0 && bounds.lo <= bounds.hi))
    throw Error(Status::invalid_argument, std::string(who) + ": scale bounds need 0 <= lo <= hi");
  const Eigen::Vector3d mx = c.sum_x / c.weight;
  const Eigen::Vector3d my = c.sum_y / c.weight;
  const Eigen::Matrix3d cov = c.sum_yx / c.weight - my * mx.transpose();
  const double var_x = c.sum_xx / c.weight - mx.squaredNorm();
  if (!cov.allFinite() || !std::isfinite(var_x))
    throw Error(Status::non_finite_input, std::string(who) + ": non-finite correspondences");
  const double var_y = c.sum_yy / c.weight - my.squaredNorm();
  // The largest singular value of the cross-covariance is at most sqrt(var_x · var_y)
  // (Cauchy-Schwarz), so d(0) / reference is unit-free: the test below gives the same answer
  // for a scan in metres and the same scan in nanometres or light years.
  const double reference = std::sqrt(std::max(var_x, 0.0)) * std::sqrt(std::max(var_y, 0.0));
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Eigen::Vector3d d = svd.singularValues();
  // Rank test: a rotation is determined when the cross-covariance has rank >= 2. Collinear
  // sets leave d(1) at round-off level relative to d(0); coincident sets (either side) leave
  // d(0) there relative to the product of the two spreads.
  if (!(reference > 0.0) || !(d(0) > 1e-12 * reference) || !(d(1) > 1e-9 * d(0)))
    throw Error(
        Status::degenerate_input,
        std::string(who) + ": points are coincident or collinear, the rotation is undetermined");
  const Eigen::Matrix3d& U = svd.matrixU();
  const Eigen::Matrix3d& V = svd.matrixV();
  Eigen::Vector3d sign(1.0, 1.0, (U.determinant() * V.determinant() < 0.0) ? -1.0 : 1.0);
  Similarity3d T;
  T.rotation = U * sign.asDiagonal() * V.transpose();
  if (with_scale) {
    if (!(var_x > 0.0))
      throw Error(Status::degenerate_input, std::string(who) + ": source points are coincident");
    const double s = d.dot(sign) / var_x;
    T.scale = std::clamp(s, bounds.lo, bounds.hi);
    if (!(T.scale > 0.0))
      throw Error(Status::degenerate_input, std::string(who) + ": estimated scale is not positive");
  }
  // With x' = x − px and y' = y − py the fit is y' ≈ sR x' + t', so y ≈ sR x + (t' + py − sR px).
  const Eigen::Vector3d t_local = my - T.scale * (T.rotation * mx);
  T.translation = t_local + c.pivot_y - T.scale * (T.rotation * c.pivot_x);
  return T;
}

template <PointCloud A, PointCloud B, class Weights>
CorrespondenceSums gather(const A& source, const B& target, const Weights* weights,
                          const char* who) {
  const std::size_t n = point_count(source);
  if (point_count(target) != n)
    throw Error(Status::invalid_argument, std::string(who) + ": source has " + std::to_string(n) +
                                              " points but target has " +
                                              std::to_string(point_count(target)));
  if (weights && static_cast<std::size_t>(weights->size()) != n)
    throw Error(Status::invalid_argument,
                std::string(who) + ": weight count differs from point count");
  if (n < 3)
    throw Error(Status::too_few_points, std::string(who) + ": " + std::to_string(n) +
                                            " correspondences, at least 3 are needed");
  const Eigen::Vector3d px = point_at(source, 0).template cast<double>();
  const Eigen::Vector3d py = point_at(target, 0).template cast<double>();
  CorrespondenceSums sums(px.allFinite() ? px : Eigen::Vector3d::Zero(),
                          py.allFinite() ? py : Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d x = point_at(source, i).template cast<double>();
    const Eigen::Vector3d y = point_at(target, i).template cast<double>();
    const double w = weights ? static_cast<double>((*weights)[static_cast<Eigen::Index>(i)]) : 1.0;
    if (!x.allFinite() || !y.allFinite() || !std::isfinite(w))
      throw Error(Status::non_finite_input,
                  std::string(who) + ": pair " + std::to_string(i) + " is not finite");
    if (w < 0.0)
      throw Error(Status::invalid_argument,
                  std::string(who) + ": negative weight at pair " + std::to_string(i));
    sums.add(x, y, w);
  }
  return sums;
}

}  // namespace detail

/// Rigid transform (R, t; s = 1) minimising Σ w‖y − (R x + t)‖² from accumulated sums.
/// Throws `Error` for fewer than 3 pairs, zero weight, non-finite or degenerate data.
[[nodiscard]] inline Similarity3d kabsch(const CorrespondenceSums& sums) {
  return detail::solve_sums(sums, false, {}, "kabsch");
}

/// Similarity minimising Σ w‖y − (s R x + t)‖² with s clamped to [bounds.lo, bounds.hi]
/// (exact; see the file comment). Throws like `kabsch`, and for lo > hi or lo < 0.
[[nodiscard]] inline Similarity3d umeyama(const CorrespondenceSums& sums, ScaleBounds bounds = {}) {
  return detail::solve_sums(sums, true, bounds, "umeyama");
}

/// Kabsch from index-aligned clouds `source[i] → target[i]`, unit weights. O(N).
template <PointCloud A, PointCloud B>
[[nodiscard]] Similarity3d kabsch(const A& source, const B& target) {
  return kabsch(detail::gather<A, B, Eigen::VectorXd>(source, target, nullptr, "kabsch"));
}

/// Weighted Kabsch from index-aligned clouds; `weights` is any Eigen vector of N non-negative
/// values.
template <PointCloud A, PointCloud B, class Derived>
[[nodiscard]] Similarity3d kabsch(const A& source, const B& target,
                                  const Eigen::MatrixBase<Derived>& weights) {
  return kabsch(detail::gather(source, target, &weights.derived(), "kabsch"));
}

/// Umeyama from index-aligned clouds `source[i] → target[i]`, unit weights, scale in `bounds`.
/// O(N).
template <PointCloud A, PointCloud B>
[[nodiscard]] Similarity3d umeyama(const A& source, const B& target, ScaleBounds bounds = {}) {
  return umeyama(detail::gather<A, B, Eigen::VectorXd>(source, target, nullptr, "umeyama"), bounds);
}

/// Weighted Umeyama from index-aligned clouds.
template <PointCloud A, PointCloud B, class Derived>
[[nodiscard]] Similarity3d umeyama(const A& source, const B& target,
                                   const Eigen::MatrixBase<Derived>& weights,
                                   ScaleBounds bounds = {}) {
  return umeyama(detail::gather(source, target, &weights.derived(), "umeyama"), bounds);
}

}  // namespace cadfit
