#pragma once
/// \file
/// The turns about a model's up axis that one frame cannot tell apart from a pose
/// (`turn_range`): a mug whose handle hides behind its body, or behind another object, renders
/// the same pixels over a wide range of turns, and a pose picked anywhere in that range is a
/// coin toss against the truth. The range says so, and its middle is the turn of least
/// worst-case error under a uniform prior over it.
///
/// Frames: poses are T_camera_model (model → camera); a turn by a about the model's z axis (the
/// up axis of the class convention, through the model origin) is T · Rz(a), which leaves a body
/// of revolution about that axis where it was.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <numbers>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/metrics/view_evidence.hpp"

namespace cadfit {

/// Settings of `turn_range`.
struct TurnRangeOptions {
  /// The turns tried: every k · `step_deg` (k = ±1, ±2, ... up to ±180°), in (0, 90].
  double step_deg = 5.0;
  /// A turned pose is indistinguishable from the pose when its duel cost exceeds the pose's by
  /// at most this many pixels (`ViewDuel::cost_b − cost_a` ≤ `noise_pixels`, ≥ 0). The demo's
  /// 12-sided mug bodies alone cost up to 7 pixels at turns between their facets; a handle that
  /// shows (or would show) costs tens to hundreds.
  double noise_pixels = 10.0;
  /// `TurnRange::ambiguous` when the range is wider than this (degrees, ≥ 0): 20° puts the
  /// truth more than 10° from the middle somewhere in it.
  double ambiguity_deg = 20.0;
};

/// What `turn_range` finds.
struct TurnRange {
  /// The range [lo_deg, hi_deg] of turns (degrees, relative to the pose, lo_deg ≤ 0 ≤ hi_deg)
  /// that cannot be told apart from the pose: every sampled turn from 0 out to each end is
  /// within `TurnRangeOptions::noise_pixels` of the pose's duel cost. [−180, 180] when every
  /// turn is (`full`).
  double lo_deg = 0.0;
  double hi_deg = 0.0;  ///< see `lo_deg`
  bool full = false;    ///< every sampled turn is indistinguishable (a body of revolution)
  /// hi_deg − lo_deg > `TurnRangeOptions::ambiguity_deg` (or `full`).
  bool ambiguous = false;
  /// The sampled turn that explains the frame best against the pose (largest cost_a − cost_b;
  /// degrees in (−180, 180]), its gain in pixels (cost_a − cost_b, ≤ 0 when none is better)
  /// and its `ViewDuel::preference`: a handle the view shows, where the pose puts none, makes it
  /// large.
  double best_turn_deg = 0.0;
  double best_gain = 0.0;        ///< see `best_turn_deg`
  double best_preference = 0.0;  ///< see `best_turn_deg`
  std::size_t duels = 0;         ///< duels run (2 · 180 / step − 1)
  /// The middle of the range (degrees; 0 when `full`): the turn of least worst-case error when
  /// the truth may lie anywhere in it.
  [[nodiscard]] double middle_deg() const noexcept { return full ? 0.0 : 0.5 * (lo_deg + hi_deg); }
};

/// `T_camera_model` turned about the model's z axis by `deg` degrees: T · Rz(deg).
[[nodiscard]] inline Similarity3d turned_about_up(const Similarity3d& T_camera_model, double deg) {
  Similarity3d T = T_camera_model;
  T.rotation = T_camera_model.rotation *
               Eigen::AngleAxisd(deg * std::numbers::pi / 180.0, Eigen::Vector3d::UnitZ()).matrix();
  return T;
}

/// Throws `Error(invalid_argument)`, naming `who`, for `TurnRangeOptions` out of range.
inline void check_turn_range_options(const TurnRangeOptions& o, const std::string& who) {
  if (!(o.step_deg > 0.0 && o.step_deg <= 90.0) || !(o.noise_pixels >= 0.0) ||
      !(o.ambiguity_deg >= 0.0))
    throw Error(Status::invalid_argument,
                who +
                    ": turn range needs 0 < step_deg <= 90, noise_pixels >= 0 and "
                    "ambiguity_deg >= 0");
}

/// The range of turns about the model's up axis that the frame cannot tell apart from
/// `T_camera_model`: `duel(T_camera_model, turned_about_up(T_camera_model, a))` (a `ViewDuel`
/// of the model at the pose, a, against the pose turned, b; e.g. `view_duel` or a
/// `FitOptions::duel` bound to the model) at every a = ±k · step up to ±180°; from 0 outward
/// each way the range grows while the turned pose costs at most `noise_pixels` more than the
/// pose, and stops at the first turn that costs more (so it is contiguous and holds 0). Also
/// the turn that explains the frame best against the pose (`TurnRange::best_turn_deg`).
/// The duel compares the renders only where they differ (`view_duel`), so the body's pixels,
/// equal at every turn, do not drown the handle's. Throws `Error(invalid_argument)` for options
/// out of range. Complexity: 2 · 180 / step duels. Thread safety: as `duel`.
template <class Duel>
[[nodiscard]] TurnRange turn_range(const Duel& duel, const Similarity3d& T_camera_model,
                                   const TurnRangeOptions& options = {}) {
  check_turn_range_options(options, "turn_range");
  const int half = std::max(1, static_cast<int>(std::lround(180.0 / options.step_deg)));
  const double step = 180.0 / half;
  TurnRange out;
  // gain[k + half] for turns k · step, k = −half + 1 .. half (the turn by ±180° once, as +180°).
  const auto at = [&](int k) {
    const ViewDuel d = duel(T_camera_model, turned_about_up(T_camera_model, k * step));
    ++out.duels;
    if (d.cost_a - d.cost_b > out.best_gain) {
      out.best_gain = d.cost_a - d.cost_b;
      out.best_turn_deg = k * step;
      out.best_preference = d.preference;
    }
    return d.cost_b - d.cost_a <= options.noise_pixels;
  };
  std::vector<char> same(static_cast<std::size_t>(2 * half), 0);  // index k + half − 1
  for (int k = -half + 1; k <= half; ++k)
    if (k != 0) same[static_cast<std::size_t>(k + half - 1)] = at(k) ? 1 : 0;
  const auto indistinguishable = [&](int k) {
    if (k == -half) k = half;  // −180° is +180°
    return same[static_cast<std::size_t>(k + half - 1)] != 0;
  };
  int hi = 0, lo = 0;
  while (hi < half && indistinguishable(hi + 1)) ++hi;
  while (lo > -half && indistinguishable(lo - 1)) --lo;
  if (hi - lo >= 2 * half - 1) {  // the two ends meet: every turn alike
    out.full = true;
    out.lo_deg = -180.0;
    out.hi_deg = 180.0;
  } else {
    out.lo_deg = lo * step;
    out.hi_deg = hi * step;
  }
  out.ambiguous = out.full || out.hi_deg - out.lo_deg > options.ambiguity_deg;
  return out;
}

}  // namespace cadfit
