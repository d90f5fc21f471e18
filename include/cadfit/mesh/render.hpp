#pragma once
/// \file
/// Depth rendering of triangle meshes: a z-buffer rasteriser with perspective-correct depth that
/// produces a float depth image plus an instance-label and a triangle-index buffer, so that
/// occlusion between several objects is exact. Uses the camera model of
/// `camera/intrinsics.hpp`: the camera looks down +z, x right, y down, and integer pixel
/// coordinates are pixel centres — so back-projecting the rendered depth with the same
/// intrinsics lands on the mesh surface.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// The bounds of the pixels a `DepthRenderer` drew: columns [u0, u1) and rows [v0, v1) of its
/// image (empty: u0 ≥ u1).
struct PixelBounds {
  int u0 = std::numeric_limits<int>::max();  ///< first column drawn
  int v0 = std::numeric_limits<int>::max();  ///< first row drawn
  int u1 = std::numeric_limits<int>::min();  ///< one past the last column drawn
  int v1 = std::numeric_limits<int>::min();  ///< one past the last row drawn
  /// Whether no pixel was drawn.
  [[nodiscard]] bool empty() const noexcept { return u0 >= u1 || v0 >= v1; }
  /// Grows the bounds to hold columns [lo, hi] of row v.
  void add_row(int v, int lo, int hi) noexcept {
    u0 = std::min(u0, lo);
    u1 = std::max(u1, hi + 1);
    v0 = std::min(v0, v);
    v1 = std::max(v1, v + 1);
  }
};

/// Renders meshes at poses into depth, label and triangle buffers.
///
/// For every pixel centre `(u, v)` the buffers hold the nearest surface along the pixel's ray:
/// `depth` its z (metres, or whatever unit the poses map into; 0 where nothing was drawn),
/// `labels` the label passed to `draw` (0 = background), `triangles` the triangle index within
/// that mesh (−1 = background). Depth is exact for planar triangles: 1/z is interpolated
/// linearly in screen space (perspective-correct interpolation). Triangles are clipped against
/// the near plane `z = near`. Both faces are drawn (no back-face culling), so open meshes show
/// their inside. A pixel centre exactly on a shared edge is drawn by both triangles with the
/// same depth; the first drawn wins ties.
///
/// Complexity: O(T + covered pixels) per `draw`. Thread safety: one renderer per thread.
/// Lens distortion is not rendered: intrinsics with distortion throw `Error(unsupported)`.
class DepthRenderer {
 public:
  /// Prepares empty buffers of the intrinsics' size. Throws `Error(invalid_argument)` for
  /// invalid intrinsics or `near_m ≤ 0`, `Error(unsupported)` for non-zero distortion.
  explicit DepthRenderer(const PinholeIntrinsics& K, double near_m = 1e-3)
      : DepthRenderer(K, near_m, false) {}

  /// As above; with `depth_only` the label and triangle buffers are not kept (`labels()` and
  /// `triangles()` are then empty images): a render-and-compare score that reads only the depth
  /// allocates, fills and writes half the bytes. The depth has the same bits either way.
  DepthRenderer(const PinholeIntrinsics& K, double near_m, bool depth_only)
      : K_(K), near_(near_m), depth_only_(depth_only) {
    K.validate("DepthRenderer: intrinsics");
    if (!K.distortion.is_zero())
      throw Error(Status::unsupported,
                  "DepthRenderer: lens distortion is not rendered; pass undistorted intrinsics");
    if (!(near_m > 0) || !std::isfinite(near_m))
      throw Error(Status::invalid_argument, "DepthRenderer: near_m must be positive");
    depth_ = Image<float>(K.width, K.height, 1, 0.f);
    if (!depth_only_) {
      labels_ = Image<std::int32_t>(K.width, K.height, 1, 0);
      triangles_ = Image<std::int32_t>(K.width, K.height, 1, -1);
    }
    zbuf_.assign(depth_.pixel_count(), empty_z());
  }

  /// Empties every buffer.
  void clear() {
    std::fill(depth_.data.begin(), depth_.data.end(), 0.f);
    std::fill(labels_.data.begin(), labels_.data.end(), 0);
    std::fill(triangles_.data.begin(), triangles_.data.end(), -1);
    std::fill(zbuf_.begin(), zbuf_.end(), empty_z());
    drawn_ = PixelBounds{};
    unresolved_ = PixelBounds{};
  }

