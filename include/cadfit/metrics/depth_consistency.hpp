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
#include <cstdint>
#include <functional>
#include <memory>
#include <numbers>
#include <optional>
#include <vector>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/support_plane.hpp"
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
  /// A model pixel outside the mask at most this many pixels below a mask pixel in its column
  /// (the band under an upright object where it meets its support), over observed depth within
  /// `depth_tolerance` of the rendered one, is not a disagreement (`Consistency::contact`): the
  /// camera sees the support at the model's own depth there, the contact line a mask cuts a
  /// pixel or two high. Above, beside or beyond the band a model too large still disagrees. 0
  /// (the default, ≤ 256): off, the same bits as without this option.
  int spill_depth_agree_px = 0;
  /// The plane the object rests on (`support_plane`; camera frame, unit normal), or none, and
  /// the band about it: a mask pixel whose observed point lies within `table_band` of the plane
  /// (camera units, ≥ 0) is the support seen through the mask's border, not the object, and
  /// counts nowhere (as a pixel without depth: no agreement, disagreement or miss), so a model
  /// sunk into the table or a few per cent too large gains nothing by covering it (see
  /// `ViewEvidenceOptions::table_band`). No plane or a band of 0 (the defaults): off, the same
  /// bits as without these options.
  std::optional<PlaneEquation> support_plane{};
  double table_band = 0.0;  ///< see `support_plane`
  /// Inside the mask, a model pixel whose rendered surface is seen more than this angle
  /// (degrees) from its normal (the model's outline too), over observed depth behind it by
  /// more than `depth_tolerance`, counts nowhere (see `ViewEvidenceOptions::grazing_deg`). 0
  /// (the default, in [0, 90)): off, the same bits as without this option.
  double grazing_deg = 0.0;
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
  /// Model pixels outside the mask in the contact band below it over depth that agrees
  /// (`ConsistencyOptions::spill_depth_agree_px`): not counted; 0 with the option off.
  std::size_t contact = 0;
  /// agree / (agree + disagree + missed + occluded_weight·occluded +
  /// known_occluder_weight·occluded_known), in [0, 1]; 0 when nothing is counted.
  double score = 0.0;
};

