#pragma once
/// \file
/// `cadfit::Convergence`: the stopping test of `Icp`, a small policy of its own (settings with
/// defaults, a per-solve `State`, and `update`, which sees one iteration and says whether the
/// solve has converged).
///
/// The test: an iteration counts as *settled* when the step it makes is small **and** the error
/// has stopped changing:
///   - rotation:    angle(ΔR) < rotation_tolerance (radians);
///   - translation: ‖ΔT·c − c‖ / extent < translation_tolerance, where c is the source centroid in
///     the target frame and extent the source's RMS radius (times the scale), so the threshold is
///     relative to the cloud and means the same in millimetres as in metres;
///   - scale:       |Δs| / s < scale_tolerance;
///   - error:       |e_k − e_{k−1}| ≤ error_tolerance · e_{k−1}, or ≤ translation_tolerance ·
///     extent (what a settled step can change it by; needed on exact data, where e → 0 and its
///     relative change never gets small).
/// The solve has converged after `patience` settled iterations in a row.
///
/// Why both and why patience: on real scans the correspondence set keeps changing by a few
/// points long after the pose has stopped moving, and a step test alone stops at the first small
/// step of a slow (point-to-point) tail, or never stops when the iterate alternates between two
/// correspondence sets (point-to-plane on the Stanford bunny: steps of 1.03e-7, 0.99e-7,
/// 1.03e-7 rad... around an absolute 1e-7 threshold). A relative tolerance above that
/// alternation's amplitude, the error test and a patience of a few iterations end every start
/// on the same answer. Zero tolerances switch the test off (a step is never < 0).

#include <cmath>
#include <limits>
#include <string>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// What one ICP iteration changed: the input of `Convergence::update`.
struct IcpStep {
  double rotation = 0.0;     ///< rotation angle of the step (radians)
  double translation = 0.0;  ///< motion of the source centroid divided by `extent` (no unit)
  double scale = 0.0;        ///< relative change of the scale, |Δs| / s (no unit)
  double error = 0.0;   ///< the solve's error at the iterate the step starts from (target units)
  double extent = 0.0;  ///< RMS radius of the source times its scale (target units)
};

/// The stopping test of `Icp` (see the file comment). Defaults: 1e-5 for the step (rotation in
/// radians, 5.7e-4 degrees; translation and scale relative), 1e-6 for the relative error change,
/// patience 3. Measured on the Stanford bunny pair (10°, 1 cm off, 5 mm gate): point-to-plane
/// ends every start `ok` in 8 to 14 iterations on the same answer to 1e-4 degrees;
/// point-to-point with Anderson acceleration ends `ok` in 24 to 49 iterations (9 starts of 10)
/// within 0.01 degrees of plain ICP's answer; noiseless fits stay accurate to 1e-6.
struct Convergence {
  /// Radians: a settled step rotates less than this (1e-5 rad = 5.7e-4 degrees, far below what
  /// scan noise lets ICP resolve; a tighter value makes the slow point-to-point tail run on).
  double rotation_tolerance = 1e-5;
  /// Relative to the source's extent (RMS radius × scale): a settled step moves the source's
  /// centroid less than this × extent (1e-5 × 5 cm = 0.5 µm on the bunny); also the absolute
  /// floor of the error test.
  double translation_tolerance = 1e-5;
  /// Relative: a settled step changes the scale by less than this × s.
  double scale_tolerance = 1e-5;
  /// Relative: the error of a settled iteration changed by at most this × the previous error
  /// (1e-6: a point entering or leaving the gate changes the error by more, so the test waits
  /// for the correspondence set to settle too).
  double error_tolerance = 1e-6;
  /// Settled iterations in a row needed to stop (≥ 1). 3 rides over a single small step in a
  /// slow tail and over a correspondence set that changes once more.
  int patience = 3;

  /// What the test remembers between iterations of one solve.
  struct State {
    int settled = 0;  ///< settled iterations in a row so far
    double previous_error = std::numeric_limits<double>::quiet_NaN();  ///< e_{k−1} (NaN: none)
  };

  /// Whether the step is small in rotation, translation and scale.
  [[nodiscard]] bool small_step(const IcpStep& step) const {
    return step.rotation < rotation_tolerance && step.translation < translation_tolerance &&
           step.scale < scale_tolerance;
  }

  /// Whether the error stopped changing since the previous iteration (false on the first).
  [[nodiscard]] bool flat_error(const IcpStep& step, double previous_error) const {
    if (!std::isfinite(previous_error)) return false;
    const double change = std::abs(step.error - previous_error);
    return change <= error_tolerance * previous_error ||
           change <= translation_tolerance * step.extent;
  }

  /// Feeds one iteration; true when the solve has converged (`patience` settled in a row).
  [[nodiscard]] bool update(State& state, const IcpStep& step) const {
    const bool settled = small_step(step) && flat_error(step, state.previous_error);
    state.previous_error = step.error;
    state.settled = settled ? state.settled + 1 : 0;
    return state.settled >= patience;
  }

  /// Throws `Error(invalid_argument)` for a negative or NaN tolerance or a patience below 1.
  void validate() const {
    const auto check = [](double v, const char* name) {
      if (!(v >= 0.0))
        throw Error(Status::invalid_argument,
                    std::string("ICP convergence: ") + name + " must be >= 0");
    };
    check(rotation_tolerance, "rotation_tolerance");
    check(translation_tolerance, "translation_tolerance");
    check(scale_tolerance, "scale_tolerance");
    check(error_tolerance, "error_tolerance");
    if (patience < 1)
      throw Error(Status::invalid_argument, "ICP convergence: patience must be at least 1");
  }
};

}  // namespace cadfit
