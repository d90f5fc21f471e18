// estimate/local_covariance.hpp and scene/detail/local_geometry.hpp against brute force: the
// scatter matrix of a neighbourhood, the PCA normal and surface variation of a plane and of a
// random blob, and the per-point geometry region growing uses.
#include <cadfit/cloud/eigen.hpp>
#include <cadfit/estimate/local_covariance.hpp>
#include <cadfit/scene/detail/local_geometry.hpp>
#include <cadfit/search/kdtree.hpp>

#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include "support/catch.hpp"

TEST_CASE("neighbourhood_scatter and local_shape match a direct computation", "[scene]") {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix3Xd pts(3, 400);
  for (Eigen::Index i = 0; i < pts.cols(); ++i)
    pts.col(i) = Eigen::Vector3d(u(rng), u(rng), 0.01 * u(rng));  // a thin slab, normal z
  const cadfit::KdTree<double> tree(pts);
  std::vector<cadfit::Neighbor<double>> nb(30);
  const std::size_t found = tree.knn(pts.col(0), 30, nb.data());
  REQUIRE(found == 30);
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& m : nb) mean += pts.col(m.index);
  mean /= 30.0;
  Eigen::Matrix3d direct = Eigen::Matrix3d::Zero();
  for (const auto& m : nb)
    direct += (pts.col(m.index) - mean) * (pts.col(m.index) - mean).transpose();
  const Eigen::Matrix3d scatter = cadfit::neighbourhood_scatter(tree, nb.data(), found);
  CHECK((scatter - direct).norm() < 1e-12 * direct.norm());
  const cadfit::LocalShape s = cadfit::local_shape(scatter);
  CHECK(s.valid);
  CHECK(std::abs(std::abs(s.normal.z()) - 1.0) < 1e-2);
  CHECK(s.curvature >= 0.0);
  CHECK(s.curvature < 1e-3);  // a plane: almost no variation across it
  // A degenerate neighbourhood (one point repeated): no shape, curvature 1.
  const cadfit::LocalShape d = cadfit::local_shape(Eigen::Matrix3d::Zero());
  CHECK(!d.valid);
  CHECK(d.curvature == 1.0);
  // An isotropic blob: variation near its maximum, 1/3.
  Eigen::Matrix3Xd blob(3, 2000);
  for (Eigen::Index i = 0; i < blob.cols(); ++i)
    blob.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng));
  const cadfit::KdTree<double> btree(blob);
  std::vector<cadfit::Neighbor<double>> all(2000);
  const std::size_t n = btree.knn(Eigen::Vector3d::Zero(), 2000, all.data());
  CHECK(cadfit::local_shape(cadfit::neighbourhood_scatter(btree, all.data(), n)).curvature > 0.3);
}

TEST_CASE("local_geometry: normals, curvature and neighbour lists per point", "[scene]") {
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix3Xd pts(3, 3000);
  for (Eigen::Index i = 0; i < pts.cols(); ++i) pts.col(i) = Eigen::Vector3d(u(rng), u(rng), 0.0);
  const cadfit::KdTree<double> tree(pts);
  const auto g = cadfit::detail::scene::local_geometry(tree, 12);
  REQUIRE(g.normals.size() == 3000);
  REQUIRE(g.neighbors.size() == 3000 * 12);
  for (std::size_t i = 0; i < 3000; i += 97) {
    CHECK((g.normals[i] - Eigen::Vector3d::UnitZ()).norm() < 1e-9);  // sign: largest component +
    CHECK(g.curvature[i] < 1e-12);
    // The neighbour list is the brute-force 12 nearest (as a set, by distance).
    std::vector<double> d;
    for (Eigen::Index j = 0; j < pts.cols(); ++j)
      d.push_back((pts.col(j) - pts.col(static_cast<Eigen::Index>(i))).squaredNorm());
    std::vector<double> sorted = d;
    std::nth_element(sorted.begin(), sorted.begin() + 11, sorted.end());
    const double kth = sorted[11];
    for (std::size_t j = 0; j < 12; ++j) CHECK(d[g.neighbors[i * 12 + j]] <= kth + 1e-15);
  }
}