  /// Draws `mesh` mapped into the camera frame by `T_camera_model` (`x_cam = s·R·x + t`, so
  /// a CAD model in millimetres is drawn in metres with s = 0.001), with instance `label`
  /// (non-zero). Throws for an invalid mesh or label 0.
  template <std::floating_point S>
  void draw(const TriangleMesh<S>& mesh, const Similarity3<S>& T_camera_model,
            std::int32_t label = 1) {
    mesh.validate("DepthRenderer::draw: mesh");
    if (label == 0)
      throw Error(Status::invalid_argument, "DepthRenderer::draw: label 0 is the background");
    const Similarity3<double> T = T_camera_model.template cast<double>();
    const Eigen::Index nv = mesh.vertices.cols();
    cam_.resize(3, nv);
    screen_.resize(3, nv);
    for (Eigen::Index i = 0; i < nv; ++i) {
      cam_.col(i) = T * Eigen::Vector3d(mesh.vertices.col(i).template cast<double>());
      // Each vertex projected once (a vertex is shared by about six triangles); a triangle with
      // a vertex before the near plane is clipped and projected from its clipped polygon.
      const Eigen::Vector3d p = cam_.col(i);
      if (p.z() >= near_) screen_.col(i) = project(p);
    }
    for (Eigen::Index f = 0; f < mesh.triangles.cols(); ++f) {
      const auto i0 = static_cast<Eigen::Index>(mesh.triangles(0, f)),
                 i1 = static_cast<Eigen::Index>(mesh.triangles(1, f)),
                 i2 = static_cast<Eigen::Index>(mesh.triangles(2, f));
      if (cam_(2, i0) >= near_ && cam_(2, i1) >= near_ && cam_(2, i2) >= near_) {
        // Unclipped: the polygon is the triangle itself (what clip_near returns for it).
        raster(screen_.col(i0), screen_.col(i1), screen_.col(i2), label,
               static_cast<std::int32_t>(f));
        continue;
      }
      std::array<Eigen::Vector3d, 4> poly;
      int n = 0;
      clip_near({cam_.col(i0), cam_.col(i1), cam_.col(i2)}, poly, n);
      for (int k = 1; k + 1 < n; ++k)
        raster(project(poly[0]), project(poly[static_cast<std::size_t>(k)]),
               project(poly[static_cast<std::size_t>(k + 1)]), label, static_cast<std::int32_t>(f));
    }
    resolve_depth();
  }

  /// Depth (z) of the nearest surface per pixel; 0 = nothing drawn.
  [[nodiscard]] const Image<float>& depth() const noexcept { return depth_; }
  /// The depth image, moved out of a renderer that is done (see `depth`).
  [[nodiscard]] Image<float> take_depth() && { return std::move(depth_); }
  /// Label of the nearest surface per pixel; 0 = background.
  [[nodiscard]] const Image<std::int32_t>& labels() const noexcept { return labels_; }
  /// Triangle index (within its mesh) of the nearest surface per pixel; −1 = background.
  [[nodiscard]] const Image<std::int32_t>& triangles() const noexcept { return triangles_; }
  /// The intrinsics rendered with.
  [[nodiscard]] const PinholeIntrinsics& intrinsics() const noexcept { return K_; }
  /// The bounds of the pixels drawn since construction or `clear` (empty when none was): every
  /// pixel outside them holds the background in every buffer.
  [[nodiscard]] const PixelBounds& drawn() const noexcept { return drawn_; }

 private:
  // Sutherland–Hodgman against z >= near: a triangle becomes 0, 3 or 4 vertices.
  void clip_near(const std::array<Eigen::Vector3d, 3>& tri, std::array<Eigen::Vector3d, 4>& out,
                 int& n) const {
    n = 0;
    for (int i = 0; i < 3; ++i) {
      const Eigen::Vector3d& a = tri[static_cast<std::size_t>(i)];
      const Eigen::Vector3d& b = tri[static_cast<std::size_t>((i + 1) % 3)];
      const bool ain = a.z() >= near_, bin = b.z() >= near_;
      if (ain) out[static_cast<std::size_t>(n++)] = a;
      if (ain != bin) {
        const double t = (near_ - a.z()) / (b.z() - a.z());
        Eigen::Vector3d p = a + t * (b - a);
        p.z() = near_;
        if (n < 4) out[static_cast<std::size_t>(n++)] = p;
      }
    }
  }

