#pragma once
/// \file
/// The linearised point-to-plane least-squares step (Chen & Medioni 1992; Low, "Linear
/// least-squares optimization for point-to-plane ICP surface registration", 2004).
///
/// Objective over pairs (p_i → q_i, target normal n_i), weights w_i:
///   min_{R, t} Σ w_i ((R p_i + t − q_i) · n_i)²
/// linearised at R ≈ I + [ω]× about a pivot c (p' = p − c): residual r_i = (p'_i − q'_i)·n_i and
/// Jacobian J_i = [p'_i × n_i ; n_i] for the unknowns (ω, t). The 6×6 normal equations are
/// solved in the subspace their spectrum determines: directions with eigenvalue below
/// `1e-10 × λ_max` are left unchanged (a plane leaves its in-plane translation and the rotation
/// about its normal free; the step then moves only along what the data constrains). The
/// rotation is formed exactly from ω (angle ‖ω‖), so the step is always a proper rigid motion.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>
#include <optional>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/detail/symmetric_eigen.hpp"
#include "cadfit/estimate/umeyama.hpp"

namespace cadfit {

/// Sufficient statistics of the linearised point-to-plane problem (sums merge in fixed order).
struct PointToPlaneSums {
  using Matrix6d = Eigen::Matrix<double, 6, 6>;     ///< JᵀJ's type (rotation, translation)
  using Vector6d = Eigen::Matrix<double, 6, 1>;     ///< Jᵀr's type
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();  ///< linearisation point c
  Matrix6d jtj = Matrix6d::Zero();                  ///< Σ w J Jᵀ
  Vector6d jtr = Vector6d::Zero();                  ///< Σ w J r
  double weight = 0.0;                              ///< Σ w
  double sum_r2 = 0.0;                              ///< Σ w r²
  std::size_t count = 0;                            ///< pairs added

  /// Empty sums linearised about the origin.
  PointToPlaneSums() = default;
  /// Empty sums linearised about `c` (the target centroid keeps JᵀJ well conditioned).
  explicit PointToPlaneSums(const Eigen::Vector3d& c) : pivot(c) {}

  /// Adds pair p → q with target unit normal n and weight w.
  void add(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& n,
           double w = 1.0) {
    const Eigen::Vector3d a = p - pivot;
    const double r = (p - q).dot(n);
    Vector6d J;
    J.head<3>() = a.cross(n);
    J.tail<3>() = n;
    jtj.noalias() += (w * J) * J.transpose();
    jtr.noalias() += (w * r) * J;
    weight += w;
    sum_r2 += w * r * r;
    ++count;
  }

