#pragma once
/// \file
/// `CellIndex<S>`: exact nearest-point queries into a fixed cloud through a regular grid of
/// precomputed candidate lists, with a kd-tree behind it for the queries the grid does not cover.
///
/// A cloud that is searched many times and never changes (a library model's samples, searched by
/// every start of every detection) can pay once for the work a kd-tree does per query. The grid
/// spans the cloud's bounding box and `CellIndexOptions::reach` cells around it; each cell near
/// the cloud keeps every point that can be the nearest of ANY query inside the cell. With B the
/// cell (a box) and p° the point, among the cell centre's 8 nearest, whose farthest distance R to
/// B is least, a query q in B has |q − p°| ≤ R, so its nearest point p_q has |q − p_q| ≤ R and
/// lies within R of B: the candidates are the points whose distance to B is at most R (found by
/// a kd-tree radius query at build time, with a margin that round-off cannot cross). A query in
/// such a cell scans its candidates (brute force, exact); a query outside the grid, in a cell
/// farther than `reach` cells from every point, or in a cell whose list would exceed
/// `CellIndexOptions::max_candidates`, asks the kd-tree.
///
/// Answers: the nearest point by the squared distance summed as nanoflann's L2 metric sums it
/// (`detail::kd_squared_distance`, so distances have a kd-tree query's bits, and every answer is
/// the kd-tree's but for exact ties). Among points at exactly the same distance: the lowest index
/// when the grid answers, the kd-tree's pick (the first it visits) when the kd-tree does.
/// `nearest_within`'s bound and fallback and `any_within` mean what they mean for `KdTree`.
/// The kd-tree answers `knn` and `radius`.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <tuple>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/search/index.hpp"
#include "cadfit/search/kdtree.hpp"
#include "cadfit/search/morton.hpp"

namespace cadfit {

/// How a `CellIndex` lays out its grid.
struct CellIndexOptions {
  /// Cell edge in units of the cloud's sample spacing (the median distance of a point to its
  /// nearest other point, from up to 256 points): more candidates a cell when larger, more cells
  /// when smaller (1.5 measured on the RGB-D demo's models: about 14 candidates a query, 90% of
  /// the queries near the surface answered by the grid).
  double cell_spacings = 1.5;
  /// Cells within this many cells (in x, y and z) of a cell that holds a point keep a list;
  /// queries farther from the cloud go to the kd-tree (their lists would be long). At most 8.
  /// 3 (with `max_candidates` 128) by measurement: scale-ICP's starts query the hollow inside of
  /// a cup and points off its surface, which reach 1 (and 32) left to the kd-tree.
  /// `BM_RgbdStartsGrid` (one model's 24 starts, 3,121 samples, 1 thread; reach, max_candidates:
  /// CPU, grid): 1, 32: 130 ms, 0.90 MB; 2, 32: 111 ms, 1.5 MB; 1, 64: 132 ms, 0.94 MB; 2, 64:
  /// 108 ms, 1.6 MB; 3, 128: 93 ms, 2.5 MB (grids of 32-bit lists; with 16-bit ones 0.93, 1.3,
  /// 0.95, 1.4 and 1.9 MB).
  int reach = 3;
  /// A cell with more candidates than this is left to the kd-tree (cells far from the cloud).
  std::size_t max_candidates = 128;
  /// The grid has at most this many cells (the cell edge grows until it fits, down to
  /// (1 + 2·reach)³ cells).
  std::size_t max_cells = std::size_t{1} << 17;
};

/// An exact nearest-point index over a fixed cloud, scalar `S`: a grid of candidate lists in
/// front of a `KdTree<S>` (see the file comment); models `SearchIndex`.
///
/// Memory: the kd-tree, plus 8 + sizeof(S) bytes a cell (where its list starts, its length and
/// its cover) and 2 bytes a candidate (an index; 4 for a cloud of more than 2¹⁶ points; the scan
/// reads the coordinates from the kd-tree's points); `memory_bytes()` reports the grid's share. The
/// lists lie in the Morton (Z) order of their cells, so the lists of cells near each other lie near
/// each other in memory (ICP's queries come in Morton order too: consecutive queries read nearby
/// lists). Build: one 8-nearest query a cell and one radius query a 2×2×2 block of cells (the
/// same lists as a radius query a cell). Thread safety: immutable once built, every query const
/// and safe to call concurrently. Movable; copies share nothing but the kd-tree (held by
/// `shared_ptr`).
template <std::floating_point S = double>
class CellIndex {
 public:
  using Scalar = S;                                      ///< float or double
  using Vector3 = Eigen::Matrix<S, 3, 1>;                ///< a query or indexed point
  using Matrix3X = Eigen::Matrix<S, 3, Eigen::Dynamic>;  ///< the indexed points, one a column
  using Tree = KdTree<S>;                                ///< the kd-tree behind the grid