namespace detail {
/// The checks of `depth_consistency` (throws `Error` as it documents).
template <class T>
void check_consistency_inputs(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                              const ConsistencyOptions& options, const Mask* occluders) {
  K.validate("depth_consistency: intrinsics");
  if (options.border_px < 0 || options.border_px > 64)
    throw Error(Status::invalid_argument, "depth_consistency: border_px must be in [0, 64]");
  if (options.spill_depth_agree_px < 0 || options.spill_depth_agree_px > 256)
    throw Error(Status::invalid_argument,
                "depth_consistency: spill_depth_agree_px must be in [0, 256]");
  if (!(options.grazing_deg >= 0 && options.grazing_deg < 90))
    throw Error(Status::invalid_argument, "depth_consistency: grazing_deg must be in [0, 90)");
  if (occluders && (occluders->width != K.width || occluders->height != K.height))
    throw Error(Status::invalid_argument,
                "depth_consistency: occluders and intrinsics differ in size");
  if (depth.width != K.width || depth.height != K.height || mask.width != K.width ||
      mask.height != K.height)
    throw Error(Status::invalid_argument,
                "depth_consistency: depth, mask and intrinsics differ in size");
  if (!(options.table_band >= 0) || !std::isfinite(options.table_band) ||
      (options.support_plane && !(options.support_plane->normal.allFinite() &&
                                  std::isfinite(options.support_plane->offset) &&
                                  std::abs(options.support_plane->normal.norm() - 1.0) < 1e-6)))
    throw Error(Status::invalid_argument,
                "depth_consistency: need a finite table_band >= 0 and a finite support plane "
                "with a unit normal");
}

/// Marks with 2, in `ring` (per pixel of `window`, as `mask_border_ring` makes it), the pixels
/// of `mask` whose observed point lies within `ConsistencyOptions::table_band` of its support
/// plane (back-projected with `K.unproject`, as `support_plane` finds the plane): the pixels
/// `depth_consistency` skips.
/// Nothing without a plane or with a band of 0. O(window pixels).
template <class T>
void mark_table_pixels(std::vector<std::uint8_t>& ring, const Image<T>& depth, const Mask& mask,
                       const MaskWindow& window, const PinholeIntrinsics& K,
                       const ConsistencyOptions& options) {
  if (!options.support_plane || !(options.table_band > 0)) return;
  const PlaneEquation& plane = *options.support_plane;
  const auto w = static_cast<std::size_t>(window.u1 - window.u0);
  for (int v = window.v0; v < window.v1; ++v)
    for (int u = window.u0; u < window.u1; ++u) {
      if (!mask.at(u, v)) continue;
      const double z = static_cast<double>(depth(u, v, 0)) * options.depth_scale;
      if (std::isfinite(z) && z > 0 && on_plane(K, plane, u, v, z, options.table_band))
        ring[static_cast<std::size_t>(v - window.v0) * w +
             static_cast<std::size_t>(u - window.u0)] = 2;
    }
}

/// Per pixel of `window` (row-major), whether it lies outside `mask` within `border_px`
/// (Chebyshev) of a mask pixel: the pixels `depth_consistency` does not count.
inline std::vector<std::uint8_t> mask_border_ring(const Mask& mask, const MaskWindow& window,
                                                  int border_px) {
  const int r = border_px, w = window.u1 - window.u0;
  std::vector<std::uint8_t> ring(
      static_cast<std::size_t>(w) * static_cast<std::size_t>(window.v1 - window.v0), 0);
  for (int v = window.v0; v < window.v1; ++v)
    for (int u = window.u0; u < window.u1; ++u) {
      if (mask.at(u, v)) continue;
      bool near = false;
      for (int dv = -r; dv <= r && !near; ++dv)
        for (int du = -r; du <= r; ++du)
          if ((du || dv) && u + du >= 0 && v + dv >= 0 && u + du < mask.width &&
              v + dv < mask.height && mask.at(u + du, v + dv)) {
            near = true;
            break;
          }
      ring[static_cast<std::size_t>(v - window.v0) * static_cast<std::size_t>(w) +
           static_cast<std::size_t>(u - window.u0)] = near;
    }
  return ring;
}

/// `depth_consistency` in its window, with the window's border ring (`mask_border_ring`, its
/// table pixels marked 2 by `mark_table_pixels`) and the
/// bounds of the mask's pixels in the window (`mask_bounds_in`) found before; inputs checked by
/// the caller. Only the pixels drawn and the mask's count, so only their bounds are visited.
/// `share_rendering`: the pose's rendering offered on this thread (`take_rendering`) is read
/// when it holds the window, instead of rendering again.
template <class T>
[[nodiscard]] Consistency depth_consistency_in(
    const Image<T>& depth, const Mask& mask, const MaskWindow& window,
    const std::vector<std::uint8_t>& ring, const PixelBounds& mask_bounds,
    const TriangleMeshD& mesh, const Similarity3d& T_camera_model,
    const ConsistencyOptions& options, const Mask* occluders, bool share_rendering = false) {
  Consistency c;
  // The view evidence's rendering of this pose when it was just made (a window around it)
  std::optional<WindowRendering> own;
  const WindowRendering* view =
      share_rendering ? take_rendering(mesh, T_camera_model, window) : nullptr;
  if (!view) view = &own.emplace(render_in_window(window, mesh, T_camera_model));
  const int u0 = window.u0, v0 = window.v0, u1 = window.u1;
  const auto w = static_cast<std::size_t>(u1 - u0);
  const int du = u0 - view->window.u0, dv = v0 - view->window.v0;  // into the rendered window
  const Image<float>& rendered = view->depth;
  const double tol = options.depth_tolerance, scale = options.depth_scale;
  const double grazing_cos = std::cos(options.grazing_deg * std::numbers::pi / 180.0);
  // Outside the pixels drawn and the mask's a pixel counts nowhere.
  const PixelBounds visit = bounds_union(bounds_within(view->drawn, window), mask_bounds);
  for (int v = visit.v0; v < visit.v1; ++v)
    for (int u = visit.u0; u < visit.u1; ++u) {
      const double zr = rendered(u - u0 + du, v - v0 + dv);
      const double zo = static_cast<double>(depth(u, v, 0)) * scale;
      const std::size_t at =
          static_cast<std::size_t>(v - v0) * w + static_cast<std::size_t>(u - u0);
      const bool observed = std::isfinite(zo) && zo > 0 && ring[at] != 2;  // 2: the table
      const bool in_mask = mask.at(u, v);
      if (zr > 0) {
        if (in_mask) {
          if (!observed) continue;
          if (std::abs(zr - zo) <= tol)
            ++c.agree;
          else if (options.grazing_deg > 0 && zr < zo - tol &&
                   rendered_grazing(rendered, view->window.K, u - view->window.u0,
                                    v - view->window.v0, grazing_cos))
            continue;  // read late at grazing incidence: as no depth
          else
            ++c.disagree;
        } else if (observed && zo < zr - tol) {
          if (occluders && occluders->at(u, v))
            ++c.occluded_known;
          else
            ++c.occluded;
        } else if ((observed || options.unobserved_disagrees) && !ring[at]) {
          if (options.spill_depth_agree_px > 0 && observed && std::abs(zr - zo) <= tol &&
              below_mask(mask, u, v, options.spill_depth_agree_px))
            ++c.contact;
          else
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
}  // namespace detail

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
/// Thread safety: pure. Many poses against one detection: `depth_consistency_scorer`.
template <class T>
[[nodiscard]] Consistency depth_consistency(const Image<T>& depth, const Mask& mask,
                                            const PinholeIntrinsics& K, const TriangleMeshD& mesh,
                                            const Similarity3d& T_camera_model,
                                            const ConsistencyOptions& options = {},
                                            const Mask* occluders = nullptr) {
  if (occluders && occluders->data.empty()) occluders = nullptr;
  detail::check_consistency_inputs(depth, mask, K, options, occluders);
  const auto window = mask_window(mask, K, options.margin_px, options.margin_fraction);
  if (!window) return {};
  std::vector<std::uint8_t> ring = detail::mask_border_ring(mask, *window, options.border_px);
  detail::mark_table_pixels(ring, depth, mask, *window, K, options);
  return detail::depth_consistency_in(depth, mask, *window, ring,
                                      detail::mask_bounds_in(mask, *window), mesh, T_camera_model,
                                      options, occluders);
}

/// `depth_consistency` of many poses against one detection: checks the inputs and finds the
/// window around `mask` and its border ring once, and returns a callable (mesh, T_camera_model)
/// → `Consistency` that gives what `depth_consistency(depth, mask, K, mesh, T_camera_model,
/// options, occluders)` gives, bit for bit. It keeps references to `depth` and `mask` and a copy
/// of `occluders` (empty: none); `depth` and `mask` must outlive it. Throws as
/// `depth_consistency`. Thread safety: the callable is const and may be called concurrently.
/// When `view_evidence_scorer`'s callable has just rendered the same mesh at the same pose on
/// this thread in a window that holds this one (`fit_detection` asks the evidence first, then
/// the rescore), its rendering is read instead of rendering again (the pixels of one camera at
/// one pose; the mesh must not change in place between the two calls).
template <class T>
[[nodiscard]] std::function<Consistency(const TriangleMeshD&, const Similarity3d&)>
depth_consistency_scorer(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                         const ConsistencyOptions& options = {}, const Mask& occluders = {}) {
  mask.validate("depth_consistency_scorer: mask");
  auto occ = std::make_shared<const Mask>(occluders);
  detail::check_consistency_inputs(depth, mask, K, options,
                                   occ->data.empty() ? nullptr : occ.get());
  const auto window = mask_window(mask, K, options.margin_px, options.margin_fraction);
  std::vector<std::uint8_t> border;
  if (window) {
    border = detail::mask_border_ring(mask, *window, options.border_px);
    detail::mark_table_pixels(border, depth, mask, *window, K, options);
  }
  auto ring = std::make_shared<const std::vector<std::uint8_t>>(std::move(border));
  const PixelBounds bounds = window ? detail::mask_bounds_in(mask, *window) : PixelBounds{};
  return [&depth, &mask, window, ring, bounds, occ, options](const TriangleMeshD& mesh,
                                                             const Similarity3d& T_camera_model) {
    if (!window) return Consistency{};
    return detail::depth_consistency_in(depth, mask, *window, *ring, bounds, mesh, T_camera_model,
                                        options, occ->data.empty() ? nullptr : occ.get(), true);
  };
}

}  // namespace cadfit
