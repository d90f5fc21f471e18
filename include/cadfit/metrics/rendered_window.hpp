#pragma once
/// \file
/// `render_in_window`: a posed model's depth rendered in the window around a detection mask,
/// the first step that `depth_consistency` and `view_evidence` share.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <memory>
#include <optional>
#include <utility>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// A model's depth rendered in a window of the image (see `render_in_window`).
struct WindowRendering {
  MaskWindow window;   ///< the window (full-image pixel bounds and its own intrinsics)
  Image<float> depth;  ///< rendered depth per window pixel (camera units; 0: no model there)
  /// The pixels drawn, in full-image pixels inside `window` (empty: none; the depth is 0
  /// outside them): the scorers skip the rest of the window where only the mask counts.
  PixelBounds drawn;
};

namespace detail {
/// What a rendering is of: a mesh (its address and buffers, never read) at a pose, compared bit
/// for bit (`of`, `is`). The offer and the cache below key their renderings by it.
struct RenderedPose {
  const void* mesh = nullptr;       ///< the mesh rendered (its address, never read)
  const void* vertices = nullptr;   ///< its vertex buffer
  const void* triangles = nullptr;  ///< its triangle buffer
  Eigen::Index vertex_count = 0;    ///< its vertex count
  Eigen::Index triangle_count = 0;  ///< its triangle count
  Similarity3d T_camera_model;      ///< the pose rendered

