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

TEMPLATE_TEST_CASE("nearest_accepted and any_within agree with brute force", "[search]", float,
                   double) {
  using S = TestType;
  std::mt19937_64 rng(23);
  const Eigen::Matrix<S, 3, Eigen::Dynamic> pts = cadfit_test::random_cloud(rng, 1500).cast<S>();
  const cadfit::KdTree<S> tree(pts);
  // Accept every third point (a subset fixed per query, as the visible samples of a round).
  std::vector<char> mask(static_cast<std::size_t>(pts.cols()));
  for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = i % 3 == 0 ? 1 : 0;
  const auto accept = [&mask](std::uint32_t i) { return mask[i] != 0; };
  for (int qi = 0; qi < 200; ++qi) {
    const Eigen::Matrix<S, 3, 1> q =
        cadfit_test::random_cloud(rng, 1, Eigen::Vector3d::Constant(1.2)).col(0).cast<S>();
    const auto all = brute_force(pts, q);
    const auto first_accepted = std::find_if(
        all.begin(), all.end(), [&](const cadfit::Neighbor<S>& n) { return accept(n.index); });
    REQUIRE(first_accepted != all.end());
    const auto got = tree.nearest_accepted(q, accept);
    CHECK(got.squared_distance == first_accepted->squared_distance);
    CHECK(accept(got.index));
    // Warm-started from an accepted point: the same answer.
    const std::uint32_t some = static_cast<std::uint32_t>(3 * (qi % 400));
    const S bound =
        brute_force(Eigen::Matrix<S, 3, Eigen::Dynamic>(pts.col(some)), q)[0].squared_distance;
    const auto warm = tree.nearest_accepted(q, accept, some, bound);
    CHECK(warm.squared_distance == std::min(bound, first_accepted->squared_distance));
    // any_within at the nearest distance itself, just below it, and far above.
    const S d0 = all[0].squared_distance;
    CHECK(tree.any_within(q, d0));
    CHECK_FALSE(tree.any_within(q, std::nextafter(d0, S(0))));
    CHECK(tree.any_within(q, S(100)));
    const S r2 = S(0.01);
    CHECK(tree.any_within(q, r2) == (d0 <= r2));
    CHECK(cadfit::index_any_within(tree, q, r2) == (d0 <= r2));
  }
  CHECK_FALSE(tree.any_within(Eigen::Matrix<S, 3, 1>::Zero(), S(-1)));
  CHECK_FALSE(tree.any_within(Eigen::Matrix<S, 3, 1>::Zero(), std::numeric_limits<S>::quiet_NaN()));
  // Nothing accepted: none found.
  const auto none =
      tree.nearest_accepted(Eigen::Matrix<S, 3, 1>::Zero(), [](std::uint32_t) { return false; });
  CHECK(none.squared_distance == std::numeric_limits<S>::infinity());
}

TEMPLATE_TEST_CASE("nearest_near agrees with brute force", "[search]", float, double) {
  using S = TestType;
  std::mt19937_64 rng(29);
  Eigen::Matrix<S, 3, Eigen::Dynamic> pts = cadfit_test::random_cloud(rng, 800).cast<S>();
  for (int d = 0; d < 12; ++d) pts.col(100 + d) = pts.col(40);  // many duplicates of one point
  const cadfit::KdTree<S> tree(pts);
  std::vector<char> mask(800);
  for (std::size_t i = 0; i < mask.size(); ++i) mask[i] = i % 4 != 1 ? 1 : 0;
  const auto accept = [&mask](std::uint32_t i) { return mask[i] != 0; };
  for (int qi = 0; qi < 2000; ++qi) {
    auto c = static_cast<std::uint32_t>((qi * 7) % 800);
    if (qi % 50 == 0) c = 40;
    // Queries near point c (where the ring certifies) and farther (where it must not).
    const S spread = S(0.004) * static_cast<S>(qi % 40);
    const Eigen::Matrix<S, 3, 1> q = pts.col(c) + spread * cadfit_test::random_unit(rng).cast<S>();
    const auto truth = brute_force(pts, q);
    const S bound = cadfit::detail::kd_squared_distance<S>(q, pts.col(c));
    const auto got = tree.nearest_near(q, c, bound);
    CHECK(got.squared_distance == truth[0].squared_distance);
    CHECK(pts.col(got.index) == pts.col(truth[0].index));
    if (accept(c)) {
      const auto first =
          std::find_if(truth.begin(), truth.end(),
                       [&](const cadfit::Neighbor<S>& n) { return accept(n.index); });
      const auto sub = tree.nearest_near_accepted(q, accept, c, bound);
      CHECK(sub.squared_distance == first->squared_distance);
      CHECK(accept(sub.index));
    }
  }
  // A tree smaller than a ring: every other point is in it.
  const Eigen::Matrix<S, 3, Eigen::Dynamic> few = pts.leftCols(5);
  const cadfit::KdTree<S> small(few);
  for (std::uint32_t c = 0; c < 5; ++c) {
    const Eigen::Matrix<S, 3, 1> q = few.col((c + 2) % 5) + S(0.01) * few.col(c);
    const auto truth = brute_force(few, q);
    const auto got =
        small.nearest_near(q, c, cadfit::detail::kd_squared_distance<S>(q, few.col(c)));
    CHECK(got.squared_distance == truth[0].squared_distance);
  }
}