  /// Builds the grid over the points of `tree` (shared, not copied). Throws `Error` with
  /// `invalid_argument` for a null tree or bad options (`cell_spacings`, `margin` not positive
  /// and finite, `max_cells` < 1).
  explicit CellIndex(std::shared_ptr<const Tree> tree, const CellIndexOptions& options = {})
      : tree_(std::move(tree)) {
    if (!tree_) throw Error(Status::invalid_argument, "CellIndex: null kd-tree");
    build(options);
  }

  /// Builds a kd-tree of `cloud` and the grid over it. Throws `Error` as `KdTree` does for an
  /// empty or non-finite cloud, and as the other constructor for bad options.
  template <PointCloud C>
  explicit CellIndex(const C& cloud, const CellIndexOptions& options = {})
      : CellIndex(std::make_shared<const Tree>(cloud), options) {}

  /// Number of indexed points.
  [[nodiscard]] std::size_t size() const noexcept { return tree_->size(); }
  /// The indexed points (3×N), in the order of the cloud the tree was built from.
  [[nodiscard]] const Matrix3X& points() const noexcept { return tree_->points(); }
  /// Indexed point `i`.
  [[nodiscard]] Vector3 point(std::size_t i) const { return tree_->point(i); }
  /// The kd-tree behind the grid.
  [[nodiscard]] const Tree& tree() const noexcept { return *tree_; }
  /// The shared kd-tree behind the grid.
  [[nodiscard]] const std::shared_ptr<const Tree>& shared_tree() const noexcept { return tree_; }

  /// Cells along x, y and z.
  [[nodiscard]] Eigen::Vector3i dims() const noexcept { return dims_.cast<int>(); }
  /// The grid's lowest corner: cell (i, j, k) spans origin() + cell_size()·[i, i+1)×[j, j+1)×[k,
  /// k+1).
  [[nodiscard]] const Vector3& origin() const noexcept { return origin_; }
  /// The cell edge (index units).
  [[nodiscard]] S cell_size() const noexcept { return cell_; }
  /// Candidates kept over all cells.
  [[nodiscard]] std::size_t candidate_count() const noexcept {
    return narrow_ ? narrow_entries_.size() : entries_.size();
  }
  /// Cells left to the kd-tree (too many candidates).
  [[nodiscard]] std::size_t overflow_cells() const noexcept { return overflow_; }
  /// Bytes of the grid (offsets and candidates), the kd-tree not counted.
  [[nodiscard]] std::size_t memory_bytes() const noexcept {
    return spans_.capacity() * sizeof(Span) + cover_squared_.capacity() * sizeof(S) +
           entries_.capacity() * sizeof(std::uint32_t) +
           narrow_entries_.capacity() * sizeof(std::uint16_t);
  }

  /// How many candidates a query at `q` scans, or −1 when the kd-tree answers it (outside the
  /// grid, or a cell left to the tree).
  [[nodiscard]] std::ptrdiff_t candidates_at(const Vector3& q) const {
    std::size_t c = 0;
    if (!cell_of(q, c)) return -1;
    return static_cast<std::ptrdiff_t>(spans_[c].count);
  }