  /// The key of `mesh` rendered at `T`.
  [[nodiscard]] static RenderedPose of(const TriangleMeshD& mesh, const Similarity3d& T) {
    return RenderedPose{&mesh,
                        mesh.vertices.data(),
                        mesh.triangles.data(),
                        mesh.vertices.cols(),
                        mesh.triangles.cols(),
                        T};
  }
  /// Whether this is `mesh` (the same buffers and counts) at exactly `T` (the same bits; NaN
  /// equals nothing).
  [[nodiscard]] bool is(const TriangleMeshD& mesh, const Similarity3d& T) const {
    return this->mesh == &mesh && vertices == mesh.vertices.data() &&
           triangles == mesh.triangles.data() && vertex_count == mesh.vertices.cols() &&
           triangle_count == mesh.triangles.cols() && T_camera_model.scale == T.scale &&
           (T_camera_model.rotation.array() == T.rotation.array()).all() &&
           (T_camera_model.translation.array() == T.translation.array()).all();
  }
};

/// A rendering that `view_evidence_scorer` leaves for the next render-and-compare score of the
/// same pose on the same thread (`pose_score` asks the view evidence first, then the rescore):
/// `depth_consistency_scorer`, whose window lies inside the evidence's, reads its pixels there
/// instead of rendering the pose again. Taken once, then dropped.
struct OfferedRendering {
  bool valid = false;                           ///< holds a rendering not taken yet
  RenderedPose of;                              ///< what it is of
  std::shared_ptr<const WindowRendering> view;  ///< the window and its depth
};

/// Whether the model surface rendered at window pixel (x, y) of `rendered` (camera units; 0: no
/// model) is seen at grazing incidence: its normal, from the back-projected rendered depth of
/// the four neighbours 1 px away (with the window's intrinsics `K`), meets the pixel's ray at
/// more than the angle whose cosine is `cos_limit`; a pixel at the model's outline (a
/// neighbour outside the window or not drawn) is grazing too. O(1).
[[nodiscard]] inline bool rendered_grazing(const Image<float>& rendered, const PinholeIntrinsics& K,
                                           int x, int y, double cos_limit) {
  if (x < 1 || y < 1 || x + 1 >= rendered.width || y + 1 >= rendered.height) return true;
  const auto point = [&](int px, int py) {
    const double z = rendered(px, py);
    return Eigen::Vector3d((px - K.cx) * z / K.fx, (py - K.cy) * z / K.fy, z);
  };
  if (!(rendered(x - 1, y) > 0) || !(rendered(x + 1, y) > 0) || !(rendered(x, y - 1) > 0) ||
      !(rendered(x, y + 1) > 0))
    return true;
  const Eigen::Vector3d n =
      (point(x + 1, y) - point(x - 1, y)).cross(point(x, y + 1) - point(x, y - 1));
  const Eigen::Vector3d ray((x - K.cx) / K.fx, (y - K.cy) / K.fy, 1.0);
  return std::abs(n.dot(ray)) < cos_limit * n.norm() * ray.norm();
}

/// Whether pixel (u, v) lies at most `rows` pixels below a pixel of `mask` in its column (a
/// mask pixel at (u, v − k) for some 1 ≤ k ≤ rows): the band under an upright object's
/// silhouette where it meets its support, the contact line (`spill_depth_agree_px` of
/// `ViewEvidenceOptions` and `ConsistencyOptions`). O(rows).
inline bool below_mask(const Mask& mask, int u, int v, int rows) {
  for (int k = 1; k <= rows && v - k >= 0; ++k)
    if (mask.at(u, v - k)) return true;
  return false;
}

/// The bounds of the pixels of `window` (full-image pixels) that `mask` holds; empty when it
/// holds none there. O(window pixels).
[[nodiscard]] inline PixelBounds mask_bounds_in(const Mask& mask, const MaskWindow& window) {
  PixelBounds b;
  for (int v = window.v0; v < window.v1; ++v) {
    int lo = window.u1, hi = window.u0 - 1;
    for (int u = window.u0; u < window.u1; ++u)
      if (mask.at(u, v)) {
        lo = std::min(lo, u);
        hi = u;
      }
    if (lo <= hi) b.add_row(v, lo, hi);
  }
  return b;
}

/// The smallest bounds holding `a` and `b` (either may be empty).
[[nodiscard]] inline PixelBounds bounds_union(const PixelBounds& a, const PixelBounds& b) {
  if (a.empty()) return b;
  if (b.empty()) return a;
  return PixelBounds{std::min(a.u0, b.u0), std::min(a.v0, b.v0), std::max(a.u1, b.u1),
                     std::max(a.v1, b.v1)};
}

/// `b` clipped to `window` (full-image pixels).
[[nodiscard]] inline PixelBounds bounds_within(const PixelBounds& b, const MaskWindow& window) {
  PixelBounds c{std::max(b.u0, window.u0), std::max(b.v0, window.v0), std::min(b.u1, window.u1),
                std::min(b.v1, window.v1)};
  return c.empty() ? PixelBounds{} : c;
}

/// This thread's offered rendering.
inline OfferedRendering& offered_rendering() {
  thread_local OfferedRendering offer;
  return offer;
}

/// Whether two windows come from the same camera (focal lengths and principal point in the full
/// image) and `inner` lies inside `outer`.
inline bool window_inside(const MaskWindow& inner, const MaskWindow& outer) {
  return inner.K.fx == outer.K.fx && inner.K.fy == outer.K.fy &&
         inner.K.cx + inner.u0 == outer.K.cx + outer.u0 &&
         inner.K.cy + inner.v0 == outer.K.cy + outer.v0 && inner.u0 >= outer.u0 &&
         inner.v0 >= outer.v0 && inner.u1 <= outer.u1 && inner.v1 <= outer.v1;
}

/// Whether two windows are the same pixels of the same camera (every field the rendering reads).
[[nodiscard]] inline bool same_window(const MaskWindow& a, const MaskWindow& b) {
  return a.u0 == b.u0 && a.v0 == b.v0 && a.u1 == b.u1 && a.v1 == b.v1 && a.K.fx == b.K.fx &&
         a.K.fy == b.K.fy && a.K.cx == b.K.cx && a.K.cy == b.K.cy && a.K.width == b.K.width &&
         a.K.height == b.K.height;
}

/// Leaves `view` (of `mesh` at `T_camera_model`) for the next `take_rendering` on this thread.
inline void offer_rendering(const TriangleMeshD& mesh, const Similarity3d& T_camera_model,
                            std::shared_ptr<const WindowRendering> view) {
  OfferedRendering& o = offered_rendering();
  o.valid = true;
  o.of = RenderedPose::of(mesh, T_camera_model);
  o.view = std::move(view);
}

/// The offered rendering when it is of `mesh` (the same buffers) at exactly `T_camera_model` and
/// its window holds `window` (same camera), dropped from the offer; else null. The caller reads
/// it before the next offer on this thread.
inline const WindowRendering* take_rendering(const TriangleMeshD& mesh,
                                             const Similarity3d& T_camera_model,
                                             const MaskWindow& window) {
  OfferedRendering& o = offered_rendering();
  if (!o.valid) return nullptr;
  o.valid = false;
  if (!o.of.is(mesh, T_camera_model) || !window_inside(window, o.view->window)) return nullptr;
  return o.view.get();
}
}  // namespace detail

