// Property tests of the filters over every cloud adaptor (tests/support/adaptors.hpp: 3×N, N×3,
// std::vector, aligned vector, cadfit::Cloud; float and double): voxel grid, statistical and
// radius outlier removal and select_points each match a brute-force oracle evaluated on the same
// scalar values, give the same bits from every adaptor of one scalar, and the same bits under
// `Serial` and `OpenMP`.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <iterator>
#include <map>
#include <random>
#include <tuple>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include <cadfit/filter/outliers.hpp>
#include <cadfit/filter/select.hpp>
#include <cadfit/filter/voxel_grid.hpp>

#include "brute_outliers.hpp"
#include "support/adaptors.hpp"
#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/status.hpp"

namespace {

/// A noisy plane patch (σ = 5 mm) with off-plane outliers mixed in at random positions, and
/// some exact duplicates (ties at distance 0 are the hard case of the neighbour queries).
Eigen::Matrix3Xd plane_with_outliers(int n, int outliers, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  Eigen::Matrix3Xd m(3, n + outliers);
  for (int i = 0; i < n; ++i)
    m.col(i) << cadfit_test::uniform(rng, -0.6, 0.9), cadfit_test::uniform(rng, -0.4, 0.7),
        0.005 * cadfit_test::gaussian(rng);
  for (int i = 0; i < outliers; ++i)
    m.col(n + i) << cadfit_test::uniform(rng, -0.6, 0.9), cadfit_test::uniform(rng, -0.4, 0.7),
        cadfit_test::uniform(rng, -0.3, 0.3);
  for (int i = 0; i < 10; ++i) m.col(7 * i + 3) = m.col(11 * i + 5);  // duplicates
  // Shuffle the columns so outliers are not a block at the end.
  std::vector<Eigen::Index> order(static_cast<std::size_t>(m.cols()));
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = static_cast<Eigen::Index>(i);
  std::shuffle(order.begin(), order.end(), rng);
  Eigen::Matrix3Xd out(3, m.cols());
  for (Eigen::Index i = 0; i < m.cols(); ++i)
    out.col(i) = m.col(order[static_cast<std::size_t>(i)]);
  return out;
}

/// The points as the filters see them: cast to the adaptor's scalar.
template <class S>
using Points = Eigen::Matrix<S, 3, Eigen::Dynamic>;

/// Every point's distances to all N−1 others, ascending (one row per point); from S-precision
/// squared norms, as the kd-tree computes them.
template <class S>
std::vector<std::vector<double>> sorted_distances(const Points<S>& p) {
  const auto n = static_cast<std::size_t>(p.cols());
  std::vector<std::vector<double>> d(n);
  for (std::size_t i = 0; i < n; ++i) {
    d[i].reserve(n - 1);
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      const Eigen::Matrix<S, 3, 1> v =
          p.col(static_cast<Eigen::Index>(i)) - p.col(static_cast<Eigen::Index>(j));
      const S sq = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
      d[i].push_back(std::sqrt(static_cast<double>(sq)));
    }
    std::sort(d[i].begin(), d[i].end());
  }
  return d;
}

/// Radius rule by definition: other points with squared distance (in S) strictly below r².
template <class S>
std::vector<std::uint32_t> brute_radius(const Points<S>& p, double radius, int min_neighbors) {
  const S r = static_cast<S>(radius);
  std::vector<std::uint32_t> kept;
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    int others = 0;
    for (Eigen::Index j = 0; j < p.cols(); ++j) {
      const Eigen::Matrix<S, 3, 1> v = p.col(i) - p.col(j);
      if (j != i && v[0] * v[0] + v[1] * v[1] + v[2] * v[2] < r * r) ++others;
    }
    if (others >= min_neighbors) kept.push_back(static_cast<std::uint32_t>(i));
  }
  return kept;
}

/// How many indices are in exactly one of two ascending lists (float distances may flip a point
/// that sits on the statistical threshold).
std::size_t symmetric_difference(const std::vector<std::uint32_t>& a,
                                 const std::vector<std::uint32_t>& b) {
  std::vector<std::uint32_t> diff;
  std::set_symmetric_difference(a.begin(), a.end(), b.begin(), b.end(), std::back_inserter(diff));
  return diff.size();
}

}  // namespace

