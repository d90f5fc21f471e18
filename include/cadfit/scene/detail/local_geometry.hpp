#pragma once
/// \file
/// Per-point local geometry for plane extraction: PCA normal, surface variation ("curvature",
/// Pauly et al. 2002) and the k-nearest-neighbour lists, from one k-NN pass. Private to
/// `cadfit/scene/`: the public `estimate_normals` (estimate/normals.hpp) gives normals only,
/// while region growing also needs the curvature (to order seeds) and the neighbour lists (to
/// grow), so computing all three here saves a second k-NN pass over the cloud. The per-point
/// covariance and its eigen-decomposition are estimate/local_covariance.hpp's.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/estimate/local_covariance.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit::detail::scene {

/// Normals (unnormalised sign: largest-magnitude component positive), curvature λ₀/(λ₀+λ₁+λ₂)
/// and `k` neighbour indices per point (row-major, the point itself included; fewer than `k`
/// only when the cloud is smaller, padded with the point's own index).
struct LocalGeometry {
  std::vector<Eigen::Vector3d> normals;
  std::vector<double> curvature;
  std::vector<std::uint32_t> neighbors;  ///< N·k
  std::size_t k = 0;
};

/// Computes `LocalGeometry` from the points of `tree`. O(N k log N); points are independent,
/// so OpenMP threads give identical results.
template <class S>
[[nodiscard]] LocalGeometry local_geometry(const KdTree<S>& tree, std::size_t k) {
  LocalGeometry g;
  const std::size_t n = tree.size();
  g.k = std::max<std::size_t>(1, k);
  g.normals.assign(n, Eigen::Vector3d::UnitZ());
  g.curvature.assign(n, 1.0);
  g.neighbors.assign(n * g.k, 0);
  // Blocks of points over the threads (one neighbour buffer a block, no allocation per point).
  constexpr std::size_t block = 1024;
  const auto blocks = static_cast<std::ptrdiff_t>((n + block - 1) / block);
  detail::parallel_for(max_threads(), blocks, [&](std::ptrdiff_t bi) {
    std::vector<Neighbor<S>> nb(g.k);
    const auto first = static_cast<std::ptrdiff_t>(static_cast<std::size_t>(bi) * block);
    const auto count =
        static_cast<std::ptrdiff_t>(std::min(n, (static_cast<std::size_t>(bi) + 1) * block));
    for (std::ptrdiff_t ii = first; ii < count; ++ii) {
      const auto i = static_cast<std::size_t>(ii);
      const Eigen::Matrix<S, 3, 1> p = tree.point(i);
      const std::size_t found = tree.knn(p, g.k, nb.data());
      const LocalShape shape = local_shape(neighbourhood_scatter(tree, nb.data(), found));
      for (std::size_t j = 0; j < g.k; ++j)
        g.neighbors[i * g.k + j] = j < found ? nb[j].index : static_cast<std::uint32_t>(i);
      if (found >= 3 && shape.valid) {
        Eigen::Vector3d normal = shape.normal;
        Eigen::Index largest = 0;
        normal.cwiseAbs().maxCoeff(&largest);
        if (normal(largest) < 0.0) normal = -normal;
        g.normals[i] = normal;
        g.curvature[i] = shape.curvature;
      }
    }
  });
  return g;
}

}  // namespace cadfit::detail::scene
