#pragma once
/// \file
/// Surface normals by PCA over the k nearest neighbours (Hoppe et al., "Surface reconstruction
/// from unorganized points", SIGGRAPH 1992).

#include <algorithm>
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/search/index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Options of `estimate_normals`.
struct NormalOptions {
  int k = 10;  ///< neighbours per point, the point itself included (≥ 3)
  /// When set, each normal is flipped to point towards this viewpoint; otherwise normals keep
  /// the eigen-solver's sign made deterministic: the largest-magnitude component is positive.
  std::optional<Eigen::Vector3d> viewpoint;
};

/// Unit normal per point of the points of `tree` (any `SearchIndex`, e.g. a `KdTree`): the
/// eigenvector of the smallest eigenvalue of the covariance of the k nearest neighbours. Points
/// whose neighbourhood is degenerate (all coincident) get the normal (0, 0, 1) before orientation.
/// Throws `Error(invalid_argument)` for k < 3. O(N k log N); each point is independent, so OpenMP
/// threads give identical results. Thread safety: reads `tree` only.
template <SearchIndex I, std::floating_point S = index_scalar_t<I>>
[[nodiscard]] Eigen::Matrix<S, 3, Eigen::Dynamic> estimate_normals(
    const I& tree, const NormalOptions& options = {}) {
  if (options.k < 3)
    throw Error(Status::invalid_argument, "estimate_normals: k must be at least 3");
  const auto n = static_cast<std::ptrdiff_t>(index_size(tree));
  const std::size_t k =
      std::min<std::size_t>(static_cast<std::size_t>(options.k), index_size(tree));
  Eigen::Matrix<S, 3, Eigen::Dynamic> normals(3, n);
  CADFIT_OMP(parallel) {
    std::vector<Neighbor<S>> nb(k);
CADFIT_OMP(for schedule(static))
for (std::ptrdiff_t i = 0; i < n; ++i) {
  const Eigen::Matrix<S, 3, 1> p = index_point(tree, static_cast<std::size_t>(i));
  const std::size_t found = index_knn(tree, p, k, nb.data());
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t j = 0; j < found; ++j)
    mean += index_point(tree, nb[j].index).template cast<double>();
  mean /= static_cast<double>(found);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t j = 0; j < found; ++j) {
    const Eigen::Vector3d d = index_point(tree, nb[j].index).template cast<double>() - mean;
    cov.noalias() += d * d.transpose();
  }
  Eigen::Vector3d normal(0.0, 0.0, 1.0);
  if (cov.trace() > 0.0) {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    normal = eig.eigenvectors().col(0).normalized();
  }
  if (options.viewpoint) {
    if (normal.dot(*options.viewpoint - p.template cast<double>()) < 0.0) normal = -normal;
  } else {
    Eigen::Index largest = 0;
    normal.cwiseAbs().maxCoeff(&largest);
    if (normal(largest) < 0.0) normal = -normal;
  }
  normals.col(i) = normal.template cast<S>();
}
  }
  return normals;
}

/// Builds a kd-tree over `cloud` and estimates its normals (see the overload above).
template <PointCloud C>
[[nodiscard]] Eigen::Matrix<cloud_scalar_t<C>, 3, Eigen::Dynamic> estimate_normals(
    const C& cloud, const NormalOptions& options = {}) {
  const KdTree<cloud_scalar_t<C>> tree(cloud);
  return estimate_normals(tree, options);
}

/// A copy of `cloud` with estimated normals.
template <PointCloud C>
[[nodiscard]] Cloud<cloud_scalar_t<C>> with_normals(const C& cloud,
                                                    const NormalOptions& options = {}) {
  Cloud<cloud_scalar_t<C>> out(to_matrix<cloud_scalar_t<C>>(cloud));
  out.normals = estimate_normals(out.points, options);
  return out;
}

}  // namespace cadfit
