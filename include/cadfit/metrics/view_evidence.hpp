#pragma once
/// \file
/// What one depth frame says about a posed model beyond the scan → model distance: the
/// detection's silhouette, free space and visible-surface support (render and compare).
///
/// A partial view constrains only scan → model distances, so a model placed too small, or with a
/// handle where the image shows none, can still have every scan point on its surface. The frame
/// knows more: (1) the projected model should fill the detection mask and not spill past it
/// (silhouette); (2) model surface in front of the observed depth is impossible, the camera would
/// see it (free space); (3) model surface that faces the camera inside the mask must have depth
/// support: observed depth at the model's depth (visibility). `view_evidence` renders the model
/// once with a z-buffer in a region around the mask and counts each of these per pixel.
///
/// Frames and units: the pose is T_camera_model (model → camera, scale included); depths are in
/// camera units (metres), the raw depth image times `depth_scale`.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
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

/// Settings of `view_evidence`.
struct ViewEvidenceOptions {
  double depth_scale = 0.001;  ///< camera units (metres) per raw depth unit, as `DepthOptions`
  /// Depth agreement tolerance τ(z) = `tolerance` + `tolerance_z2` · z² (camera units): sensor
  /// noise of structured-light and ToF cameras grows with z². A rendered depth within τ of the
  /// observed one is support; one nearer than the observed by more than τ violates free space.
  double tolerance = 0.003;
  double tolerance_z2 = 0.003;  ///< see `tolerance` (per camera unit of depth, squared)
  /// The region checked: the mask's bounding box grown by max(margin_px, margin_fraction × its
  /// larger side) on every side (a model that spills further is clipped there).
  int margin_px = 16;
  double margin_fraction = 0.5;  ///< see `margin_px`
  /// Mask pixels count toward the silhouette only when their observed depth lies within this
  /// far behind the nearest rendered or observed object depth (camera units, plus τ): a loose
  /// detection mask that also covers the far background is not the object.
  double mask_depth_band = 0.25;
  /// Weight of a model pixel outside the mask behind a nearer observed surface in the
  /// silhouette's union: 0 trusts every occluder; the default 0.5 keeps a supporting table from
  /// hiding a model pushed through it (a cup upside down, a bottle too large and too low) for
  /// free, at half the cost of a pixel that spills over visible background.
  double occluded_weight = 0.5;
  /// Weight, in the silhouette's union, of a model pixel behind a nearer observed surface that
  /// lies inside a *known occluder* (another detection's mask, the `occluders` argument of
  /// `view_evidence`): another object in front hides that part of the model, so it is not
  /// contradicted. The default 0 lets a half-hidden can keep its full size; a detection's own
  /// mask cut by the occluder then no longer pulls the model inside the cut.
  double known_occluder_weight = 0.0;
  /// Whether a model pixel in the uncertain ring between the two masks (inside `outer`, outside
  /// `inner`) can violate free space. Off by default: at the object's border the observed depth
  /// mixes object and background, and a model of the right size whose rim covers those pixels
  /// is not contradicted there (a tight hand-drawn mask otherwise shrinks it by the ring).
  bool free_space_in_ring = false;
  /// The plane the object rests on (`support_plane`; camera frame, normal away from the
  /// support), or none. With a plane, the model's lowest point along the normal at the pose
  /// (`support_gap`) should touch it: `ViewEvidence::support` = exp(−½ (gap / support_sigma)²),
  /// so a model floating above its table, or sunk into it, costs. Without one (the default)
  /// `support` is 1 and the score has exactly the bits it has without this option.
  std::optional<PlaneEquation> support_plane{};
  double support_sigma = 0.005;  ///< see `support_plane` (camera units, > 0)
  /// A gap of at most this (camera units, ≥ 0) either way costs nothing; beyond it the excess
  /// counts: `support` = exp(−½ (max(0, |gap| − support_tolerance) / support_sigma)²). 0 (the
  /// default): every millimetre counts. Real frames (YCB-Video 000001, 000002) fit their objects
  /// 4-5 mm into the estimated shelf, which a tolerance absorbs.
  double support_tolerance = 0.0;
  /// A model sunk into the plane by at most max(support_tolerance, support_sink_tolerance)
  /// (camera units, ≥ 0) costs nothing, one floating above it only up to `support_tolerance`:
  /// an asymmetric band for a sensor whose objects' depth lies behind its table's near the
  /// contact (the real frames above) while a model floating above its table stays a
  /// contradiction. 0 (the default): the band is `support_tolerance` both ways, and the score
  /// has exactly the bits it has without this option.
  double support_sink_tolerance = 0.0;
  /// A model pixel outside `outer` at most this many pixels below a pixel of it in its column
  /// (image rows: the band under an upright object where it meets its support), over observed
  /// depth within τ of the rendered one, is not spill (`ViewEvidence::spill_agreed`): the camera
  /// sees the support at the model's own depth there, the contact line, which a hand-drawn or
  /// detector mask cuts a pixel or two high. Elsewhere (above or beside the mask, or beyond this
  /// band) a model too large still spills. 0 (the default, ≤ 256): off, and the score has
  /// exactly the bits it has without this option. `view_duel` ignores it.
  int spill_depth_agree_px = 0;
  /// With `support_plane`: a pixel of the inner mask (the object for sure) whose observed
  /// point lies within this distance of the plane (camera units, ≥ 0) is the support seen
  /// through the mask's border, not the object: it joins the uncertain ring (neither object nor
  /// background: no silhouette, no support, no spill). A detector's mask spills a few pixels
  /// past the object, and under an upright object those pixels show the table at the depth of
  /// the object's base, so a model sunk into the table, or a few per cent too large, covers them
  /// "supported" and outscores the truth, which cannot (cadfit-demo seed 9: mug_10 6.4% large,
  /// 5.6 mm into the table, gains 33 such pixels over the true mug_00). The object's own surface
  /// within this height of the plane drops out too, for every pose alike. 0 (the default) or no
  /// plane: off, the score has exactly the bits it has without this option. The same for the
  /// `inner` mask of `view_evidence_scorer` and `view_duel_scorer` made with these options.
  double table_band = 0.0;
  /// Inside `outer`, a model pixel whose rendered surface is seen more than this angle
  /// (degrees) from its normal (`detail::rendered_grazing`; the model's outline too) over
  /// observed depth behind it by more than τ violates nothing: no free-space violation, not
  /// unsupported (it counts toward the silhouette only). Depth cameras read surfaces at grazing
  /// incidence late (a can's lid seen 65-75 deg from its normal reads 5-15 mm behind it in
  /// YCB-Video 000001), which otherwise pulls a model down and small to meet it. Outside the
  /// mask nothing changes, so a model too large still spills and violates free space past the
  /// object. 0 (the default, in [0, 90)): off, and the score has exactly the bits it has
  /// without this option. `view_duel` ignores it.
  double grazing_deg = 0.0;
};

