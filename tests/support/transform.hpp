// Applying a similarity to a 3xN matrix of points: the one-line helper most tests need.
#pragma once
#include <Eigen/Core>

#include <cadfit/core/similarity.hpp>

namespace cadfit_test {

/// T applied to every column of `x`: s·R·x + t.
inline Eigen::Matrix3Xd apply(const cadfit::Similarity3d& T, const Eigen::Matrix3Xd& x) {
  return ((T.scale * T.rotation) * x).colwise() + T.translation;
}

}  // namespace cadfit_test