TEMPLATE_TEST_CASE("voxel_downsample gives the brute-force voxel centroids from every adaptor",
                   "[filter][voxel][cloud]", CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  const Eigen::Matrix3Xd m = plane_with_outliers(3000, 200, 41);
  const C cloud = cadfit_test::make_cloud<C>(m);
  const Points<S> p = m.cast<S>();
  for (const double leaf : {0.05, 0.13, 1.0}) {
    INFO("leaf " << leaf);
    const cadfit::Cloud<S> out = cadfit::voxel_downsample(cloud, leaf);
    // Oracle: cells floor(p·(1/leaf)) in S, the centroid of each cell summed in double in index
    // order, cells in (z, y, x) order.
    std::map<std::tuple<long, long, long>, std::pair<Eigen::Vector3d, int>> cells;
    const S inv = S(1) / static_cast<S>(leaf);
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      const auto c = [&](int a) {
        return static_cast<long>(std::floor(static_cast<double>(p(a, i) * inv)));
      };
      auto& e = cells.try_emplace({c(2), c(1), c(0)}, Eigen::Vector3d::Zero(), 0).first->second;
      e.first += p.col(i).template cast<double>();
      ++e.second;
    }
    REQUIRE(out.size() == cells.size());
    CHECK_FALSE(out.has_normals());
    std::size_t k = 0;
    std::size_t exact = 0;
    for (const auto& [key, e] : cells) {
      const Eigen::Matrix<S, 3, 1> centroid = (e.first / e.second).template cast<S>();
      exact += out.points.col(static_cast<Eigen::Index>(k)) == centroid ? 1 : 0;
      ++k;
    }
    CHECK(exact == cells.size());  // same sums in the same order: the same bits
    // Every adaptor of this scalar gives the bits of the 3×N matrix.
    const cadfit::Cloud<S> columns = cadfit::voxel_downsample(p, leaf);
    CHECK(out.points == columns.points);
  }
}

TEST_CASE("voxel_downsample averages and re-normalises a Cloud's normals",
          "[filter][voxel][normals]") {
  const Eigen::Matrix3Xd m = plane_with_outliers(2000, 100, 43);
  std::mt19937_64 rng(44);
  Eigen::Matrix3Xd normals(3, m.cols());
  for (Eigen::Index i = 0; i < m.cols(); ++i)
    normals.col(i) =
        Eigen::Vector3d(0.2 * cadfit_test::gaussian(rng), 0.2 * cadfit_test::gaussian(rng), 1.0)
            .normalized();
  const cadfit::Cloud<double> cloud(m, normals);
  const double leaf = 0.1;
  const cadfit::Cloud<double> out = cadfit::voxel_downsample(cloud, leaf);
  REQUIRE(out.has_normals());
  std::map<std::tuple<long, long, long>, Eigen::Vector3d> sums;
  for (Eigen::Index i = 0; i < m.cols(); ++i) {
    const auto c = [&](int a) { return static_cast<long>(std::floor(m(a, i) * (1.0 / leaf))); };
    sums.try_emplace({c(2), c(1), c(0)}, Eigen::Vector3d::Zero()).first->second += normals.col(i);
  }
  REQUIRE(out.size() == sums.size());
  std::size_t k = 0;
  for (const auto& [key, sum] : sums) {
    CHECK((out.normals.col(static_cast<Eigen::Index>(k)) - sum.normalized()).norm() < 1e-15);
    ++k;
  }
}

TEMPLATE_TEST_CASE("statistical outlier removal matches its definition from every adaptor",
                   "[filter][outliers][cloud]", CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  const Eigen::Matrix3Xd m = plane_with_outliers(700, 50, 45);
  const C cloud = cadfit_test::make_cloud<C>(m);
  const Points<S> p = m.cast<S>();
  const auto distances = sorted_distances(p);
  for (const auto& [k, ratio] :
       std::vector<std::pair<int, double>>{{6, 1.0}, {20, 0.5}, {3, 2.5}}) {
    INFO("k " << k << " std_ratio " << ratio);
    const auto kept = cadfit::statistical_outlier_inliers(cloud, {k, ratio});
    const auto oracle = cadfit_test::brute_statistical(distances, k, ratio);
    if constexpr (std::is_same_v<S, double>)
      CHECK(kept == oracle);
    else
      CHECK(symmetric_difference(kept, oracle) <= 2);
    CHECK(std::is_sorted(kept.begin(), kept.end()));
    CHECK(cadfit::statistical_outlier_inliers(p, {k, ratio}) == kept);  // any adaptor: same
    CHECK(cadfit::statistical_outlier_inliers(cloud, {k, ratio}, cadfit::OpenMP{}) == kept);
    CHECK(cadfit::statistical_outlier_inliers(cloud, {k, ratio}, cadfit::OpenMP{1}) == kept);
    const cadfit::Cloud<S> removed = cadfit::remove_statistical_outliers(cloud, {k, ratio});
    REQUIRE(removed.size() == kept.size());
    for (std::size_t i = 0; i < kept.size(); ++i)
      REQUIRE(removed.point(i) == p.col(static_cast<Eigen::Index>(kept[i])));
  }
  // The filter does its job on this cloud: most off-plane points go, the plane stays.
  const auto kept = cadfit::statistical_outlier_inliers(cloud, {10, 1.0});
  std::size_t off_plane_kept = 0;
  for (const std::uint32_t i : kept) off_plane_kept += std::abs(m(2, i)) > 0.1 ? 1 : 0;
  CHECK(off_plane_kept < 5);
  CHECK(kept.size() > 600);
}