/// Pixel counts of `view_evidence` and the three scores they give (each in [0, 1], 1 = no
/// contradiction).
struct ViewEvidence {
  std::size_t rendered = 0;     ///< model pixels in the region
  std::size_t mask_pixels = 0;  ///< mask pixels that belong to the object (see `mask_depth_band`)
  std::size_t overlap = 0;      ///< model pixels inside the mask (of those `mask_pixels`)
  /// Model pixels outside the mask over observed surface that is not nearer (the model spills
  /// past the silhouette where the camera sees something else at or behind its depth). Pixels
  /// without depth outside the mask (the shadow beside a near object) are unknown, not spill.
  std::size_t spill = 0;
  /// Model pixels outside the mask that would be spill but lie in the contact band below it
  /// with the observed depth at the model's (`ViewEvidenceOptions::spill_depth_agree_px`; not
  /// in `spill` and not in the silhouette's union); 0 with the option off.
  std::size_t spill_agreed = 0;
  std::size_t occluded = 0;  ///< model pixels outside the mask behind a nearer observed surface
  /// Of `occluded`, those inside a known occluder's mask (weighted by `known_occluder_weight`).
  std::size_t occluded_known = 0;
  std::size_t free_space_violations = 0;  ///< model pixels nearer than the observed depth by > τ
  std::size_t observed = 0;               ///< model pixels with valid observed depth
  /// Model pixels inside the mask with valid depth: `supported` within τ (weighted by
  /// 1 − (Δ/τ)², so a tighter fit scores higher), `unsupported` behind the observed surface by
  /// more than τ (the camera sees the object's own surface in front of where the model puts it).
  double supported = 0.0;            ///< see above (weighted count)
  std::size_t in_mask_observed = 0;  ///< model pixels inside the mask with valid depth
  std::size_t unsupported = 0;       ///< see `supported`
  /// |model ∩ mask| / (|mask| + spill + occluded_weight · (occluded − occluded_known) +
  /// known_occluder_weight · occluded_known): the intersection over union of the silhouettes,
  /// model pixels hidden by a nearer surface counted at `occluded_weight` (at
  /// `known_occluder_weight` behind another detection).
  double silhouette = 0.0;
  double free_space = 0.0;  ///< 1 − free_space_violations / observed
  double visibility = 0.0;  ///< supported / in_mask_observed
  /// exp(−½ (support_gap / σ)²) with `ViewEvidenceOptions::support_plane` (σ its
  /// `support_sigma`; |support_gap| less its `support_tolerance`, a sunk gap less the larger of
  /// it and `support_sink_tolerance`); 1 without a plane.
  double support = 1.0;
  /// The model's lowest point above the support plane (`support_gap`; < 0: sunk into it), camera
  /// units; 0 without a plane.
  double support_gap = 0.0;
  /// silhouette · free_space · visibility (· support with a support plane): the product, so
  /// that any one contradiction is enough to lose.
  double score = 0.0;
};

