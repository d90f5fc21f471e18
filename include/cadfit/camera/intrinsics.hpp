#pragma once
/// \file
/// `PinholeIntrinsics`: the pinhole camera model (with optional Brown–Conrady distortion) that
/// cadfit's back-projection and depth renderer share.
///
/// Camera frame: x right, y down, z forward (the camera looks down +z). Pixel `(u, v)` is
/// column u, row v; integer coordinates are pixel centres (the OpenCV / PCL convention), so
/// the centre of the top-left pixel is `(0, 0)`.

#include <cmath>
#include <string>

#include <Eigen/Core>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// Brown–Conrady lens distortion with radial k1, k2, k3 and tangential p1, p2 (the OpenCV
/// 5-coefficient model). Acts on normalised coordinates `(x, y) = (X/Z, Y/Z)`:
/// `x_d = x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²)`,
/// `y_d = y·(1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2y²) + 2 p2 x y`.
/// D. C. Brown, "Decentering distortion of lenses", Photogrammetric Engineering 32(3), 1966.
struct BrownConrady {
  /// Radial (k1, k2, k3) and tangential (p1, p2) coefficients, dimensionless, in OpenCV's order
  /// k1 k2 p1 p2 k3; all 0 by default: no distortion, the pinhole that rectified RGB-D data uses.
  double k1 = 0, k2 = 0, p1 = 0, p2 = 0, k3 = 0;

  /// True when every coefficient is zero (an ideal pinhole).
  [[nodiscard]] bool is_zero() const noexcept {
    return k1 == 0 && k2 == 0 && p1 == 0 && p2 == 0 && k3 == 0;
  }

  /// Distorts normalised coordinates.
  [[nodiscard]] Eigen::Vector2d distort(const Eigen::Vector2d& xy) const noexcept {
    const double x = xy.x(), y = xy.y();
    const double r2 = x * x + y * y;
    const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
    return {x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y};
  }

  /// Inverts `distort` by fixed-point iteration (the scheme of OpenCV's `undistortPoints`),
  /// `iterations` steps; exact for zero distortion. Converges for the moderate distortion of
  /// depth cameras (|k1| < ~0.5 within the image).
  [[nodiscard]] Eigen::Vector2d undistort(const Eigen::Vector2d& xy_d,
                                          int iterations = 20) const noexcept {
    if (is_zero()) return xy_d;
    Eigen::Vector2d xy = xy_d;
    for (int i = 0; i < iterations; ++i) {
      const double x = xy.x(), y = xy.y();
      const double r2 = x * x + y * y;
      const double radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3));
      const double dx = 2 * p1 * x * y + p2 * (r2 + 2 * x * x);
      const double dy = p1 * (r2 + 2 * y * y) + 2 * p2 * x * y;
      xy = Eigen::Vector2d((xy_d.x() - dx) / radial, (xy_d.y() - dy) / radial);
    }
    return xy;
  }
};

/// Pinhole intrinsics: focal lengths `fx, fy` and principal point `cx, cy` in pixels, the image
/// size, and optional lens distortion. Projection of a camera-frame point `(X, Y, Z)`, Z > 0:
/// `u = fx·x_d + cx`, `v = fy·y_d + cy` with `(x_d, y_d) = distort(X/Z, Y/Z)`.
/// Common values: PrimeSense / Kinect v1 "ROS default" 525, 525, 319.5, 239.5 at 640×480.
/// Thread safety: a plain value.
struct PinholeIntrinsics {
  double fx = 0;            ///< focal length along x, pixels (> 0)
  double fy = 0;            ///< focal length along y, pixels (> 0)
  double cx = 0;            ///< principal point column, pixels
  double cy = 0;            ///< principal point row, pixels
  int width = 0;            ///< image columns (> 0)
  int height = 0;           ///< image rows (> 0)
  BrownConrady distortion;  ///< zero by default

  /// Throws `Error(invalid_argument)` naming `what` and the bad field when fx or fy is not a
  /// finite positive number, cx or cy is not finite, width or height is not positive, or a
  /// distortion coefficient is not finite.
  void validate(const std::string& what = "intrinsics") const {
    auto bad = [&](const std::string& m) {
      throw Error(Status::invalid_argument, what + ": " + m);
    };
    if (!(std::isfinite(fx) && fx > 0))
      bad("fx = " + std::to_string(fx) + " must be a finite positive focal length");
    if (!(std::isfinite(fy) && fy > 0))
      bad("fy = " + std::to_string(fy) + " must be a finite positive focal length");
    if (!std::isfinite(cx)) bad("cx is not finite");
    if (!std::isfinite(cy)) bad("cy is not finite");
    if (width <= 0 || height <= 0)
      bad("image size " + std::to_string(width) + "x" + std::to_string(height) +
          " must be positive");
    const BrownConrady& d = distortion;
    if (!(std::isfinite(d.k1) && std::isfinite(d.k2) && std::isfinite(d.k3) &&
          std::isfinite(d.p1) && std::isfinite(d.p2)))
      bad("a distortion coefficient is not finite");
  }

  /// Pixel coordinates of camera-frame point `p` (precondition: p.z() > 0).
  [[nodiscard]] Eigen::Vector2d project(const Eigen::Vector3d& p) const noexcept {
    const Eigen::Vector2d xy = distortion.distort(Eigen::Vector2d(p.x() / p.z(), p.y() / p.z()));
    return {fx * xy.x() + cx, fy * xy.y() + cy};
  }

  /// Camera-frame point at depth `z` (along the optical axis, not along the ray) seen at pixel
  /// `(u, v)`: `X = x·z`, `Y = y·z`, `Z = z` with `(x, y) = undistort((u − cx)/fx, (v − cy)/fy)`.
  [[nodiscard]] Eigen::Vector3d unproject(double u, double v, double z) const noexcept {
    const Eigen::Vector2d xy = distortion.undistort(Eigen::Vector2d((u - cx) / fx, (v - cy) / fy));
    return {xy.x() * z, xy.y() * z, z};
  }

  /// The intrinsics of the same camera with the image scaled by `factor` (e.g. 0.5 for a
  /// half-resolution depth stream): focal lengths and principal point scale about the corner
  /// `(−0.5, −0.5)` so that pixel centres stay consistent. Throws for factor ≤ 0.
  [[nodiscard]] PinholeIntrinsics scaled(double factor) const {
    if (!(factor > 0))
      throw Error(Status::invalid_argument, "PinholeIntrinsics::scaled: factor must be positive");
    PinholeIntrinsics k = *this;
    k.fx *= factor;
    k.fy *= factor;
    k.cx = (cx + 0.5) * factor - 0.5;
    k.cy = (cy + 0.5) * factor - 0.5;
    k.width = static_cast<int>(std::lround(width * factor));
    k.height = static_cast<int>(std::lround(height * factor));
    return k;
  }
};

}  // namespace cadfit
