#pragma once
/// \file
/// `mask_window`: the pixel window around a detection's mask that render-and-compare scores
/// look at, with the intrinsics of that window, so a model is rendered only where it matters.

#include <algorithm>
#include <optional>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"

namespace cadfit {

/// A window [u0, u1) × [v0, v1) of an image and the intrinsics of the window as an image of its
/// own (principal point shifted by (u0, v0), size u1 − u0 by v1 − v0, no distortion).
struct MaskWindow {
  int u0 = 0, v0 = 0, u1 = 0, v1 = 0;  ///< pixel bounds in the full image (u1, v1 exclusive)
  PinholeIntrinsics K;                 ///< intrinsics of the window
};

/// The bounding box of `mask` grown by max(`margin_px`, `margin_fraction` · the box's longer
/// side) on every side and clipped to the image of `K`; `std::nullopt` when the mask is empty or
/// the window is. The window's intrinsics drop distortion (the renderers are pinhole).
[[nodiscard]] inline std::optional<MaskWindow> mask_window(const Mask& mask,
                                                           const PinholeIntrinsics& K,
                                                           int margin_px, double margin_fraction) {
  const auto box = mask_bounding_box(mask);
  if (!box) return std::nullopt;
  const double side = std::max(box->x2 - box->x1, box->y2 - box->y1);
  const double margin = std::max(static_cast<double>(margin_px), margin_fraction * side);
  MaskWindow w;
  w.u0 = std::max(0, static_cast<int>(box->x1 - margin));
  w.v0 = std::max(0, static_cast<int>(box->y1 - margin));
  w.u1 = std::min(K.width, static_cast<int>(box->x2 + margin));
  w.v1 = std::min(K.height, static_cast<int>(box->y2 + margin));
  if (w.u1 <= w.u0 || w.v1 <= w.v0) return std::nullopt;
  w.K = K;
  w.K.distortion = {};
  w.K.cx -= w.u0;
  w.K.cy -= w.v0;
  w.K.width = w.u1 - w.u0;
  w.K.height = w.v1 - w.v0;
  return w;
}

}  // namespace cadfit
