#pragma once
/// \file
/// `KdTree<S>`: a 3-D kd-tree over any `PointCloud`, backed by nanoflann.
///
/// The tree owns a contiguous 3×N copy of the points, so it does not depend on the lifetime or
/// layout of the cloud it was built from, and queries read coordinates straight from that copy
/// (the adaptor costs nothing over raw nanoflann). A built tree is immutable: every query is
/// `const` and safe to call from many threads at once.
///
/// Works with nanoflann 1.4.x (Debian 12: `SearchParams`, `std::pair` results; 1.4.3 reports
/// itself as 0x142), 1.5 (`SearchParameters`, `ResultItem`), 1.6 (result sets need `sort()`) and
/// 1.7 to 1.12 (result sets name their `DistanceType` and `IndexType`); CI builds against 1.4.3,
/// 1.5.5, 1.6.3 and 1.12.1. cadfit never passes nanoflann
/// a parameter whose meaning differs between them (1.4's `SearchParams(x)` sets the ignored
/// `checks`, not eps) and never uses nanoflann's result containers, only its callback interface.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <concepts>
#include <cstdint>
#include <limits>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nanoflann.hpp>

#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/search/index.hpp"

namespace cadfit {

namespace detail {

#if NANOFLANN_VERSION >= 0x150
using NanoflannParams = nanoflann::SearchParameters;
inline NanoflannParams make_search_params(float eps, bool sorted) {
  return NanoflannParams(eps, sorted);
}
#else
using NanoflannParams = nanoflann::SearchParams;
inline NanoflannParams make_search_params(float eps, bool sorted) {
  return NanoflannParams(/*checks_IGNORED_=*/32, eps, sorted);
}
#endif

/// Squared distance of two points summed as nanoflann's L2 metric sums it (x, then y, then z,
/// from 0), so a distance computed here has the bits of the one a kd-tree query reports.
template <class S>
[[nodiscard]] inline S kd_squared_distance(const Eigen::Matrix<S, 3, 1>& a,
                                           const Eigen::Matrix<S, 3, 1>& b) {
  S r = S(0);
  for (int k = 0; k < 3; ++k) {
    const S d = a(k) - b(k);
    r += d * d;
  }
  return r;
}

/// The dataset adaptor nanoflann reads: a 3×N column-major matrix.
template <class S>
struct KdDataset {
  Eigen::Matrix<S, 3, Eigen::Dynamic> points;
  [[nodiscard]] std::size_t kdtree_get_point_count() const {
    return static_cast<std::size_t>(points.cols());
  }
  [[nodiscard]] S kdtree_get_pt(std::size_t idx, std::size_t dim) const {
    return points.data()[3 * idx + dim];
  }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

/// Admits every index: `NearestResultSet`'s default, the plain nearest-point search.
struct AcceptAll {
  constexpr bool operator()(std::uint32_t) const noexcept { return true; }
};

/// nanoflann result set keeping the single nearest point among those `accept(index)` admits
/// (the others are skipped as if they were not indexed; `AcceptAll`: every point). `Accept` may
/// be a reference type (`const F&`), so that a caller's predicate is not copied.
template <class S, class Accept = AcceptAll>
class NearestResultSet {
 public:
  using DistanceType = S;           // nanoflann 1.7+ reads the result set's distance type
  using IndexType = std::uint32_t;  // and index type from it
  NearestResultSet() = default;
  explicit NearestResultSet(Neighbor<S> start) : start_(start), best_(start) {}
  NearestResultSet(Neighbor<S> start, Accept accept)
      : start_(start), best_(start), accept_(accept) {}
  void init() { best_ = start_; }
  void clear() { init(); }
  [[nodiscard]] std::size_t size() const {
    return best_.squared_distance < std::numeric_limits<S>::infinity() ? 1 : 0;
  }
  [[nodiscard]] bool empty() const { return size() == 0; }
  [[nodiscard]] bool full() const { return true; }
  bool addPoint(S dist, std::uint32_t index) {
    if (dist < best_.squared_distance && accept_(index)) best_ = {index, dist};
    return true;
  }
  [[nodiscard]] S worstDist() const { return best_.squared_distance; }
  void sort() {}  // one element: always sorted (nanoflann 1.6+ calls it for sorted searches)
  [[nodiscard]] const Neighbor<S>& best() const { return best_; }

