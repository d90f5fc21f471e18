#pragma once
/// \file
/// Coarse-to-fine correspondence gates: one ICP solver run to convergence under each of a
/// decreasing list of distance gates in turn, each from where the previous one ended. The
/// first (wide) gate absorbs the initial pose's error, the last (narrow) one rejects the clutter
/// next to the object (Günther et al., "Matching CAD Object Models in Semantic Mapping", fit
/// cropped scans this way; the gate schedule of the planes pipeline, `fit/furniture.hpp`).

#include <vector>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/icp/convergence.hpp"

namespace cadfit {

/// The schedule `run_gates` follows.
struct GateSchedule {
  /// Correspondence gates (target units, metres for furniture), run in this order; positive.
  std::vector<double> gates{0.25, 0.1, 0.04};
  /// ICP iteration budget per gate (≥ 1).
  int iterations_per_gate = 40;
  /// The stopping test under every gate. Looser than `Icp`'s default (1e-5): on a flat top
  /// point-to-point ICP creeps in-plane for many iterations, and a cropped real scan's
  /// correspondence set keeps changing by a few points, so on pcl/office1.pcd every gate ran to
  /// its 40-iteration budget (`not_converged`) with 1e-5 and still with 1e-4; with steps of
  /// 1e-3 rad (0.06°) and 2e-3 of the source's extent (about 1 mm) and a 2e-3 relative error
  /// change, the desk and chair fits end `ok` in 130–180 iterations over all gates, far below
  /// what a scan with centimetre noise resolves.
  Convergence convergence{1e-3, 2e-3, 1e-5, 2e-3, 3};
  /// > 0 and a solver whose rejector has a robust kernel (`Robust<K>`): the kernel's scale is
  /// set to this × the current gate under each gate, so the weights shrink with the gates;
  /// 0 (the default): the kernel keeps its own scale.
  double kernel_scale_per_gate = 0.0;
};

/// Runs `icp` (a copy: its gate, budget and stopping test are set here) from `T` under each of
/// `schedule.gates` in turn and returns the last gate's result with the iterations summed over
/// the gates; the status is the last gate's (`not_converged` when it ran out of budget). Stops
/// early, returning that result, when a gate loses every correspondence or fails numerically.
/// Throws what `Icp::solve` throws, and `Error(invalid_argument)` for an empty schedule.
template <class Solver, class Source>
[[nodiscard]] Result run_gates(Solver icp, const Source& source,
                               const typename Solver::Target& target, Similarity3d T,
                               const GateSchedule& schedule) {
  if (schedule.gates.empty())
    throw Error(Status::invalid_argument, "run_gates: at least one gate is needed");
  Result r;
  int iterations = 0;
  icp.options.max_iterations = schedule.iterations_per_gate;
  icp.options.convergence = schedule.convergence;
  for (const double g : schedule.gates) {
    icp.options.max_correspondence_distance = g;
    if constexpr (requires { icp.rejector.kernel.scale; })
      if (schedule.kernel_scale_per_gate > 0.0)
        icp.rejector.kernel.scale = schedule.kernel_scale_per_gate * g;
    r = icp.solve(source, target, T);
    iterations += r.iterations;
    if (r.status == Status::no_correspondences || r.status == Status::numerical_failure) break;
    T = r.transform;
  }
  r.iterations = iterations;
  return r;
}

}  // namespace cadfit
