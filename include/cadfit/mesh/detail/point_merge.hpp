#pragma once
/// \file
/// Internal: greedy, order-preserving merging of points closer than a radius, through a spatial
/// hash whose table holds only point indices (the cell of a slot is recomputed from its first
/// point), so it allocates a fixed number of buffers and nothing per point.

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace cadfit::detail {

/// Marks `keep[i]` for the points that survive a greedy pass in index order: point i is kept
/// when no earlier kept point lies within distance `radius` (strictly less). The result does not
/// depend on anything but the input order. `radius` must be positive. O(N) expected.
inline std::vector<char> merge_close_points(const std::vector<Eigen::Vector3d>& points,
                                            double radius) {
  const std::size_t n = points.size();
  std::vector<char> keep(n, 1);
  if (n < 2) return keep;
  constexpr std::uint32_t empty = std::numeric_limits<std::uint32_t>::max();

  // Cell edge 2r: the points within r of x lie, per axis, in x's cell and in the one on the
  // side of the cell's centre that x is on, so 8 cells are enough.
  const double h = 2.0 * radius;
  Eigen::Vector3d origin = points[0];
  for (const auto& p : points) origin = origin.cwiseMin(p);
  using Cell = Eigen::Matrix<std::int64_t, 3, 1>;
  const auto cell_of = [&](const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = (p - origin) / h;
    return Cell(static_cast<std::int64_t>(std::floor(q.x())),
                static_cast<std::int64_t>(std::floor(q.y())),
                static_cast<std::int64_t>(std::floor(q.z())));
  };
  const auto hash_of = [](const Cell& c) {
    std::uint64_t x = static_cast<std::uint64_t>(c.x()) * 0x9E3779B97F4A7C15ull;
    x ^= static_cast<std::uint64_t>(c.y()) * 0xC2B2AE3D27D4EB4Full + (x << 6) + (x >> 2);
    x ^= static_cast<std::uint64_t>(c.z()) * 0x165667B19E3779F9ull + (x << 6) + (x >> 2);
    x ^= x >> 31;
    x *= 0xBF58476D1CE4E5B9ull;
    x ^= x >> 29;
    return x;
  };

  std::size_t table_size = 16;
  while (table_size < 2 * n) table_size *= 2;
  const std::uint64_t mask = table_size - 1;
  std::vector<std::uint32_t> table(table_size, empty);  // head point of a cell's chain
  std::vector<std::uint32_t> next(n, empty);            // chain of kept points per cell
  const double r2 = radius * radius;

  // Slot holding `c`, or the empty slot where it would go.
  const auto find_slot = [&](const Cell& c) {
    std::uint64_t s = hash_of(c) & mask;
    while (table[s] != empty && cell_of(points[table[s]]) != c) s = (s + 1) & mask;
    return s;
  };

  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d& p = points[i];
    const Eigen::Vector3d q = (p - origin) / h;
    const Cell c = cell_of(p);
    Cell step;
    for (int k = 0; k < 3; ++k) step(k) = (q(k) - std::floor(q(k)) < 0.5) ? -1 : 1;
    bool close = false;
    for (int corner = 0; corner < 8 && !close; ++corner) {
      const Cell nc(c.x() + ((corner & 1) ? step.x() : 0), c.y() + ((corner & 2) ? step.y() : 0),
                    c.z() + ((corner & 4) ? step.z() : 0));
      const std::uint64_t s = find_slot(nc);
      for (std::uint32_t j = table[s]; j != empty; j = next[j]) {
        if ((points[j] - p).squaredNorm() < r2) {
          close = true;
          break;
        }
      }
    }
    if (close) {
      keep[i] = 0;
      continue;
    }
    const std::uint64_t s = find_slot(c);
    next[i] = table[s];
    table[s] = static_cast<std::uint32_t>(i);
  }
  return keep;
}

}  // namespace cadfit::detail