/// The signed distance from `plane` of the lowest point of `mesh` posed by `T_camera_model`:
/// min over the mesh's vertices v of n · (T v) + d = s (Rᵀn) · v + n · t + d (a vertex is where a
/// linear function of the surface is least). > 0: the model floats above the plane; < 0: it is
/// sunk into it. +∞ for a mesh without vertices. O(vertices). Thread safety: pure.
[[nodiscard]] inline double support_gap(const TriangleMeshD& mesh,
                                        const Similarity3d& T_camera_model,
                                        const PlaneEquation& plane) {
  const Eigen::Vector3d m =
      T_camera_model.scale * (T_camera_model.rotation.transpose() * plane.normal);
  double low = std::numeric_limits<double>::infinity();
  for (Eigen::Index i = 0; i < mesh.vertices.cols(); ++i)
    low = std::min(low, m.dot(mesh.vertices.col(i)));
  return low + plane.normal.dot(T_camera_model.translation) + plane.offset;
}

namespace detail {
/// Throws `Error(invalid_argument)`, naming `who`, for invalid intrinsics, a depth / mask /
/// occluder / intrinsics size mismatch or options out of range (`view_evidence`, `view_duel`).
template <class T>
void check_view_inputs(const char* who, const Image<T>& depth, const Mask& inner, const Mask& outer,
                       const PinholeIntrinsics& K, const ViewEvidenceOptions& options,
                       const Mask* occluders) {
  K.validate(std::string(who) + ": intrinsics");
  if (occluders && occluders->data.empty()) occluders = nullptr;
  if (depth.width != K.width || depth.height != K.height || outer.width != K.width ||
      outer.height != K.height || inner.width != K.width || inner.height != K.height ||
      (occluders && (occluders->width != K.width || occluders->height != K.height)))
    throw Error(Status::invalid_argument,
                std::string(who) + ": depth, mask, occluders and intrinsics differ in size");
  if (!(options.depth_scale > 0) || !(options.tolerance >= 0) || !(options.tolerance_z2 >= 0) ||
      !(options.tolerance + options.tolerance_z2 > 0) || options.margin_px < 0 ||
      !(options.margin_fraction >= 0) || !(options.mask_depth_band > 0) ||
      !(options.occluded_weight >= 0 && options.occluded_weight <= 1) ||
      !(options.known_occluder_weight >= 0 && options.known_occluder_weight <= 1) ||
      !(options.support_sigma > 0) || !(options.support_tolerance >= 0) ||
      !(options.support_sink_tolerance >= 0) || !(options.table_band >= 0) ||
      !std::isfinite(options.table_band) || options.spill_depth_agree_px < 0 ||
      options.spill_depth_agree_px > 256 ||
      !(options.grazing_deg >= 0 && options.grazing_deg < 90) ||
      (options.support_plane && !(options.support_plane->normal.allFinite() &&
                                  std::isfinite(options.support_plane->offset) &&
                                  std::abs(options.support_plane->normal.norm() - 1.0) < 1e-6)))
    throw Error(Status::invalid_argument,
                std::string(who) +
                    ": need depth_scale > 0, tolerances >= 0 (not both 0), margins >= 0, "
                    "mask_depth_band > 0, occluded weights in [0, 1], support_sigma > 0, "
                    "support_tolerance >= 0, support_sink_tolerance >= 0, finite "
                    "table_band >= 0, "
                    "spill_depth_agree_px in [0, 256], grazing_deg in [0, 90) and a "
                    "finite support plane with a unit normal");
}

/// `inner` without its pixels on the support plane (`ViewEvidenceOptions::table_band`):
/// unchanged without a plane or with a band of 0. O(pixels).
template <class T>
[[nodiscard]] Mask inner_off_table(const Mask& inner, const Image<T>& depth,
                                   const PinholeIntrinsics& K, const ViewEvidenceOptions& options) {
  if (!options.support_plane || !(options.table_band > 0)) return inner;
  Mask out = inner;
  for (int v = 0; v < inner.height; ++v)
    for (int u = 0; u < inner.width; ++u)
      if (inner.at(u, v)) {
        const double z = static_cast<double>(depth(u, v, 0)) * options.depth_scale;
        if (std::isfinite(z) && z > 0 &&
            on_plane(K, *options.support_plane, u, v, z, options.table_band))
          out.set(u, v, false);
      }
  return out;
}

/// The observed depth (camera units) of the object under `inner` in `window`: the 5th
/// percentile of the valid depths there, not the minimum (a few flying pixels at the border are
/// not the object); +∞ when none is valid. It does not depend on the pose (`view_evidence` and
/// `view_duel` take the nearer of it and their renders' nearest depth).
template <class T>
[[nodiscard]] double inner_mask_depth(const Image<T>& depth, const Mask& inner,
                                      const MaskWindow& window, double depth_scale) {
  std::vector<double> zs;
  for (int v = window.v0; v < window.v1; ++v)
    for (int u = window.u0; u < window.u1; ++u)
      if (inner.at(u, v)) {
        const double z = static_cast<double>(depth(u, v, 0)) * depth_scale;
        if (std::isfinite(z) && z > 0) zs.push_back(z);
      }
  if (zs.empty()) return std::numeric_limits<double>::infinity();
  const auto k = static_cast<std::ptrdiff_t>(zs.size() / 20);
  std::nth_element(zs.begin(), zs.begin() + k, zs.end());
  return zs[static_cast<std::size_t>(k)];
}

/// `view_evidence` in the window around `outer` (`mask_window`), with `inner_mask_depth` and
/// the bounds of `inner` in the window (`mask_bounds_in`) found before; inputs checked by the
/// caller. Only the pixels drawn and those of `inner` count, so only their bounds are visited.
/// `offer`: the rendering is left for the next score of the same pose on this thread
/// (`offer_rendering`).
template <class T>
[[nodiscard]] ViewEvidence view_evidence_in(const Image<T>& depth, const Mask& inner,
                                            const Mask& outer, const MaskWindow& window,
                                            double inner_depth, const PixelBounds& inner_bounds,
                                            const TriangleMeshD& mesh,
                                            const Similarity3d& T_camera_model,
                                            const ViewEvidenceOptions& options,
                                            const Mask* occluders, bool offer = false) {
  const Mask& mask = outer;
  ViewEvidence e;
  const std::shared_ptr<const WindowRendering> shared =
      shared_render_in_window(window, mesh, T_camera_model);
  const WindowRendering& view = *shared;
  const Image<float>& rendered = view.depth;
  const int wu0 = window.u0, wv0 = window.v0;
  const double scale = options.depth_scale;
  const auto tol = [&](double z) { return options.tolerance + options.tolerance_z2 * z * z; };
  const auto observed_at = [&](int u, int v) {
    const double z = static_cast<double>(depth(u, v, 0)) * scale;
    return std::isfinite(z) && z > 0 ? z : 0.0;
  };
  // The object's depth: the nearest of the rendered model and of the observed depth in the mask
  // (a model placed too far back must not move the band behind the object).
  double z_near = std::numeric_limits<double>::infinity();
  for (int v = view.drawn.v0; v < view.drawn.v1; ++v)
    for (int u = view.drawn.u0; u < view.drawn.u1; ++u) {
      const double zr = rendered(u - wu0, v - wv0);
      if (zr > 0) z_near = std::min(z_near, zr);
    }
  z_near = std::min(z_near, inner_depth);
  const double z_far = z_near + options.mask_depth_band;
  const double grazing_cos = std::cos(options.grazing_deg * std::numbers::pi / 180.0);
  // Outside the pixels drawn and those of `inner` a pixel counts nowhere.
  const PixelBounds visit = bounds_union(view.drawn, inner_bounds);
  for (int v = visit.v0; v < visit.v1; ++v)
    for (int u = visit.u0; u < visit.u1; ++u) {
      const double zr = rendered(u - wu0, v - wv0);
      const bool in_mask = mask.at(u, v);
      double zo = observed_at(u, v);
      if (options.grazing_deg > 0 && in_mask && zr > 0 && zo > 0 && zr < zo - tol(zr) &&
          rendered_grazing(rendered, window.K, u - wu0, v - wv0, grazing_cos))
        zo = 0.0;  // read late at grazing incidence: as no depth
      const bool object_pixel = inner.at(u, v) && (zo == 0.0 || zo <= z_far + tol(zo));
      if (object_pixel) ++e.mask_pixels;
      if (!(zr > 0)) continue;
      ++e.rendered;
      const double t = tol(zr);
      if (zo > 0) {
        const bool ring = in_mask && !inner.at(u, v);
        ++e.observed;
        if (zr < zo - t && (options.free_space_in_ring || !ring)) ++e.free_space_violations;
      }
      if (object_pixel) {
        ++e.overlap;
        if (zo > 0) {
          ++e.in_mask_observed;
          const double d = (zr - zo) / t;
          if (std::abs(d) <= 1.0)
            e.supported += 1.0 - d * d;
          else if (d > 1.0)
            ++e.unsupported;
        }
      } else if (!in_mask && zo > 0) {
        if (zo < zr - t) {
          ++e.occluded;
          if (occluders && occluders->at(u, v)) ++e.occluded_known;
        } else if (options.spill_depth_agree_px > 0 && std::abs(zr - zo) <= t &&
                   below_mask(mask, u, v, options.spill_depth_agree_px))
          ++e.spill_agreed;
        else
          ++e.spill;
      }
    }
  const double uni = static_cast<double>(e.mask_pixels + e.spill) +
                     options.occluded_weight * static_cast<double>(e.occluded - e.occluded_known) +
                     options.known_occluder_weight * static_cast<double>(e.occluded_known);
  e.silhouette = uni > 0 ? static_cast<double>(e.overlap) / uni : 0.0;
  e.free_space = e.observed ? 1.0 - static_cast<double>(e.free_space_violations) /
                                        static_cast<double>(e.observed)
                            : 0.0;
  e.visibility = e.in_mask_observed ? e.supported / static_cast<double>(e.in_mask_observed) : 0.0;
  e.score = e.silhouette * e.free_space * e.visibility;
  if (options.support_plane) {
    e.support_gap = support_gap(mesh, T_camera_model, *options.support_plane);
    const double g = (e.support_gap < 0.0
                          ? std::max(0.0, -e.support_gap - std::max(options.support_tolerance,
                                                                    options.support_sink_tolerance))
                          : std::max(0.0, e.support_gap - options.support_tolerance)) /
                     options.support_sigma;
    e.support = std::exp(-0.5 * g * g);
    e.score *= e.support;
  }
  if (offer) offer_rendering(mesh, T_camera_model, shared);
  return e;
}
}  // namespace detail

