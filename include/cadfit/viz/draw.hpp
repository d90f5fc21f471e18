#pragma once
/// \file
/// Small drawing helpers for pictures of results on 8-bit RGB(A) images: lines, mask overlays,
/// projected points, and a false-colour rendering of a depth image. No libpng needed.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <string>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// An 8-bit RGB colour.
using Rgb = std::array<std::uint8_t, 3>;

namespace detail {
inline void require_rgb(const Image<std::uint8_t>& im, const char* what) {
  im.validate(what);
  if (im.channels < 3)
    throw Error(Status::invalid_argument, std::string(what) + ": needs an RGB or RGBA image");
}
inline void put(Image<std::uint8_t>& im, int x, int y, const Rgb& c) {
  if (!im.contains(x, y)) return;
  for (int k = 0; k < 3; ++k) im(x, y, k) = c[static_cast<std::size_t>(k)];
}
}  // namespace detail

/// Sets pixel `(x, y)` (ignored outside the image) and, for `radius > 0`, the disc around it.
inline void draw_dot(Image<std::uint8_t>& image, int x, int y, const Rgb& colour, int radius = 0) {
  detail::require_rgb(image, "draw_dot: image");
  for (int dy = -radius; dy <= radius; ++dy)
    for (int dx = -radius; dx <= radius; ++dx)
      if (dx * dx + dy * dy <= radius * radius) detail::put(image, x + dx, y + dy, colour);
}

/// Draws the segment from `(x0, y0)` to `(x1, y1)` (pixel coordinates, Bresenham), clipped to
/// the image. O(length).
inline void draw_line(Image<std::uint8_t>& image, int x0, int y0, int x1, int y1,
                      const Rgb& colour) {
  detail::require_rgb(image, "draw_line: image");
  const int dx = std::abs(x1 - x0), sx = x0 < x1 ? 1 : -1;
  const int dy = -std::abs(y1 - y0), sy = y0 < y1 ? 1 : -1;
  int err = dx + dy;
  for (;;) {
    detail::put(image, x0, y0, colour);
    if (x0 == x1 && y0 == y1) break;
    const int e2 = 2 * err;
    if (e2 >= dy) err += dy, x0 += sx;
    if (e2 <= dx) err += dx, y0 += sy;
  }
}

/// Blends `colour` into the pixels set in `mask`: `out = (1 − alpha)·in + alpha·colour`.
/// Throws when the mask and the image differ in size or alpha is outside [0, 1].
inline void blend_mask(Image<std::uint8_t>& image, const Mask& mask, const Rgb& colour,
                       double alpha = 0.5) {
  detail::require_rgb(image, "blend_mask: image");
  if (mask.width != image.width || mask.height != image.height)
    throw Error(Status::invalid_argument, "blend_mask: mask and image differ in size");
  if (!(alpha >= 0 && alpha <= 1))
    throw Error(Status::invalid_argument, "blend_mask: alpha must be in [0, 1]");
  for (int y = 0; y < image.height; ++y)
    for (int x = 0; x < image.width; ++x)
      if (mask.at(x, y))
        for (int k = 0; k < 3; ++k)
          image(x, y, k) = static_cast<std::uint8_t>(std::lround(
              (1 - alpha) * image(x, y, k) + alpha * colour[static_cast<std::size_t>(k)]));
}

/// Projects every point of `cloud`, mapped into the camera frame by `T_camera_cloud`, with `K`
/// and draws it as a dot; points behind the camera (z ≤ 0) are skipped. Returns the number of
/// dots that landed in the image. Use it for the outline of a fitted model over the colour image.
template <PointCloud C>
std::size_t draw_points(Image<std::uint8_t>& image, const PinholeIntrinsics& K, const C& cloud,
                        const Similarity3d& T_camera_cloud, const Rgb& colour, int radius = 0) {
  detail::require_rgb(image, "draw_points: image");
  K.validate("draw_points: intrinsics");
  std::size_t drawn = 0;
  for (std::size_t i = 0; i < point_count(cloud); ++i) {
    const Eigen::Vector3d p =
        T_camera_cloud * Eigen::Vector3d(point_at(cloud, i).template cast<double>());
    if (!(p.z() > 0)) continue;
    const Eigen::Vector2d uv = K.project(p);
    const int x = static_cast<int>(std::lround(uv.x())), y = static_cast<int>(std::lround(uv.y()));
    if (!image.contains(x, y)) continue;
    draw_dot(image, x, y, colour, radius);
    ++drawn;
  }
  return drawn;
}

/// A false-colour RGB picture of a depth image: depths in [near, far] map blue → red, zero or
/// non-finite depth is black. Works for float (metres) and integer (raw units) depth.
template <class T>
[[nodiscard]] Image<std::uint8_t> colorize_depth(const Image<T>& depth, double near, double far) {
  depth.validate("colorize_depth: depth");
  if (!(far > near)) throw Error(Status::invalid_argument, "colorize_depth: need far > near");
  Image<std::uint8_t> out(depth.width, depth.height, 3, 0);
  for (int y = 0; y < depth.height; ++y)
    for (int x = 0; x < depth.width; ++x) {
      const double d = static_cast<double>(depth(x, y, 0));
      if (!(std::isfinite(d) && d > 0)) continue;
      const double t = std::clamp((d - near) / (far - near), 0.0, 1.0);
      // A simple blue-cyan-yellow-red ramp.
      const double r = std::clamp(2 * t - 0.5, 0.0, 1.0), g = 1 - std::abs(2 * t - 1),
                   b = std::clamp(1.5 - 2 * t, 0.0, 1.0);
      out(x, y, 0) = static_cast<std::uint8_t>(255 * r);
      out(x, y, 1) = static_cast<std::uint8_t>(255 * g);
      out(x, y, 2) = static_cast<std::uint8_t>(255 * b);
    }
  return out;
}

}  // namespace cadfit