/// Renders `mesh` at `T_camera_model` in a window found before (`mask_window`), as the overload
/// below does with the window it finds: the same bits, without finding the window again (the
/// scorers of one detection render many poses in one window). Throws as `DepthRenderer` does.
[[nodiscard]] inline WindowRendering render_in_window(const MaskWindow& window,
                                                      const TriangleMeshD& mesh,
                                                      const Similarity3d& T_camera_model) {
  DepthRenderer renderer(window.K, 1e-3, true);  // only the depth is read
  renderer.draw(mesh, T_camera_model, 1);
  PixelBounds drawn = renderer.drawn();
  if (!drawn.empty())
    drawn = PixelBounds{drawn.u0 + window.u0, drawn.v0 + window.v0, drawn.u1 + window.u0,
                        drawn.v1 + window.v0};
  return WindowRendering{window, std::move(renderer).take_depth(), drawn};
}

namespace detail {
/// This thread's renderings of the current `RenderCacheScope` (see `shared_render_in_window`):
/// the last `size` renderings made or asked for, each with what it is of. Entries are only
/// filled, and looked up, while a scope is open on the thread; the last scope to close empties
/// it.
struct RenderCache {
  /// How many renderings are kept (the duel of a turn range renders its fit once per rival).
  static constexpr std::size_t size = 4;
  /// One rendering and what it is of.
  struct Entry {
    RenderedPose of;                              ///< what it is of
    std::uint64_t used = 0;                       ///< when it was last made or asked for (0: empty)
    std::shared_ptr<const WindowRendering> view;  ///< the window and its depth
  };
  std::array<Entry, size> entries;  ///< the renderings kept
  std::uint64_t clock = 0;          ///< counts the look-ups
  int scopes = 0;                   ///< scopes open on this thread
};

/// This thread's rendering cache.
inline RenderCache& render_cache() {
  thread_local RenderCache cache;
  return cache;
}

/// While one lives on a thread, `shared_render_in_window` on that thread keeps its last few
/// renderings and hands out a kept one for a pose rendered again (the same mesh buffers, pose
/// bits and window): the same bits, rendered once. Open one only where every mesh rendered
/// stays alive and unchanged until it closes (`fit_detection`'s tasks: the library's models);
/// the last to close on a thread drops the renderings. Nests; neither copied nor moved.
class RenderCacheScope {
 public:
  /// Opens a scope on this thread.
  RenderCacheScope() { ++render_cache().scopes; }
  /// Closes it; the last one empties the cache.
  ~RenderCacheScope() {
    RenderCache& c = render_cache();
    if (--c.scopes == 0) c.entries = {};
  }
  RenderCacheScope(const RenderCacheScope&) = delete;             ///< not copied
  RenderCacheScope& operator=(const RenderCacheScope&) = delete;  ///< not copied
};

/// `render_in_window(window, mesh, T_camera_model)`, shared: inside a `RenderCacheScope` a kept
/// rendering of the same mesh (buffers and counts) at the same pose bits in the same window
/// when there is one (the least recently used of `RenderCache::size` makes room for a new one),
/// else a new one; outside any scope always a new one. The same bits either way.
[[nodiscard]] inline std::shared_ptr<const WindowRendering> shared_render_in_window(
    const MaskWindow& window, const TriangleMeshD& mesh, const Similarity3d& T_camera_model) {
  RenderCache& c = render_cache();
  if (c.scopes == 0)
    return std::make_shared<const WindowRendering>(render_in_window(window, mesh, T_camera_model));
  ++c.clock;
  RenderCache::Entry* oldest = &c.entries[0];
  for (RenderCache::Entry& e : c.entries) {
    if (e.used != 0 && e.of.is(mesh, T_camera_model) && same_window(e.view->window, window)) {
      e.used = c.clock;
      return e.view;
    }
    if (e.used < oldest->used) oldest = &e;
  }
  auto view =
      std::make_shared<const WindowRendering>(render_in_window(window, mesh, T_camera_model));
  *oldest = RenderCache::Entry{RenderedPose::of(mesh, T_camera_model), c.clock, view};
  return view;
}
}  // namespace detail

/// Renders `mesh` at `T_camera_model` (model → camera) in `mask_window(mask, K, margin_px,
/// margin_fraction)` with a 1 mm near plane (camera units of metres); `std::nullopt` when the
/// mask or its window is empty. Throws as `DepthRenderer` does (distortion is dropped by the
/// window). O(window pixels + triangles). Pure.
[[nodiscard]] inline std::optional<WindowRendering> render_in_window(
    const Mask& mask, const PinholeIntrinsics& K, const TriangleMeshD& mesh,
    const Similarity3d& T_camera_model, int margin_px, double margin_fraction) {
  const auto window = mask_window(mask, K, margin_px, margin_fraction);
  if (!window) return std::nullopt;
  return render_in_window(*window, mesh, T_camera_model);
}

}  // namespace cadfit
