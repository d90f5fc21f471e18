#pragma once
/// \file
/// `select_points`: the sub-cloud at given indices (points and, when present, normals). The
/// common last step of every index-producing filter.

#include <concepts>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// The points (and normals, when the cloud has them) at `indices`, in that order, as a
/// `Cloud<S>`. Throws `Error(invalid_argument)` for an index out of range. O(|indices|).
template <PointCloud C, std::floating_point S = cloud_scalar_t<C>>
[[nodiscard]] Cloud<S> select_points(const C& cloud, const std::vector<std::uint32_t>& indices) {
  const std::size_t n = point_count(cloud);
  Cloud<S> out;
  out.points.resize(3, static_cast<Eigen::Index>(indices.size()));
  for (std::size_t k = 0; k < indices.size(); ++k) {
    if (indices[k] >= n)
      throw Error(Status::invalid_argument, "select_points: index " + std::to_string(indices[k]) +
                                                " >= cloud size " + std::to_string(n));
    out.points.col(static_cast<Eigen::Index>(k)) = point_at(cloud, indices[k]).template cast<S>();
  }
  if constexpr (NormalCloud<C>) {
    if (has_normals(cloud)) {
      out.normals.resize(3, static_cast<Eigen::Index>(indices.size()));
      for (std::size_t k = 0; k < indices.size(); ++k)
        out.normals.col(static_cast<Eigen::Index>(k)) =
            normal_at(cloud, indices[k]).template cast<S>();
    }
  }
  return out;
}

}  // namespace cadfit