  /// The squared cover of the cell holding `q`: every indexed point within this squared distance
  /// of `q` is one of the cell's candidates (so the nearest admitted candidate is the nearest
  /// admitted point when it lies within it); −1 when the kd-tree answers `q`.
  [[nodiscard]] S cover_squared_at(const Vector3& q) const {
    std::size_t c = 0;
    return cell_of(q, c) ? cover_squared_[c] : S(-1);
  }

  /// The nearest indexed point to `query` (exact; ties: see the file comment).
  [[nodiscard]] Neighbor<S> nearest(const Vector3& query) const {
    return nearest_within(query, 0, std::numeric_limits<S>::infinity());
  }

  /// The nearest point when one is strictly closer than `bound_squared`; otherwise
  /// `{fallback_index, bound_squared}` (as `KdTree::nearest_within`).
  [[nodiscard]] Neighbor<S> nearest_within(const Vector3& query, std::uint32_t fallback_index,
                                           S bound_squared) const {
    std::size_t c = 0;
    if (!cell_of(query, c)) return tree_->nearest_within(query, fallback_index, bound_squared);
    return scan_cell(c, query, fallback_index, bound_squared);
  }

  /// The nearest of the points `i` that `accept(i)` admits, strictly closer than
  /// `bound_squared`, else `{fallback_index, bound_squared}` (as `KdTree::nearest_accepted`):
  /// answered by the grid when the nearest of all points is admitted (then it is the nearest
  /// admitted one) or lies no nearer than the bound, or when the nearest admitted candidate of
  /// the cell (or the bound) lies within the cell's cover (`cover_squared_at`: every point that
  /// near is a candidate) and no other admitted candidate ties with it; else by the kd-tree,
  /// whose search then starts bounded by the nearest admitted candidate of the cell, when there
  /// is one (the same answer: the search still visits every point no farther than that
  /// candidate, in the same order, so it picks the same one; it only prunes what lies beyond).
  /// The grid's answer within the cover is the one the kd-tree would give.
  template <class Accept>
  [[nodiscard]] Neighbor<S> nearest_accepted(
      const Vector3& query, const Accept& accept, std::uint32_t fallback_index = 0,
      S bound_squared = std::numeric_limits<S>::infinity()) const {
    std::size_t c = 0;
    if (cell_of(query, c)) {
      Neighbor<S> admitted{fallback_index, bound_squared};
      bool tied = false;
      const Neighbor<S> best =
          scan_cell_admitted(c, query, accept, fallback_index, bound_squared, admitted, &tied);
      if (!(best.squared_distance < bound_squared) || accept(best.index)) return best;
      // the cell's list holds every point within its cover of the query: no admitted point
      // outside it is as near (without an exact tie among the candidates, the kd-tree's answer)
      if (admitted.squared_distance <= cover_squared_[c] &&
          !(tied && admitted.squared_distance < bound_squared))
        return admitted;
      if (admitted.squared_distance < bound_squared) {
        // strictly closer than the bound just above it: that candidate or one no farther
        Neighbor<S> nb = tree_->nearest_accepted(
            query, accept, admitted.index,
            std::nextafter(admitted.squared_distance, std::numeric_limits<S>::infinity()));
        if (nb.index == admitted.index) nb.squared_distance = admitted.squared_distance;
        return nb;
      }
    }
    return tree_->nearest_accepted(query, accept, fallback_index, bound_squared);
  }

  /// `KdTree::nearest_near_accepted` (`candidate`, admitted, at squared distance
  /// `bound_squared` from `query`): the grid's answer as `nearest_accepted`'s (within the cover,
  /// the nearest admitted candidate, or `candidate` when none is strictly nearer, whatever the
  /// ties: the kd-tree, asked from it, keeps it), else the kd-tree's `nearest_near_accepted`,
  /// from the nearest admitted candidate of the cell when it is nearer than `candidate` (exact
  /// either way; the same answer but for exact ties).
  template <class Accept>
  [[nodiscard]] Neighbor<S> nearest_near_accepted(const Vector3& query, const Accept& accept,
                                                  std::uint32_t candidate, S bound_squared) const {
    std::size_t c = 0;
    if (cell_of(query, c)) {
      Neighbor<S> admitted{candidate, bound_squared};
      const Neighbor<S> best =
          scan_cell_admitted(c, query, accept, candidate, bound_squared, admitted, nullptr);
      if (!(best.squared_distance < bound_squared) || accept(best.index)) return best;
      // as in `nearest_accepted`: within the cell's cover the nearest admitted candidate (or
      // `candidate`, when none is nearer) is the answer; the kd-tree, asked from it, keeps it
      if (admitted.squared_distance <= cover_squared_[c]) return admitted;
      return tree_->nearest_near_accepted(query, accept, admitted.index, admitted.squared_distance);
    }
    return tree_->nearest_near_accepted(query, accept, candidate, bound_squared);
  }

