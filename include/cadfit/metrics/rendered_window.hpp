#pragma once
/// \file
/// `render_in_window`: a posed model's depth rendered in the window around a detection mask,
/// the first step that `depth_consistency` and `view_evidence` share.

#include <optional>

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
};

/// Renders `mesh` at `T_camera_model` in a window found before (`mask_window`), as the overload
/// below does with the window it finds: the same bits, without finding the window again (the
/// scorers of one detection render many poses in one window). Throws as `DepthRenderer` does.
[[nodiscard]] inline WindowRendering render_in_window(const MaskWindow& window,
                                                      const TriangleMeshD& mesh,
                                                      const Similarity3d& T_camera_model) {
  DepthRenderer renderer(window.K, 1e-3);
  renderer.draw(mesh, T_camera_model, 1);
  return WindowRendering{window, renderer.depth()};
}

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
