#pragma once
/// \file
/// The point-cloud customisation point `cloud_traits` and the concepts built on it.
///
/// Any type becomes a cadfit cloud by specialising `cadfit::cloud_traits<C>` next to the type:
///
/// \code
/// template <> struct cadfit::cloud_traits<MyCloud> {
///   using scalar_type = float;                                      // required: float or double
///   static std::size_t size(const MyCloud& c);                      // required
///   static Eigen::Vector3f point(const MyCloud& c, std::size_t i);  // required
///   static Eigen::Vector3f normal(const MyCloud& c, std::size_t i); // optional: makes a
///   NormalCloud static bool has_normals(const MyCloud& c);                      // optional:
///   run-time presence
/// };
/// \endcode
///
/// `point` and `normal` may return anything convertible to `Eigen::Vector3<scalar_type>` (an
/// `Eigen::Map` of the user's memory works, so adaptation never copies). Models shipped with
/// cadfit: `Eigen::Matrix<S,3,Dynamic>`, `Eigen::Matrix<S,Dynamic,3>`,
/// `std::vector<Eigen::Vector3<S>, Alloc>` (cloud/eigen.hpp) and `cadfit::Cloud<S>`
/// (cloud/cloud.hpp). `cloud_traits<const C>` reuses `cloud_traits<C>`.

#include <concepts>
#include <cstddef>
#include <type_traits>

#include <Eigen/Core>

namespace cadfit {

/// Customisation point: specialise for a type to make it a `PointCloud` (see the file comment).
template <class C>
struct cloud_traits;

/// A const cloud has the traits of its type.
template <class C>
struct cloud_traits<const C> : cloud_traits<C> {};

/// The scalar type of a cloud, `float` or `double`.
template <class C>
using cloud_scalar_t = typename cloud_traits<std::remove_cvref_t<C>>::scalar_type;

/// A type with `cloud_traits` giving a floating-point scalar, a size and points by index.
template <class C>
concept PointCloud = requires(const std::remove_cvref_t<C>& c, std::size_t i) {
  typename cloud_traits<std::remove_cvref_t<C>>::scalar_type;
  requires std::floating_point<typename cloud_traits<std::remove_cvref_t<C>>::scalar_type>;
  { cloud_traits<std::remove_cvref_t<C>>::size(c) } -> std::convertible_to<std::size_t>;
  {
    cloud_traits<std::remove_cvref_t<C>>::point(c, i)
    } -> std::convertible_to<Eigen::Matrix<cloud_scalar_t<C>, 3, 1>>;
};

/// A `PointCloud` whose traits also give a normal per point. Whether a particular value holds
/// normals may still be a run-time question: see `has_normals`.
template <class C>
concept NormalCloud = PointCloud<C> && requires(const std::remove_cvref_t<C>& c, std::size_t i) {
  {
    cloud_traits<std::remove_cvref_t<C>>::normal(c, i)
    } -> std::convertible_to<Eigen::Matrix<cloud_scalar_t<C>, 3, 1>>;
};

/// Number of points of a cloud.
template <PointCloud C>
[[nodiscard]] inline std::size_t point_count(const C& c) {
  return static_cast<std::size_t>(cloud_traits<std::remove_cvref_t<C>>::size(c));
}

/// Point `i` of a cloud (precondition: `i < point_count(c)`).
template <PointCloud C>
[[nodiscard]] inline Eigen::Matrix<cloud_scalar_t<C>, 3, 1> point_at(const C& c, std::size_t i) {
  return cloud_traits<std::remove_cvref_t<C>>::point(c, i);
}

/// Normal `i` of a cloud (precondition: `has_normals(c)` and `i < point_count(c)`).
template <NormalCloud C>
[[nodiscard]] inline Eigen::Matrix<cloud_scalar_t<C>, 3, 1> normal_at(const C& c, std::size_t i) {
  return cloud_traits<std::remove_cvref_t<C>>::normal(c, i);
}

/// Whether this cloud value carries normals: false for a plain `PointCloud`, the traits'
/// `has_normals(c)` when given, else true for a `NormalCloud`.
template <PointCloud C>
[[nodiscard]] inline bool has_normals(const C& c) {
  using T = cloud_traits<std::remove_cvref_t<C>>;
  if constexpr (!NormalCloud<C>) {
    (void)c;
    return false;
  } else if constexpr (requires {
                         { T::has_normals(c) } -> std::convertible_to<bool>;
                       }) {
    return T::has_normals(c);
  } else {
    (void)c;
    return true;
  }
}

}  // namespace cadfit