  /// With `depth_only`: the depth of every drawn pixel of the bounds drawn since the last call
  /// (`unresolved_`), 1/iz from the z-buffer's inverse depth (a pixel drawn before and not since
  /// gets the bits it had); then none is left unresolved. O(those bounds).
  void resolve_depth() {
    if (!depth_only_ || unresolved_.empty()) return;
    for (int v = unresolved_.v0; v < unresolved_.v1; ++v) {
      const std::size_t row = depth_.index(0, v);
      for (int u = unresolved_.u0; u < unresolved_.u1; ++u) {
        const std::size_t i = row + static_cast<std::size_t>(u);
        if (zbuf_[i] > 0.0) depth_.data[i] = static_cast<float>(1.0 / zbuf_[i]);
      }
    }
    unresolved_ = PixelBounds{};
  }

  /// With `depth_only`: row v's pixels us..ue of the triangle (u, v) `pa`, `pb`, `pc` with
  /// inverse depths `iza`, `izb`, `izc`: where the barycentric weights (edge functions times
  /// `inv_area`) are all ≥ 0 and the inverse depth iz is larger than the z-buffer's, the
  /// z-buffer takes iz; `drawn_lo`, `drawn_hi` grow to the pixels it took. The z-buffer holds
  /// the inverse depth: a pixel keeps the largest iz drawn there, 1/iz the least z (1/iz rounds
  /// monotonically: iz larger, z no larger), so the depth has the bits of the test on z of the
  /// full renderer (only the labels' first-drawn-wins ties differ, and there are none); the
  /// depth itself is written once per pixel when the draw ends (`resolve_depth`), not once per
  /// triangle drawn over it. Two pixels at a time with SSE2 (each lane the scalar expressions'
  /// operations in their order: the same bits), selecting rather than branching (a few pixels a
  /// row, each test a coin toss for a branch predictor).
  void raster_row_inverse_depth(int v, int us, int ue, const Eigen::Vector2d& pa,
                                const Eigen::Vector2d& pb, const Eigen::Vector2d& pc,
                                double inv_area, double iza, double izb, double izc, int& drawn_lo,
                                int& drawn_hi) {
    const double y = v;
    double* zrow = zbuf_.data() + depth_.index(0, v);
    int u = us;
#if defined(__SSE2__)
    const __m128d ay = _mm_set1_pd(pa.y() - y), by = _mm_set1_pd(pb.y() - y),
                  cy = _mm_set1_pd(pc.y() - y);
    const __m128d ax = _mm_set1_pd(pa.x()), bx = _mm_set1_pd(pb.x()), cx = _mm_set1_pd(pc.x());
    const __m128d ia = _mm_set1_pd(inv_area), one = _mm_set1_pd(1.0), zero = _mm_setzero_pd();
    const __m128d za = _mm_set1_pd(iza), zb = _mm_set1_pd(izb), zc = _mm_set1_pd(izc);
    const __m128d two = _mm_set1_pd(2.0);  // (integers: exact steps)
    __m128d x = _mm_set_pd(static_cast<double>(u + 1), static_cast<double>(u));
    for (; u + 1 <= ue; u += 2, x = _mm_add_pd(x, two)) {
      const __m128d w0 = _mm_mul_pd(
          _mm_sub_pd(_mm_mul_pd(_mm_sub_pd(bx, x), cy), _mm_mul_pd(by, _mm_sub_pd(cx, x))), ia);
      const __m128d w1 = _mm_mul_pd(
          _mm_sub_pd(_mm_mul_pd(_mm_sub_pd(cx, x), ay), _mm_mul_pd(cy, _mm_sub_pd(ax, x))), ia);
      const __m128d w2 = _mm_sub_pd(_mm_sub_pd(one, w0), w1);
      const __m128d iz =
          _mm_add_pd(_mm_add_pd(_mm_mul_pd(w0, za), _mm_mul_pd(w1, zb)), _mm_mul_pd(w2, zc));
      const __m128d old = _mm_loadu_pd(zrow + u);
      // !(w < 0) for each weight (NaN passes, as in the scalar test), and iz > the z-buffer's
      const __m128d in =
          _mm_and_pd(_mm_and_pd(_mm_and_pd(_mm_cmpnlt_pd(w0, zero), _mm_cmpnlt_pd(w1, zero)),
                                _mm_cmpnlt_pd(w2, zero)),
                     _mm_cmpgt_pd(iz, old));
      const int lanes = _mm_movemask_pd(in);
      if (lanes == 0) continue;
      _mm_storeu_pd(zrow + u, _mm_or_pd(_mm_and_pd(in, iz), _mm_andnot_pd(in, old)));
      const int first = (lanes & 1) ? u : u + 1, last = (lanes & 2) ? u + 1 : u;
      drawn_lo = std::min(drawn_lo, first);
      drawn_hi = std::max(drawn_hi, last);
    }
#endif
    for (; u <= ue; ++u) {
      const double x = u;
      const double w0 = ((pb.x() - x) * (pc.y() - y) - (pb.y() - y) * (pc.x() - x)) * inv_area;
      const double w1 = ((pc.x() - x) * (pa.y() - y) - (pc.y() - y) * (pa.x() - x)) * inv_area;
      const double w2 = 1.0 - w0 - w1;
      if (w0 < 0 || w1 < 0 || w2 < 0) continue;
      const double iz = w0 * iza + w1 * izb + w2 * izc;
      if (!(iz > zrow[u])) continue;
      zrow[u] = iz;
      drawn_lo = std::min(drawn_lo, u);
      drawn_hi = std::max(drawn_hi, u);
    }
  }

