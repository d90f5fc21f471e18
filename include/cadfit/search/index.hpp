#pragma once
/// \file
/// The search-index customisation point `search_index_traits` and the `SearchIndex` concept:
/// what a matcher, a metric or the multi-start driver needs from a spatial index of a cloud.
///
/// This is a family of its own, separate from `cloud_traits` (STYLE rule 1): a cloud gives
/// points by index, an index answers queries over a cloud. Any type becomes a cadfit search index
/// by specialising `cadfit::search_index_traits<I>` next to the type:
///
/// \code
/// template <> struct cadfit::search_index_traits<MyIndex> {
///   using scalar_type = double;                      // required: float or double
///   static std::size_t size(const MyIndex&);         // required: number of indexed points
///   static Eigen::Vector3d point(const MyIndex&, std::size_t i);  // required: indexed point i
///   static Neighbor<double> nearest(const MyIndex&, const Eigen::Vector3d& q);  // required
///   // required: the k nearest, ascending by distance (ties by index), into out[0..count)
///   static std::size_t knn(const MyIndex&, const Eigen::Vector3d& q, std::size_t k,
///                          Neighbor<double>* out);
///   // required: every point strictly within `r` (Euclidean, not squared), ascending
///   static void radius(const MyIndex&, const Eigen::Vector3d& q, double r,
///                      std::vector<Neighbor<double>>& out);
///   // optional: whether a point lies within squared distance r2 (distance² <= r2)
///   static bool any_within(const MyIndex&, const Eigen::Vector3d& q, double r2);
///   // optional: the nearest point strictly closer than bound2, else {fallback, bound2}
///   static Neighbor<double> nearest_within(const MyIndex&, const Eigen::Vector3d& q,
///                                          std::uint32_t fallback, double bound2);
/// };
/// \endcode
///
/// Every query must be exact (the ICP oracles compare against brute force) and const: an index
/// is immutable once built and may be queried from many threads at once. Distances are squared
/// Euclidean distances in the index's units. Models shipped with cadfit: `KdTree<S>`
/// (search/kdtree.hpp).

#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

