#pragma once
/// \file
/// The k-nearest-neighbour covariance of one point and what its eigen-decomposition says about
/// the surface there: the PCA normal (smallest eigenvector) and the surface variation
/// λ₀/(λ₀+λ₁+λ₂) (Pauly, Gross & Kobbelt, "Efficient simplification of point-sampled
/// surfaces", 2002), the "curvature" region growing orders its seeds by. One body for the
/// per-point loops of the normal estimators and of plane extraction (scene/), which needs the
/// neighbour lists and the curvature as well as the normal from the same k-NN pass.

#include <algorithm>
#include <cstddef>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "cadfit/search/index.hpp"

namespace cadfit {

/// Covariance (divided by nothing: the scatter matrix Σ (x − x̄)(x − x̄)ᵀ) of the `count` points
/// of `index` named by `nb[0..count)`, accumulated in double in neighbour order (so the bits
/// are those of the loops it replaces). O(count).
template <SearchIndex I, class N>
[[nodiscard]] Eigen::Matrix3d neighbourhood_scatter(const I& index, const N* nb,
                                                    std::size_t count) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < count; ++j)
    mean += index_point(index, nb[j].index).template cast<double>();
  mean /= static_cast<double>(count);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t j = 0; j < count; ++j) {
    const Eigen::Vector3d d = index_point(index, nb[j].index).template cast<double>() - mean;
    cov.noalias() += d * d.transpose();
  }
  return cov;
}

/// The local shape a neighbourhood's scatter matrix describes.
struct LocalShape {
  /// Unit eigenvector of the smallest eigenvalue, sign not fixed (the caller orients it);
  /// (0, 0, 1) for a degenerate neighbourhood (zero trace).
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();
  /// λ₀/(λ₀+λ₁+λ₂) in [0, 1/3]: 0 on a plane; 1 (no evidence) for a degenerate neighbourhood.
  double curvature = 1.0;
  bool valid = false;  ///< false for a zero-trace scatter (all neighbours coincide)
};

/// Normal and surface variation of a scatter matrix (`neighbourhood_scatter`). O(1).
[[nodiscard]] inline LocalShape local_shape(const Eigen::Matrix3d& scatter) {
  LocalShape s;
  const double trace = scatter.trace();
  if (!(trace > 0.0)) return s;
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(scatter);
  s.normal = eig.eigenvectors().col(0).normalized();
  s.curvature = std::max(0.0, eig.eigenvalues()(0)) / trace;
  s.valid = true;
  return s;
}

}  // namespace cadfit
