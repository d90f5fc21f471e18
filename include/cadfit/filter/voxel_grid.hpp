#pragma once
/// \file
/// Voxel-grid down-sampling: one point per occupied voxel, the centroid of the points in it.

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
  std::size_t voxels = 0;
  for (std::size_t i = 0; i < n; ++i)
    voxels += (i == 0 || keyed[i].first != keyed[i - 1].first) ? 1 : 0;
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

}  // namespace cadfit
