#pragma once
/// \file
/// Render-and-compare consistency of a posed model with a depth image under a detection mask
/// (the verification step of model-based detection): agreeing, disagreeing, occluded and missed
/// pixels and the score they give.
///
/// Frames and units: the pose is T_camera_model (model → camera, scale included); depths in
/// camera units (the raw depth times `ConsistencyOptions::depth_scale`).

#include <cmath>
#include <cstddef>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/metrics/rendered_window.hpp"

namespace cadfit {

/// Settings of `depth_consistency`.
struct ConsistencyOptions {
  double depth_scale = 0.001;     ///< metres (camera units) per raw depth unit, as `DepthOptions`
  double depth_tolerance = 0.01;  ///< |rendered − observed| within this agrees (camera units)
  /// The region checked: the mask's bounding box grown by max(margin_px, margin_fraction × its
  /// larger side) on every side.
  int margin_px = 16;
  double margin_fraction = 0.5;  ///< see `margin_px`
  /// Weight of a model pixel hidden behind a nearer observed surface, as a fraction of a
  /// disagreement: 0 trusts every occluder; the default 0.5 keeps the table from hiding a model
  /// pushed through it (a bottle too large and too low) at half the cost of a visible error.
  double occluded_weight = 0.5;
  /// Weight of a model pixel behind a nearer observed surface inside a known occluder (another
  /// detection's mask, `depth_consistency`'s `occluders`): 0, that object hides it.
  double known_occluder_weight = 0.0;
  /// Whether a model pixel outside the mask where the camera has no depth (the shadow beside a
  /// near object, a dark lid) disagrees. Off by default: without depth nothing is observed
  /// there, as `view_evidence` counts it.
  bool unobserved_disagrees = false;
  /// Model pixels within this many pixels outside the mask are not counted (the mask border is
  /// uncertain by a pixel or two: hand-drawn masks miss by that much). 0: every pixel counts.
  /// The default 2 matches `view_evidence_scorer`'s border.
  int border_px = 2;
};

/// Pixel counts of `depth_consistency` and the score they give.
struct Consistency {
  std::size_t agree = 0;  ///< model pixel in the mask, depth within tolerance
  /// model pixel in the mask with other depth, or outside the mask (farther than `border_px`)
  /// over observed background that is not nearer
  std::size_t disagree = 0;
  std::size_t occluded =
      0;  ///< model pixel outside the mask behind a nearer observed surface (not counted)
  /// model pixel outside the mask behind a nearer observed surface inside a known occluder
  /// (another detection's mask): hidden by that object, counted at `known_occluder_weight`
  std::size_t occluded_known = 0;
  std::size_t missed = 0;  ///< mask pixel with valid depth that the model does not cover
  /// agree / (agree + disagree + missed + occluded_weight·occluded +
  /// known_occluder_weight·occluded_known), in [0, 1]; 0 when nothing is counted.
  double score = 0.0;
};

/// How well a model at a pose explains a detection in the depth image (a render-and-compare
/// check, as the verification step of model-based detection): the model is rendered with `K`
/// at `T_camera_model` in a region around the mask; each model pixel inside the mask agrees
/// when its depth matches the observed depth within `depth_tolerance` (pixels without depth are
/// skipped), a model pixel outside the mask (beyond `border_px`) over observed depth is a
/// free-space violation unless the observed surface there is nearer (an occluder); each mask pixel
/// with valid depth that the model leaves uncovered is a miss. Upside-down poses, wrong proportions
/// and wrong scales score low; partial occlusion does not. `occluders` (optional; null or empty:
/// none): pixels of other detections, where a model pixel behind the observed surface is hidden by
/// that object (counted at `known_occluder_weight`, default 0). Model pixels outside the mask
/// without observed depth are unknown unless `unobserved_disagrees`. Throws `Error` for invalid
/// intrinsics or a mask/depth/occluder/intrinsics size mismatch. O(region pixels + triangles).
/// Thread safety: pure.
template <class T>
[[nodiscard]] Consistency depth_consistency(const Image<T>& depth, const Mask& mask,
                                            const PinholeIntrinsics& K, const TriangleMeshD& mesh,
                                            const Similarity3d& T_camera_model,
                                            const ConsistencyOptions& options = {},
                                            const Mask* occluders = nullptr) {
  K.validate("depth_consistency: intrinsics");
  if (occluders && occluders->data.empty()) occluders = nullptr;
  if (options.border_px < 0 || options.border_px > 64)
    throw Error(Status::invalid_argument, "depth_consistency: border_px must be in [0, 64]");
  if (occluders && (occluders->width != K.width || occluders->height != K.height))
    throw Error(Status::invalid_argument,
                "depth_consistency: occluders and intrinsics differ in size");
  if (depth.width != K.width || depth.height != K.height || mask.width != K.width ||
      mask.height != K.height)
    throw Error(Status::invalid_argument,
                "depth_consistency: depth, mask and intrinsics differ in size");
  Consistency c;
  const auto view =
      render_in_window(mask, K, mesh, T_camera_model, options.margin_px, options.margin_fraction);
  if (!view) return c;
  const int u0 = view->window.u0, v0 = view->window.v0, u1 = view->window.u1, v1 = view->window.v1;
  const Image<float>& rendered = view->depth;
  const double tol = options.depth_tolerance, scale = options.depth_scale;
  const int r = options.border_px;
  // Whether a pixel outside the mask lies within `border_px` (Chebyshev) of it.
  const auto near_mask = [&](int u, int v) {
    for (int dv = -r; dv <= r; ++dv)
      for (int du = -r; du <= r; ++du)
        if ((du || dv) && u + du >= 0 && v + dv >= 0 && u + du < mask.width &&
            v + dv < mask.height && mask.at(u + du, v + dv))
          return true;
    return false;
  };
  for (int v = v0; v < v1; ++v)
    for (int u = u0; u < u1; ++u) {
      const double zr = rendered(u - u0, v - v0);
      const double zo = static_cast<double>(depth(u, v, 0)) * scale;
      const bool observed = std::isfinite(zo) && zo > 0;
      const bool in_mask = mask.at(u, v);
      if (zr > 0) {
        if (in_mask) {
          if (!observed) continue;
          if (std::abs(zr - zo) <= tol)
            ++c.agree;
          else
            ++c.disagree;
        } else if (observed && zo < zr - tol) {
          if (occluders && occluders->at(u, v))
            ++c.occluded_known;
          else
            ++c.occluded;
        } else if ((observed || options.unobserved_disagrees) && !near_mask(u, v)) {
          ++c.disagree;
        }
      } else if (in_mask && observed) {
        ++c.missed;
      }
    }
  const double total = static_cast<double>(c.agree + c.disagree + c.missed) +
                       options.occluded_weight * static_cast<double>(c.occluded) +
                       options.known_occluder_weight * static_cast<double>(c.occluded_known);
  c.score = total > 0 ? static_cast<double>(c.agree) / total : 0.0;
  return c;
}

}  // namespace cadfit
