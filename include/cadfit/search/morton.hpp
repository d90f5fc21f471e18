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

/// Fills `order` with (Morton key, index) of the `n` points `point(i)` (each convertible to
/// `Eigen::Vector3d`), keys on a 2^21 grid over their bounding box, sorted (ties by index, so the
/// order is a pure function of the points; a set with no extent keeps its order). Reads the
/// points twice and stores nothing of them (ICP orders a cloud this way without copying it
/// first). Reuses `order`'s storage. O(N log N).
template <class PointAt>
void morton_order(Eigen::Index n, const PointAt& point,
                  std::vector<std::pair<std::uint64_t, Eigen::Index>>& order) {
  order.resize(static_cast<std::size_t>(n));
  if (n == 0) return;
  Eigen::Vector3d lo = point(Eigen::Index{0});
  Eigen::Vector3d hi = lo;
  for (Eigen::Index i = 1; i < n; ++i) {
    const Eigen::Vector3d p = point(i);
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const double span = (hi - lo).maxCoeff();
  const double q = span > 0.0 ? static_cast<double>((1u << 21) - 1) / span : 0.0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d p = point(i);
    std::uint64_t key = 0;
    for (int k = 0; k < 3; ++k)
      key |= morton_spread_bits(static_cast<std::uint64_t>((p(k) - lo(k)) * q)) << k;
    order[static_cast<std::size_t>(i)] = {key, i};
  }
  std::sort(order.begin(), order.end());
}

/// The same order of the columns of `P`. O(N log N).
inline void morton_order(const Eigen::Matrix3Xd& P,
                         std::vector<std::pair<std::uint64_t, Eigen::Index>>& order) {
  morton_order(
      P.cols(), [&P](Eigen::Index i) -> Eigen::Vector3d { return P.col(i); }, order);
}

}  // namespace cadfit::detail