TEMPLATE_TEST_CASE("radius outlier removal matches its definition from every adaptor",
                   "[filter][outliers][cloud]", CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  const Eigen::Matrix3Xd m = plane_with_outliers(700, 50, 47);
  const C cloud = cadfit_test::make_cloud<C>(m);
  const Points<S> p = m.cast<S>();
  for (const auto& [r, min_neighbors] :
       std::vector<std::pair<double, int>>{{0.05, 3}, {0.1, 12}, {0.02, 0}, {0.03, 1}}) {
    INFO("radius " << r << " min_neighbors " << min_neighbors);
    const auto kept = cadfit::radius_outlier_inliers(cloud, {r, min_neighbors});
    CHECK(kept == brute_radius(p, r, min_neighbors));
    CHECK(cadfit::radius_outlier_inliers(p, {r, min_neighbors}) == kept);
    CHECK(cadfit::radius_outlier_inliers(cloud, {r, min_neighbors}, cadfit::OpenMP{}) == kept);
    const cadfit::Cloud<S> removed = cadfit::remove_radius_outliers(cloud, {r, min_neighbors});
    REQUIRE(removed.size() == kept.size());
    for (std::size_t i = 0; i < kept.size(); ++i)
      REQUIRE(removed.point(i) == p.col(static_cast<Eigen::Index>(kept[i])));
  }
  CHECK(cadfit_test::status_of([&] {
          (void)cadfit::radius_outlier_inliers(cloud, {-1.0, 3});
        }) == cadfit::Status::invalid_argument);
}

TEMPLATE_TEST_CASE("select_points copies the indexed points from every adaptor",
                   "[filter][select][cloud]", CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  const Eigen::Matrix3Xd m = plane_with_outliers(300, 20, 49);
  const C cloud = cadfit_test::make_cloud<C>(m);
  const Points<S> p = m.cast<S>();
  // Repeats, any order, first and last point.
  std::mt19937_64 rng(50);
  std::vector<std::uint32_t> indices{0, static_cast<std::uint32_t>(m.cols() - 1), 5, 5};
  for (int i = 0; i < 200; ++i)
    indices.push_back(static_cast<std::uint32_t>(rng() % static_cast<std::uint64_t>(m.cols())));
  const cadfit::Cloud<S> out = cadfit::select_points(cloud, indices);
  REQUIRE(out.size() == indices.size());
  for (std::size_t k = 0; k < indices.size(); ++k)
    REQUIRE(out.point(k) == p.col(static_cast<Eigen::Index>(indices[k])));
  CHECK(cadfit::select_points(cloud, {}).size() == 0);
  // Into double from float (or double) storage: the exact widening of each coordinate.
  const cadfit::Cloud<double> wide = cadfit::select_points<C, double>(cloud, indices);
  CHECK(wide.points == out.points.template cast<double>());
  const auto e = cadfit_test::error_of(
      [&] { (void)cadfit::select_points(cloud, {static_cast<std::uint32_t>(m.cols())}); });
  CHECK(e.status == cadfit::Status::invalid_argument);
  CHECK(e.message.find("select_points") != std::string::npos);
}

TEST_CASE("select_points carries a Cloud's normals", "[filter][select][normals]") {
  const Eigen::Matrix3Xd m = plane_with_outliers(200, 0, 51);
  Eigen::Matrix3Xd normals = Eigen::Matrix3Xd::Zero(3, m.cols());
  normals.row(2).setOnes();
  normals(0, 7) = 1.0;  // distinct normals, so the mapping is checked, not only the count
  const cadfit::Cloud<float> cloud(m.cast<float>(), normals.cast<float>());
  const cadfit::Cloud<float> out = cadfit::select_points(cloud, {7, 3, 7});
  REQUIRE(out.has_normals());
  CHECK(out.normals.col(0) == cloud.normals.col(7));
  CHECK(out.normals.col(1) == cloud.normals.col(3));
  CHECK(out.normals.col(2) == cloud.normals.col(7));
}
