#pragma once
/// \file
/// Morton (Z-order) ordering of 3-D points: sorting queries along the curve makes consecutive
/// kd-tree queries land near each other, so the tree's nodes stay in cache (ICP's source and the
/// truncated CPD Gauss transform's fixed points both use it). Internal.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>

namespace cadfit::detail {

/// Spreads the low 21 bits of `v` so that two zero bits separate each (Morton interleave).
inline std::uint64_t morton_spread_bits(std::uint64_t v) {
  v &= 0x1fffff;
  v = (v | v << 32) & 0x1f00000000ffffULL;
  v = (v | v << 16) & 0x1f0000ff0000ffULL;
  v = (v | v << 8) & 0x100f00f00f00f00fULL;
  v = (v | v << 4) & 0x10c30c30c30c30c3ULL;
  v = (v | v << 2) & 0x1249249249249249ULL;
  return v;
}

/// Fills `order` with (Morton key, column index) of the columns of `P`, keys on a 2^21 grid over
/// their bounding box, sorted (ties by index, so the order is a pure function of the points; a
/// set with no extent keeps its order). Reuses `order`'s storage. O(N log N).
inline void morton_order(const Eigen::Matrix3Xd& P,
                         std::vector<std::pair<std::uint64_t, Eigen::Index>>& order) {
  const Eigen::Index n = P.cols();
  order.resize(static_cast<std::size_t>(n));
  if (n == 0) return;
  const Eigen::Vector3d lo = P.rowwise().minCoeff();
  const double span = (P.rowwise().maxCoeff() - lo).maxCoeff();
  const double q = span > 0.0 ? static_cast<double>((1u << 21) - 1) / span : 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    std::uint64_t key = 0;
    for (int k = 0; k < 3; ++k)
      key |= morton_spread_bits(static_cast<std::uint64_t>((P(k, i) - lo(k)) * q)) << k;
    order[static_cast<std::size_t>(i)] = {key, i};
  }
  std::sort(order.begin(), order.end());
}

}  // namespace cadfit::detail
