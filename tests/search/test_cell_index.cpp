#include <cadfit/cloud/eigen.hpp>
#include <cadfit/search/cell_index.hpp>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <random>
#include <tuple>
#include <vector>

#include "support/catch.hpp"
#include "support/random.hpp"

namespace {
/// The nearest point of q by brute force: the least squared distance summed as nanoflann sums
/// it, ties to the lowest index (CellIndex's rule).
template <class S>
cadfit::Neighbor<S> cell_brute_nearest(const Eigen::Matrix<S, 3, Eigen::Dynamic>& pts,
                                       const Eigen::Matrix<S, 3, 1>& q) {
  cadfit::Neighbor<S> best;
  for (Eigen::Index i = 0; i < pts.cols(); ++i) {
    const S dx = pts(0, i) - q(0), dy = pts(1, i) - q(1), dz = pts(2, i) - q(2);
    const S d = dx * dx + dy * dy + dz * dz;
    if (d < best.squared_distance) best = {static_cast<std::uint32_t>(i), d};
  }
  return best;
}

/// Checks every query of the index against brute force; returns how many the grid answered.
template <class S>
std::size_t check_cell_queries(const cadfit::CellIndex<S>& index,
                               const Eigen::Matrix<S, 3, Eigen::Dynamic>& pts,
                               const std::vector<Eigen::Matrix<S, 3, 1>>& queries) {
  std::size_t in_grid = 0;
  for (const auto& q : queries) {
    const cadfit::Neighbor<S> truth = cell_brute_nearest(pts, q);
    const cadfit::Neighbor<S> got = index.nearest(q);
    REQUIRE(got.squared_distance == truth.squared_distance);
    // ties: the lowest index when the grid answers; the kd-tree's pick (one of the tied points)
    // when it does
    const bool grid = index.candidates_at(q) >= 0;
    if (grid) {
      REQUIRE(got.index == truth.index);
    } else {
      REQUIRE(static_cast<Eigen::Index>(got.index) < pts.cols());
      REQUIRE(cell_brute_nearest<S>(pts.col(got.index), q).squared_distance ==
              truth.squared_distance);
    }
    // a bound above the truth finds it; a bound at or below it gives the fallback
    const cadfit::Neighbor<S> within =
        index.nearest_within(q, 7, truth.squared_distance * S(2) + S(1e-3));
    CHECK(within.squared_distance == truth.squared_distance);
    if (grid) CHECK(within.index == truth.index);
    const cadfit::Neighbor<S> none = index.nearest_within(q, 7, truth.squared_distance);
    CHECK(none.index == 7);
    CHECK(none.squared_distance == truth.squared_distance);
    CHECK(index.any_within(q, truth.squared_distance));
    if (truth.squared_distance > S(0))
      CHECK_FALSE(index.any_within(q, truth.squared_distance * S(0.999)));
    CHECK(cadfit::index_nearest(index, q) == got);
    in_grid += grid;
  }
  return in_grid;
}
}  // namespace