namespace cadfit {

/// One search result: index into the indexed cloud and the squared Euclidean distance (index
/// units squared). The default is "none found": index 0 at an infinite distance.
template <std::floating_point S>
struct Neighbor {
  std::uint32_t index = 0;                                  ///< into the indexed cloud
  S squared_distance = std::numeric_limits<S>::infinity();  ///< squared, index units
  /// Member-wise equality (tests compare results of two searches).
  friend bool operator==(const Neighbor&, const Neighbor&) = default;
};

/// Customisation point: specialise for a type to make it a `SearchIndex` (see the file comment).
template <class I>
struct search_index_traits;

/// `search_index_traits<const I>` reuses `search_index_traits<I>`.
template <class I>
struct search_index_traits<const I> : search_index_traits<I> {};

/// The scalar type of an index's points and distances, `float` or `double`.
template <class I>
using index_scalar_t = typename search_index_traits<std::remove_cvref_t<I>>::scalar_type;

/// A type whose `search_index_traits` give a floating-point scalar, the indexed point count,
/// the indexed points, and exact nearest, k-nearest and radius queries (see the file comment).
template <class I>
concept SearchIndex = requires {
  typename search_index_traits<std::remove_cvref_t<I>>::scalar_type;
  requires std::floating_point<typename search_index_traits<std::remove_cvref_t<I>>::scalar_type>;
}
&&requires(const std::remove_cvref_t<I>& index, const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q,
           std::size_t i, index_scalar_t<I> r, Neighbor<index_scalar_t<I>>* out,
           std::vector<Neighbor<index_scalar_t<I>>>& found) {
  { search_index_traits<std::remove_cvref_t<I>>::size(index) } -> std::convertible_to<std::size_t>;
  {
    search_index_traits<std::remove_cvref_t<I>>::point(index, i)
    } -> std::convertible_to<Eigen::Matrix<index_scalar_t<I>, 3, 1>>;
  {
    search_index_traits<std::remove_cvref_t<I>>::nearest(index, q)
    } -> std::same_as<Neighbor<index_scalar_t<I>>>;
  {
    search_index_traits<std::remove_cvref_t<I>>::knn(index, q, i, out)
    } -> std::convertible_to<std::size_t>;
  search_index_traits<std::remove_cvref_t<I>>::radius(index, q, r, found);
};

/// `search_index_traits` for an index type `I` (scalar `S`) whose own members answer every query
/// under the trait's names (`size`, `point`, `nearest`, `nearest_within`, `any_within`, `knn`,
/// `radius`, with the meanings of the file comment): specialise `search_index_traits<MyIndex>` by
/// deriving from `member_search_index_traits<MyIndex, double>`, as `KdTree` and `CellIndex` do.
template <class I, std::floating_point S>
struct member_search_index_traits {
  using scalar_type = S;                   ///< the index's scalar
  using Vector3 = Eigen::Matrix<S, 3, 1>;  ///< a query point, index units
  /// Number of indexed points.
  static std::size_t size(const I& t) noexcept { return t.size(); }
  /// Indexed point i.
  static Vector3 point(const I& t, std::size_t i) { return t.point(i); }
  /// Exact nearest point of q.
  static Neighbor<S> nearest(const I& t, const Vector3& q) { return t.nearest(q); }
  /// Exact nearest point of q strictly closer than bound2, else `{fallback, bound2}`.
  static Neighbor<S> nearest_within(const I& t, const Vector3& q, std::uint32_t fallback,
                                    S bound2) {
    return t.nearest_within(q, fallback, bound2);
  }
  /// Whether a point lies within squared distance r2 of q.
  static bool any_within(const I& t, const Vector3& q, S r2) { return t.any_within(q, r2); }
  /// The k nearest points of q into out, ascending (ties by index).
  static std::size_t knn(const I& t, const Vector3& q, std::size_t k, Neighbor<S>* out) {
    return t.knn(q, k, out);
  }
  /// Every point strictly within r of q, ascending, into out.
  static void radius(const I& t, const Vector3& q, S r, std::vector<Neighbor<S>>& out) {
    t.radius(q, r, out);
  }
};

/// Number of indexed points.
template <SearchIndex I>
[[nodiscard]] inline std::size_t index_size(const I& index) {
  return static_cast<std::size_t>(search_index_traits<std::remove_cvref_t<I>>::size(index));
}

/// Indexed point `i` (precondition: `i < index_size(index)`), index units.
template <SearchIndex I>
[[nodiscard]] inline Eigen::Matrix<index_scalar_t<I>, 3, 1> index_point(const I& index,
                                                                        std::size_t i) {
  return search_index_traits<std::remove_cvref_t<I>>::point(index, i);
}

/// The nearest indexed point of `q` (exact).
template <SearchIndex I>
[[nodiscard]] inline Neighbor<index_scalar_t<I>> index_nearest(
    const I& index, const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q) {
  return search_index_traits<std::remove_cvref_t<I>>::nearest(index, q);
}

/// The nearest indexed point of `q` strictly closer than `bound2` (squared), else `{fallback,
/// bound2}`; with `bound2` the squared distance to point `fallback` this is an exact nearest
/// query that can prune more (ICP's warm start). Uses the traits' optional `nearest_within`, and
/// a plain `nearest` (same answer, no pruning) when the index has none.
template <SearchIndex I>
[[nodiscard]] inline Neighbor<index_scalar_t<I>> index_nearest_within(
    const I& index, const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q, std::uint32_t fallback,
    index_scalar_t<I> bound2) {
  using T = search_index_traits<std::remove_cvref_t<I>>;
  if constexpr (requires { T::nearest_within(index, q, fallback, bound2); }) {
    return T::nearest_within(index, q, fallback, bound2);
  } else {
    const Neighbor<index_scalar_t<I>> n = T::nearest(index, q);
    return n.squared_distance < bound2 ? n : Neighbor<index_scalar_t<I>>{fallback, bound2};
  }
}

/// Whether an indexed point lies within squared distance `r2` of `q` (distance² ≤ `r2`; false
/// for a negative or NaN `r2`): `index_nearest(index, q).squared_distance <= r2`, answered by the
/// traits' optional `any_within` (which may stop at the first such point) when the index has one.
template <SearchIndex I>
[[nodiscard]] inline bool index_any_within(const I& index,
                                           const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q,
                                           index_scalar_t<I> r2) {
  using T = search_index_traits<std::remove_cvref_t<I>>;
  if constexpr (requires {
                  { T::any_within(index, q, r2) } -> std::convertible_to<bool>;
                }) {
    return T::any_within(index, q, r2);
  } else {
    return T::nearest(index, q).squared_distance <= r2;
  }
}

/// The `k` nearest indexed points of `q`, ascending by distance (ties by index), into
/// `out[0..count)`; returns count = min(k, size). `out` must have room for k entries.
template <SearchIndex I>
inline std::size_t index_knn(const I& index, const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q,
                             std::size_t k, Neighbor<index_scalar_t<I>>* out) {
  return search_index_traits<std::remove_cvref_t<I>>::knn(index, q, k, out);
}

/// Every indexed point strictly within Euclidean distance `r` of `q`, ascending by distance
/// (ties by index), into `out` (cleared first).
template <SearchIndex I>
inline void index_radius(const I& index, const Eigen::Matrix<index_scalar_t<I>, 3, 1>& q,
                         index_scalar_t<I> r, std::vector<Neighbor<index_scalar_t<I>>>& out) {
  search_index_traits<std::remove_cvref_t<I>>::radius(index, q, r, out);
}

}  // namespace cadfit
