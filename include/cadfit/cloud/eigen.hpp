#pragma once
/// \file
/// `cloud_traits` for Eigen storage: `Matrix<S,3,Dynamic>` (one point per column),
/// `Matrix<S,Dynamic,3>` (one point per row) and `std::vector<Vector3<S>, Alloc>` (any allocator,
/// including `Eigen::aligned_allocator`). None of them copies.

#include <cstddef>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/traits.hpp"

namespace cadfit {

/// Points as the columns of a 3×N matrix.
template <class S, int Options, int MaxCols>
struct cloud_traits<Eigen::Matrix<S, 3, Eigen::Dynamic, Options, 3, MaxCols>> {
  using scalar_type = S;                                                  ///< the matrix's scalar
  using Type = Eigen::Matrix<S, 3, Eigen::Dynamic, Options, 3, MaxCols>;  ///< the adapted type
  /// Number of columns.
  static std::size_t size(const Type& c) { return static_cast<std::size_t>(c.cols()); }
  /// Column i.
  static Eigen::Matrix<S, 3, 1> point(const Type& c, std::size_t i) {
    return c.col(static_cast<Eigen::Index>(i));
  }
};

/// Points as the rows of an N×3 matrix.
template <class S, int Options, int MaxRows>
struct cloud_traits<Eigen::Matrix<S, Eigen::Dynamic, 3, Options, MaxRows, 3>> {
  using scalar_type = S;                                                  ///< the matrix's scalar
  using Type = Eigen::Matrix<S, Eigen::Dynamic, 3, Options, MaxRows, 3>;  ///< the adapted type
  /// Number of rows.
  static std::size_t size(const Type& c) { return static_cast<std::size_t>(c.rows()); }
  /// Row i, as a column vector.
  static Eigen::Matrix<S, 3, 1> point(const Type& c, std::size_t i) {
    return c.row(static_cast<Eigen::Index>(i)).transpose();
  }
};

/// Points as a vector of `Eigen::Vector3<S>`.
template <class S, int Options, class Alloc>
struct cloud_traits<std::vector<Eigen::Matrix<S, 3, 1, Options, 3, 1>, Alloc>> {
  using scalar_type = S;                                                   ///< the points' scalar
  using Type = std::vector<Eigen::Matrix<S, 3, 1, Options, 3, 1>, Alloc>;  ///< the adapted type
  /// Number of elements.
  static std::size_t size(const Type& c) { return c.size(); }
  /// Element i, by reference (no copy).
  static const Eigen::Matrix<S, 3, 1>& point(const Type& c, std::size_t i) { return c[i]; }
};

}  // namespace cadfit
