// Filters against brute-force references: statistical and radius outlier removal, voxel grid.
#include <algorithm>
#include <cmath>
#include <limits>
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

// A brute-force `voxel_thin`: per voxel floor((p - min) / edge), the point nearest its centre
// (ties: the lower index), as the set of kept input indices.
template <class S>
std::vector<int> brute_thin(const cadfit::Cloud<S>& c, double edge) {
  const Eigen::Vector3d lo = c.points.rowwise().minCoeff().template cast<double>();
  std::map<std::tuple<long, long, long>, std::pair<double, int>> best;
  for (int i = 0; i < static_cast<int>(c.size()); ++i) {
    const Eigen::Vector3d q = (c.points.col(i).template cast<double>() - lo) * (1.0 / edge);
    const Eigen::Vector3d f = q.array().floor();
    const double d = (q - f - Eigen::Vector3d::Constant(0.5)).squaredNorm() * edge * edge;
    const auto key =
        std::make_tuple(static_cast<long>(f[0]), static_cast<long>(f[1]), static_cast<long>(f[2]));
    auto [it, fresh] = best.try_emplace(key, d, i);
    if (!fresh && d < it->second.first) it->second = {d, i};
  }
  std::vector<int> kept;
  for (const auto& [key, e] : best) kept.push_back(e.second);
  std::sort(kept.begin(), kept.end());
  return kept;
}

// The input index of each output point (it must be one of them, in ascending order).
template <class S>
std::vector<int> source_indices(const cadfit::Cloud<S>& in, const cadfit::Cloud<S>& out) {
  std::vector<int> idx;
  int j = 0;
  for (Eigen::Index k = 0; k < out.points.cols(); ++k) {
    while (j < static_cast<int>(in.size()) && in.points.col(j) != out.points.col(k)) ++j;
    idx.push_back(j < static_cast<int>(in.size()) ? j : -1);
    ++j;
  }
  return idx;
}

TEMPLATE_TEST_CASE("thin_to_count keeps at most N of the cloud's own points, spread evenly",
                   "[filter]", float, double) {
  using S = TestType;
  std::mt19937 rng(11);
  std::normal_distribution<double> g(0, 1);
  // 4,000 points on an ellipsoid's surface (0.3 x 0.2 x 0.1), outward normals.
  const int n = 4000;
  cadfit::Cloud<S> c;
  c.points.resize(3, n);
  c.normals.resize(3, n);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d u = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    c.points.col(i) = Eigen::Vector3d(0.3 * u.x(), 0.2 * u.y(), 0.1 * u.z()).cast<S>();
    c.normals.col(i) =
        Eigen::Vector3d(u.x() / 0.3, u.y() / 0.2, u.z() / 0.1).normalized().cast<S>();
  }
  for (const std::size_t cap :
       {std::size_t{1}, std::size_t{7}, std::size_t{150}, std::size_t{800}, std::size_t{3999}}) {
    CAPTURE(cap);
    double edge = 0;
    const cadfit::Cloud<S> out = cadfit::thin_to_count(c, cap, &edge);
    REQUIRE(out.size() <= cap);
    REQUIRE(out.size() >= 1);
    REQUIRE(edge > 0);
    if (cap >= 150) CHECK(static_cast<double>(out.size()) >= 0.8 * static_cast<double>(cap));
    // Its own points with their own normals, in input order: the brute-force thinning.
    const std::vector<int> idx = source_indices(c, out);
    REQUIRE(idx == brute_thin(c, edge));
    REQUIRE(out.has_normals());
    for (std::size_t k = 0; k < idx.size(); ++k)
      REQUIRE(out.normals.col(static_cast<Eigen::Index>(k)) == c.normals.col(idx[k]));
    // Every input point within sqrt(3) edges of a kept one (brute force).
    double worst = 0;
    for (int i = 0; i < n; ++i) {
      double d = std::numeric_limits<double>::infinity();
      for (Eigen::Index k = 0; k < out.points.cols(); ++k)
        d = std::min(d, (c.points.col(i) - out.points.col(k)).template cast<double>().norm());
      worst = std::max(worst, d);
    }
    CHECK(worst <= std::sqrt(3.0) * edge * (1 + 1e-6));
    // Deterministic.
    const cadfit::Cloud<S> again = cadfit::thin_to_count(c, cap);
    REQUIRE(again.points == out.points);
  }
  // Already small enough: unchanged, edge 0.
  double edge = -1;
  const cadfit::Cloud<S> same = cadfit::thin_to_count(c, 4000, &edge);
  CHECK(same.points == c.points);
  CHECK(edge == 0);
  // One location repeated: one point.
  cadfit::Cloud<S> dup;
  dup.points = Eigen::Matrix<S, 3, Eigen::Dynamic>::Ones(3, 10);
  CHECK(cadfit::thin_to_count(dup, 3).size() == 1);
  // voxel_thin against the brute force directly, without normals.
  cadfit::Cloud<S> bare;
  bare.points = c.points;
  const cadfit::Cloud<S> vt = cadfit::voxel_thin(bare, 0.05);
  CHECK(source_indices(bare, vt) == brute_thin(bare, 0.05));
  CHECK_FALSE(vt.has_normals());
  // Bad input.
  CHECK_THROWS_AS(cadfit::thin_to_count(c, 0), cadfit::Error);
  CHECK_THROWS_AS(cadfit::thin_to_count(cadfit::Cloud<S>{}, 5), cadfit::Error);
  CHECK_THROWS_AS(cadfit::voxel_thin(c, 0.0), cadfit::Error);
  CHECK_THROWS_AS(cadfit::voxel_thin(c, 1e-9), cadfit::Error);
  cadfit::Cloud<S> nan = bare;
  nan.points(1, 7) = std::numeric_limits<S>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::thin_to_count(nan, 5), cadfit::Error);
  cadfit::Cloud<S> wrong = bare;
  wrong.normals = c.normals.leftCols(5);
  CHECK_THROWS_AS(cadfit::thin_to_count(wrong, 5), cadfit::Error);
}