/// Renders `mesh` at `T_camera_model` with `K` (distortion ignored) in a region around the
/// detection and compares it with the observed `depth` (raw units × `depth_scale`; 0 or
/// non-finite = no depth) pixel by pixel; see `ViewEvidence` for what is counted. The detection
/// is given by two nested masks: `inner` is the object for sure (the silhouette counts it and
/// the visible surface must be supported there), outside `outer` is not the object (model
/// pixels there spill); the ring between them (a loose or slightly misplaced mask border) is
/// neither. Pixels without observed depth count only toward the silhouette. `occluders`
/// (optional; null or empty: none) marks pixels of other detected objects: a model pixel there
/// behind the observed surface is hidden by that object (see `known_occluder_weight`). Throws
/// `Error(invalid_argument)` for invalid intrinsics, a depth/mask/occluder/intrinsics size
/// mismatch or options out of range. Complexity O(region pixels + triangles). Thread safety: pure.
template <class T>
[[nodiscard]] ViewEvidence view_evidence(const Image<T>& depth, const Mask& inner,
                                         const Mask& outer, const PinholeIntrinsics& K,
                                         const TriangleMeshD& mesh,
                                         const Similarity3d& T_camera_model,
                                         const ViewEvidenceOptions& options = {},
                                         const Mask* occluders = nullptr) {
  detail::check_view_inputs("view_evidence", depth, inner, outer, K, options, occluders);
  if (occluders && occluders->data.empty()) occluders = nullptr;
  const auto window = mask_window(outer, K, options.margin_px, options.margin_fraction);
  if (!window) return {};
  const Mask object = detail::inner_off_table(inner, depth, K, options);
  return detail::view_evidence_in(
      depth, object, outer, *window,
      detail::inner_mask_depth(depth, object, *window, options.depth_scale),
      detail::mask_bounds_in(object, *window), mesh, T_camera_model, options, occluders);
}

