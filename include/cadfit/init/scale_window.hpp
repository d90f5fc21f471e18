#pragma once
/// \file
/// Scale windows: the range a scale-estimating solve may move the scale in, set relative to a
/// size-ratio guess so that a model in millimetres, centimetres, metres or inches fits a scan in
/// metres with no flags.
///
/// The rule (used by `multi_start`, `retrieve`, the tools and the RGB-D pipeline): the first
/// scale guess s0 is the ratio of the clouds' RMS spreads about their centroids (target over
/// source); the solve's scale is then bounded to [s0 / f, s0 · f] with f =
/// `MultiStartOptions::relative_scale_window` (4 by default: a partial view's spread is rarely
/// under a third of the whole object's, and a factor of 4 either way still rules out the unit
/// confusions of 10, 25.4, 100 and 1000). Bounds the caller set on the solver itself are kept:
/// the window is intersected with them (and, when the two are disjoint, the solver's own bounds
/// win, so an explicit choice is never overridden).

#include <algorithm>
#include <cmath>
#include <limits>
#include <optional>
#include <string>

#include <Eigen/Core>

#include "cadfit/core/status.hpp"
#include "cadfit/estimate/umeyama.hpp"

namespace cadfit {

/// The scale bounds `solver` applies, when it has any: `estimator.bounds` of scale-ICP
/// (`Icp<ScaledPointToPoint, ...>`) or `transform.scale_min/scale_max` of rigid CPD.
template <class Solver>
[[nodiscard]] std::optional<ScaleBounds> solver_scale_bounds(const Solver& solver) {
  if constexpr (requires {
                  solver.estimator.bounds.lo;
                  solver.estimator.bounds.hi;
                }) {
    return ScaleBounds{solver.estimator.bounds.lo, solver.estimator.bounds.hi};
  } else if constexpr (requires {
                         solver.transform.scale_min;
                         solver.transform.scale_max;
                       }) {
    return ScaleBounds{solver.transform.scale_min, solver.transform.scale_max};
  } else {
    return std::nullopt;
  }
}

/// A copy of `solver` whose scale bounds (source → target), when it has any, are `bounds`;
/// solvers without scale bounds are returned unchanged.
template <class Solver>
[[nodiscard]] Solver with_scale_bounds(const Solver& solver, const ScaleBounds& bounds) {
  Solver s = solver;
  if constexpr (requires {
                  s.estimator.bounds.lo;
                  s.estimator.bounds.hi;
                }) {
    s.estimator.bounds = bounds;
  } else if constexpr (requires {
                         s.transform.scale_min;
                         s.transform.scale_max;
                       }) {
    s.transform.scale_min = bounds.lo;
    s.transform.scale_max = bounds.hi;
  }
  return s;
}

/// RMS distance of the columns of `points` from `centre`.
[[nodiscard]] inline double rms_spread(const Eigen::Matrix3Xd& points,
                                       const Eigen::Vector3d& centre) {
  if (points.cols() == 0) return 0.0;
  return std::sqrt((points.colwise() - centre).colwise().squaredNorm().mean());
}

/// The size-ratio guess of the scale that maps `source` onto `target`: the ratio of their RMS
/// spreads about their centroids (target over source). Throws `Error` (degenerate_input) when
/// either cloud has no spread (a single repeated point), naming which.
[[nodiscard]] inline double size_ratio_guess(const Eigen::Matrix3Xd& source,
                                             const Eigen::Matrix3Xd& target) {
  const double ss = rms_spread(source, source.rowwise().mean());
  const double st = rms_spread(target, target.rowwise().mean());
  if (!(ss > 0.0) || !std::isfinite(ss))
    throw Error(Status::degenerate_input,
                "scale guess: the source has no spread (all its points coincide)");
  if (!(st > 0.0) || !std::isfinite(st))
    throw Error(Status::degenerate_input,
                "scale guess: the target has no spread (all its points coincide)");
  return st / ss;
}

/// [guess / factor, guess · factor]. Throws `Error` (invalid_argument) unless guess > 0 and
/// factor ≥ 1 are finite.
[[nodiscard]] inline ScaleBounds relative_scale_window(double guess, double factor) {
  if (!(guess > 0.0) || !std::isfinite(guess))
    throw Error(Status::invalid_argument, "relative_scale_window: the guess must be positive");
  if (!(factor >= 1.0) || !std::isfinite(factor))
    throw Error(
        Status::invalid_argument,
        "relative_scale_window: the factor must be finite and >= 1, got " + std::to_string(factor));
  return {guess / factor, guess * factor};
}

/// The window `w` intersected with the solver's own bounds `own` (see the file comment); `own`
/// alone when the two are disjoint.
[[nodiscard]] inline ScaleBounds intersect_scale_bounds(const ScaleBounds& w,
                                                        const std::optional<ScaleBounds>& own) {
  if (!own) return w;
  const ScaleBounds both{std::max(w.lo, own->lo), std::min(w.hi, own->hi)};
  return both.lo <= both.hi ? both : *own;
}

/// True when `scale` sits on a bound of `b` (relative tolerance `tol`): the solve wanted to go
/// further, so the window (or the units) is probably wrong.
[[nodiscard]] inline bool at_scale_bound(double scale, const ScaleBounds& b, double tol = 1e-6) {
  const auto near = [&](double bound) {
    return std::isfinite(bound) && bound > 0.0 && std::abs(scale - bound) <= tol * bound;
  };
  return near(b.lo) || near(b.hi);
}

}  // namespace cadfit
