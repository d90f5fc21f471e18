// Every cloud adaptor cadfit ships (cloud/eigen.hpp, cloud/cloud.hpp), in float and double, for
// property tests that must hold whatever the storage: TEMPLATE_TEST_CASE(...,
// CADFIT_TEST_ADAPTORS).
#pragma once
#include <cstddef>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include <cadfit/cloud/cloud.hpp>
#include <cadfit/cloud/eigen.hpp>

namespace cadfit_test {

template <class S>
using Columns = Eigen::Matrix<S, 3, Eigen::Dynamic>;  ///< one point per column
template <class S>
using Rows = Eigen::Matrix<S, Eigen::Dynamic, 3>;  ///< one point per row
template <class S>
using Vectors = std::vector<Eigen::Matrix<S, 3, 1>>;  ///< a vector of points
template <class S>
using AlignedVectors =
    std::vector<Eigen::Matrix<S, 3, 1>, Eigen::aligned_allocator<Eigen::Matrix<S, 3, 1>>>;
template <class S>
using Owned = cadfit::Cloud<S>;  ///< cadfit's own cloud

/// The points of `m` (3×N, double) stored as the adaptor `C` (converted to its scalar).
template <class C>
C make_cloud(const Eigen::Matrix3Xd& m) {
  using S = cadfit::cloud_scalar_t<C>;
  if constexpr (std::is_same_v<C, Columns<S>>) {
    return m.cast<S>();
  } else if constexpr (std::is_same_v<C, Rows<S>>) {
    return m.transpose().cast<S>();
  } else if constexpr (std::is_same_v<C, Owned<S>>) {
    return cadfit::Cloud<S>(m.cast<S>());
  } else {
    C out;
    for (Eigen::Index i = 0; i < m.cols(); ++i) out.push_back(m.col(i).cast<S>());
    return out;
  }
}

}  // namespace cadfit_test

/// The adaptor list for TEMPLATE_TEST_CASE: every shipped cloud adaptor, float and double.
#define CADFIT_TEST_ADAPTORS                                                                \
  cadfit_test::Columns<float>, cadfit_test::Columns<double>, cadfit_test::Rows<float>,      \
      cadfit_test::Rows<double>, cadfit_test::Vectors<float>, cadfit_test::Vectors<double>, \
      cadfit_test::AlignedVectors<float>, cadfit_test::AlignedVectors<double>,              \
      cadfit_test::Owned<float>, cadfit_test::Owned<double>