 private:
  Neighbor<S> start_;
  Neighbor<S> best_;
  Accept accept_;
};

/// nanoflann result set that stops the search at the first point within its bound.
template <class S>
class AnyWithinResultSet {
 public:
  using DistanceType = S;           // nanoflann 1.7+ reads the result set's distance type
  using IndexType = std::uint32_t;  // and index type from it
  /// nanoflann offers a point when its squared distance is < `bound` (the worst distance).
  explicit AnyWithinResultSet(S bound) : bound_(bound) {}
  void init() { found_ = false; }
  void clear() { init(); }
  [[nodiscard]] std::size_t size() const { return found_ ? 1 : 0; }
  [[nodiscard]] bool empty() const { return !found_; }
  [[nodiscard]] bool full() const { return true; }
  bool addPoint(S dist, std::uint32_t) {
    if (dist < bound_) found_ = true;
    return !found_;  // false: nanoflann ends the search
  }
  [[nodiscard]] S worstDist() const { return bound_; }
  void sort() {}
  [[nodiscard]] bool found() const { return found_; }

 private:
  S bound_;
  bool found_ = false;
};

/// nanoflann result set keeping the k nearest, sorted ascending (insertion into a small array).
template <class S>
class KnnResultSet {
 public:
  using DistanceType = S;           // nanoflann 1.7+ reads the result set's distance type
  using IndexType = std::uint32_t;  // and index type from it
  KnnResultSet(Neighbor<S>* out, std::size_t k) : out_(out), k_(k) {}
  void init() { count_ = 0; }
  void clear() { init(); }
  [[nodiscard]] std::size_t size() const { return count_; }
  [[nodiscard]] bool empty() const { return count_ == 0; }
  [[nodiscard]] bool full() const { return count_ == k_; }
  bool addPoint(S dist, std::uint32_t index) {
    std::size_t i = count_;
    if (count_ < k_) {
      ++count_;
    } else if (dist >= out_[k_ - 1].squared_distance) {
      return true;
    } else {
      i = k_ - 1;
    }
    // Ties keep the lower index first, so results do not depend on traversal order.
    while (i > 0 && (out_[i - 1].squared_distance > dist ||
                     (out_[i - 1].squared_distance == dist && out_[i - 1].index > index))) {
      out_[i] = out_[i - 1];
      --i;
    }
    out_[i] = {index, dist};
    return true;
  }
  [[nodiscard]] S worstDist() const {
    return full() ? out_[k_ - 1].squared_distance : std::numeric_limits<S>::max();
  }
  void sort() {}  // kept sorted by insertion (nanoflann 1.6+ calls it for sorted searches)

 private:
  Neighbor<S>* out_;
  std::size_t k_;
  std::size_t count_ = 0;
};

/// nanoflann result set collecting every point within a squared radius.
template <class S>
class RadiusResultSet {
 public:
  using DistanceType = S;           // nanoflann 1.7+ reads the result set's distance type
  using IndexType = std::uint32_t;  // and index type from it
  RadiusResultSet(std::vector<Neighbor<S>>& out, S radius_sq) : out_(out), radius_sq_(radius_sq) {}
  void init() { out_.clear(); }
  void clear() { init(); }
  [[nodiscard]] std::size_t size() const { return out_.size(); }
  [[nodiscard]] bool empty() const { return out_.empty(); }
  [[nodiscard]] bool full() const { return true; }
  bool addPoint(S dist, std::uint32_t index) {
    if (dist < radius_sq_) out_.push_back({index, dist});
    return true;
  }
  [[nodiscard]] S worstDist() const { return radius_sq_; }
  void sort() {}  // KdTree::radius sorts with index tie-breaks itself (nanoflann 1.6+ calls it)

 private:
  std::vector<Neighbor<S>>& out_;
  S radius_sq_;
};

}  // namespace detail

/// A kd-tree over a copy of a cloud's points, scalar `S`; models `SearchIndex`.
///
/// Memory: 3·N scalars for the points (none extra when built from a moved-in 3×N matrix, which
/// the tree then indexes in place) plus nanoflann's permutation (4 bytes a point) and about
/// N / leaf_size · 2 nodes. Build: O(N log N). Queries: O(log N) expected. Thread safety: all
/// queries are const and may run concurrently; the tree is immutable after construction. Movable,
/// not copyable.
template <std::floating_point S = double>
class KdTree {
 public:
  using Scalar = S;                                      ///< float or double
  using Vector3 = Eigen::Matrix<S, 3, 1>;                ///< a query or indexed point
  using Matrix3X = Eigen::Matrix<S, 3, Eigen::Dynamic>;  ///< the indexed points, one a column

