#pragma once
/// \file
/// Depth back-projection: the pixels of a depth image under a mask (or inside a box) become a
/// camera-frame `Cloud<S>`.
///
/// For pixel `(u, v)` with raw depth `d`: `z = d · depth_scale`,
/// `X = ((u − cx)·z)·(1/fx)`, `Y = ((v − cy)·z)·(1/fy)`, `Z = z` (pinhole; with lens distortion the
/// normalised coordinates are undistorted first). Depth is the distance along the optical axis
/// (what Kinect, RealSense and PrimeSense sensors store), not along the ray. Zero depth (sensor
/// shadow), non-finite depth and depth outside `[near, far]` are skipped. The arithmetic is
/// done in `S` in the order above (1/f computed first), which reproduces PCL's `ImageGrabber`
/// bit for bit in float (tests/camera/test_pcl_grabber.cpp, ORACLES.md D4).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// Settings of `backproject`.
struct DepthOptions {
  /// Metres (or the caller's output unit) per raw depth unit. Unset: 0.001 for integer depth
  /// images (RealSense / Kinect 16-bit PNGs store millimetres), 1 for floating-point images
  /// (already metres). TUM RGB-D uses 1/5000, YCB-Video 1/10000.
  std::optional<double> depth_scale;
  double near_m = 0.0;                                     ///< smallest kept depth (after scaling)
  double far_m = std::numeric_limits<double>::infinity();  ///< largest kept depth (after scaling)
};

/// What `backproject` returns: the points, the pixel each came from, and counts that let a
/// caller report why a detection gave few or no points.
template <std::floating_point S>
struct DepthCloud {
  Cloud<S> cloud;                     ///< camera-frame points, in row-major pixel order
  std::vector<std::uint32_t> pixels;  ///< pixel index `v·width + u` of each point
  std::size_t selected_pixels = 0;    ///< pixels under the mask / in the box
  std::size_t invalid_depth = 0;      ///< of those: zero or non-finite depth
  std::size_t out_of_range = 0;       ///< of those: depth outside [near, far]
  /// `ok`, or `empty_input` when no selected pixel had valid depth (the cloud is then empty).
  Status status = Status::ok;
};

namespace detail {
template <class T>
double default_depth_scale() {
  return std::is_floating_point_v<T> ? 1.0 : 0.001;
}

template <std::floating_point S, class T>
DepthCloud<S> backproject_impl(const Image<T>& depth, const PinholeIntrinsics& K, const Mask* mask,
                               int u0, int v0, int u1, int v1, const DepthOptions& opt) {
  const S scale = static_cast<S>(opt.depth_scale.value_or(default_depth_scale<T>()));
  const S inv_fx = S(1) / static_cast<S>(K.fx), inv_fy = S(1) / static_cast<S>(K.fy);
  const S cx = static_cast<S>(K.cx), cy = static_cast<S>(K.cy);
  const bool distorted = !K.distortion.is_zero();
  DepthCloud<S> out;
  // Two passes: count, then fill, so the cloud is allocated once.
  std::size_t valid = 0;
  for (int pass = 0; pass < 2; ++pass) {
    if (pass == 1) {
      out.cloud.points.resize(3, static_cast<Eigen::Index>(valid));
      out.pixels.resize(valid);
    }
    std::size_t k = 0, selected = 0, invalid = 0, range = 0;
    for (int v = v0; v < v1; ++v)
      for (int u = u0; u < u1; ++u) {
        if (mask && !mask->at(u, v)) continue;
        ++selected;
        const T raw = depth(u, v, 0);
        const S z = static_cast<S>(raw) * scale;
        if (!(std::isfinite(z) && z > S(0))) {
          ++invalid;
          continue;
        }
        if (!(static_cast<double>(z) >= opt.near_m && static_cast<double>(z) <= opt.far_m)) {
          ++range;
          continue;
        }
        if (pass == 1) {
          Eigen::Matrix<S, 3, 1> p;
          if (distorted) {
            p = K.unproject(u, v, static_cast<double>(z)).template cast<S>();
          } else {
            p = {(static_cast<S>(u) - cx) * z * inv_fx, (static_cast<S>(v) - cy) * z * inv_fy, z};
          }
          out.cloud.points.col(static_cast<Eigen::Index>(k)) = p;
          out.pixels[k] = static_cast<std::uint32_t>(v) * static_cast<std::uint32_t>(depth.width) +
                          static_cast<std::uint32_t>(u);
        }
        ++k;
      }
    valid = k;
    out.selected_pixels = selected;
    out.invalid_depth = invalid;
    out.out_of_range = range;
  }
  out.status = valid == 0 ? Status::empty_input : Status::ok;
  return out;
}

template <class T>
void check_depth(const Image<T>& depth, const PinholeIntrinsics& K, const DepthOptions& opt) {
  K.validate("backproject: intrinsics");
  depth.validate("backproject: depth image");
  if (depth.channels != 1)
    throw Error(
        Status::invalid_argument,
        "backproject: depth image has " + std::to_string(depth.channels) + " channels, expected 1");
  if (depth.width != K.width || depth.height != K.height)
    throw Error(Status::invalid_argument,
                "backproject: depth image is " + std::to_string(depth.width) + "x" +
                    std::to_string(depth.height) + " but the intrinsics are for " +
                    std::to_string(K.width) + "x" + std::to_string(K.height));
  const double s = opt.depth_scale.value_or(1.0);
  if (!(std::isfinite(s) && s > 0))
    throw Error(Status::invalid_argument, "backproject: depth_scale must be finite and positive");
  if (std::isnan(opt.near_m) || std::isnan(opt.far_m) || opt.near_m < 0 || opt.far_m < opt.near_m)
    throw Error(Status::invalid_argument, "backproject: need 0 <= near_m <= far_m");
}

/// Validates `mask` and checks that it covers `depth` pixel for pixel; errors start with `what`.
template <class T>
void check_mask_fits(const Mask& mask, const Image<T>& depth, const char* what) {
  mask.validate(std::string(what) + ": mask");
  if (mask.width != depth.width || mask.height != depth.height)
    throw Error(Status::invalid_argument,
                std::string(what) + ": mask is " + std::to_string(mask.width) + "x" +
                    std::to_string(mask.height) + " but the depth image is " +
                    std::to_string(depth.width) + "x" + std::to_string(depth.height));
}
}  // namespace detail

