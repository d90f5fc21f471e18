#pragma once
/// \file
/// Internal: greedy, order-preserving merging of points closer than a radius. `PointMerger`
/// takes the points one at a time (so a caller can write the survivors straight into its
/// output), keeps the survivors in a flat open-addressing hash grid whose slots hold the packed
/// cell key and the head of the cell's chain, and allocates only buffers that grow with the
/// number of kept points.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

namespace cadfit::detail {

/// Greedy merge in insertion order: `insert(p)` returns true (and keeps p) when no kept point
/// lies within distance `radius` (strictly less) of p. The outcome depends only on the points
/// and their order, never on the cell size or the box (those only affect speed), provided every
/// point lies in the box [lo, hi] given at construction (up to a few cells of slack).
class PointMerger {
 public:
  /// `radius` > 0; `cell_hint` a cell edge the caller expects to be efficient (the cell edge is
  /// max(2·radius, cell_hint, extent/2^20)); `expected` the expected number of kept points and
  /// `expected_cells` that of occupied cells (the table grows past it when needed).
  PointMerger(const Eigen::Vector3d& lo, const Eigen::Vector3d& hi, double radius, double cell_hint,
              std::size_t expected, std::size_t expected_cells)
      : r2_(radius * radius) {
    const double extent = (hi - lo).maxCoeff();
    h_ = std::max({2.0 * radius, cell_hint, extent / static_cast<double>(1 << 20)});
    rh_ = radius / h_ + 1e-6;
    origin_ = lo - Eigen::Vector3d::Constant(4.0 * h_);  // keeps every cell index ≥ 1
    std::size_t size = 64;
    while (size < 2 * expected_cells) size *= 2;
    table_.assign(size, Slot{});
    points_.reserve(expected);
    next_.reserve(expected);
  }

  /// Keeps p unless a kept point lies within `radius`; returns whether p was kept.
  bool insert(const Eigen::Vector3d& p) {
    const Eigen::Vector3d q = (p - origin_) / h_;
    // The kept points within r of p lie, per axis, in the cells that [q − r/h, q + r/h] meets
    // (widened by 1e-6 cell for the rounding of q): one cell per axis unless p is within r of a
    // cell face, so most queries probe a single cell.
    std::int64_t c[3], lo[3], hi[3];
    for (int k = 0; k < 3; ++k) {
      c[k] = cell(q(k));
      lo[k] = cell(q(k) - rh_);
      hi[k] = cell(q(k) + rh_);
    }
    for (std::int64_t z = lo[2]; z <= hi[2]; ++z)
      for (std::int64_t y = lo[1]; y <= hi[1]; ++y)
        for (std::int64_t x = lo[0]; x <= hi[0]; ++x) {
          const Slot& s = table_[find(pack(x, y, z))];
          for (std::uint32_t j = s.head; j != empty_index; j = next_[j])
            if ((points_[j] - p).squaredNorm() < r2_) return false;
        }
    if (2 * (cells_ + 1) > table_.size()) grow();
    const auto i = static_cast<std::uint32_t>(points_.size());
    points_.push_back(p);
    Slot& s = table_[find(pack(c[0], c[1], c[2]))];
    if (s.key == empty_key) {
      s.key = pack(c[0], c[1], c[2]);
      ++cells_;
    }
    next_.push_back(s.head);
    s.head = i;
    return true;
  }

  /// Number of points kept so far.
  std::size_t size() const { return points_.size(); }

 private:
  static constexpr std::int64_t axis_max = std::int64_t(1) << 21;
  static constexpr std::uint64_t empty_key = std::numeric_limits<std::uint64_t>::max();
  static constexpr std::uint32_t empty_index = std::numeric_limits<std::uint32_t>::max();
  struct Slot {
    std::uint64_t key = empty_key;
    std::uint32_t head = empty_index;
  };

  static std::int64_t cell(double t) {
    return std::clamp<std::int64_t>(static_cast<std::int64_t>(std::floor(t)), 0, axis_max - 1);
  }
  static std::uint64_t pack(std::int64_t x, std::int64_t y, std::int64_t z) {
    return static_cast<std::uint64_t>(x) | (static_cast<std::uint64_t>(y) << 21) |
           (static_cast<std::uint64_t>(z) << 42);
  }
  static std::uint64_t hash(std::uint64_t x) {
    x ^= x >> 31;
    x *= 0xBF58476D1CE4E5B9ull;
    x ^= x >> 29;
    x *= 0x94D049BB133111EBull;
    x ^= x >> 32;
    return x;
  }
  /// Slot holding `key`, or the empty slot where it would go. The probe starts in a group of 8
  /// slots shared by a 2×2×2 block of cells, so that neighbouring cells (the 8 of a query, and
  /// those of the next point) sit in the same cache lines.
  std::size_t find(std::uint64_t key) const {
    const std::size_t mask = table_.size() - 1;
    constexpr std::uint64_t low = 1 | (std::uint64_t(1) << 21) | (std::uint64_t(1) << 42);
    const std::uint64_t local = (key & 1) | ((key >> 20) & 2) | ((key >> 40) & 4);
    std::size_t s = ((hash(key & ~low) << 3) | local) & mask;
    while (table_[s].key != key && table_[s].key != empty_key) s = (s + 1) & mask;
    return s;
  }
  void grow() {
    std::vector<Slot> old(table_.size() * 2);
    old.swap(table_);
    for (const Slot& s : old)
      if (s.key != empty_key) table_[find(s.key)] = s;
  }

  double r2_;
  double h_ = 0.0;
  double rh_ = 0.0;  ///< radius in cell units, plus slack for rounding
  Eigen::Vector3d origin_;
  std::vector<Slot> table_;
  std::vector<Eigen::Vector3d> points_;
  std::vector<std::uint32_t> next_;
  std::size_t cells_ = 0;
};

/// Marks `keep[i]` for the points that survive a greedy pass in index order: point i is kept
/// when no earlier kept point lies within distance `radius` (strictly less). The result does not
/// depend on anything but the input order. `radius` must be positive. O(N) expected.
inline std::vector<char> merge_close_points(const std::vector<Eigen::Vector3d>& points,
                                            double radius) {
  std::vector<char> keep(points.size(), 1);
  if (points.size() < 2) return keep;
  Eigen::Vector3d lo = points[0], hi = points[0];
  for (const auto& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  PointMerger merger(lo, hi, radius, 0.0, points.size(), points.size());
  for (std::size_t i = 0; i < points.size(); ++i) keep[i] = merger.insert(points[i]) ? 1 : 0;
  return keep;
}

}  // namespace cadfit::detail