  /// Builds the tree over the points of `cloud` (converted to `S`). Throws `Error` with
  /// `empty_input` for an empty cloud, `non_finite_input` for a NaN/Inf coordinate, and
  /// `invalid_argument` for more than 2³²−1 points or `leaf_size` < 1.
  template <PointCloud C>
  explicit KdTree(const C& cloud, int leaf_size = 10)
      : dataset_(std::make_unique<detail::KdDataset<S>>()) {
    const std::size_t n = point_count(cloud);
    if (n == 0) throw Error(Status::empty_input, "KdTree: the cloud to index is empty");
    if (n >= std::numeric_limits<std::uint32_t>::max())
      throw Error(Status::invalid_argument, "KdTree: more than 2^32-1 points");
    if (leaf_size < 1)
      throw Error(Status::invalid_argument, "KdTree: leaf_size must be at least 1");
    dataset_->points.resize(3, static_cast<Eigen::Index>(n));
    for (std::size_t i = 0; i < n; ++i)
      dataset_->points.col(static_cast<Eigen::Index>(i)) = point_at(cloud, i).template cast<S>();
    build(leaf_size);
  }

  /// Builds the tree over `points` (3×N), taking the matrix over instead of copying it: the
  /// caller's cloud is indexed in place (the memory of one copy of the cloud saved; read it back
  /// through `points()`). Same errors as the cloud constructor.
  explicit KdTree(Matrix3X&& points, int leaf_size = 10)
      : dataset_(std::make_unique<detail::KdDataset<S>>()) {
    dataset_->points = std::move(points);
    build(leaf_size);
  }

  KdTree(KdTree&&) noexcept = default;             ///< moves the index (no rebuild)
  KdTree& operator=(KdTree&&) noexcept = default;  ///< moves the index (no rebuild)
  KdTree(const KdTree&) = delete;                  ///< share it (shared_ptr) instead of copying
  KdTree& operator=(const KdTree&) = delete;       ///< share it instead of copying

  /// Number of indexed points.
  [[nodiscard]] std::size_t size() const noexcept {
    return static_cast<std::size_t>(dataset_->points.cols());
  }
  /// The indexed points (3×N), in the order of the cloud the tree was built from.
  [[nodiscard]] const Matrix3X& points() const noexcept { return dataset_->points; }
  /// Indexed point `i`.
  [[nodiscard]] Vector3 point(std::size_t i) const {
    return dataset_->points.col(static_cast<Eigen::Index>(i));
  }

  /// The nearest indexed point to `query`. With `eps` > 0 the search is approximate: the
  /// returned distance is at most (1+eps) times the true one.
  [[nodiscard]] Neighbor<S> nearest(const Vector3& query, float eps = 0.0f) const {
    detail::NearestResultSet<S> result;
    result.init();
    index_->findNeighbors(result, query.data(), detail::make_search_params(eps, false));
    return result.best();
  }

  /// The nearest point when one is strictly closer than `bound_squared`; otherwise
  /// `{fallback_index, bound_squared}`. With `bound_squared` the squared distance to a known
  /// point `fallback_index`, this is an exact nearest query that prunes far more of the tree
  /// (ICP warm start: the previous iteration's match).
  [[nodiscard]] Neighbor<S> nearest_within(const Vector3& query, std::uint32_t fallback_index,
                                           S bound_squared) const {
    detail::NearestResultSet<S> result(Neighbor<S>{fallback_index, bound_squared});
    result.init();
    index_->findNeighbors(result, query.data(), detail::make_search_params(0.0f, false));
    return result.best();
  }

  /// The nearest of the indexed points `i` for which `accept(i)` is true (a subset chosen per
  /// query, e.g. the samples of a model that face the camera at the current pose), strictly
  /// closer than `bound_squared`; otherwise `{fallback_index, bound_squared}` (the defaults: none
  /// found, index 0 at an infinite distance). As `nearest_within`, a bound that is the squared
  /// distance to an accepted point `fallback_index` makes it an exact query that prunes more.
  /// Exact, no allocation; the cost grows with the rejected points near `query`.
  template <class Accept>
  [[nodiscard]] Neighbor<S> nearest_accepted(
      const Vector3& query, const Accept& accept, std::uint32_t fallback_index = 0,
      S bound_squared = std::numeric_limits<S>::infinity()) const {
    detail::NearestResultSet<S, const Accept&> result(Neighbor<S>{fallback_index, bound_squared},
                                                      accept);
    result.init();
    index_->findNeighbors(result, query.data(), detail::make_search_params(0.0f, false));
    return result.best();
  }

