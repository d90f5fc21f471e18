#pragma once
/// \file
/// Furniture hypotheses from planar patches: the rules of `scene/rules.hpp` applied to a
/// `PlaneSegmentation`, each hypothesis with its candidate initial poses and a crop box for the
/// later model fit (Günther et al., "Matching CAD Object Models in Semantic Mapping", §III).
///
/// Model frames: a hypothesis's poses are T_scene_model for a model in the canonical frame of
/// `cadfit/sim/office.hpp`: z up, x along the long side of the defining plane, origin at the
/// centre of the defining plane (table top, seat) or, for `origin ground` classes (shelves), on
/// the floor below it; chairs face −y (the backrest at +y). PCA gives the long axis only up to
/// sign, so PCA-yaw hypotheses carry both candidates (θ and θ + π) for the fit to try.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/scene/planes.hpp"
#include "cadfit/scene/rules.hpp"

namespace cadfit {

/// An oriented box: points x with |axesᵀ(x − centre)| ≤ half_extents componentwise.
struct OrientedBox {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();        ///< scan frame
  Eigen::Matrix3d axes = Eigen::Matrix3d::Identity();      ///< columns: the box axes (a rotation)
  Eigen::Vector3d half_extents = Eigen::Vector3d::Zero();  ///< along `axes`' columns
  /// Whether `p` lies inside or on the box.
  [[nodiscard]] bool contains(const Eigen::Vector3d& p) const {
    return ((axes.transpose() * (p - centre)).cwiseAbs().array() <= half_extents.array()).all();
  }
};

/// One object hypothesis.
struct Hypothesis {
  std::string class_name;        ///< the `ClassRule::name` it is an instance of
  std::size_t rule_index = 0;    ///< index of its class in the `RuleSet`
  std::size_t anchor_plane = 0;  ///< the plane the pose comes from (index into the segmentation)
  std::size_t seed_plane = 0;    ///< the plane that met the class's conditions
  /// Planes its relations matched (sorted, unique; may include the anchor when it is not the seed).
  std::vector<std::size_t> support_planes;
  /// T_scene_model candidates: two (yaw θ and θ + π) for PCA yaw, one for normal yaw; PCA-yaw
  /// hypotheses also get two per wall direction (`HypothesisOptions::wall_yaw_candidates`).
  std::vector<Similarity3d> initial_poses;
  /// Box around the anchor and support planes, enlarged by the class's crop margin, aligned with
  /// the first pose; down to 2 cm above the ground for `crop_to_ground` classes.
  OrientedBox crop_box;
  /// The room's wall directions (horizontal unit vectors, scene frame, largest wall first,
  /// distinct modulo 90°) for a PCA-yaw hypothesis (`HypothesisOptions::room_walls`): the fit
  /// may square its pose to them (`FurnitureFitOptions::snap_to_room`). Empty for `yaw normal`
  /// classes (a chair's yaw comes from its backrest and need not be square to the room).
  std::vector<Eigen::Vector3d> room_directions;
  /// Heights along up (up · centroid, scene frame) of the horizontal planes other than the
  /// anchor whose centroid lies in `crop_box` and whose occupied area is at least
  /// `HypothesisOptions::min_level_area`: levels the scan shows inside the object, where a fit
  /// may legitimately place the model's origin (`FurnitureFitOptions::max_height_change` is
  /// measured to the nearest of the anchor's height and these). On
  /// pcl_data_repo/room_scan2.pcd the chair rule anchors a chair on a 0.05 m² patch at 0.58 m
  /// (an armrest's height) while the seat is a 0.04 m² plane at 0.45 m.
  std::vector<double> level_heights;
};

namespace detail::scene {

inline bool orientation_ok(OrientationRequirement r, PlaneOrientation o) {
  switch (r) {
    case OrientationRequirement::horizontal:
      return o == PlaneOrientation::horizontal;
    case OrientationRequirement::vertical:
      return o == PlaneOrientation::vertical;
    case OrientationRequirement::other:
      return o == PlaneOrientation::other;
    case OrientationRequirement::upright:
      return o != PlaneOrientation::horizontal;
    case OrientationRequirement::any:
      break;
  }
  return true;
}

/// A horizontal unit direction in the plane of `p`: its major axis without the up component, or
/// up × normal when the major axis is (nearly) vertical.
inline Eigen::Vector3d horizontal_axis(const Plane& p, const Eigen::Vector3d& up) {
  Eigen::Vector3d h = p.rectangle.major_axis - p.rectangle.major_axis.dot(up) * up;
  if (p.orientation != PlaneOrientation::horizontal || h.norm() < 0.5) h = up.cross(p.normal);
  if (h.norm() < 1e-9)
    h = up.cross(Eigen::Vector3d::UnitX()).norm() > 1e-6 ? up.cross(Eigen::Vector3d::UnitX())
                                                         : up.cross(Eigen::Vector3d::UnitY());
  return h.normalized();
}

/// Horizontal distance from `q` to the footprint of `p`'s rectangle (0 inside): measured in the
/// horizontal frame (e1 = horizontal_axis, e2 = up × e1) against the bounding box of the
/// rectangle's projected corners — exact for horizontal planes.
inline double footprint_gap(const Plane& p, const Eigen::Vector3d& q, const Eigen::Vector3d& up) {
  const Eigen::Vector3d e1 = horizontal_axis(p, up), e2 = up.cross(e1);
  double lo1 = std::numeric_limits<double>::infinity(), hi1 = -lo1, lo2 = lo1, hi2 = -lo1;
  for (const Eigen::Vector3d& c : p.rectangle.corners()) {
    lo1 = std::min(lo1, c.dot(e1));
    hi1 = std::max(hi1, c.dot(e1));
    lo2 = std::min(lo2, c.dot(e2));
    hi2 = std::max(hi2, c.dot(e2));
  }
  const double a = q.dot(e1), b = q.dot(e2);
  const double da = std::max({lo1 - a, 0.0, a - hi1}), db = std::max({lo2 - b, 0.0, b - hi2});
  return std::hypot(da, db);
}

}  // namespace detail::scene

/// Whether plane `p` meets the class's own conditions (orientation, height, top, area, sides);
/// relations are not checked.
[[nodiscard]] inline bool meets_conditions(const Plane& p, const ClassRule& rule) {
  const double lo = std::min(p.rectangle.extents(0), p.rectangle.extents(1));
  const double hi = std::max(p.rectangle.extents(0), p.rectangle.extents(1));
  return detail::scene::orientation_ok(rule.orientation, p.orientation) &&
         rule.height.contains(p.height) && rule.top.contains(p.height_max) &&
         rule.area.contains(p.area) && rule.long_side.contains(hi) && rule.short_side.contains(lo);
}

/// The planes other than `self` that satisfy `relation` with respect to plane `self`, in index
/// order. O(planes).
[[nodiscard]] inline std::vector<std::size_t> relation_matches(const PlaneSegmentation& seg,
                                                               std::size_t self,
                                                               const PlaneRelation& relation) {
  std::vector<std::size_t> out;
  const Plane& a = seg.planes.at(self);
  for (std::size_t j = 0; j < seg.planes.size(); ++j) {
    if (j == self) continue;
    const Plane& b = seg.planes[j];
    if (!detail::scene::orientation_ok(relation.orientation, b.orientation)) continue;
    if (!relation.top_above.contains(b.height_max - a.height) ||
        !relation.above.contains(b.height - a.height) ||
        !relation.vertical_distance.contains(std::abs(b.height - a.height)) ||
        !relation.area.contains(b.area))
      continue;
    if (!(detail::scene::footprint_gap(a, b.rectangle.centre, seg.up) <= relation.max_gap))
      continue;
    out.push_back(j);
  }
  return out;
}

/// The candidate poses T_scene_model of a model anchored on plane `anchor` (see the file
/// comment): rotation columns (x, y, z) = (h, up × h, up) with h the anchor's horizontal major
/// axis, for h and −h; or, when `yaw_plane` is given, y = the horizontal normal of that plane
/// pointing away from the anchor, x = y × up (one pose). The origin is the anchor's rectangle
/// centre, or its foot on the ground plane for `PoseOrigin::ground`.
[[nodiscard]] inline std::vector<Similarity3d> initial_poses(
    const PlaneSegmentation& seg, std::size_t anchor, PoseOrigin origin,
    std::optional<std::size_t> yaw_plane = std::nullopt) {
  const Plane& a = seg.planes.at(anchor);
  const Eigen::Vector3d up = seg.up;
  Eigen::Vector3d t = a.rectangle.centre;
  if (origin == PoseOrigin::ground) {
    const Eigen::Vector3d n = seg.ground ? seg.planes[*seg.ground].normal : up;
    t -= a.height * n;
  }
  auto frame = [&](const Eigen::Vector3d& x) {
    Eigen::Matrix3d R;
    R.col(0) = x;
    R.col(1) = up.cross(x);
    R.col(2) = up;
    return Similarity3d::rigid(R, t);
  };
  if (yaw_plane) {
    const Plane& b = seg.planes.at(*yaw_plane);
    Eigen::Vector3d y = b.normal - b.normal.dot(up) * up;
    if (y.norm() > 1e-6) {
      y.normalize();
      Eigen::Vector3d away = b.rectangle.centre - a.rectangle.centre;
      away -= away.dot(up) * up;
      if (y.dot(away) < 0.0) y = -y;
      return {frame(y.cross(up))};
    }
  }
  const Eigen::Vector3d h = detail::scene::horizontal_axis(a, up);
  return {frame(h), frame(-h)};
}

/// How central `x` lies in `r`: 1 − |2(x − min)/(max − min) − 1| for a bounded range (1 at the
/// middle, 0 at either end), 1 for a range with an infinite end (no preference), 0 outside.
[[nodiscard]] inline double range_centrality(const Range& r, double x) {
  if (!r.contains(x)) return 0.0;
  if (!std::isfinite(r.min) || !std::isfinite(r.max) || !(r.max > r.min)) return 1.0;
  return 1.0 - std::abs(2.0 * (x - r.min) / (r.max - r.min) - 1.0);
}

/// The evidence that plane `p` is the defining plane of `rule`, given that it meets the
/// conditions and the relations matched `matched` planes in all (see `make_hypotheses`): the
/// mean centrality (`range_centrality`) of its height, top, area and sides in the rule's bounded
/// ranges (0.5 when the rule bounds none), plus 0.5 per relation (a seat with a backrest is more
/// specific evidence than a bare horizontal patch). In [0, 1 + 0.5·relations].
[[nodiscard]] inline double rule_score(const Plane& p, const ClassRule& rule) {
  const double lo = std::min(p.rectangle.extents(0), p.rectangle.extents(1));
  const double hi = std::max(p.rectangle.extents(0), p.rectangle.extents(1));
  const std::pair<const Range*, double> terms[] = {{&rule.height, p.height},
                                                   {&rule.top, p.height_max},
                                                   {&rule.area, p.area},
                                                   {&rule.long_side, hi},
                                                   {&rule.short_side, lo}};
  double sum = 0.0;
  int n = 0;
  for (const auto& [r, x] : terms)
    if (std::isfinite(r->min) && std::isfinite(r->max)) {
      sum += range_centrality(*r, x);
      ++n;
    }
  return (n > 0 ? sum / n : 0.5) + 0.5 * static_cast<double>(rule.relations.size());
}

/// Options of `make_hypotheses`.
struct HypothesisOptions {
  /// PCA-yaw hypotheses (tables, desks) also get initial poses along the directions of the
  /// this many largest walls (vertical planes of at least `min_wall_area`, directions distinct
  /// modulo 90° by `wall_yaw_separation_deg`, each unless within that of the PCA axis modulo
  /// 90°), both signs: furniture mostly stands square to the walls, while the PCA axis of a
  /// partly seen or cluttered top can be far off. 0 (the default), by measurement: on
  /// pcl_data_repo/room_scan1.pcd, where the visible top of the table along the x = −2.6 m wall
  /// is L-shaped and its PCA axis 20° off, the wall-aligned candidates are fitted but lose on
  /// coverage (the same pose as without, 106° against the measured 88°), and on pcl/office1.pcd
  /// they change nothing, at twice the fitting time.
  std::size_t wall_yaw_candidates = 0;
  double min_wall_area = 1.0;  ///< m² (cloud units²)
  /// PCA-yaw hypotheses get the directions of up to this many largest walls (the same walls as
  /// `wall_yaw_candidates`) as `Hypothesis::room_directions`. 1: a room's Manhattan frame is one
  /// direction modulo 90°, the largest wall's; on pcl_data_repo/room_scan1.pcd the next wall
  /// distinct from it (a 1.07 m² cupboard front 7.5° off the walls) squared a table to itself.
  /// 0: none.
  std::size_t room_walls = 1;
  double wall_yaw_separation_deg = 10.0;  ///< degrees
  /// Smallest occupied area (m², cloud units²) of a horizontal plane in the crop box that
  /// counts as a level of the object (`Hypothesis::level_heights`). 0.03: a chair seat's
  /// visible strip is 0.043 m² on room_scan2.pcd and 0.045 m² on pcl/office1.pcd.
  double min_level_area = 0.03;
};

/// Applies `rules` to the planes of `seg` and returns the hypotheses, class by class in rule
/// order, planes in segmentation order within a class.
///
/// A plane is a candidate of a class when it meets the class's conditions and every relation
/// matches at least its count (and at most its max) of planes. Every (plane, class) candidate is
/// weighed
/// (`rule_score`) and the explanations are kept best first (ties: earlier class, then earlier
/// plane): a candidate is kept when neither its plane nor its anchor is already claimed; the
/// anchor is chosen among the seed and the matched planes (`AnchorChoice`), and the seed, the
/// anchor and every matched plane become claimed, so each plane anchors at most one object and
/// a shelf's boards give one shelf, not one per board. So a desk top is not taken for a shelf
/// board only because the rules list shelves first. The yaw plane of a `yaw normal` class is the
/// largest plane its relation matched (ties: lower index). O(classes · planes²).
[[nodiscard]] inline std::vector<Hypothesis> make_hypotheses(
    const PlaneSegmentation& seg, const RuleSet& rules = default_rules(),
    const HypothesisOptions& options = {}) {
  struct Candidate {
    double score;
    std::size_t rule, plane;
    std::vector<std::size_t> support;
    std::optional<std::size_t> yaw_plane;
  };
  std::vector<Candidate> candidates;
  for (std::size_t r = 0; r < rules.classes.size(); ++r) {
    const ClassRule& rule = rules.classes[r];
    for (std::size_t i = 0; i < seg.planes.size(); ++i) {
      if (!meets_conditions(seg.planes[i], rule)) continue;
      Candidate c{rule_score(seg.planes[i], rule), r, i, {}, std::nullopt};
      bool ok = true;
      for (const PlaneRelation& rel : rule.relations) {
        const std::vector<std::size_t> m = relation_matches(seg, i, rel);
        if (m.size() < static_cast<std::size_t>(rel.min_count) ||
            (rel.max_count >= 0 && m.size() > static_cast<std::size_t>(rel.max_count))) {
          ok = false;
          break;
        }
        c.support.insert(c.support.end(), m.begin(), m.end());
        if (rel.name == rule.yaw_relation && !rule.yaw_relation.empty() && !m.empty()) {
          std::size_t best = m.front();
          for (const auto j : m)
            if (seg.planes[j].area > seg.planes[best].area) best = j;
          c.yaw_plane = best;
        }
      }
      if (!ok) continue;
      std::sort(c.support.begin(), c.support.end());
      c.support.erase(std::unique(c.support.begin(), c.support.end()), c.support.end());
      candidates.push_back(std::move(c));
    }
  }
  std::stable_sort(candidates.begin(), candidates.end(),
                   [](const Candidate& a, const Candidate& b) { return a.score > b.score; });
  std::vector<Hypothesis> out;
  std::vector<bool> claimed(seg.planes.size(), false);
  const Eigen::Vector3d up = seg.up;
  // Wall directions (horizontal, unit), largest walls first, distinct modulo 90°.
  const double separation = std::sin(options.wall_yaw_separation_deg * std::numbers::pi / 180.0);
  auto distinct90 = [&](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    // |sin 2φ| of the angle φ between a and b: small when a ∥ b or a ⟂ b.
    const double c = a.dot(b), s2 = up.dot(a.cross(b));
    return std::abs(2.0 * c * s2) > separation;
  };
  std::vector<Eigen::Vector3d> walls;
  {
    std::vector<std::size_t> vertical;
    for (std::size_t i = 0; i < seg.planes.size(); ++i)
      if (seg.planes[i].orientation == PlaneOrientation::vertical &&
          seg.planes[i].area >= options.min_wall_area)
        vertical.push_back(i);
    std::stable_sort(vertical.begin(), vertical.end(), [&](std::size_t a, std::size_t b) {
      return seg.planes[a].area > seg.planes[b].area;
    });
    for (const auto i : vertical) {
      if (walls.size() >= std::max(options.wall_yaw_candidates, options.room_walls)) break;
      Eigen::Vector3d d = up.cross(seg.planes[i].normal);
      if (d.norm() < 1e-6) continue;
      d.normalize();
      bool fresh = true;
      for (const auto& w : walls) fresh = fresh && distinct90(d, w);
      if (fresh) walls.push_back(d);
    }
  }
  for (const Candidate& cand : candidates) {
    const ClassRule& rule = rules.classes[cand.rule];
    const std::size_t i = cand.plane;
    const std::vector<std::size_t>& support = cand.support;
    if (claimed[i]) continue;
    std::size_t anchor = i;
    for (const auto j : support) {
      const Plane &pj = seg.planes[j], &pa = seg.planes[anchor];
      const bool better = rule.anchor == AnchorChoice::largest   ? pj.area > pa.area
                          : rule.anchor == AnchorChoice::lowest  ? pj.height < pa.height
                          : rule.anchor == AnchorChoice::highest ? pj.height > pa.height
                                                                 : false;
      if (better) anchor = j;
    }
    if (claimed[anchor]) continue;
    Hypothesis h;
    h.class_name = rule.name;
    h.rule_index = cand.rule;
    h.anchor_plane = anchor;
    h.seed_plane = i;
    h.support_planes = support;
    h.initial_poses = initial_poses(seg, anchor, rule.origin, cand.yaw_plane);
    if (!cand.yaw_plane)
      for (std::size_t w = 0; w < walls.size() && w < options.room_walls; ++w)
        h.room_directions.push_back(walls[w]);
    if (!cand.yaw_plane && !walls.empty()) {
      const Similarity3d first = h.initial_poses.front();
      const Eigen::Vector3d x0 = first.rotation.col(0);
      for (std::size_t wi = 0; wi < walls.size() && wi < options.wall_yaw_candidates; ++wi) {
        const Eigen::Vector3d& w = walls[wi];
        if (!distinct90(w, x0)) continue;
        for (const double sign : {1.0, -1.0}) {
          Similarity3d T = first;
          T.rotation.col(0) = sign * w;
          T.rotation.col(1) = up.cross(sign * w);
          T.rotation.col(2) = up;
          h.initial_poses.push_back(T);
        }
      }
    }
    claimed[i] = claimed[anchor] = true;
    for (const auto j : support) claimed[j] = true;

    // Crop box in the frame of the first pose.
    const Similarity3d& T = h.initial_poses.front();
    Eigen::Vector3d lo = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity()),
                    hi = -lo;
    auto extend = [&](const Plane& p) {
      for (const Eigen::Vector3d& c : p.rectangle.corners()) {
        const Eigen::Vector3d q = T.rotation.transpose() * (c - T.translation);
        lo = lo.cwiseMin(q);
        hi = hi.cwiseMax(q);
      }
    };
    extend(seg.planes[i]);
    extend(seg.planes[anchor]);
    for (const auto j : support) extend(seg.planes[j]);
    lo.array() -= rule.crop_margin;
    hi.array() += rule.crop_margin;
    if (rule.crop_to_ground) {
      const Eigen::Vector3d n = seg.ground ? seg.planes[*seg.ground].normal : up;
      const double d = seg.ground ? seg.planes[*seg.ground].offset : 0.0;
      lo.z() = -(n.dot(T.translation) - d) + 0.02;  // T's z axis is up
      hi.z() = std::max(hi.z(), lo.z());
    }
    h.crop_box.axes = T.rotation;
    h.crop_box.centre = T * Eigen::Vector3d(0.5 * (lo + hi));
    h.crop_box.half_extents = 0.5 * (hi - lo);
    for (std::size_t k = 0; k < seg.planes.size(); ++k) {
      const Plane& p = seg.planes[k];
      if (k != anchor && p.orientation == PlaneOrientation::horizontal &&
          p.area >= options.min_level_area && h.crop_box.contains(p.centroid))
        h.level_heights.push_back(up.dot(p.centroid));
    }
    out.push_back(std::move(h));
  }
  std::stable_sort(out.begin(), out.end(), [](const Hypothesis& a, const Hypothesis& b) {
    return a.rule_index < b.rule_index ||
           (a.rule_index == b.rule_index && a.seed_plane < b.seed_plane);
  });
  return out;
}

/// Indices of the points of `cloud` inside `box`, ascending. O(N).
template <PointCloud C>
[[nodiscard]] std::vector<std::uint32_t> points_in_box(const C& cloud, const OrientedBox& box) {
  std::vector<std::uint32_t> out;
  const std::size_t n = point_count(cloud);
  for (std::size_t i = 0; i < n; ++i)
    if (box.contains(point_at(cloud, i).template cast<double>()))
      out.push_back(static_cast<std::uint32_t>(i));
  return out;
}

}  // namespace cadfit