TEMPLATE_TEST_CASE("cell index agrees with brute force inside, outside and on cell borders",
                   "[search]", float, double) {
  using S = TestType;
  using V = Eigen::Matrix<S, 3, 1>;
  std::mt19937_64 rng(21);
  // a surface (the case the index is for) with duplicates: the first 40 points repeated
  const Eigen::Matrix<S, 3, Eigen::Dynamic> surf =
      cadfit_test::asymmetric_surface(rng, 1500).cast<S>();
  Eigen::Matrix<S, 3, Eigen::Dynamic> pts(3, surf.cols() + 40);
  pts << surf, surf.leftCols(40);
  const cadfit::CellIndex<S> index(pts);
  REQUIRE(index.size() == static_cast<std::size_t>(pts.cols()));
  REQUIRE(index.candidate_count() > 0);
  CHECK(index.memory_bytes() > 0);
  std::vector<V> near, far, border;
  for (int k = 0; k < 600; ++k) {
    const V p = pts.col(k % pts.cols());
    near.push_back(p + V::NullaryExpr([&] { return S(0.03 * cadfit_test::gaussian(rng)); }));
    far.push_back(V::NullaryExpr([&] { return S(cadfit_test::uniform(rng, -4.0, 4.0)); }));
  }
  // queries exactly on cell borders and corners of the grid (and at the duplicated points)
  const Eigen::Vector3i d = index.dims();
  for (int k = 0; k < 400; ++k) {
    V q;
    for (int a = 0; a < 3; ++a) {
      const auto i = static_cast<int>(rng() % static_cast<std::uint64_t>(d(a) + 1));
      q(a) = index.origin()(a) + index.cell_size() * static_cast<S>(i);
    }
    border.push_back(q);
  }
  for (int k = 0; k < 40; ++k) border.push_back(pts.col(k));
  const std::size_t grid_near = check_cell_queries(index, pts, near);
  check_cell_queries(index, pts, far);
  check_cell_queries(index, pts, border);
  // the grid answers most queries near the surface (the index is not the kd-tree alone)
  CHECK(grid_near > near.size() / 2);
  // duplicates: the lowest index of the copies (a query at a point is in the grid)
  REQUIRE(index.candidates_at(V(pts.col(3))) >= 0);
  CHECK(index.nearest(V(pts.col(3))).index == 3);
  CHECK(index.nearest(V(pts.col(3))).squared_distance == S(0));
}

TEMPLATE_TEST_CASE("cell index of a flat lattice: exact ties go to the lowest index", "[search]",
                   float, double) {
  using S = TestType;
  using V = Eigen::Matrix<S, 3, 1>;
  // a 20 x 20 lattice in z = 0: queries at lattice midpoints tie between 2 or 4 points
  Eigen::Matrix<S, 3, Eigen::Dynamic> pts(3, 400);
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) pts.col(20 * i + j) = V(S(i) * S(0.25), S(j) * S(0.25), S(0));
  const cadfit::CellIndex<S> index(pts);
  std::vector<V> queries;
  for (int i = 0; i < 19; ++i)
    for (int j = 0; j < 19; ++j) {
      queries.push_back(V((S(i) + S(0.5)) * S(0.25), (S(j) + S(0.5)) * S(0.25), S(0.1)));
      queries.push_back(V((S(i) + S(0.5)) * S(0.25), S(j) * S(0.25), S(-0.05)));
    }
  std::mt19937_64 rng(5);
  for (int k = 0; k < 300; ++k)
    queries.push_back(V(S(cadfit_test::uniform(rng, -1.0, 6.0)),
                        S(cadfit_test::uniform(rng, -1.0, 6.0)),
                        S(cadfit_test::uniform(rng, -0.5, 0.5))));
  const std::size_t in_grid = check_cell_queries(index, pts, queries);
  CHECK(in_grid > queries.size() / 2);
}