/// The result of `view_duel`: two renders compared only where they differ.
struct ViewDuel {
  /// Window pixels where the two renders differ: one covers the pixel and the other not, or both
  /// do at depths more than τ apart (`ViewEvidenceOptions::tolerance`).
  std::size_t differing = 0;
  /// The contradiction of render a (b) with the frame summed over the differing pixels, each in
  /// [0, 1]: a model pixel in the mask costs min(1, (Δ/τ)²) for its depth error Δ against the
  /// observed depth, a pixel in front of the observed surface (free space) or outside the mask
  /// over background at or behind it (spill) 1, one outside the mask behind a nearer surface
  /// `occluded_weight` (`known_occluder_weight` inside a known occluder), an object pixel of the
  /// mask the render leaves uncovered 1, and so does a pixel inside the outer mask that it leaves
  /// uncovered where the other render is at the observed depth (a handle is a few pixels wide:
  /// the ring between the masks may hold all of it); otherwise the ring and pixels without depth
  /// outside the mask cost nothing, as in `view_evidence`.
  double cost_a = 0.0;
  double cost_b = 0.0;  ///< see `cost_a`
  /// (cost_a − cost_b) / differing, in [−1, 1]: > 0 when b explains the pixels where the two
  /// disagree better than a; 0 when they do not differ.
  double preference = 0.0;
};