  /// Whether some indexed point lies within squared distance `radius_squared` of `query`
  /// (distance² ≤ `radius_squared`; false for a negative or NaN one), as `KdTree::any_within`.
  [[nodiscard]] bool any_within(const Vector3& query, S radius_squared) const {
    if (!(radius_squared >= S(0))) return false;
    std::size_t c = 0;
    if (!cell_of(query, c)) return tree_->any_within(query, radius_squared);
    return with_list(c, [&](const auto* e, const auto* end) {
      const S* p = points().data();
      for (; e != end; ++e)
        if (squared_distance(query, p + 3 * std::size_t{*e}) <= radius_squared) return true;
      return false;  // the nearest point is a candidate, and none is within the radius
    });
  }

  /// The `k` nearest points (the kd-tree's `knn`).
  std::size_t knn(const Vector3& query, std::size_t k, Neighbor<S>* out) const {
    return tree_->knn(query, k, out);
  }

  /// Every point strictly within `radius` of `query`, sorted (the kd-tree's `radius`).
  void radius(const Vector3& query, S radius, std::vector<Neighbor<S>>& out) const {
    tree_->radius(query, radius, out);
  }

 private:
  /// A cell's list: entries [begin, begin + count); count 0: no list (the kd-tree answers; a
  /// cell with a list has at least the centre's nearest point).
  struct Span {
    std::uint32_t begin = 0;  ///< where the list starts in `entries_`
    std::uint32_t count = 0;  ///< its length
  };

  std::shared_ptr<const Tree> tree_;
  Vector3 origin_ = Vector3::Zero();  ///< the grid's lowest corner
  S cell_ = S(1);                     ///< cell edge
  S inv_cell_ = S(1);                 ///< 1 / cell edge
  Eigen::Matrix<std::size_t, 3, 1> dims_ = Eigen::Matrix<std::size_t, 3, 1>::Zero();
  std::vector<Span> spans_;             ///< per cell: its list in `entries_` or `narrow_entries_`
  std::vector<std::uint32_t> entries_;  ///< the lists, cells in Morton order, each by index
  /// `entries_` in 16 bits, for a cloud of at most 2¹⁶ points (then `entries_` is empty): half
  /// the bytes for the scans to read.
  std::vector<std::uint16_t> narrow_entries_;
  bool narrow_ = false;  ///< whether the lists are `narrow_entries_`
  /// Per cell with a list: R², R the cover of the build (every point within R of a query in the
  /// cell is one of its candidates; the margin of the lists lies beyond it).
  std::vector<S> cover_squared_;
  std::size_t overflow_ = 0;

  /// |q − p|² summed as nanoflann's L2 metric sums it (x, then y, then z, from 0): the bits a
  /// kd-tree query reports. `p`: a point's three coordinates.
  [[nodiscard]] static S squared_distance(const Vector3& q, const S* p) {
    S r = S(0);
    const S dx = q(0) - p[0];
    r += dx * dx;
    const S dy = q(1) - p[1];
    r += dy * dy;
    const S dz = q(2) - p[2];
    r += dz * dz;
    return r;
  }

