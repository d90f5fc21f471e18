#include <cadfit/cloud/eigen.hpp>
#include <cadfit/search/kdtree.hpp>

#include <algorithm>
#include <vector>

#include "support/catch.hpp"
#include "support/random.hpp"

namespace {
template <class S>
std::vector<cadfit::Neighbor<S>> brute_force(const Eigen::Matrix<S, 3, Eigen::Dynamic>& pts,
                                             const Eigen::Matrix<S, 3, 1>& q) {
  std::vector<cadfit::Neighbor<S>> all;
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    // Same summation order as nanoflann's L2 metric, so float results compare exactly.
    const S dx = pts(0, i) - q(0), dy = pts(1, i) - q(1), dz = pts(2, i) - q(2);
    all.push_back({static_cast<std::uint32_t>(i), dx * dx + dy * dy + dz * dz});
  }
  std::sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
    return a.squared_distance < b.squared_distance ||
           (a.squared_distance == b.squared_distance && a.index < b.index);
  });
  return all;
}
}  // namespace

TEMPLATE_TEST_CASE("kd-tree agrees with brute force", "[search]", float, double) {
  using S = TestType;
  std::mt19937_64 rng(11);
  Eigen::Matrix<S, 3, Eigen::Dynamic> pts = cadfit_test::random_cloud(rng, 2000).cast<S>();
  // duplicate points: the first 50 repeated
  Eigen::Matrix<S, 3, Eigen::Dynamic> dup(3, pts.cols() + 50);
  dup << pts, pts.leftCols(50);
  const cadfit::KdTree<S> tree(dup);
  REQUIRE(tree.size() == 2050);
  for (int qi = 0; qi < 200; ++qi) {
    const Eigen::Matrix<S, 3, 1> q =
        cadfit_test::random_cloud(rng, 1, Eigen::Vector3d::Constant(1.2)).col(0).cast<S>();
    const auto truth = brute_force(dup, q);
    const auto nn = tree.nearest(q);
    CHECK(nn.squared_distance == truth[0].squared_distance);
    CHECK((dup.col(nn.index) - q).squaredNorm() == Approx(truth[0].squared_distance).epsilon(1e-5));
    const auto k = tree.knn(q, 8);
    REQUIRE(k.size() == 8);
    for (int j = 0; j < 8; ++j)
      CHECK(k[static_cast<std::size_t>(j)].squared_distance ==
            truth[static_cast<std::size_t>(j)].squared_distance);
    const S r = S(0.15);
    const auto within = tree.radius(q, r);
    std::size_t expected = 0;
    while (expected < truth.size() && truth[expected].squared_distance < r * r) ++expected;
    REQUIRE(within.size() == expected);
    for (std::size_t j = 0; j < expected; ++j) CHECK(within[j] == truth[j]);
  }
  // a duplicated point's query finds distance zero
  const auto self = tree.nearest(dup.col(3));
  CHECK(self.squared_distance == S(0));
  // k larger than the cloud returns every point
  CHECK(tree.knn(Eigen::Matrix<S, 3, 1>::Zero(), 5000).size() == 2050);
  CHECK(tree.radius(Eigen::Matrix<S, 3, 1>::Zero(), S(0)).empty());
}

TEST_CASE("kd-tree on a single point and bad input", "[search]") {
  const Eigen::Matrix3Xd one = Eigen::Vector3d(1, 2, 3);
  const cadfit::KdTree tree(one);
  CHECK(tree.nearest(Eigen::Vector3d::Zero()).index == 0);
  CHECK(tree.nearest(Eigen::Vector3d::Zero()).squared_distance == Approx(14.0));
  try {
    cadfit::KdTree<double> empty{Eigen::Matrix3Xd(3, 0)};
    FAIL("empty cloud accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::empty_input);
  }
  Eigen::Matrix3Xd nan = Eigen::Matrix3Xd::Zero(3, 5);
  nan(2, 4) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(cadfit::KdTree<double>(nan), cadfit::Error);
}

TEST_CASE("kd-tree is movable and independent of its source cloud", "[search]") {
  std::mt19937_64 rng(5);
  Eigen::Matrix3Xd pts = cadfit_test::random_cloud(rng, 100);
  cadfit::KdTree<double> a(pts);
  const auto before = a.nearest(Eigen::Vector3d(0.1, 0.1, 0.1));
  pts.setZero();  // the tree owns its copy
  cadfit::KdTree<double> b = std::move(a);
  CHECK(b.nearest(Eigen::Vector3d(0.1, 0.1, 0.1)) == before);
}
