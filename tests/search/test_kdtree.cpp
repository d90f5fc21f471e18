#include <cadfit/cloud/eigen.hpp>
#include <cadfit/search/kdtree.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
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

TEMPLATE_TEST_CASE(
    "KdTree as a SearchIndex: the traits' queries are the tree's; a moved-in "
    "matrix is indexed in place",
    "[search]", float, double) {
  using S = TestType;
  using Matrix = Eigen::Matrix<S, 3, Eigen::Dynamic>;
  static_assert(cadfit::SearchIndex<cadfit::KdTree<S>>);
  static_assert(!cadfit::SearchIndex<Matrix>);  // a cloud is not an index
  static_assert(!cadfit::SearchIndex<cadfit::Neighbor<S>>);
  std::mt19937_64 rng(6);
  const Matrix pts = cadfit_test::random_cloud(rng, 300).cast<S>();
  const cadfit::KdTree<S> copied(pts);
  Matrix given = pts;
  const S* storage = given.data();
  const cadfit::KdTree<S> in_place(std::move(given));
  CHECK(in_place.points().data() == storage);
  CHECK(cadfit::index_size(in_place) == 300);
  for (int j = 0; j < 20; ++j) {
    const Eigen::Matrix<S, 3, 1> q = cadfit_test::random_cloud(rng, 1).cast<S>().col(0);
    const auto truth = brute_force<S>(pts, q);
    CHECK(cadfit::index_nearest(in_place, q) == copied.nearest(q));
    CHECK(cadfit::index_nearest(in_place, q).index == truth[0].index);
    // nearest_within from a known point's bound is still the exact nearest.
    const std::uint32_t start = truth[5].index;
    CHECK(cadfit::index_nearest_within(in_place, q, start, truth[5].squared_distance).index ==
          truth[0].index);
    cadfit::Neighbor<S> out[4];
    REQUIRE(cadfit::index_knn(in_place, q, 4, out) == 4);
    for (int k = 0; k < 4; ++k) CHECK(out[k].index == truth[static_cast<std::size_t>(k)].index);
    std::vector<cadfit::Neighbor<S>> within;
    const S r = std::sqrt(truth[9].squared_distance) * S(1.0001);
    cadfit::index_radius(in_place, q, r, within);
    CHECK(within.size() >= 10);
    CHECK(cadfit::index_point(in_place, truth[0].index) == pts.col(truth[0].index));
  }
  Matrix bad = pts;
  bad(1, 7) = std::numeric_limits<S>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::KdTree<S>(std::move(bad)), cadfit::Error);
  CHECK_THROWS_AS(cadfit::KdTree<S>(Matrix(3, 0)), cadfit::Error);
}