  /// The nearest of cell `c`'s candidates strictly closer than `bound_squared` (ties: the lowest
  /// index), else `{fallback_index, bound_squared}`.
  [[nodiscard]] Neighbor<S> scan_cell(std::size_t c, const Vector3& query,
                                      std::uint32_t fallback_index, S bound_squared) const {
    return with_list(c, [&](const auto* e, const auto* end) {
      Neighbor<S> best{fallback_index, bound_squared};
      const S* p = points().data();
      for (; e != end; ++e) {
        const std::uint32_t j = *e;
        const S d2 = squared_distance(query, p + 3 * std::size_t{j});
        if (d2 < best.squared_distance) best = {j, d2};
      }
      return best;
    });
  }

  /// `f(begin, end)` over cell `c`'s list (pointers to its 16- or 32-bit entries).
  template <class F>
  [[nodiscard]] decltype(auto) with_list(std::size_t c, F&& f) const {
    const Span sp = spans_[c];
    if (narrow_) {
      const std::uint16_t* e = narrow_entries_.data() + sp.begin;
      return f(e, e + sp.count);
    }
    const std::uint32_t* e = entries_.data() + sp.begin;
    return f(e, e + sp.count);
  }

  /// `scan_cell`, and the nearest of the candidates that `accept` admits strictly closer than
  /// `admitted.squared_distance` into `admitted` (unchanged when none is). With `tied` given:
  /// whether another admitted candidate lies at exactly the distance `admitted` ends at.
  template <class Accept>
  [[nodiscard]] Neighbor<S> scan_cell_admitted(std::size_t c, const Vector3& query,
                                               const Accept& accept, std::uint32_t fallback_index,
                                               S bound_squared, Neighbor<S>& admitted,
                                               bool* tied) const {
    return with_list(c, [&](const auto* e, const auto* end) {
      Neighbor<S> best{fallback_index, bound_squared};
      const S* p = points().data();
      bool tie = false;
      for (; e != end; ++e) {
        const std::uint32_t j = *e;
        const S d2 = squared_distance(query, p + 3 * std::size_t{j});
        if (d2 < best.squared_distance) best = {j, d2};
        if (d2 <= admitted.squared_distance && accept(j)) {
          tie = d2 == admitted.squared_distance;
          if (!tie) admitted = {j, d2};
        }
      }
      if (tied) *tied = tie;
      return best;
    });
  }

  /// The cell holding `q` when it lies in the grid and the cell has a list.
  [[nodiscard]] bool cell_of(const Vector3& q, std::size_t& c) const {
    return locate(q, c) && spans_[c].count != 0;
  }
  /// The cell holding `q` when it lies in the grid.
  [[nodiscard]] bool locate(const Vector3& q, std::size_t& c) const {
    std::size_t at[3];
    for (int k = 0; k < 3; ++k) {
      const S t = (q(k) - origin_(k)) * inv_cell_;
      if (!(t >= S(0) && t < static_cast<S>(dims_(k)))) return false;  // NaN too
      at[k] = std::min(static_cast<std::size_t>(t), dims_(k) - 1);
    }
    c = (at[2] * dims_(1) + at[1]) * dims_(0) + at[0];
    return true;
  }

  /// The largest distance from `p` to a point of the box [lo, hi].
  [[nodiscard]] static S far_to_box(const Vector3& p, const Vector3& lo, const Vector3& hi) {
    S r = S(0);
    for (int k = 0; k < 3; ++k) {
      const S d = std::max(std::abs(p(k) - lo(k)), std::abs(p(k) - hi(k)));
      r += d * d;
    }
    return std::sqrt(r);
  }
  /// The squared distance from `p` to the box [lo, hi] (0 inside).
  [[nodiscard]] static S near_to_box_squared(const Vector3& p, const Vector3& lo,
                                             const Vector3& hi) {
    S r = S(0);
    for (int k = 0; k < 3; ++k) {
      const S d = std::max(std::max(lo(k) - p(k), p(k) - hi(k)), S(0));
      r += d * d;
    }
    return r;
  }
  /// Whether the distance from `p` to the box [lo, hi], √`near_to_box_squared` rounded, exceeds
  /// `R` (`R_squared_lo`, `R_squared_hi`: R² times 1 ∓ 4ε, between which the square root
  /// decides; outside them the squared distance does: √ is correctly rounded and monotone, so
  /// r ≤ R²(1 − 4ε) gives √r ≤ R(1 − ε) < R and r > R²(1 + 4ε) gives √r > R).
  [[nodiscard]] static bool beyond_box(const Vector3& p, const Vector3& lo, const Vector3& hi, S R,
                                       S R_squared_lo, S R_squared_hi) {
    const S r = near_to_box_squared(p, lo, hi);
    if (r <= R_squared_lo) return false;
    if (r > R_squared_hi) return true;
    return std::sqrt(r) > R;
  }