  /// Whether some indexed point lies within squared distance `radius_squared` of `query`
  /// (distance² ≤ `radius_squared`): the same answer as `nearest(query).squared_distance <=
  /// radius_squared`, but the search ends at the first such point and prunes everything farther
  /// (an inlier count needs no nearest point, only whether one is near).
  [[nodiscard]] bool any_within(const Vector3& query, S radius_squared) const {
    if (!(radius_squared >= S(0))) return false;
    detail::AnyWithinResultSet<S> result(
        std::nextafter(radius_squared, std::numeric_limits<S>::infinity()));
    result.init();
    index_->findNeighbors(result, query.data(), detail::make_search_params(0.0f, false));
    return result.found();
  }

  /// Neighbours kept per point by the certificate of `nearest_near`.
  static constexpr std::size_t ring_size = 10;

  /// The exact nearest point of `query` given a point `candidate` expected near it (e.g. the
  /// previous ICP iteration's match), usually without a search. `bound_squared` must be the
  /// squared distance from `query` to `candidate`. Certificate: with R the distance from
  /// `candidate` to the farthest of its `ring_size` nearest other points (its ring) and c the
  /// query's distance to `candidate`, every point outside the ring is at least R − c from the
  /// query (triangle inequality); so when the nearest of `candidate` and its ring lies closer
  /// than that (with a 0.1% margin that round-off cannot cross), it is the nearest point of all.
  /// Otherwise `nearest_within(query, candidate, bound_squared)`. The answer (index and the
  /// distance's bits) is `nearest_within`'s but for exact ties. A point's ring is found the first
  /// time it is a candidate (a k-nearest query) and kept: safe to call from many threads at once;
  /// memory 4·`ring_size` + 2·sizeof(S) bytes a point, allocated at the first call.
  [[nodiscard]] Neighbor<S> nearest_near(const Vector3& query, std::uint32_t candidate,
                                         S bound_squared) const {
    return nearest_near_accepted(
        query, [](std::uint32_t) { return true; }, candidate, bound_squared);
  }

  /// `nearest_near` among the points that `accept` admits (as `nearest_accepted`; `candidate`
  /// must be one of them): the ring's points that `accept` rejects are skipped, and the
  /// certificate still holds, since every point outside the ring is at least R − c away.
  template <class Accept>
  [[nodiscard]] Neighbor<S> nearest_near_accepted(const Vector3& query, const Accept& accept,
                                                  std::uint32_t candidate, S bound_squared) const {
    if (const Ring* ring = ring_of(candidate)) {
      const S dc = detail::kd_squared_distance<S>(query, point(candidate));
      std::uint32_t best = candidate;
      S best_d2 = dc;
      for (std::uint32_t k = 0; k < ring->count; ++k) {
        const std::uint32_t j = ring->index[k];
        if (!accept(j)) continue;
        const S d2 = detail::kd_squared_distance<S>(query, point(j));
        if (d2 < best_d2) best = j, best_d2 = d2;
      }
      if (std::sqrt(best_d2) + std::sqrt(dc) < S(0.999) * ring->radius)
        return best == candidate ? Neighbor<S>{candidate, std::min(bound_squared, dc)}
                                 : Neighbor<S>{best, best_d2};
    }
    return nearest_accepted(query, accept, candidate, bound_squared);
  }

  /// The `k` nearest points, ascending by distance (ties by index), written to `out[0..count)`;
  /// returns count = min(k, size()). `out` must have room for k entries. No allocation.
  std::size_t knn(const Vector3& query, std::size_t k, Neighbor<S>* out) const {
    if (k == 0) return 0;
    detail::KnnResultSet<S> result(out, k);
    result.init();
    index_->findNeighbors(result, query.data(), detail::make_search_params(0.0f, true));
    return result.size();
  }

  /// The `k` nearest points, ascending by distance (ties by index).
  [[nodiscard]] std::vector<Neighbor<S>> knn(const Vector3& query, std::size_t k) const {
    std::vector<Neighbor<S>> out(std::min(k, size()));
    out.resize(knn(query, out.size(), out.data()));
    return out;
  }

  /// Every point strictly within Euclidean distance `radius` (not squared) of `query`, sorted
  /// ascending by distance (ties by index), into `out` (cleared first; its capacity is reused).
  void radius(const Vector3& query, S radius, std::vector<Neighbor<S>>& out,
              bool sorted = true) const {
    out.clear();
    if (!(radius > S(0))) return;
    detail::RadiusResultSet<S> result(out, radius * radius);
    index_->findNeighbors(result, query.data(), detail::make_search_params(0.0f, false));
    if (sorted)
      std::sort(out.begin(), out.end(), [](const Neighbor<S>& a, const Neighbor<S>& b) {
        return a.squared_distance < b.squared_distance ||
               (a.squared_distance == b.squared_distance && a.index < b.index);
      });
  }