namespace detail {
/// `view_duel` in the window around `outer` (`mask_window`), with `inner_mask_depth` found
/// before; inputs checked by the caller.
template <class T>
[[nodiscard]] ViewDuel view_duel_in(const Image<T>& depth, const Mask& inner, const Mask& outer,
                                    const MaskWindow& window, double inner_depth,
                                    const TriangleMeshD& mesh_a, const Similarity3d& T_a,
                                    const TriangleMeshD& mesh_b, const Similarity3d& T_b,
                                    const ViewEvidenceOptions& options, const Mask* occluders) {
  ViewDuel out;
  const std::shared_ptr<const WindowRendering> shared_a =
      shared_render_in_window(window, mesh_a, T_a);
  const std::shared_ptr<const WindowRendering> shared_b =
      shared_render_in_window(window, mesh_b, T_b);
  const WindowRendering &va = *shared_a, &vb = *shared_b;
  const int u0 = window.u0, v0 = window.v0;
  const double scale = options.depth_scale;
  const auto tol = [&](double z) { return options.tolerance + options.tolerance_z2 * z * z; };
  // Where neither render drew, they do not differ: only the bounds of the pixels drawn count.
  const PixelBounds visit = bounds_union(va.drawn, vb.drawn);
  double z_near = std::numeric_limits<double>::infinity();
  for (int v = visit.v0; v < visit.v1; ++v)
    for (int u = visit.u0; u < visit.u1; ++u)
      for (const Image<float>* r : {&va.depth, &vb.depth})
        if (const double z = (*r)(u - u0, v - v0); z > 0) z_near = std::min(z_near, z);
  z_near = std::min(z_near, inner_depth);
  const double z_far = z_near + options.mask_depth_band;
  for (int v = visit.v0; v < visit.v1; ++v)
    for (int u = visit.u0; u < visit.u1; ++u) {
      const double za = va.depth(u - u0, v - v0), zb = vb.depth(u - u0, v - v0);
      const bool differ =
          (za > 0) != (zb > 0) || (za > 0 && std::abs(za - zb) > tol(std::min(za, zb)));
      if (!differ) continue;
      ++out.differing;
      double zo = static_cast<double>(depth(u, v, 0)) * scale;
      if (!(std::isfinite(zo) && zo > 0)) zo = 0.0;
      const bool in_inner = inner.at(u, v), in_outer = outer.at(u, v);
      const bool object_pixel = in_inner && (zo == 0.0 || zo <= z_far + tol(zo));
      const bool known = occluders && occluders->at(u, v);
      // Whether a render at depth z there is at the observed depth.
      const auto explains = [&](double z) { return z > 0 && std::abs(z - zo) <= tol(z); };
      const auto cost = [&](double zr, double z_other) {
        // Uncovered: the mask's object left out, or, inside the outer mask, what the other render
        // explains (a mug's handle is a few pixels wide: the eroded mask may hold none of it).
        if (!(zr > 0))
          return object_pixel || (zo > 0.0 && in_outer && explains(z_other)) ? 1.0 : 0.0;
        if (zo == 0.0) return 0.0;  // nothing observed: no contradiction
        const double t = tol(zr), d = (zr - zo) / t;
        if (object_pixel) return std::min(1.0, d * d);
        if (in_inner) return d < 1.0 ? 1.0 : 0.0;  // in front of far background: free space
        if (in_outer) return options.free_space_in_ring && d < -1.0 ? 1.0 : 0.0;
        if (d > 1.0) return known ? options.known_occluder_weight : options.occluded_weight;
        return 1.0;  // spill over background, or in front of it (free space)
      };
      out.cost_a += cost(za, zb);
      out.cost_b += cost(zb, za);
    }
  if (out.differing)
    out.preference = (out.cost_a - out.cost_b) / static_cast<double>(out.differing);
  return out;
}
}  // namespace detail