  /// Adds another set of sums with the same pivot.
  void merge(const PointToPlaneSums& o) {
    jtj += o.jtj;
    jtr += o.jtr;
    weight += o.weight;
    sum_r2 += o.sum_r2;
    count += o.count;
  }
};

namespace detail {
/// Minimum-norm solution of the symmetric positive semi-definite system A x = b: directions
/// with eigenvalue below `1e-10 × λ_max` are left at 0 (what the data does not constrain stays
/// unchanged); none when λ_max ≤ 0 (no direction is constrained).
template <int N>
[[nodiscard]] std::optional<Eigen::Matrix<double, N, 1>> pseudo_solve(
    const Eigen::Matrix<double, N, N>& A, const Eigen::Matrix<double, N, 1>& b) {
  const auto eig = symmetric_eigen(A);
  const double lmax = eig.values(N - 1);
  if (!(lmax > 0.0)) return std::nullopt;
  const Eigen::Matrix<double, N, 1> proj = eig.vectors.transpose() * b;
  Eigen::Matrix<double, N, 1> x = Eigen::Matrix<double, N, 1>::Zero();
  for (int k = 0; k < N; ++k)
    if (eig.values(k) > 1e-10 * lmax) x += eig.vectors.col(k) * (proj(k) / eig.values(k));
  return x;
}

/// The rotation by the vector ω (angle ‖ω‖ about ω / ‖ω‖; the identity for ω = 0).
[[nodiscard]] inline Eigen::Matrix3d rotation_of(const Eigen::Vector3d& omega) {
  const double angle = omega.norm();
  if (!(angle > 0.0)) return Eigen::Matrix3d::Identity();
  return Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
}
}  // namespace detail

/// Solves one linearised point-to-plane step: the rigid increment ΔT (s = 1) to apply *after*
/// the transform that produced the p_i, i.e. p ↦ ΔT·p. Throws `Error(too_few_points)` for fewer
/// than 3 pairs and `Error(degenerate_input)` when no direction is constrained or the system is
/// not finite.
[[nodiscard]] inline Similarity3d point_to_plane_step(const PointToPlaneSums& sums) {
  if (sums.count < 3)
    throw Error(Status::too_few_points, "point_to_plane_step: " + std::to_string(sums.count) +
                                            " correspondences, at least 3 are needed");
  if (!sums.jtj.allFinite() || !sums.jtr.allFinite())
    throw Error(Status::non_finite_input, "point_to_plane_step: non-finite correspondences");
  const std::optional<PointToPlaneSums::Vector6d> x =
      detail::pseudo_solve<6>(sums.jtj, PointToPlaneSums::Vector6d(-sums.jtr));
  if (!x) throw Error(Status::degenerate_input, "point_to_plane_step: the system is empty");
  const Eigen::Matrix3d R = detail::rotation_of(x->head<3>());
  // p ↦ R (p − c) + c + t
  return Similarity3d::rigid(R, sums.pivot + x->tail<3>() - R * sums.pivot);
}

/// Sufficient statistics of the linearised *scaled* point-to-plane problem, optionally with a
/// point-to-point term (sums merge in fixed order).
///
/// Objective over pairs (p_i → q_i, target unit normal n_i), weights w_i, where p_i is the
/// source point under the current similarity:
///   min_{ω, δ, σ} Σ w_i [ ((p''_i − q_i)·n_i)² + λ ‖p''_i − q_i‖² ],
///   p''_i = e^σ R(ω) (p_i − c) + c + δ ≈ p_i + ω × a_i + δ + σ a_i,  a_i = p_i − c,
/// c the pivot (the target centroid), λ = `point_weight` ≥ 0 (0: pure point-to-plane, Chen &
/// Medioni 1992, with the relative scale increment σ of Du et al. 2010's scale-ICP as a seventh
/// unknown). The plane residual's Jacobian is [a × n ; n ; a·n], the point residual's
/// [−[a]× , I , a] (rows x, y, z); the unknowns are ordered (ω, δ, σ).
struct ScaledPointToPlaneSums {
  using Matrix7d = Eigen::Matrix<double, 7, 7>;     ///< JᵀJ's type (rotation, translation, scale)
  using Vector7d = Eigen::Matrix<double, 7, 1>;     ///< Jᵀr's type
  Eigen::Vector3d pivot = Eigen::Vector3d::Zero();  ///< linearisation point c
  double point_weight = 0.0;                        ///< λ, weight of the point-to-point term
  Matrix7d jtj = Matrix7d::Zero();                  ///< Σ w JᵀJ
  Vector7d jtr = Vector7d::Zero();                  ///< Σ w Jᵀr
  double weight = 0.0;                              ///< Σ w
  std::size_t count = 0;                            ///< pairs added

  /// Empty sums linearised about the origin, pure point-to-plane.
  ScaledPointToPlaneSums() = default;
  /// Empty sums linearised about `c` (the target centroid keeps JᵀJ well conditioned), with
  /// point-to-point weight `lambda` (≥ 0).
  explicit ScaledPointToPlaneSums(const Eigen::Vector3d& c, double lambda = 0.0)
      : pivot(c), point_weight(lambda) {}

  /// Adds pair p → q (p: the source point under the current transform) with target unit normal
  /// n and weight w. O(1), no allocation.
  void add(const Eigen::Vector3d& p, const Eigen::Vector3d& q, const Eigen::Vector3d& n,
           double w = 1.0) {
    const Eigen::Vector3d a = p - pivot;
    const Eigen::Vector3d d = p - q;
    const double r = d.dot(n);
    Vector7d J;
    J.head<3>() = a.cross(n);
    J.segment<3>(3) = n;
    J(6) = a.dot(n);
    jtj.noalias() += (w * J) * J.transpose();
    jtr.noalias() += (w * r) * J;
    if (point_weight > 0.0) {
      // Σ_k J_kᵀ J_k over the rows k = x, y, z of [−[a]× , I , a], written out.
      const double lw = point_weight * w;
      const double aa = a.squaredNorm();
      Eigen::Matrix3d rr = aa * Eigen::Matrix3d::Identity() - a * a.transpose();  // [a]×ᵀ[a]×
      Eigen::Matrix3d skew;
      skew << 0.0, -a.z(), a.y(), a.z(), 0.0, -a.x(), -a.y(), a.x(), 0.0;  // [a]×
      jtj.block<3, 3>(0, 0) += lw * rr;
      jtj.block<3, 3>(0, 3) += lw * skew;  // (−[a]×)ᵀ I = [a]×
      jtj.block<3, 3>(3, 0) += lw * skew.transpose();
      jtj.block<3, 3>(3, 3) += lw * Eigen::Matrix3d::Identity();
      // (−[a]×)ᵀ a = a × a = 0: rotation and scale decouple in the point term.
      jtj.block<3, 1>(3, 6) += lw * a;
      jtj.block<1, 3>(6, 3) += lw * a.transpose();
      jtj(6, 6) += lw * aa;
      jtr.head<3>() += lw * a.cross(d);  // (−[a]×)ᵀ d = [a]× d = a × d
      jtr.segment<3>(3) += lw * d;
      jtr(6) += lw * a.dot(d);
    }
    weight += w;
    ++count;
  }

