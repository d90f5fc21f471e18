#pragma once
/// \file
/// Occlusion in a depth frame: whether a camera-frame point is hidden behind a nearer observed
/// surface outside a detection's mask (another object, the table edge in front).

#include <cmath>
#include <functional>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// An occlusion test for `VisibleRefineOptions::hidden` from a depth image and the detection's
/// mask: a camera-frame point p is hidden when its pixel lies outside the mask and the observed
/// depth there is valid and nearer than p.z by more than `tolerance` (camera units): something
/// else (another object, the table edge) is in front. Inside the mask the observed surface is
/// the object itself, so a model point behind it is a misfit, not an occlusion. Points outside
/// the image or without depth are not hidden. The callable keeps references to `depth` and
/// `mask`, which must outlive it. Throws `Error` for invalid intrinsics, a size mismatch, or
/// depth_scale ≤ 0 / tolerance < 0.
template <class T>
[[nodiscard]] std::function<bool(const Eigen::Vector3d&)> occlusion_test(const Image<T>& depth,
                                                                         const Mask& mask,
                                                                         const PinholeIntrinsics& K,
                                                                         double depth_scale,
                                                                         double tolerance = 0.01) {
  K.validate("occlusion_test: intrinsics");
  if (depth.width != K.width || depth.height != K.height || mask.width != K.width ||
      mask.height != K.height)
    throw Error(Status::invalid_argument,
                "occlusion_test: depth, mask and intrinsics differ in size");
  if (!(depth_scale > 0.0) || !(tolerance >= 0.0))
    throw Error(Status::invalid_argument,
                "occlusion_test: need depth_scale > 0 and tolerance >= 0");
  return [&depth, &mask, K, depth_scale, tolerance](const Eigen::Vector3d& p) {
    if (!(p.z() > 0.0)) return false;
    const Eigen::Vector2d uv = K.project(p);  // pixel centres at integer coordinates
    if (!(uv.x() > -0.5 && uv.y() > -0.5 && uv.x() < K.width - 0.5 && uv.y() < K.height - 0.5))
      return false;
    const int u = static_cast<int>(std::lround(uv.x())), v = static_cast<int>(std::lround(uv.y()));
    if (mask.at(u, v)) return false;
    const double z = static_cast<double>(depth(u, v, 0)) * depth_scale;
    return std::isfinite(z) && z > 0.0 && z < p.z() - tolerance;
  };
}

}  // namespace cadfit
