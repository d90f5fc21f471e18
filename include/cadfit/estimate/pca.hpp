#pragma once
/// \file
/// PCA frame of a point set: centroid and principal axes.

#include <algorithm>
#include <cstddef>
#include <span>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// Centroid and principal axes of a point set. `axes.col(0)` has the largest variance,
/// `axes.col(2)` the smallest (the normal of a planar set); the frame is right-handed
/// (`axes.col(2) = axes.col(0) × axes.col(1)`), so `axes` is a rotation from the PCA frame to
/// the cloud's frame. `variances` are the covariance eigenvalues, descending. The sign of each
/// axis is arbitrary (PCA's 180° ambiguity): callers that need a side must fix it themselves.
struct PcaFrame {
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();   ///< mean of the points (cloud frame)
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();   ///< PCA frame → cloud frame, columns
  Eigen::Vector3d variances = Eigen::Vector3d::Zero();  ///< eigenvalues, descending (units²)
};

namespace detail {
inline PcaFrame pca_from_moments(const Eigen::Vector3d& mean, const Eigen::Matrix3d& cov) {
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  PcaFrame f;
  f.centroid = mean;
  for (int k = 0; k < 3; ++k) {
    f.axes.col(k) = eig.eigenvectors().col(2 - k);
    f.variances(k) = std::max(0.0, eig.eigenvalues()(2 - k));
  }
  f.axes.col(2) = f.axes.col(0).cross(f.axes.col(1));
  return f;
}
}  // namespace detail

/// PCA frame of a whole cloud (two passes, double accumulation). Throws `Error(empty_input)`
/// for an empty cloud. O(N).
template <PointCloud C>
[[nodiscard]] PcaFrame pca_frame(const C& cloud) {
  const std::size_t n = point_count(cloud);
  if (n == 0) throw Error(Status::empty_input, "pca_frame: cloud is empty");
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (std::size_t i = 0; i < n; ++i) mean += point_at(cloud, i).template cast<double>();
  mean /= static_cast<double>(n);
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const Eigen::Vector3d d = point_at(cloud, i).template cast<double>() - mean;
    cov.noalias() += d * d.transpose();
  }
  return detail::pca_from_moments(mean, cov / static_cast<double>(n));
}

/// PCA frame of the points `indices` of a cloud. Throws `Error(empty_input)` when empty.
template <PointCloud C, class Index>
[[nodiscard]] PcaFrame pca_frame(const C& cloud, std::span<const Index> indices) {
  if (indices.empty()) throw Error(Status::empty_input, "pca_frame: no indices");
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const Index i : indices)
    mean += point_at(cloud, static_cast<std::size_t>(i)).template cast<double>();
  mean /= static_cast<double>(indices.size());
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const Index i : indices) {
    const Eigen::Vector3d d =
        point_at(cloud, static_cast<std::size_t>(i)).template cast<double>() - mean;
    cov.noalias() += d * d.transpose();
  }
  return detail::pca_from_moments(mean, cov / static_cast<double>(indices.size()));
}

}  // namespace cadfit
