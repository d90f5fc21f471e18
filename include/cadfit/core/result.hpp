#pragma once
/// \file
/// `Result` and `IterationInfo`: what every solver (ICP, scale-ICP, CPD) returns and reports,
/// so that the multi-start driver, retrieval and the tools take any of them.

#include <cstddef>
#include <functional>
#include <string>

#include "cadfit/core/similarity.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// The outcome of one registration solve.
struct Result {
  /// T_target_source: maps source points into the target frame, x_t ≈ s·R·x_s + t. On a failed
  /// status it is the last good transform (the initial guess when no step succeeded).
  Similarity3d transform;
  /// Iterations run (ICP: matching passes, an accelerated iterate the safeguard rejected
  /// included; CPD: EM steps).
  int iterations = 0;
  bool converged = false;  ///< the convergence tests passed before the iteration budget ran out
  double rmse = 0.0;     ///< RMS distance of the accepted correspondences at the end (target units)
  double fitness = 0.0;  ///< share of source points within the solver's inlier distance at the end
  Status status = Status::ok;  ///< ok, not_converged, or what went wrong
  /// What stopped the solve, in words, when `status` is not `ok` (empty when it is): the message
  /// of the step's `Error` (e.g. `"kabsch: points are coincident or collinear, ..."`), or the
  /// solver's own account (`"ICP: not converged after 50 iterations ..."`). For logs and JSON.
  std::string message;
};

/// What an observer sees after each iteration.
struct IterationInfo {
  int iteration = 0;       ///< 1-based
  double rmse = 0.0;       ///< RMS of the accepted correspondences (ICP) or of the residual (CPD)
  Similarity3d transform;  ///< T_target_source after this iteration
  std::size_t correspondences = 0;  ///< accepted correspondences (ICP) or M (CPD)
  double sigma2 = 0.0;              ///< CPD's variance (0 for ICP)
};

/// Optional per-iteration callback (progress output, logging, convergence plots). Called on the
/// calling thread, after each iteration.
using IterationObserver = std::function<void(const IterationInfo&)>;

}  // namespace cadfit
