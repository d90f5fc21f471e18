// The solver choices of the example programs (--method, --init, ...), mapped onto cadfit's
// compile-time policies: `with_solver(config, f)` calls `f(solver)` with the configured solver.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>
#include <cadfit/init/rotations.hpp>

#include "usage_error.hpp"

namespace cadfit_examples {

/// What --method, --init and their numbers ask for.
struct MethodConfig {
  std::string method = "icp";  ///< icp | icp-plane | sicp | cpd-rigid | cpd-affine | cpd-nonrigid
  int max_iterations = 0;      ///< 0: the method's default
  double max_distance = std::numeric_limits<double>::infinity();
  /// --scale-min/--scale-max: absolute scale bounds (source → target). Unset by default: the
  /// scale is then bounded by the relative window around the size-ratio guess
  /// (MultiStartOptions::relative_scale_window), so clouds in different units fit with no flags.
  double scale_min = 0.0, scale_max = std::numeric_limits<double>::infinity();
  bool scale_given = false;  ///< either of --scale-min/--scale-max was given
  double trim = 1.0;         ///< kept fraction of correspondences (1: no trimming)
  double w = 0.1;
  bool no_scale = false;
  bool anderson = false;  ///< --anderson: Anderson-accelerated ICP (icp/anderson.hpp)
  /// --halving: the starts race by successive halving (MultiStartOptions::halving at its
  /// defaults) instead of each being solved to the end; rigid and similarity methods only.
  bool halving = false;
  std::string gauss = "auto";  ///< exact | fast | auto
  std::string init = "identity";
  double score_epsilon = 0.0;  ///< 0: automatic (2 × the source's point spacing)
  int threads = 0;
};

/// The rotation set of --init: identity, cube24 (the cube group) or so3-N (N near-uniform).
inline std::vector<Eigen::Matrix3d> init_rotations(const std::string& init) {
  if (init == "identity") return {Eigen::Matrix3d::Identity()};
  if (init == "cube24") return cadfit::cube_rotations();
  if (init.rfind("so3-", 0) == 0) {
    const std::string n = init.substr(4);
    char* end = nullptr;
    const long count = std::strtol(n.c_str(), &end, 10);
    if (n.empty() || end != n.c_str() + n.size() || count < 1 || count > 100000)
      throw UsageError("--init so3-N needs 1 <= N <= 100000, got '" + init + "'");
    return cadfit::near_uniform_rotations(static_cast<std::size_t>(count));
  }
  throw UsageError("--init must be identity, cube24 or so3-N, got '" + init + "'");
}

/// The multi-start settings the method flags imply: rotations of --init, threads, and the
/// scale window (relative by default; the solver's absolute bounds alone when --scale-min or
/// --scale-max was given). `score_epsilon` is left for the caller (it depends on the data).
inline cadfit::MultiStartOptions multi_start_options(const MethodConfig& c) {
  cadfit::MultiStartOptions ms;
  ms.rotations = init_rotations(c.init);
  ms.threads = c.threads;
  if (c.scale_given) ms.relative_scale_window.reset();
  if (c.halving) ms.halving = cadfit::HalvingSchedule{};
  return ms;
}

namespace detail {
/// --gauss as settings of one back end type (AutoGauss), so each motion model is instantiated
/// once: exact = always the direct sum, fast = never the direct sum (grid fast Gauss transform
/// while σ is wide, kd-tree truncation once it is small, chosen by cost), auto = all three.
template <class Transform, class F>
decltype(auto) with_cpd_gauss(const MethodConfig& c, Transform transform, F&& f) {
  cadfit::Cpd<Transform, cadfit::AutoGauss> solver;
  solver.transform = transform;
  solver.options.w = c.w;
  if (c.max_iterations > 0) solver.options.max_iterations = c.max_iterations;
  if (c.gauss == "exact") {
    solver.gauss.exact_max_pairs = std::numeric_limits<double>::infinity();
  } else if (c.gauss == "fast") {
    solver.gauss.exact_max_pairs = 0.0;
    solver.gauss.dense_fraction = std::numeric_limits<double>::infinity();
  }
  return f(solver);
}
}  // namespace detail

/// Calls `f(solver)` with the solver `c` describes (every branch must return the same type).
template <class F>
decltype(auto) with_solver(const MethodConfig& c, F&& f) {
  auto icp = [&](auto solver) -> decltype(auto) {
    solver.rejector.overlap = c.trim;
    solver.options.max_correspondence_distance = c.max_distance;
    if (c.max_iterations > 0) solver.options.max_iterations = c.max_iterations;
    solver.parallel.thread_count = c.threads;
    solver.options.anderson.enabled = c.anderson;
    return f(solver);
  };
  using Rej = cadfit::Trimmed;
  using M = cadfit::KdTreeMatcher;
  if (c.method == "icp") return icp(cadfit::Icp<cadfit::PointToPoint, M, Rej, cadfit::OpenMP>{});
  if (c.method == "icp-plane")
    return icp(cadfit::Icp<cadfit::PointToPlane, M, Rej, cadfit::OpenMP>{});
  if (c.method == "sicp") {
    cadfit::Icp<cadfit::ScaledPointToPoint, M, Rej, cadfit::OpenMP> s;
    if (c.scale_given) s.estimator.bounds = {c.scale_min, c.scale_max};
    return icp(s);
  }
  if (c.method == "cpd-rigid") {
    cadfit::RigidTransform t;
    t.estimate_scale = !c.no_scale;
    if (c.scale_given) {
      t.scale_min = c.scale_min;
      t.scale_max = c.scale_max;
    }
    return detail::with_cpd_gauss(c, t, f);
  }
  if (c.method == "cpd-affine") return detail::with_cpd_gauss(c, cadfit::AffineTransform{}, f);
  return detail::with_cpd_gauss(c, cadfit::NonrigidTransform{}, f);
}

}  // namespace cadfit_examples
