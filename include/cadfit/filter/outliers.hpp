#pragma once
/// \file
/// Outlier removal on any `PointCloud`: statistical (mean distance to the k nearest neighbours
/// against the cloud-wide distribution of that mean) and radius (too few neighbours within a
/// radius). Each comes as an `..._inliers` function returning the kept indices (ascending) and a
/// `remove_...` function returning the kept points as a `Cloud<S>`.
///
/// Both are embarrassingly parallel over points: with the `OpenMP` policy each point's query
/// runs on a thread and the statistics are reduced serially in index order afterwards, so the
/// result is identical for any thread count.

#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/filter/select.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Settings of the statistical outlier filter. The defaults are the common published values:
/// k = 20 is Open3D's documented example (`nb_neighbors=20`), enough neighbours for a stable mean
/// at the cost of one 20-NN query per point; std_ratio = 1 is PCL's tutorial value
/// (`setStddevMulThresh(1.0)`), which drops the tail beyond one σ, i.e. specks and mixed pixels.
struct StatisticalOutlierOptions {
  int neighbors = 20;      ///< k: neighbours (excluding the point itself) averaged per point
  double std_ratio = 1.0;  ///< keep points whose mean distance ≤ μ + std_ratio·σ
};

/// Settings of the radius outlier filter. The defaults suit a metric depth-camera cloud: at 1 m a
/// 525 px focal length spaces points about 2 mm apart, so a 1 cm ball on a surface holds some 80
/// others; requiring 5 keeps thin parts and edges and drops isolated points. Scale `radius` with
/// the cloud's units and density.
struct RadiusOutlierOptions {
  double radius = 0.01;  ///< search radius (Euclidean, cloud units)
  int min_neighbors =
      5;  ///< keep points with at least this many *other* points strictly within `radius`
};

/// Indices (ascending) kept by the statistical outlier filter: for every point p_i, d_i is the
/// mean Euclidean distance to its k nearest other points; with μ and σ the mean and sample
/// standard deviation of all d_i, p_i is kept when d_i ≤ μ + std_ratio·σ. Same rule as PCL's
/// `StatisticalOutlierRemoval` (R. B. Rusu et al., "Towards 3D point cloud based object maps
/// for household environments", RAS 56(11), 2008). A cloud of at most k points is returned
/// whole. Throws `Error` for an empty / non-finite cloud, k < 1 or a non-finite std_ratio.
/// O(N log N + N·k log N).
template <PointCloud C, ParallelPolicy P = Serial>
[[nodiscard]] std::vector<std::uint32_t> statistical_outlier_inliers(
    const C& cloud, const StatisticalOutlierOptions& opt = {}, const P& parallel = {}) {
  using S = cloud_scalar_t<C>;
  require_valid_cloud(cloud, "statistical_outlier_inliers: cloud");
  if (opt.neighbors < 1)
    throw Error(Status::invalid_argument, "statistical_outlier_inliers: neighbors must be >= 1");
  if (!std::isfinite(opt.std_ratio))
    throw Error(Status::invalid_argument, "statistical_outlier_inliers: std_ratio must be finite");
  const std::size_t n = point_count(cloud);
  const auto k = static_cast<std::size_t>(opt.neighbors);
  std::vector<std::uint32_t> kept;
  if (n <= k) {
    kept.resize(n);
    for (std::size_t i = 0; i < n; ++i) kept[i] = static_cast<std::uint32_t>(i);
    return kept;
  }
  const KdTree<S> tree(cloud);
  const int threads = parallel.threads();
  std::vector<Neighbor<S>> scratch(static_cast<std::size_t>(std::max(threads, max_threads())) *
                                   (k + 1));
  std::vector<double> mean_distance(n);
  detail::parallel_for(threads, static_cast<std::ptrdiff_t>(n), [&](std::ptrdiff_t ii) {
    const auto i = static_cast<std::size_t>(ii);
    Neighbor<S>* nb = scratch.data() + static_cast<std::size_t>(thread_index()) * (k + 1);
    const std::size_t got = tree.knn(tree.point(i), k + 1, nb);
    // Skip the point itself. When it is missing, k+1 exact duplicates at distance 0 pushed it
    // out (ties go by index), and dropping any one of them gives the same sum.
    double sum = 0;
    std::size_t used = 0;
    for (std::size_t j = 0; j < got && used < k; ++j) {
      if (nb[j].index == i) continue;
      sum += std::sqrt(static_cast<double>(nb[j].squared_distance));
      ++used;
    }
    mean_distance[i] = used ? sum / static_cast<double>(used) : 0.0;
  });
  double mu = 0;
  for (double d : mean_distance) mu += d;
  mu /= static_cast<double>(n);
  double var = 0;
  for (double d : mean_distance) var += (d - mu) * (d - mu);
  const double sigma = std::sqrt(var / static_cast<double>(n - 1));
  const double threshold = mu + opt.std_ratio * sigma;
  kept.reserve(n);
  for (std::size_t i = 0; i < n; ++i)
    if (mean_distance[i] <= threshold) kept.push_back(static_cast<std::uint32_t>(i));
  return kept;
}

