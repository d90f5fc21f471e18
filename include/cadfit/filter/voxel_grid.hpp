#pragma once
/// \file
/// Voxel-grid down-sampling: one point per occupied voxel, the centroid of the points in it
/// (`voxel_downsample`), or the input point nearest the voxel's centre (`voxel_thin`,
/// `thin_to_count`: a subset of the input, normals kept).

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

namespace detail {
/// Occupied voxels of `keyed`, voxel keys with point indices sorted by key.
inline std::size_t voxel_count(const std::vector<std::pair<std::uint64_t, std::uint32_t>>& keyed) {
  std::size_t voxels = 0;
  for (std::size_t i = 0; i < keyed.size(); ++i)
    voxels += (i == 0 || keyed[i].first != keyed[i - 1].first) ? 1 : 0;
  return voxels;
}
}  // namespace detail

/// Down-samples `cloud` on a grid of cubic voxels of edge `voxel_size` anchored at the origin:
/// point p falls in voxel `floor(p · (1/voxel_size))` (per axis, computed in the cloud's scalar,
/// the rule of PCL's `VoxelGrid`), and each occupied voxel gives the centroid of its points
/// (accumulated in double). Normals, when present, are averaged and re-normalised (a zero sum
/// keeps the first normal). Output order is deterministic: voxels sorted by (z, y, x) index.
/// Throws `Error` for an empty / non-finite cloud, a non-positive voxel size, or a grid of
/// more than 2²¹ voxels along an axis. O(N log N) time, O(N) memory, no allocation per point.
template <PointCloud C>
[[nodiscard]] Cloud<cloud_scalar_t<C>> voxel_downsample(const C& cloud, double voxel_size) {
  using S = cloud_scalar_t<C>;
  require_valid_cloud(cloud, "voxel_downsample: cloud");
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    throw Error(Status::invalid_argument,
                "voxel_downsample: voxel_size must be finite and positive");
  const std::size_t n = point_count(cloud);
  const S inv = S(1) / static_cast<S>(voxel_size);
  Eigen::Matrix<std::int64_t, 3, Eigen::Dynamic> cell(3, static_cast<Eigen::Index>(n));
  Eigen::Matrix<std::int64_t, 3, 1> lo =
      Eigen::Matrix<std::int64_t, 3, 1>::Constant(std::numeric_limits<std::int64_t>::max());
  Eigen::Matrix<std::int64_t, 3, 1> hi =
      Eigen::Matrix<std::int64_t, 3, 1>::Constant(std::numeric_limits<std::int64_t>::min());
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Matrix<S, 3, 1> p = point_at(cloud, i);
    for (int a = 0; a < 3; ++a) {
      const double q = std::floor(static_cast<double>(p[a] * inv));
      if (std::abs(q) > 4e18)
        throw Error(Status::invalid_argument,
                    "voxel_downsample: voxel_size too small for the cloud's extent");
      const auto c = static_cast<std::int64_t>(q);
      cell(a, static_cast<Eigen::Index>(i)) = c;
      lo[a] = std::min(lo[a], c);
      hi[a] = std::max(hi[a], c);
    }
  }
  const std::int64_t limit = std::int64_t(1) << 21;
  for (int a = 0; a < 3; ++a)
    if (hi[a] - lo[a] >= limit)
      throw Error(Status::invalid_argument,
                  "voxel_downsample: more than 2^21 voxels along an axis; increase voxel_size");
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = cell.col(static_cast<Eigen::Index>(i));
    const auto x = static_cast<std::uint64_t>(c[0] - lo[0]),
               y = static_cast<std::uint64_t>(c[1] - lo[1]),
               z = static_cast<std::uint64_t>(c[2] - lo[2]);
    keyed[i] = {(z << 42) | (y << 21) | x, static_cast<std::uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());  // by key, then by index: deterministic sums
  const std::size_t voxels = detail::voxel_count(keyed);
  bool normals = false;
  if constexpr (NormalCloud<C>) normals = has_normals(cloud);
  Cloud<S> out;
  out.points.resize(3, static_cast<Eigen::Index>(voxels));
  if (normals) out.normals.resize(3, static_cast<Eigen::Index>(voxels));
  std::size_t begin = 0, v = 0;
  while (begin < n) {
    std::size_t end = begin + 1;
    while (end < n && keyed[end].first == keyed[begin].first) ++end;
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    for (std::size_t j = begin; j < end; ++j)
      sum += point_at(cloud, keyed[j].second).template cast<double>();
    out.points.col(static_cast<Eigen::Index>(v)) =
        (sum / static_cast<double>(end - begin)).template cast<S>();
    if constexpr (NormalCloud<C>) {
      if (normals) {
        Eigen::Vector3d ns = Eigen::Vector3d::Zero();
        for (std::size_t j = begin; j < end; ++j)
          ns += normal_at(cloud, keyed[j].second).template cast<double>();
        const double len = ns.norm();
        out.normals.col(static_cast<Eigen::Index>(v)) =
            len > 0 ? Eigen::Matrix<S, 3, 1>((ns / len).template cast<S>())
                    : Eigen::Matrix<S, 3, 1>(normal_at(cloud, keyed[begin].second));
      }
    }
    ++v;
    begin = end;
  }
  return out;
}

