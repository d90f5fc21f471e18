// Filters against brute-force references: statistical and radius outlier removal, voxel grid.
#include <algorithm>
#include <cmath>
#include <map>
#include <random>
#include <tuple>
#include <vector>

#include <cadfit/cloud/eigen.hpp>
#include <cadfit/filter/outliers.hpp>
#include <cadfit/filter/voxel_grid.hpp>

#include "brute_outliers.hpp"
#include "support/catch.hpp"

namespace {

// A wrong "cloud" is rejected at the call site by the PointCloud concept.
template <class T>
concept Filterable = requires(const T& x) {
  cadfit::statistical_outlier_inliers(x);
};

template <class S>
cadfit::Cloud<S> noisy_cloud(int n_surface, int n_outliers, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-1, 1);
  std::normal_distribution<double> g(0, 0.005);
  cadfit::Cloud<S> c;
  c.points.resize(3, n_surface + n_outliers);
  for (int i = 0; i < n_surface; ++i)
    c.points.col(i) = Eigen::Vector3d(u(rng), u(rng), g(rng)).cast<S>();  // a plane
  for (int i = 0; i < n_outliers; ++i)
    c.points.col(n_surface + i) = Eigen::Vector3d(u(rng), u(rng), 0.3 * u(rng)).cast<S>();
  return c;
}

// Every point's distances to all others, ascending; computed once per cloud and shared by the
// (k, ratio) settings below.
template <class S>
std::vector<std::vector<double>> neighbour_distances(const cadfit::Cloud<S>& c) {
  const auto n = static_cast<std::size_t>(c.points.cols());
  std::vector<std::vector<double>> d(n);
  for (std::size_t i = 0; i < n; ++i) {
    for (std::size_t j = 0; j < n; ++j)
      if (j != i)
        d[i].push_back(std::sqrt(static_cast<double>((c.point(i) - c.point(j)).squaredNorm())));
    std::sort(d[i].begin(), d[i].end());
  }
  return d;
}

}  // namespace

TEMPLATE_TEST_CASE("statistical outlier removal matches brute force", "[filter]", float, double) {
  using S = TestType;
  const auto c = noisy_cloud<S>(1500, 60, 3);
  const auto distances = neighbour_distances(c);
  for (const auto& [k, ratio] :
       std::vector<std::pair<int, double>>{{8, 1.0}, {20, 0.5}, {4, 2.0}}) {
    const auto kept = cadfit::statistical_outlier_inliers(c, {k, ratio});
    const auto ref = cadfit_test::brute_statistical(distances, k, ratio);
    // Float distances may flip a point sitting exactly on the threshold; allow none in double.
    if constexpr (std::is_same_v<S, double>) {
      CHECK(kept == ref);
    } else {
      std::vector<std::uint32_t> diff;
      std::set_symmetric_difference(kept.begin(), kept.end(), ref.begin(), ref.end(),
                                    std::back_inserter(diff));
      CHECK(diff.size() <= 2);
    }
    CHECK(cadfit::statistical_outlier_inliers(c, {k, ratio}, cadfit::OpenMP{}) == kept);
  }
  // Most off-plane outliers go, most plane points stay.
  const auto kept = cadfit::statistical_outlier_inliers(c, {10, 1.0});
  const auto outliers_kept =
      std::count_if(kept.begin(), kept.end(), [](std::uint32_t i) { return i >= 1500; });
  CHECK(outliers_kept < 20);
  CHECK(kept.size() > 1300);
  const cadfit::Cloud<S> cleaned = cadfit::remove_statistical_outliers(c, {10, 1.0});
  REQUIRE(cleaned.size() == kept.size());
  CHECK(cleaned.points.col(5) == c.points.col(kept[5]));
}

TEST_CASE("statistical outlier removal handles duplicates, tiny clouds and bad options",
          "[filter]") {
  std::vector<Eigen::Vector3d> pts(30,
                                   Eigen::Vector3d(1, 2, 3));  // all duplicates: every mean is 0
  pts.push_back({5, 5, 5});
  const auto kept = cadfit::statistical_outlier_inliers(pts, {4, 0.5});
  CHECK(kept.size() == 30);
  CHECK(std::find(kept.begin(), kept.end(), 30u) == kept.end());
  std::vector<Eigen::Vector3d> few(3, Eigen::Vector3d::Zero());
  CHECK(cadfit::statistical_outlier_inliers(few, {5, 1.0}).size() == 3);
  CHECK_THROWS_AS(cadfit::statistical_outlier_inliers(pts, {0, 1.0}), cadfit::Error);
  CHECK_THROWS_AS(cadfit::statistical_outlier_inliers(std::vector<Eigen::Vector3d>{}),
                  cadfit::Error);
  static_assert(!Filterable<int>);
  static_assert(Filterable<std::vector<Eigen::Vector3f>>);
}

