#pragma once
/// \file
/// ICP estimators for upright objects: a rotation about one fixed axis (yaw) plus a free 3-D
/// translation, 4 degrees of freedom instead of 6. Furniture stands on the floor, so once the
/// floor fixes roll and pitch, freeing only yaw and translation keeps a table top from tilting
/// onto a chair's seat and halves the ways ICP can go wrong (Günther et al., "Matching CAD
/// Object Models in Semantic Mapping", fit their models with the same constraint in mind).
///
/// `YawPointToPoint` shares `PointToPoint`'s sums and pairs (it derives from it) and replaces
/// only the closed-form step; `YawPointToPlane` shares `PointToPlane`'s 6×6 normal equations and
/// solves them restricted to (yaw, t). Both model `IcpEstimator`.

#include <cmath>
#include <utility>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/detail/symmetric_eigen.hpp"
#include "cadfit/estimate/point_to_plane.hpp"
#include "cadfit/icp/policies.hpp"

namespace cadfit {

namespace detail::yaw {
/// Orthonormal (u, v) with u × v = a for a unit axis a, deterministic in a.
inline std::pair<Eigen::Vector3d, Eigen::Vector3d> axis_basis(const Eigen::Vector3d& a) {
  const Eigen::Vector3d helper =
      std::abs(a.x()) < 0.9 ? Eigen::Vector3d::UnitX() : Eigen::Vector3d::UnitY();
  const Eigen::Vector3d u = (helper - helper.dot(a) * a).normalized();
  return {u, a.cross(u)};
}
}  // namespace detail::yaw

/// Point-to-point ICP step with the rotation restricted to the axis `axis` (in the target
/// frame): minimises Σ w‖R_axis(θ)·p' + t − q‖² over the currently transformed source points
/// p' = T·p in closed form. With the centred cross-covariance C = Σ w (q − q̄)(p' − p̄')ᵀ in a
/// basis (u, v, axis): θ = atan2(C_vu − C_uv, C_uu + C_vv), t = q̄ − R p̄'; then T ← ΔT·T.
/// The sums and pairs are `PointToPoint`'s (inherited); only `update` differs. In a
/// scan→model fit the axis is the model's z (the default); model→scan uses the scene's up.
struct YawPointToPoint : PointToPoint {
  /// Rotation axis in the target frame (normalised on use). Default z: the up axis of the
  /// canonical furniture frames (and of levelled scans).
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  /// true: the yaw stays as it is and only the translation is estimated (t = q̄ − p̄', the
  /// closed form of the same objective at θ = 0). For poses whose yaw comes from elsewhere (the
  /// room's wall directions, `FurnitureFitOptions::snap_to_room`). Default false: yaw is free.
  bool fixed_yaw = false;
  /// The closed-form step (see the struct comment) composed with T. Throws
  /// `Error(degenerate_input)` for a zero total weight.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d& T) const {
    if (!(s.weight > 0.0))
      throw Error(Status::degenerate_input, "YawPointToPoint: zero total weight");
    const Eigen::Vector3d mx = s.sum_x / s.weight, my = s.sum_y / s.weight;
    const Eigen::Matrix3d C = s.sum_yx / s.weight - my * mx.transpose();
    const Eigen::Vector3d a = axis.normalized();
    const auto [u, v] = detail::yaw::axis_basis(a);
    const double cuu = u.dot(C * u), cvv = v.dot(C * v), cuv = u.dot(C * v), cvu = v.dot(C * u);
    const double theta = fixed_yaw ? 0.0 : std::atan2(cvu - cuv, cuu + cvv);
    const Eigen::Matrix3d R = Eigen::AngleAxisd(theta, a).toRotationMatrix();
    const Eigen::Vector3d x_bar = s.pivot_x + mx, y_bar = s.pivot_y + my;
    return Similarity3d::rigid(R, y_bar - R * x_bar) * T;
  }
};
static_assert(IcpEstimator<YawPointToPoint>);

/// Point-to-plane ICP step with the rotation restricted to `axis`: the linearised objective
/// Σ w((R p' + t − q)·n)² of `PointToPlane` (Chen & Medioni 1992) over (θ, t) only. The 6×6
/// normal equations JᵀJ, Jᵀr (unknowns ω, t) are projected by B = [axis 0; 0 I] onto the 4
/// unknowns (θ, t); directions the pairs do not constrain (a lone plane leaves its in-plane
/// translation free) are left unchanged, as in `point_to_plane_step`. Residuals along the
/// target normals let a scan's top slide over a model's top that is shorter or longer than the
/// real one, while edges and vertical panels fix the yaw and the position across them.
struct YawPointToPlane : PointToPlane {
  /// Rotation axis in the target frame (normalised on use); default z as for YawPointToPoint.
  Eigen::Vector3d axis = Eigen::Vector3d::UnitZ();
  /// The restricted linearised step composed with T. Throws `Error(too_few_points)` for fewer
  /// than 3 pairs and `Error(degenerate_input)` for an empty or non-finite system.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d& T) const {
    if (s.count < 3) throw Error(Status::too_few_points, "YawPointToPlane: fewer than 3 pairs");
    if (!s.jtj.allFinite() || !s.jtr.allFinite())
      throw Error(Status::degenerate_input, "YawPointToPlane: non-finite correspondences");
    const Eigen::Vector3d a = axis.normalized();
    Eigen::Matrix<double, 6, 4> B = Eigen::Matrix<double, 6, 4>::Zero();
    B.block<3, 1>(0, 0) = a;
    B.block<3, 3>(3, 1) = Eigen::Matrix3d::Identity();
    const Eigen::Matrix4d A = B.transpose() * s.jtj * B;
    const Eigen::Vector4d b = -(B.transpose() * s.jtr);
    // The project's Jacobi solver, as in point_to_plane_step: Eigen's SelfAdjointEigenSolver of a
    // fixed 4x4 cost every translation unit including this header about 10 s to instantiate.
    const auto eig = detail::symmetric_eigen(A);
    const Eigen::Vector4d& lambda = eig.values;
    const double lmax = lambda(3);
    if (!(lmax > 0.0)) throw Error(Status::degenerate_input, "YawPointToPlane: empty system");
    Eigen::Vector4d x = Eigen::Vector4d::Zero();
    const Eigen::Vector4d proj = eig.vectors.transpose() * b;
    for (int k = 0; k < 4; ++k)
      if (lambda(k) > 1e-10 * lmax) x += eig.vectors.col(k) * (proj(k) / lambda(k));
    const Eigen::Matrix3d R = Eigen::AngleAxisd(x(0), a).toRotationMatrix();
    // p ↦ R (p − c) + c + t
    return Similarity3d::rigid(R, s.pivot + x.tail<3>() - R * s.pivot) * T;
  }
};
static_assert(IcpEstimator<YawPointToPlane>);

}  // namespace cadfit
