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

#include "cli.hpp"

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
  bool anderson = false;       ///< --anderson: Anderson-accelerated ICP (icp/anderson.hpp)
  std::string gauss = "auto";  ///< exact | fast | auto
  std::string init = "identity";
  double score_epsilon = 0.0;  ///< 0: automatic (2 × the source's point spacing)
  int threads = 0;
};

inline std::string method_flags_help() {
  return "  --method icp|icp-plane|sicp|cpd-rigid|cpd-affine|cpd-nonrigid   solver (default icp)\n"
         "  --max-distance D        reject correspondences farther than D (ICP; default: none)\n"
         "  --max-iterations N      iteration budget (default 50 for ICP, 150 for CPD)\n"
         "  --scale-min A --scale-max B   absolute scale bounds for sicp and cpd-rigid (default:\n"
         "                          a window of x/÷ 4 around the ratio of the clouds' sizes)\n"
         "  --trim F                keep the best fraction F of correspondences (ICP; default 1)\n"
         "  --w W                   CPD outlier weight in [0, 1) (default 0.1)\n"
         "  --no-scale              rigid CPD without scale\n"
         "  --anderson              Anderson-accelerated ICP (fewer iterations for "
         "point-to-point)\n"
         "  --gauss exact|fast|auto CPD Gauss-transform back end (default auto)\n"
         "  --init identity|cube24|so3-N   initial rotations (default identity)\n"
         "  --score-epsilon E       inlier distance of the multi-start score (default: 2x point "
         "spacing)\n" +
         threads_help();
}

inline std::vector<std::string> method_value_flags() {
  return {
      "--method", "--max-distance", "--max-iterations", "--scale-min",     "--scale-max", "--trim",
      "--w",      "--gauss",        "--init",           "--score-epsilon", "--threads"};
}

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
  return ms;
}

/// Reads and checks the method flags; throws `UsageError` naming a bad one.
inline MethodConfig parse_method(const Args& args, const std::string& default_method = "icp") {
  MethodConfig c;
  c.method = args.text("--method", default_method);
  const std::vector<std::string> methods{"icp",       "icp-plane",  "sicp",
                                         "cpd-rigid", "cpd-affine", "cpd-nonrigid"};
  if (std::find(methods.begin(), methods.end(), c.method) == methods.end())
    throw UsageError("--method: unknown method '" + c.method + "'");
  c.max_iterations = args.integer("--max-iterations", 0);
  if (args.has("--max-iterations") && c.max_iterations < 1)
    throw UsageError("--max-iterations must be at least 1");
  c.max_distance = args.number("--max-distance", c.max_distance);
  if (!(c.max_distance > 0.0)) throw UsageError("--max-distance must be positive");
  c.scale_given = args.has("--scale-min") || args.has("--scale-max");
  c.scale_min = args.number("--scale-min", c.scale_min);
  c.scale_max = args.number("--scale-max", c.scale_max);
  if (args.has("--scale-min") && !(c.scale_min > 0.0 && std::isfinite(c.scale_min)))
    throw UsageError("--scale-min must be positive and finite");
  if (args.has("--scale-max") && !(c.scale_max > 0.0 && std::isfinite(c.scale_max)))
    throw UsageError("--scale-max must be positive and finite");
  if (!(c.scale_min <= c.scale_max)) throw UsageError("--scale-min/--scale-max need min <= max");
  c.trim = args.number("--trim", c.trim);
  if (!(c.trim > 0.0 && c.trim <= 1.0)) throw UsageError("--trim must be in (0, 1]");
  c.w = args.number("--w", c.w);
  if (!(c.w >= 0.0 && c.w < 1.0)) throw UsageError("--w must be in [0, 1)");
  c.no_scale = args.has("--no-scale");
  c.anderson = args.has("--anderson");
  c.gauss = args.text("--gauss", c.gauss);
  if (c.gauss != "exact" && c.gauss != "fast" && c.gauss != "auto")
    throw UsageError("--gauss must be exact, fast or auto");
  c.init = args.text("--init", c.init);
  c.score_epsilon = args.number("--score-epsilon", 0.0);
  if (args.has("--score-epsilon") && !(c.score_epsilon > 0.0))
    throw UsageError("--score-epsilon must be positive");
  c.threads = args.integer("--threads", 0);
  if (c.threads < 0) throw UsageError("--threads must be >= 0");
  (void)init_rotations(c.init);  // validates
  return c;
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