  /// The median distance to the nearest other point (duplicates skipped) of up to 256 points (0
  /// when they all coincide with another).
  [[nodiscard]] S sample_spacing() const {
    const std::size_t n = size();
    if (n < 2) return S(0);
    const std::size_t m = std::min<std::size_t>(n, 256);
    std::vector<S> d;
    d.reserve(m);
    Neighbor<S> nb[2];
    for (std::size_t k = 0; k < m; ++k) {
      const std::size_t i = k * n / m;
      if (tree_->knn(point(i), 2, nb) == 2 && nb[1].squared_distance > S(0))
        d.push_back(std::sqrt(nb[1].squared_distance));
    }
    if (d.empty()) return S(0);
    std::nth_element(d.begin(), d.begin() + static_cast<std::ptrdiff_t>(d.size() / 2), d.end());
    return d[d.size() / 2];
  }

  void build(const CellIndexOptions& o) {
    if (!(o.cell_spacings > 0.0) || !std::isfinite(o.cell_spacings) || o.max_cells < 1 ||
        o.reach < 0 || o.reach > 8)
      throw Error(Status::invalid_argument,
                  "CellIndex: cell_spacings must be positive and finite, max_cells at least 1 "
                  "and reach in [0, 8]");
    const Matrix3X& p = points();
    const Vector3 lo = p.rowwise().minCoeff(), hi = p.rowwise().maxCoeff();
    const S spacing = sample_spacing();
    // A cloud of one point, or of one point repeated: cells of its own size scale
    S cell = spacing > S(0) ? static_cast<S>(o.cell_spacings) * spacing
                            : std::max((hi - lo).norm(), std::max(S(1), lo.cwiseAbs().maxCoeff()));
    const auto reach = static_cast<std::size_t>(o.reach);
    const auto cells_for = [&](S edge) {
      Eigen::Matrix<std::size_t, 3, 1> d;
      double total = 1.0;
      for (int k = 0; k < 3; ++k) {
        d(k) = static_cast<std::size_t>(std::floor((hi(k) - lo(k)) / edge)) + 1 + 2 * reach;
        total *= static_cast<double>(d(k));
      }
      return std::pair{d, total};
    };
    auto [d, total] = cells_for(cell);
    // (no fewer than 1 + 2·reach cells along an axis, however few `max_cells` asks for)
    const auto least = static_cast<std::size_t>(1 + 2 * reach);
    while (total > static_cast<double>(o.max_cells) &&
           (d(0) > least || d(1) > least || d(2) > least)) {
      cell *= S(1.25);
      std::tie(d, total) = cells_for(cell);
    }
    dims_ = d;
    cell_ = cell;
    inv_cell_ = S(1) / cell;
    for (int k = 0; k < 3; ++k)  // the box centred in the grid
      origin_(k) = S(0.5) * (lo(k) + hi(k)) - S(0.5) * cell * static_cast<S>(dims_(k));
    const std::size_t n_cells = dims_(0) * dims_(1) * dims_(2);
    // The cells within `reach` cells of a cell holding a point get a list; the others (farther
    // from the cloud, where lists grow long) are left to the kd-tree.
    std::vector<std::uint8_t> occupied(n_cells, 0);
    for (Eigen::Index i = 0; i < p.cols(); ++i) {
      std::size_t c = 0;
      if (locate(p.col(i), c)) occupied[c] = 1;
    }
    std::vector<std::uint8_t> overflow_flag(n_cells, 1);  // per cell: 1 when left to the tree
    const auto id = [&](std::size_t x, std::size_t y, std::size_t z) {
      return (z * dims_(1) + y) * dims_(0) + x;
    };
    for (std::size_t z = 0; z < dims_(2); ++z)
      for (std::size_t y = 0; y < dims_(1); ++y)
        for (std::size_t x = 0; x < dims_(0); ++x) {
          if (!occupied[id(x, y, z)]) continue;
          for (std::size_t zz = z - std::min(z, reach); zz <= std::min(z + reach, dims_(2) - 1);
               ++zz)
            for (std::size_t yy = y - std::min(y, reach); yy <= std::min(y + reach, dims_(1) - 1);
                 ++yy)
              for (std::size_t xx = x - std::min(x, reach); xx <= std::min(x + reach, dims_(0) - 1);
                   ++xx)
                overflow_flag[id(xx, yy, zz)] = 0;
        }
    const S h = S(0.5) * std::sqrt(S(3)) * cell;  // half diagonal
    spans_.assign(n_cells, Span{});
    cover_squared_.assign(n_cells, S(0));
    // the cells with a list, in Morton order of their (x, y, z): the order of their lists
    std::vector<std::pair<std::uint64_t, std::size_t>> order;
    for (std::size_t z = 0, c = 0; z < dims_(2); ++z)
      for (std::size_t y = 0; y < dims_(1); ++y)
        for (std::size_t x = 0; x < dims_(0); ++x, ++c)
          if (!overflow_flag[c])
            order.emplace_back(detail::morton_spread_bits(x) | detail::morton_spread_bits(y) << 1 |
                                   detail::morton_spread_bits(z) << 2,
                               c);
    std::sort(order.begin(), order.end());
    // The cells are listed in blocks of 2×2×2 (the cells of one block are consecutive in
    // Morton order): per cell its cover R (from the centre's nearest points, as the file comment
    // says), then one radius query per block around the block's centre, wide enough to hold
    // every cell's ball of radius R + h, whose points, sorted by index once, each cell filters
    // by the two tests a query per cell would apply (within R + h of the centre, squared as
    // nanoflann sums it, and not beyond R from the box): the lists of one query per cell,
    // already in ascending index order.
    std::vector<Neighbor<S>> found;
    std::vector<std::uint32_t> block_ids;
    constexpr std::size_t probe = 8;
    constexpr int block_shift = 3;  // 2×2×2 cells a block
    Neighbor<S> probe_found[probe];
    struct CellCover {
      std::size_t c;
      Vector3 centre, box_lo, box_hi;
      S R, ball_squared, R_squared_lo, R_squared_hi;
    };
    CellCover block[std::size_t{1} << block_shift];
    for (std::size_t first = 0; first < order.size();) {
      std::size_t last = first + 1;
      while (last < order.size() &&
             order[last].first >> block_shift == order[first].first >> block_shift)
        ++last;
      const std::size_t in_block = last - first;
      Vector3 block_lo = Vector3::Constant(std::numeric_limits<S>::infinity());
      Vector3 block_hi = -block_lo;
      for (std::size_t b = 0; b < in_block; ++b) {
        CellCover& cc = block[b];
        cc.c = order[first + b].second;
        const std::size_t c = cc.c;
        const std::size_t x = c % dims_(0), y = c / dims_(0) % dims_(1),
                          z = c / dims_(0) / dims_(1);
        cc.centre =
            origin_ +
            cell *
                (Vector3(static_cast<S>(x), static_cast<S>(y), static_cast<S>(z)).array() + S(0.5))
                    .matrix();
        // R: the least, over the centre's nearest points, of a point's farthest distance to
        // the cell box; a query in the cell is within R of that point, so its nearest point
        // lies within R of it, i.e. at most R from the box: the candidates are the points
        // whose distance to the box is at most R (found among those within R + h of the
        // centre), with a margin that the round-off of the distances and of the query's cell
        // lookup cannot cross
        cc.box_lo = cc.centre.array() - S(0.5) * cell;
        cc.box_hi = cc.centre.array() + S(0.5) * cell;
        const std::size_t k = tree_->knn(cc.centre, probe, probe_found);
        S R = std::numeric_limits<S>::infinity();
        for (std::size_t j = 0; j < k; ++j)
          R = std::min(R, far_to_box(point(probe_found[j].index), cc.box_lo, cc.box_hi));
        cover_squared_[c] = R * R;
        R += S(1e-6) * cell +
             S(8) * std::numeric_limits<S>::epsilon() * (R + h + cc.centre.cwiseAbs().sum());
        cc.R = R;
        // the ball of a radius query of R + h about the centre (`KdTree::radius`: squared
        // distance < (R + h)²)
        cc.ball_squared = (R + h) * (R + h);
        // (where R² is subnormal, its relative round-off is unbounded: the square roots decide)
        const S eps4 = S(4) * std::numeric_limits<S>::epsilon();
        const bool normal = R * R >= S(16) * std::numeric_limits<S>::min();
        cc.R_squared_lo = normal ? R * R * (S(1) - eps4) : S(-1);
        cc.R_squared_hi = normal ? R * R * (S(1) + eps4) : std::numeric_limits<S>::infinity();
        block_lo = block_lo.cwiseMin(cc.box_lo);
        block_hi = block_hi.cwiseMax(cc.box_hi);
      }
      // One query holding every cell's ball: radius max(R + h + |centre − block centre|),
      // widened far beyond the round-off of the distances (relative 1e-9)
      const Vector3 block_centre = S(0.5) * (block_lo + block_hi);
      S reach_block = S(0);
      for (std::size_t b = 0; b < in_block; ++b)
        reach_block =
            std::max(reach_block, block[b].R + h + (block[b].centre - block_centre).norm());
      reach_block = reach_block * (S(1) + S(1e-9)) + S(1e-9) * cell;
      tree_->radius(block_centre, reach_block, found, false);
      block_ids.clear();
      for (const Neighbor<S>& f : found) block_ids.push_back(f.index);
      std::sort(block_ids.begin(), block_ids.end());  // ascending: ties go to the lowest index
      const S* pts = points().data();
      for (std::size_t b = 0; b < in_block; ++b) {
        const CellCover& cc = block[b];
        const std::size_t begin = entries_.size();  // the list is appended in place
        for (const std::uint32_t j : block_ids) {
          const S* pj = pts + 3 * std::size_t{j};
          if (!(squared_distance(cc.centre, pj) < cc.ball_squared)) continue;
          const Vector3 pv(pj[0], pj[1], pj[2]);
          if (beyond_box(pv, cc.box_lo, cc.box_hi, cc.R, cc.R_squared_lo, cc.R_squared_hi))
            continue;
          entries_.push_back(j);
        }
        const std::size_t count = entries_.size() - begin;
        if (count > o.max_candidates) {  // left to the kd-tree
          entries_.resize(begin);
          continue;
        }
        if (entries_.size() >= std::numeric_limits<std::uint32_t>::max())
          throw Error(Status::invalid_argument, "CellIndex: more than 2^32-1 candidates");
        spans_[cc.c] = {static_cast<std::uint32_t>(begin), static_cast<std::uint32_t>(count)};
      }
      first = last;
    }
    if (size() <= std::size_t{1} << 16) {
      narrow_entries_.assign(entries_.begin(), entries_.end());
      std::vector<std::uint32_t>().swap(entries_);  // (its storage freed)
      narrow_ = true;
    } else {
      entries_.shrink_to_fit();
    }
    overflow_ = static_cast<std::size_t>(
        std::count_if(spans_.begin(), spans_.end(), [](const Span& sp) { return sp.count == 0; }));
  }
};

template <PointCloud C>
CellIndex(const C&, const CellIndexOptions& = {}) -> CellIndex<cloud_scalar_t<C>>;

/// `CellIndex<S>` as a `SearchIndex`: every query forwards to the member of the same name.
template <std::floating_point S>
struct search_index_traits<CellIndex<S>> : member_search_index_traits<CellIndex<S>, S> {};

static_assert(SearchIndex<CellIndex<double>>);
static_assert(SearchIndex<CellIndex<float>>);

}  // namespace cadfit