  /// Adds another set of sums with the same pivot and point weight.
  void merge(const ScaledPointToPlaneSums& o) {
    jtj += o.jtj;
    jtr += o.jtr;
    weight += o.weight;
    count += o.count;
  }
};

/// Solves one linearised scaled point-to-plane step: the similarity increment ΔT, x ↦ e^σ R(ω)
/// (x − c) + c + δ, to apply *after* the current transform (whose scale is `current_scale`),
/// with the total scale e^σ · current_scale kept in `bounds`.
///
/// The bound is met by a bounded solve, not a clamp: the linearised objective is a convex
/// quadratic and σ its only bounded unknown, so when the free minimiser's scale falls outside
/// `bounds` the constrained minimiser has σ on the violated bound, and (ω, δ) are re-solved
/// with σ held there (a clamp of σ alone would leave the rotation and translation that
/// compensated for the rejected scale). Directions the data does not constrain (e.g. sliding
/// along a plane, turning about a cylinder's axis) are left unchanged, as in
/// `point_to_plane_step`. Throws `Error(too_few_points)` for fewer than 3 pairs,
/// `Error(non_finite_input)` for non-finite sums or scale, `Error(invalid_argument)` for bounds
/// that are not 0 ≤ lo ≤ hi or a scale that is not positive, and `Error(degenerate_input)` when
/// no direction is constrained (e.g. every normal zero or every weight zero).
[[nodiscard]] inline Similarity3d scaled_point_to_plane_step(const ScaledPointToPlaneSums& sums,
                                                             double current_scale,
                                                             ScaleBounds bounds = {}) {
  if (sums.count < 3)
    throw Error(Status::too_few_points,
                "scaled_point_to_plane_step: " + std::to_string(sums.count) +
                    " correspondences, at least 3 are needed");
  if (!sums.jtj.allFinite() || !sums.jtr.allFinite() || !std::isfinite(current_scale))
    throw Error(Status::non_finite_input, "scaled_point_to_plane_step: non-finite correspondences");
  if (!(current_scale > 0.0))
    throw Error(Status::invalid_argument,
                "scaled_point_to_plane_step: the current scale must be positive");
  if (!(bounds.lo >= 0.0 && bounds.lo <= bounds.hi))
    throw Error(Status::invalid_argument,
                "scaled_point_to_plane_step: scale bounds need 0 <= lo <= hi");
  if (!(sums.jtj.diagonal().maxCoeff() > 0.0))
    throw Error(Status::degenerate_input,
                "scaled_point_to_plane_step: the system is empty (no constrained direction)");
  using Vector7d = ScaledPointToPlaneSums::Vector7d;
  const std::optional<Vector7d> free = detail::pseudo_solve<7>(sums.jtj, Vector7d(-sums.jtr));
  if (!free)
    throw Error(Status::degenerate_input,
                "scaled_point_to_plane_step: the system is empty (no constrained direction)");
  Vector7d x = *free;
  const double free_scale = current_scale * std::exp(x(6));
  const double lo = std::max(bounds.lo, std::numeric_limits<double>::min());
  if (!(free_scale >= lo && free_scale <= bounds.hi)) {
    const double sigma = std::log(std::clamp(free_scale, lo, bounds.hi) / current_scale);
    const Eigen::Matrix<double, 6, 6> a6 = sums.jtj.topLeftCorner<6, 6>();
    const Eigen::Matrix<double, 6, 1> b6 =
        -sums.jtr.head<6>() - sigma * sums.jtj.topRightCorner<6, 1>();
    x.setZero();
    if (a6.diagonal().maxCoeff() > 0.0)
      x.head<6>() = detail::pseudo_solve<6>(a6, b6).value_or(Eigen::Matrix<double, 6, 1>::Zero());
    x(6) = sigma;
  }
  const Eigen::Matrix3d R = detail::rotation_of(x.head<3>());
  const double s = std::exp(x(6));
  // p ↦ s R (p − c) + c + δ
  return {R, sums.pivot + x.segment<3>(3) - s * (R * sums.pivot), s};
}

}  // namespace cadfit