TEST_CASE("cell index of one point, of one point repeated, and bad input", "[search]") {
  Eigen::Matrix3Xd one(3, 1);
  one << 1, 2, 3;
  const cadfit::CellIndex one_index(one);
  for (const Eigen::Vector3d& q : {Eigen::Vector3d(1, 2, 3), Eigen::Vector3d(0, 0, 0),
                                   Eigen::Vector3d(1.2, 2.1, 2.9), Eigen::Vector3d(1e6, 0, 0)}) {
    CHECK(one_index.nearest(q).index == 0);
    CHECK(one_index.nearest(q).squared_distance == cell_brute_nearest(one, q).squared_distance);
  }
  const Eigen::Matrix3Xd same = one.replicate(1, 5);
  const cadfit::CellIndex same_index(same);
  CHECK(same_index.nearest(Eigen::Vector3d(1.1, 2, 3)).index == 0);
  try {
    const cadfit::CellIndex<double> empty{Eigen::Matrix3Xd(3, 0)};
    FAIL("empty cloud accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::empty_input);
  }
  try {
    const cadfit::CellIndex<double> null_tree{std::shared_ptr<const cadfit::KdTree<double>>()};
    FAIL("null tree accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::invalid_argument);
  }
  cadfit::CellIndexOptions bad;
  bad.cell_spacings = 0.0;
  CHECK_THROWS_AS(cadfit::CellIndex<double>(one, bad), cadfit::Error);
  bad = {};
  bad.reach = -1;
  CHECK_THROWS_AS(cadfit::CellIndex<double>(one, bad), cadfit::Error);
  Eigen::Matrix3Xd nan = Eigen::Matrix3Xd::Zero(3, 5);
  nan(1, 2) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::CellIndex<double>(nan), cadfit::Error);
  // a NaN query: answered by the kd-tree, no crash
  const cadfit::CellIndex<double> index(same);
  CHECK(index.candidates_at(Eigen::Vector3d(std::numeric_limits<double>::quiet_NaN(), 0, 0)) == -1);
}

TEST_CASE("cell index options: a tight cap and a small grid stay exact", "[search]") {
  std::mt19937_64 rng(9);
  const Eigen::Matrix3Xd pts = cadfit_test::asymmetric_surface(rng, 800);
  std::vector<Eigen::Vector3d> queries;
  for (int k = 0; k < 300; ++k)
    queries.push_back(pts.col(k) + 0.05 * cadfit_test::random_unit(rng));
  for (const auto& [cap, cells, reach] : {std::tuple{std::size_t{4}, std::size_t{1} << 17, 1},
                                          std::tuple{std::size_t{48}, std::size_t{8}, 0},
                                          std::tuple{std::size_t{1000}, std::size_t{1} << 12, 3}}) {
    cadfit::CellIndexOptions o;
    o.max_candidates = cap;
    o.max_cells = cells;
    o.reach = reach;
    const cadfit::CellIndex<double> index(std::make_shared<const cadfit::KdTree<double>>(pts), o);
    CHECK(static_cast<std::size_t>(index.dims().prod()) <= std::max<std::size_t>(cells, 27));
    check_cell_queries(index, pts, queries);
  }
}

TEST_CASE("cell index with the widest reach and no cap: long lists from the buckets stay exact",
          "[search]") {
  // reach 8 and no cap: cells up to 8 cells from the cloud keep lists, whose R spans many cells
  // (the build scans many rows of buckets); a point far off the surface stretches the grid
  std::mt19937_64 rng(31);
  const Eigen::Matrix3Xd surf = cadfit_test::asymmetric_surface(rng, 600);
  Eigen::Matrix3Xd pts(3, surf.cols() + 1);
  pts << surf, Eigen::Vector3d(3.0, -2.5, 1.5);
  cadfit::CellIndexOptions o;
  o.reach = 8;
  o.max_candidates = 1000000;
  const cadfit::CellIndex<double> index(pts, o);
  CHECK(index.overflow_cells() < static_cast<std::size_t>(index.dims().prod()));
  std::vector<Eigen::Vector3d> queries;
  const Eigen::Vector3d span = index.cell_size() * index.dims().cast<double>();
  for (int k = 0; k < 1500; ++k) {
    Eigen::Vector3d q;
    for (int a = 0; a < 3; ++a)
      q(a) = index.origin()(a) + span(a) * cadfit_test::uniform(rng, 0.0, 1.0);
    queries.push_back(q);
  }
  for (int k = 0; k < 300; ++k) queries.push_back(pts.col(k) + 0.2 * cadfit_test::random_unit(rng));
  // (most of the uniform queries lie in cells more than 8 cells from the cloud: the kd-tree's)
  const std::size_t in_grid = check_cell_queries(index, pts, queries);
  CHECK(in_grid > queries.size() / 3);
}

TEST_CASE("cell index nearest_accepted and nearest_near_accepted agree with brute force",
          "[search]") {
  // A noisy sphere shell (samples of a model) and a subset admitted per round (the samples that
  // face a camera, as refine_visible asks): queries on and off the surface and far outside the
  // grid; the answer must be the nearest admitted point, the distance's bits included, and the
  // kd-tree's answer to the same query.
  std::mt19937_64 rng(29);
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const int n = 1500;
  Eigen::Matrix3Xd pts(3, n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d d = Eigen::Vector3d(N(rng), N(rng), N(rng)).normalized();
    pts.col(i) = d * (1.0 + 0.01 * N(rng));
  }
  const cadfit::CellIndex<double> index(pts);
  std::size_t grid = 0, checked = 0;
  for (int round = 0; round < 6; ++round) {
    const Eigen::Vector3d view = Eigen::Vector3d(N(rng), N(rng), N(rng)).normalized();
    std::vector<char> admitted(static_cast<std::size_t>(n));
    for (int i = 0; i < n; ++i) admitted[static_cast<std::size_t>(i)] = pts.col(i).dot(view) > 0.1;
    const auto accept = [&](std::uint32_t j) { return admitted[j] != 0; };
    for (int k = 0; k < 400; ++k) {
      const double r = k % 4 == 0 ? 3.0 * U(rng) : 1.0 + 0.1 * (U(rng) - 0.5);
      const Eigen::Vector3d q = r * Eigen::Vector3d(N(rng), N(rng), N(rng)).normalized();
      cadfit::Neighbor<double> truth;
      for (int i = 0; i < n; ++i)
        if (accept(static_cast<std::uint32_t>(i))) {
          const double d = cadfit::detail::kd_squared_distance<double>(q, pts.col(i));
          if (d < truth.squared_distance) truth = {static_cast<std::uint32_t>(i), d};
        }
      const auto got = index.nearest_accepted(q, accept);
      REQUIRE(got.squared_distance == truth.squared_distance);
      REQUIRE(accept(got.index));
      const auto tree = index.tree().nearest_accepted(q, accept);
      CHECK(got.squared_distance == tree.squared_distance);
      // from an admitted candidate (a previous match), near and far from the query
      const auto cand = static_cast<std::uint32_t>(k % 2 ? truth.index : (k * 37) % n);
      if (accept(cand)) {
        const double bound = cadfit::detail::kd_squared_distance<double>(q, pts.col(cand));
        const auto near = index.nearest_near_accepted(q, accept, cand, bound);
        REQUIRE(near.squared_distance == truth.squared_distance);
        REQUIRE(accept(near.index));
        ++checked;
      }
      // a bound at the truth gives the fallback
      const auto none = index.nearest_accepted(q, accept, 7, truth.squared_distance);
      CHECK(none.index == 7);
      CHECK(none.squared_distance == truth.squared_distance);
      grid += index.candidates_at(q) >= 0;
    }
  }
  CHECK(grid > 1000);  // most queries answered in the grid's cells
  CHECK(checked > 1000);
}

TEST_CASE("cell index nearest admitted point within a cell's cover: sparse subsets and ties",
          "[search]") {
  // Sparse admitted subsets put the nearest admitted point a few spacings from the query, at
  // and beyond the cells' covers (where the grid answers without the kd-tree, and where it does
  // not): every answer must be brute force's distance, bit for bit, an admitted point, and with
  // a previous match the same; on a lattice with exact ties, one of the tied admitted points.
  std::mt19937_64 rng(41);
  std::normal_distribution<double> N(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  const int n = 2000;
  Eigen::Matrix3Xd pts(3, n);
  for (int i = 0; i < n; ++i) {  // a cylinder side and its base: a cup-like shell
    const double a = 2.0 * 3.141592653589793 * U(rng), h = U(rng);
    pts.col(i) = i % 5 == 0 ? Eigen::Vector3d(0.6 * std::sqrt(U(rng)) * std::cos(a),
                                              0.6 * std::sqrt(U(rng)) * std::sin(a), 0.0)
                            : Eigen::Vector3d(0.6 * std::cos(a), 0.6 * std::sin(a), 1.5 * h);
  }
  const cadfit::CellIndex<double> index(pts);
  std::size_t covered = 0, beyond = 0;
  for (const double share : {0.5, 0.2, 0.05}) {
    std::vector<char> admitted(static_cast<std::size_t>(n));
    for (auto& a : admitted) a = U(rng) < share;
    const auto accept = [&](std::uint32_t j) { return admitted[j] != 0; };
    for (int k = 0; k < 1500; ++k) {
      const Eigen::Vector3d q = pts.col(k % n) + 0.05 * Eigen::Vector3d(N(rng), N(rng), N(rng));
      cadfit::Neighbor<double> truth, all;
      for (int i = 0; i < n; ++i) {
        const double d = cadfit::detail::kd_squared_distance<double>(q, pts.col(i));
        if (d < all.squared_distance) all = {static_cast<std::uint32_t>(i), d};
        if (accept(static_cast<std::uint32_t>(i)) && d < truth.squared_distance)
          truth = {static_cast<std::uint32_t>(i), d};
      }
      const auto got = index.nearest_accepted(q, accept);
      REQUIRE(got.squared_distance == truth.squared_distance);
      REQUIRE(got.index == truth.index);  // no ties in a random cloud
      const auto cand = static_cast<std::uint32_t>((k * 7919) % n);
      if (accept(cand)) {
        const double bound = cadfit::detail::kd_squared_distance<double>(q, pts.col(cand));
        const auto near = index.nearest_near_accepted(q, accept, cand, bound);
        REQUIRE(near.squared_distance == truth.squared_distance);
        REQUIRE(near.index == truth.index);
      }
      const double cover = index.cover_squared_at(q);
      if (cover >= 0.0 && !accept(all.index))
        ++(truth.squared_distance <= cover ? covered : beyond);
    }
  }
  CHECK(covered > 500);  // the grid's certificate was exercised
  CHECK(beyond > 100);   // and the kd-tree's search from the nearest admitted candidate

  // exact ties: a lattice, every other point admitted, queries at midpoints
  Eigen::Matrix3Xd lat(3, 400);
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) lat.col(20 * i + j) = Eigen::Vector3d(0.25 * i, 0.25 * j, 0.0);
  const cadfit::CellIndex<double> lattice(lat);
  const auto odd = [](std::uint32_t j) { return (j / 20 + j % 20) % 2 == 1; };
  for (int i = 0; i < 19; ++i)
    for (int j = 0; j < 19; ++j) {
      const Eigen::Vector3d q(0.25 * (i + 0.5), 0.25 * (j + 0.5), 0.05);  // 2 admitted tie
      double best = std::numeric_limits<double>::infinity();
      for (int p = 0; p < 400; ++p)
        if (odd(static_cast<std::uint32_t>(p)))
          best = std::min(best, cadfit::detail::kd_squared_distance<double>(q, lat.col(p)));
      const auto got = lattice.nearest_accepted(q, odd);
      REQUIRE(odd(got.index));
      REQUIRE(got.squared_distance == best);
      REQUIRE(cadfit::detail::kd_squared_distance<double>(q, lat.col(got.index)) == best);
    }
}

TEST_CASE("cell index of more than 2^16 points: 32-bit lists stay exact", "[search]") {
  // Up to 2^16 points the lists hold 16-bit indices; beyond, 32-bit ones: the same answers.
  std::mt19937_64 rng(63);
  const Eigen::Matrix3Xd pts = cadfit_test::asymmetric_surface(rng, 70000);
  // (so many points fill the default grid's cells past max_candidates: no cap here)
  cadfit::CellIndexOptions o;
  o.max_candidates = 100000;
  o.reach = 1;
  const cadfit::CellIndex<double> index(pts, o);
  const Eigen::Matrix3Xd head = pts.leftCols(65536);  // 2^16 points: 16-bit lists
  const cadfit::CellIndex<double> small(head, o);
  std::vector<Eigen::Vector3d> queries;
  for (int k = 0; k < 300; ++k)
    queries.push_back(pts.col((k * 9973) % pts.cols()) + 0.01 * cadfit_test::random_unit(rng));
  const std::size_t in_grid = check_cell_queries(index, pts, queries);
  CHECK(in_grid > queries.size() / 2);
  // the largest index a 16-bit list holds: the last of 2^16 points, found by a query at it
  REQUIRE(small.candidates_at(head.col(65535)) >= 0);
  CHECK(small.nearest(head.col(65535)).index == 65535);
  check_cell_queries(small, head, queries);
}
