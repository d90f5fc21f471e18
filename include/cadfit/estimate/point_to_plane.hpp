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

#include <cmath>
#include <cstddef>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/detail/symmetric_eigen.hpp"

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
  const auto eig = detail::symmetric_eigen(sums.jtj);
  const auto& lambda = eig.values;
  const double lmax = lambda(5);
  if (!(lmax > 0.0))
    throw Error(Status::degenerate_input, "point_to_plane_step: the system is empty");
  PointToPlaneSums::Vector6d x = PointToPlaneSums::Vector6d::Zero();
  const PointToPlaneSums::Vector6d proj = eig.vectors.transpose() * (-sums.jtr);
  for (int k = 0; k < 6; ++k)
    if (lambda(k) > 1e-10 * lmax) x += eig.vectors.col(k) * (proj(k) / lambda(k));
  const Eigen::Vector3d omega = x.head<3>();
  const double angle = omega.norm();
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (angle > 0.0) R = Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix();
  // p ↦ R (p − c) + c + t
  return Similarity3d::rigid(R, sums.pivot + x.tail<3>() - R * sums.pivot);
}

}  // namespace cadfit