/// The points kept by `statistical_outlier_inliers`, as a `Cloud<S>` (normals kept when present).
template <PointCloud C, ParallelPolicy P = Serial>
[[nodiscard]] Cloud<cloud_scalar_t<C>> remove_statistical_outliers(
    const C& cloud, const StatisticalOutlierOptions& opt = {}, const P& parallel = {}) {
  return select_points(cloud, statistical_outlier_inliers(cloud, opt, parallel));
}

/// Indices (ascending) of the points with at least `min_neighbors` other points strictly within
/// `radius`. Throws `Error` for an empty / non-finite cloud, radius ≤ 0 or min_neighbors < 0.
/// O(N log N + N·(log N + neighbours)).
template <PointCloud C, ParallelPolicy P = Serial>
[[nodiscard]] std::vector<std::uint32_t> radius_outlier_inliers(const C& cloud,
                                                                const RadiusOutlierOptions& opt,
                                                                const P& parallel = {}) {
  using S = cloud_scalar_t<C>;
  require_valid_cloud(cloud, "radius_outlier_inliers: cloud");
  if (!(opt.radius > 0) || !std::isfinite(opt.radius))
    throw Error(Status::invalid_argument,
                "radius_outlier_inliers: radius must be finite and positive");
  if (opt.min_neighbors < 0)
    throw Error(Status::invalid_argument, "radius_outlier_inliers: min_neighbors must be >= 0");
  const std::size_t n = point_count(cloud);
  const KdTree<S> tree(cloud);
  const int threads = parallel.threads();
  std::vector<std::vector<Neighbor<S>>> scratch(
      static_cast<std::size_t>(std::max(threads, max_threads())));
  std::vector<std::uint8_t> keep(n, 0);
  const auto r = static_cast<S>(opt.radius);
  detail::parallel_for(threads, static_cast<std::ptrdiff_t>(n), [&](std::ptrdiff_t ii) {
    const auto i = static_cast<std::size_t>(ii);
    auto& buf = scratch[static_cast<std::size_t>(thread_index())];
    tree.radius(tree.point(i), r, buf, false);
    std::size_t others = 0;
    for (const auto& nb : buf) others += nb.index != i ? 1 : 0;
    keep[i] = others >= static_cast<std::size_t>(opt.min_neighbors) ? 1 : 0;
  });
  std::vector<std::uint32_t> kept;
  for (std::size_t i = 0; i < n; ++i)
    if (keep[i]) kept.push_back(static_cast<std::uint32_t>(i));
  return kept;
}

/// The points kept by `radius_outlier_inliers`, as a `Cloud<S>` (normals kept when present).
template <PointCloud C, ParallelPolicy P = Serial>
[[nodiscard]] Cloud<cloud_scalar_t<C>> remove_radius_outliers(const C& cloud,
                                                              const RadiusOutlierOptions& opt,
                                                              const P& parallel = {}) {
  return select_points(cloud, radius_outlier_inliers(cloud, opt, parallel));
}

}  // namespace cadfit