/// A duel of two posed models (`mesh_a` at `T_a`, `mesh_b` at `T_b`, T_camera_model each) over
/// one detection: both are rendered in the window of `view_evidence` and compared with the
/// observed `depth` only on the pixels where the renders differ (see `ViewDuel`). A score summed
/// over the whole mask lets fit noise on a mug's body hide its handle, or a bottle's cap and
/// neck, which cover a few per cent of the pixels; on the pixels where a handle turned by 30°,
/// or a body upside down, differs from the pose at hand, the frame says which one is there.
/// Masks, occluders, tolerances, the depth band and weights as in `view_evidence` (`inner`:
/// the object for sure, outside `outer`: not the object). Throws `Error(invalid_argument)` as
/// `view_evidence` does. Complexity O(window pixels + triangles of both). Thread safety: pure.
template <class T>
[[nodiscard]] ViewDuel view_duel(const Image<T>& depth, const Mask& inner, const Mask& outer,
                                 const PinholeIntrinsics& K, const TriangleMeshD& mesh_a,
                                 const Similarity3d& T_a, const TriangleMeshD& mesh_b,
                                 const Similarity3d& T_b, const ViewEvidenceOptions& options = {},
                                 const Mask* occluders = nullptr) {
  detail::check_view_inputs("view_duel", depth, inner, outer, K, options, occluders);
  if (occluders && occluders->data.empty()) occluders = nullptr;
  const auto window = mask_window(outer, K, options.margin_px, options.margin_fraction);
  if (!window) return {};
  return detail::view_duel_in(depth, inner, outer, *window,
                              detail::inner_mask_depth(depth, inner, *window, options.depth_scale),
                              mesh_a, T_a, mesh_b, T_b, options, occluders);
}

/// `view_evidence` with one mask for both: the mask is the object, outside it is not.
template <class T>
[[nodiscard]] ViewEvidence view_evidence(const Image<T>& depth, const Mask& mask,
                                         const PinholeIntrinsics& K, const TriangleMeshD& mesh,
                                         const Similarity3d& T_camera_model,
                                         const ViewEvidenceOptions& options = {}) {
  return view_evidence(depth, mask, mask, K, mesh, T_camera_model, options);
}

}  // namespace cadfit