/// Back-projects the pixels of `depth` that are set in `mask` (see the file comment).
/// Throws `Error(invalid_argument)` for invalid intrinsics or options, a multi-channel depth
/// image, or when the depth image, the intrinsics and the mask differ in size. A mask with no
/// valid depth gives an empty cloud with `status == empty_input` (not an exception), so a
/// pipeline can report that detection and go on. O(width·height). Thread safety: pure.
template <std::floating_point S = double, class T>
[[nodiscard]] DepthCloud<S> backproject(const Image<T>& depth, const PinholeIntrinsics& K,
                                        const Mask& mask, const DepthOptions& opt = {}) {
  detail::check_depth(depth, K, opt);
  detail::check_mask_fits(mask, depth, "backproject");
  return detail::backproject_impl<S>(depth, K, &mask, 0, 0, depth.width, depth.height, opt);
}

/// Back-projects the pixels of `depth` whose centres lie in `box` (clipped to the image; see
/// `PixelBox`). Throws as the mask overload, and for a box with swapped corners.
template <std::floating_point S = double, class T>
[[nodiscard]] DepthCloud<S> backproject(const Image<T>& depth, const PinholeIntrinsics& K,
                                        const PixelBox& box, const DepthOptions& opt = {}) {
  detail::check_depth(depth, K, opt);
  if (!(box.x2 >= box.x1 && box.y2 >= box.y1))
    throw Error(Status::invalid_argument, "backproject: box corners are swapped or not finite");
  const auto lo = [](double a, int n) {
    return static_cast<int>(std::clamp(std::ceil(a - 0.5), 0.0, double(n)));
  };
  return detail::backproject_impl<S>(depth, K, nullptr, lo(box.x1, depth.width),
                                     lo(box.y1, depth.height), lo(box.x2, depth.width),
                                     lo(box.y2, depth.height), opt);
}

/// Back-projects every pixel of `depth` with valid depth.
template <std::floating_point S = double, class T>
[[nodiscard]] DepthCloud<S> backproject(const Image<T>& depth, const PinholeIntrinsics& K,
                                        const DepthOptions& opt = {}) {
  detail::check_depth(depth, K, opt);
  return detail::backproject_impl<S>(depth, K, nullptr, 0, 0, depth.width, depth.height, opt);
}

}  // namespace cadfit