  /// A camera-frame point in front of the near plane as (u, v, 1/z): its pixel coordinates and
  /// its inverse depth, what the rasteriser interpolates.
  [[nodiscard]] Eigen::Vector3d project(const Eigen::Vector3d& p) const {
    return Eigen::Vector3d(K_.fx * p.x() / p.z() + K_.cx, K_.fy * p.y() / p.z() + K_.cy,
                           1.0 / p.z());
  }

  /// The z-buffer's value for a pixel where nothing is drawn: +∞ (depth), or 0 (inverse depth,
  /// with `depth_only`; see `raster`).
  [[nodiscard]] double empty_z() const noexcept {
    return depth_only_ ? 0.0 : std::numeric_limits<double>::infinity();
  }

  /// Draws the triangle of projected vertices (u, v, 1/z) `a`, `b`, `c` (see `project`).
  void raster(const Eigen::Vector3d& a, const Eigen::Vector3d& b, const Eigen::Vector3d& c,
              std::int32_t label, std::int32_t tri) {
    const Eigen::Vector2d pa = a.head<2>(), pb = b.head<2>(), pc = c.head<2>();
    const double area =
        (pb.x() - pa.x()) * (pc.y() - pa.y()) - (pb.y() - pa.y()) * (pc.x() - pa.x());
    if (!(std::abs(area) > 1e-12) || !std::isfinite(area)) return;
    const double minx = std::min({pa.x(), pb.x(), pc.x()}),
                 maxx = std::max({pa.x(), pb.x(), pc.x()});
    const double miny = std::min({pa.y(), pb.y(), pc.y()}),
                 maxy = std::max({pa.y(), pb.y(), pc.y()});
    const int u0 = static_cast<int>(std::max(0.0, std::ceil(minx)));
    const int u1 = static_cast<int>(std::min(double(K_.width - 1), std::floor(maxx)));
    const int v0 = static_cast<int>(std::max(0.0, std::ceil(miny)));
    const int v1 = static_cast<int>(std::min(double(K_.height - 1), std::floor(maxy)));
    if (u0 > u1 || v0 > v1) return;
    const double inv_area = 1.0 / area;
    const double iza = a.z(), izb = b.z(), izc = c.z();
    // Per row, the weights are linear in x: w_k(x) = α_k + β_k·x. A pixel where one of them lies
    // below −tol is rejected by the test below whatever its round-off (tol is 10⁸ times the
    // largest error of either evaluation), so each row only tests the span where all three are
    // at least −tol (padded by a pixel): the same pixels pass, with the same bits, but a sliver
    // (a cylinder's side) no longer tests its whole bounding box.
    const bool spans = u1 - u0 >= 4;
    double tol = 0.0, beta[3] = {0.0, 0.0, 0.0}, inv_beta[3] = {0.0, 0.0, 0.0};
    if (spans) {  // (only the rows' spans read them: a narrow triangle tests its whole box)
      const double cmax =
          std::max({std::abs(minx), std::abs(maxx), std::abs(miny), std::abs(maxy), 1.0});
      tol = 1e-8 * (4.0 * cmax * cmax * std::abs(inv_area) + 1.0);
      const double b0 = (pb.y() - pc.y()) * inv_area, b1 = (pc.y() - pa.y()) * inv_area;
      beta[0] = b0;
      beta[1] = b1;
      beta[2] = -b0 - b1;
      // 1/β_k once per triangle, not a division per row and edge: x below is then off by a few
      // ulps, far less than the pixel of padding, so the same pixels are tested.
      for (int k = 0; k < 3; ++k) inv_beta[k] = beta[k] != 0.0 ? 1.0 / beta[k] : 0.0;
    }
    for (int v = v0; v <= v1; ++v) {
      const double y = v;
      int us = u0, ue = u1;
      if (spans) {
        const double a0 = (pb.x() * (pc.y() - y) - (pb.y() - y) * pc.x()) * inv_area;
        const double a1 = (pc.x() * (pa.y() - y) - (pc.y() - y) * pa.x()) * inv_area;
        const double alpha[3] = {a0, a1, 1.0 - a0 - a1};
        double lo = u0, hi = u1;
        bool empty = false;
        for (int k = 0; k < 3; ++k) {
          if (beta[k] == 0.0) {
            empty = empty || alpha[k] < -tol;
            continue;
          }
          const double x = (-tol - alpha[k]) * inv_beta[k];  // w_k(x) = −tol
          if (!(std::abs(x) < 1e9)) continue;                // too far to bound the row: no limit
          if (beta[k] > 0.0)
            lo = std::max(lo, std::ceil(x - 1.0));
          else
            hi = std::min(hi, std::floor(x + 1.0));
        }
        if (empty || lo > hi) continue;
        us = static_cast<int>(lo);
        ue = static_cast<int>(hi);
      }
      int drawn_lo = ue + 1, drawn_hi = us - 1;  // the row's pixels drawn
      if (depth_only_) {
        raster_row_inverse_depth(v, us, ue, pa, pb, pc, inv_area, iza, izb, izc, drawn_lo,
                                 drawn_hi);
        if (drawn_lo <= drawn_hi) {
          drawn_.add_row(v, drawn_lo, drawn_hi);
          unresolved_.add_row(v, drawn_lo, drawn_hi);
        }
        continue;
      }
      for (int u = us; u <= ue; ++u) {
        const double x = u;
        // Barycentric weights from edge functions (signed by the area, so either winding works).
        const double w0 = ((pb.x() - x) * (pc.y() - y) - (pb.y() - y) * (pc.x() - x)) * inv_area;
        const double w1 = ((pc.x() - x) * (pa.y() - y) - (pc.y() - y) * (pa.x() - x)) * inv_area;
        const double w2 = 1.0 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const double iz = w0 * iza + w1 * izb + w2 * izc;
        const std::size_t i = depth_.index(u, v);
        const double z = 1.0 / iz;
        if (!(z < zbuf_[i])) continue;
        zbuf_[i] = z;
        depth_.data[i] = static_cast<float>(z);
        labels_.data[i] = label;
        triangles_.data[i] = tri;
        drawn_lo = std::min(drawn_lo, u);
        drawn_hi = std::max(drawn_hi, u);
      }
      if (drawn_lo <= drawn_hi) drawn_.add_row(v, drawn_lo, drawn_hi);
    }
  }

  PinholeIntrinsics K_;
  double near_;
  bool depth_only_ = false;
  Image<float> depth_;
  Image<std::int32_t> labels_;
  Image<std::int32_t> triangles_;
  std::vector<double> zbuf_;  // per pixel z (+∞: empty), or 1/z with depth_only_ (0: empty)
  PixelBounds drawn_;
  PixelBounds unresolved_;  // with depth_only_: drawn since the last `resolve_depth`
  Eigen::Matrix3Xd cam_;
  Eigen::Matrix3Xd screen_;  // per vertex (u, v, 1/z) when in front of the near plane
};

/// Renders one mesh at a pose and returns its depth image (0 = background). See `DepthRenderer`.
template <std::floating_point S>
[[nodiscard]] Image<float> render_depth(const TriangleMesh<S>& mesh,
                                        const Similarity3<S>& T_camera_model,
                                        const PinholeIntrinsics& K, double near_m = 1e-3) {
  DepthRenderer r(K, near_m);
  r.draw(mesh, T_camera_model);
  return r.depth();
}

}  // namespace cadfit