  /// Every point strictly within `radius` of `query`, sorted ascending.
  [[nodiscard]] std::vector<Neighbor<S>> radius(const Vector3& query, S radius) const {
    std::vector<Neighbor<S>> out;
    this->radius(query, radius, out);
    return out;
  }

 private:
  /// Checks the points (count, finiteness) and builds nanoflann's index over them.
  void build(int leaf_size) {
    const auto n = static_cast<std::size_t>(dataset_->points.cols());
    if (n == 0) throw Error(Status::empty_input, "KdTree: the cloud to index is empty");
    if (n >= std::numeric_limits<std::uint32_t>::max())
      throw Error(Status::invalid_argument, "KdTree: more than 2^32-1 points");
    if (leaf_size < 1)
      throw Error(Status::invalid_argument, "KdTree: leaf_size must be at least 1");
    for (std::size_t i = 0; i < n; ++i) {
      if (!dataset_->points.col(static_cast<Eigen::Index>(i)).allFinite())
        throw Error(Status::non_finite_input,
                    "KdTree: point " + std::to_string(i) + " has a non-finite coordinate");
    }
    index_ = std::make_unique<Index>(
        3, *dataset_,
        nanoflann::KDTreeSingleIndexAdaptorParams(static_cast<std::size_t>(leaf_size)));
    index_->buildIndex();
  }

  using Index = nanoflann::KDTreeSingleIndexAdaptor<
      nanoflann::L2_Simple_Adaptor<S, detail::KdDataset<S>, S, std::uint32_t>, detail::KdDataset<S>,
      3, std::uint32_t>;
  std::unique_ptr<detail::KdDataset<S>> dataset_;
  std::unique_ptr<Index> index_;
  /// A point's `ring_size` nearest other points (fewer in a small tree) and the distance R to
  /// the farthest of them (∞ when they are all the others): every other point is at least R away.
  struct Ring {
    std::uint32_t index[ring_size];  ///< the nearest other points, nearest first
    std::uint32_t count;             ///< how many of `index` are set
    S radius;                        ///< R: no point outside the ring is nearer than this
  };
  /// The rings, each found the first time it is asked for. state: 0 none, 1 being found (the
  /// asker then searches instead of waiting), 2 ready (published with release, read with acquire).
  struct Rings {
    std::once_flag once;                                 ///< allocates both arrays
    std::unique_ptr<Ring[]> ring;                        ///< one ring per indexed point
    std::unique_ptr<std::atomic<std::uint8_t>[]> state;  ///< 0, 1 or 2 per point (see above)
  };
  std::unique_ptr<Rings> rings_ = std::make_unique<Rings>();

  /// Point `i`'s ring, found now when nobody has; null while another thread is finding it.
  [[nodiscard]] const Ring* ring_of(std::uint32_t i) const {
    Rings& r = *rings_;
    std::call_once(r.once, [&] {
      r.ring = std::make_unique<Ring[]>(size());
      r.state = std::make_unique<std::atomic<std::uint8_t>[]>(size());  // value-initialised: 0
    });
    std::atomic<std::uint8_t>& st = r.state[i];
    std::uint8_t seen = st.load(std::memory_order_acquire);
    if (seen == 2) return &r.ring[i];
    if (seen == 1 || !st.compare_exchange_strong(seen, 1, std::memory_order_acq_rel))
      return seen == 2 ? &r.ring[i] : nullptr;
    Ring& ring = r.ring[i];
    Neighbor<S> found[ring_size + 1];
    const std::size_t n = knn(point(i), ring_size + 1, found);
    ring.count = 0;
    for (std::size_t k = 0; k < n && ring.count < ring_size; ++k)
      if (found[k].index != i) ring.index[ring.count++] = found[k].index;
    // The k-nearest of point i hold i itself (distance 0) unless more than ring_size duplicates
    // of it do; either way every point not listed is at least as far as the last one listed.
    ring.radius = ring.count + 1 >= size() ? std::numeric_limits<S>::infinity()
                  : ring.count > 0         ? std::sqrt(found[n - 1].squared_distance)
                                           : S(0);
    st.store(2, std::memory_order_release);
    return &ring;
  }
};

template <PointCloud C>
KdTree(const C&, int = 10) -> KdTree<cloud_scalar_t<C>>;

/// `KdTree<S>` as a `SearchIndex`: every query forwards to the tree's member of the same name.
template <std::floating_point S>
struct search_index_traits<KdTree<S>> : member_search_index_traits<KdTree<S>, S> {};

static_assert(SearchIndex<KdTree<double>>);
static_assert(SearchIndex<KdTree<float>>);

}  // namespace cadfit