TEMPLATE_TEST_CASE("radius outlier removal matches brute force", "[filter]", float, double) {
  using S = TestType;
  const auto c = noisy_cloud<S>(800, 40, 9);
  for (const auto& [r, m] : std::vector<std::pair<double, int>>{{0.05, 3}, {0.1, 10}, {0.02, 0}}) {
    std::vector<std::uint32_t> ref;
    for (Eigen::Index i = 0; i < c.points.cols(); ++i) {
      int count = 0;
      for (Eigen::Index j = 0; j < c.points.cols(); ++j)
        if (j != i && (c.points.col(i) - c.points.col(j)).squaredNorm() < S(r) * S(r)) ++count;
      if (count >= m) ref.push_back(static_cast<std::uint32_t>(i));
    }
    CHECK(cadfit::radius_outlier_inliers(c, {r, m}) == ref);
    CHECK(cadfit::remove_radius_outliers(c, {r, m}, cadfit::OpenMP{}).size() == ref.size());
  }
  CHECK_THROWS_AS(cadfit::radius_outlier_inliers(c, {0.0, 3}), cadfit::Error);
}

TEMPLATE_TEST_CASE("voxel down-sampling gives per-voxel centroids in a deterministic order",
                   "[filter]", float, double) {
  using S = TestType;
  std::mt19937 rng(4);
  std::uniform_real_distribution<double> u(-0.37, 0.81);
  cadfit::Cloud<S> c;
  const int n = 5000;
  c.points.resize(3, n);
  c.normals.resize(3, n);
  for (int i = 0; i < n; ++i) {
    c.points.col(i) = Eigen::Vector3d(u(rng), u(rng), 0.5 * u(rng)).cast<S>();
    c.normals.col(i) = Eigen::Vector3d(0.1 * u(rng), 0.1 * u(rng), 1).normalized().cast<S>();
  }
  const double leaf = 0.1;
  const cadfit::Cloud<S> out = cadfit::voxel_downsample(c, leaf);
  // Brute-force reference keyed by (z, y, x) cell with the same floor(p * (1/leaf)) rule.
  std::map<std::tuple<long, long, long>, std::pair<Eigen::Vector3d, int>> ref;
  const S inv = S(1) / S(leaf);
  for (int i = 0; i < n; ++i) {
    const auto cell = [&](int a) {
      return static_cast<long>(std::floor(static_cast<double>(c.points(a, i) * inv)));
    };
    auto& e =
        ref.try_emplace({cell(2), cell(1), cell(0)}, Eigen::Vector3d::Zero(), 0).first->second;
    e.first += c.points.col(i).template cast<double>();
    ++e.second;
  }
  REQUIRE(out.size() == ref.size());
  REQUIRE(out.has_normals());
  std::size_t k = 0;
  for (const auto& [key, e] : ref) {
    REQUIRE(
        (out.points.col(static_cast<Eigen::Index>(k)).template cast<double>() - e.first / e.second)
            .norm() < 1e-6);
    REQUIRE(std::abs(out.normals.col(static_cast<Eigen::Index>(k)).norm() - S(1)) < S(1e-5));
    ++k;
  }
  // A lattice of 4x4x4 points per unit voxel: every voxel centroid is the voxel's lattice mean.
  std::vector<Eigen::Vector3d> lattice;
  for (int x = 0; x < 8; ++x)
    for (int y = 0; y < 8; ++y)
      for (int z = 0; z < 4; ++z)
        lattice.emplace_back(0.125 + 0.25 * x, 0.125 + 0.25 * y, 0.125 + 0.25 * z);
  const auto lat = cadfit::voxel_downsample(lattice, 1.0);
  REQUIRE(lat.size() == 4);
  CHECK((lat.points.col(0) - Eigen::Vector3d(0.5, 0.5, 0.5)).norm() < 1e-12);
  CHECK((lat.points.col(1) - Eigen::Vector3d(1.5, 0.5, 0.5)).norm() < 1e-12);  // x varies fastest
  CHECK((lat.points.col(3) - Eigen::Vector3d(1.5, 1.5, 0.5)).norm() < 1e-12);
  CHECK_FALSE(lat.has_normals());
  CHECK_THROWS_AS(cadfit::voxel_downsample(lattice, 0.0), cadfit::Error);
  CHECK_THROWS_AS(cadfit::voxel_downsample(lattice, 1e-9), cadfit::Error);
}