namespace detail {
/// The voxel keys of `cloud` on a grid of edge `voxel_size` anchored at `origin` (voxel
/// `floor((p - origin) / voxel_size)`), packed (z, y, x) with each point's index into `keyed`
/// (resized, so a caller's buffer is reused). False when an axis spans more than 2²¹ voxels.
template <std::floating_point S>
bool voxel_keys(const Cloud<S>& cloud, const Eigen::Vector3d& origin, double voxel_size,
                std::vector<std::pair<std::uint64_t, std::uint32_t>>& keyed) {
  const Eigen::Index n = cloud.points.cols();
  keyed.resize(static_cast<std::size_t>(n));
  const double inv = 1.0 / voxel_size;
  const double limit = static_cast<double>(std::int64_t(1) << 21);
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d q =
        ((cloud.points.col(i).template cast<double>() - origin) * inv).array().floor();
    if (!(q.maxCoeff() < limit)) return false;
    const auto x = static_cast<std::uint64_t>(std::max(q[0], 0.0)),
               y = static_cast<std::uint64_t>(std::max(q[1], 0.0)),
               z = static_cast<std::uint64_t>(std::max(q[2], 0.0));
    keyed[static_cast<std::size_t>(i)] = {(z << 42) | (y << 21) | x, static_cast<std::uint32_t>(i)};
  }
  std::sort(keyed.begin(), keyed.end());
  return true;
}

/// The points of `cloud` (with their normals) nearest the centres of the voxels of sorted
/// `keyed` (ties: the lower index), in ascending index order.
template <std::floating_point S>
Cloud<S> nearest_to_voxel_centres(
    const Cloud<S>& cloud, const Eigen::Vector3d& origin, double voxel_size,
    const std::vector<std::pair<std::uint64_t, std::uint32_t>>& keyed) {
  std::vector<std::uint32_t> kept;
  kept.reserve(voxel_count(keyed));
  const std::uint64_t mask = (std::uint64_t(1) << 21) - 1;
  std::size_t begin = 0;
  while (begin < keyed.size()) {
    const std::uint64_t key = keyed[begin].first;
    const Eigen::Vector3d centre =
        origin + voxel_size * (Eigen::Vector3d(static_cast<double>(key & mask),
                                               static_cast<double>((key >> 21) & mask),
                                               static_cast<double>(key >> 42)) +
                               Eigen::Vector3d::Constant(0.5));
    std::uint32_t best = keyed[begin].second;
    double best_d = std::numeric_limits<double>::infinity();
    std::size_t end = begin;
    for (; end < keyed.size() && keyed[end].first == key; ++end) {
      const double d =
          (cloud.points.col(keyed[end].second).template cast<double>() - centre).squaredNorm();
      if (d < best_d) best_d = d, best = keyed[end].second;  // indices ascend within a voxel
    }
    kept.push_back(best);
    begin = end;
  }
  std::sort(kept.begin(), kept.end());
  const bool normals = cloud.has_normals();
  Cloud<S> out;
  out.points.resize(3, static_cast<Eigen::Index>(kept.size()));
  if (normals) out.normals.resize(3, static_cast<Eigen::Index>(kept.size()));
  for (std::size_t k = 0; k < kept.size(); ++k) {
    out.points.col(static_cast<Eigen::Index>(k)) = cloud.points.col(kept[k]);
    if (normals) out.normals.col(static_cast<Eigen::Index>(k)) = cloud.normals.col(kept[k]);
  }
  return out;
}

/// Throws unless `cloud` is non-empty, finite, has no more than 2³² points and normals of its
/// count (or none).
template <std::floating_point S>
void require_thinnable(const Cloud<S>& cloud, const char* who) {
  require_valid_cloud(cloud, who);
  if (cloud.points.cols() > Eigen::Index(std::numeric_limits<std::uint32_t>::max()))
    throw Error(Status::invalid_argument, std::string(who) + ": more than 2^32 points");
  if (cloud.normals.cols() != 0 && cloud.normals.cols() != cloud.points.cols())
    throw Error(Status::invalid_argument,
                std::string(who) + ": normals and points differ in count");
}
}  // namespace detail

/// Thins `cloud` to a subset: on a grid of cubic voxels of edge `voxel_size` anchored at the
/// cloud's bounding-box minimum, each occupied voxel keeps the one input point nearest its centre
/// (ties: the lower index), with its normal. So every input point lies within √3 · `voxel_size`
/// of a kept one (the same voxel), and kept points are real samples (not centroids, which leave
/// a curved surface). Output in ascending input order. Deterministic. Throws `Error` for an
/// empty / non-finite cloud, normals of another count, a non-positive voxel size, or more than
/// 2²¹ voxels along an axis. O(N log N) time, O(N) memory, no allocation per point.
template <std::floating_point S>
[[nodiscard]] Cloud<S> voxel_thin(const Cloud<S>& cloud, double voxel_size) {
  detail::require_thinnable(cloud, "voxel_thin: cloud");
  if (!(voxel_size > 0) || !std::isfinite(voxel_size))
    throw Error(Status::invalid_argument, "voxel_thin: voxel_size must be finite and positive");
  const Eigen::Vector3d origin = cloud.points.rowwise().minCoeff().template cast<double>();
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
  if (!detail::voxel_keys(cloud, origin, voxel_size, keyed))
    throw Error(Status::invalid_argument,
                "voxel_thin: more than 2^21 voxels along an axis; increase voxel_size");
  return detail::nearest_to_voxel_centres(cloud, origin, voxel_size, keyed);
}

/// Thins `cloud` to at most `max_points` of its own points, evenly over its extent: `voxel_thin`
/// with the voxel edge searched (ratio steps √(count / max_points), as for points on a surface,
/// then geometric bisection; at most 40 tries) for the largest count that is still at most
/// `max_points`, stopping once it is within 5% below it. The count can fall further below
/// `max_points` when no edge gives one nearer (counts jump as the edge changes); an edge as
/// large as the bounding box always gives 1. Returns `cloud` unchanged (edge 0) when it has at
/// most `max_points` points. Writes the edge used to `voxel_size` when given: every input point
/// lies within √3 · that edge of a kept one. Throws `Error` for `max_points` 0 and for the
/// clouds `voxel_thin` refuses. O(tries · N log N) time, O(N) memory, no allocation per point;
/// deterministic. Thread safety: pure.
template <std::floating_point S>
[[nodiscard]] Cloud<S> thin_to_count(const Cloud<S>& cloud, std::size_t max_points,
                                     double* voxel_size = nullptr) {
  detail::require_thinnable(cloud, "thin_to_count: cloud");
  if (max_points == 0)
    throw Error(Status::invalid_argument, "thin_to_count: max_points must be at least 1");
  if (voxel_size) *voxel_size = 0.0;
  const std::size_t n = static_cast<std::size_t>(cloud.points.cols());
  if (n <= max_points) return cloud;
  const Eigen::Vector3d origin = cloud.points.rowwise().minCoeff().template cast<double>();
  Eigen::Vector3d e = cloud.points.rowwise().maxCoeff().template cast<double>() - origin;
  const double span = e.maxCoeff();
  // An edge past the span puts every point in one voxel: always feasible.
  double hi = span > 0 ? span * (1.0 + 1e-6) : 1.0, lo = 0.0;
  std::size_t best_count = 1;
  double best = hi;
  std::sort(e.data(), e.data() + 3);
  double v = std::sqrt(std::max(e[2] * e[1], e[2] * e[2] * 1e-4) / static_cast<double>(max_points));
  if (!(v > 0) || v >= hi) v = 0.5 * hi;
  std::vector<std::pair<std::uint64_t, std::uint32_t>> keyed;
  const double target = static_cast<double>(max_points);
  for (int attempt = 0; attempt < 40; ++attempt) {
    const bool fits = detail::voxel_keys(cloud, origin, v, keyed);
    const std::size_t count = fits ? detail::voxel_count(keyed) : n;
    if (count <= max_points) {
      if (count > best_count) best_count = count, best = v;
      hi = std::min(hi, v);
      if (static_cast<double>(count) >= 0.95 * target) break;
    } else {
      lo = std::max(lo, v);
    }
    // Next edge: the surface ratio step, kept strictly inside (lo, hi); bisect when it is not.
    double next = v * std::sqrt(static_cast<double>(std::max<std::size_t>(count, 1)) / target);
    if (count <= max_points) next = std::min(next, v * 0.999);  // fewer than asked: go finer
    if (!(next > lo && next < hi)) next = lo > 0 ? std::sqrt(lo * hi) : 0.5 * hi;
    if (lo > 0 && hi / lo < 1.0 + 1e-6) break;
    v = next;
  }
  if (voxel_size) *voxel_size = best;
  if (!detail::voxel_keys(cloud, origin, best, keyed))
    throw Error(Status::invalid_argument, "thin_to_count: internal grid overflow");
  return detail::nearest_to_voxel_centres(cloud, origin, best, keyed);
}

}  // namespace cadfit
