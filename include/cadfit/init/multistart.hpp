#pragma once
/// \file
/// The multi-start driver: one registration solve per initial rotation of a set (the cube
/// group's 24 by default), each scored, all returned ranked — Table 1 of the RGB-D CAD paper
/// ("per start, the score"), best first. Works with any `Registration` solver (ICP, scale-ICP,
/// CPD).
///
/// Start k: both clouds are centred and the source rotated by R_k about its centroid:
///   T_k(x) = s0 · R_k · (x − c_source) + c_target,
/// with s0 = 1 for solvers that keep the scale, and for scale-estimating solvers the ratio of
/// the clouds' RMS spreads about their centroids (`size_ratio_guess`). Scale-estimating solves
/// are bounded to the window [s0 / f, s0 · f] (f = `relative_scale_window`, intersected with the
/// solver's own bounds; see init/scale_window.hpp), so the units of the two clouds need not
/// match. Every result is scored by the inlier rate of the source: the share of source points
/// within `score_epsilon` (source units) of the target under the result's transform.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <limits>
#include <memory>
#include <optional>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/init/rotations.hpp"
#include "cadfit/init/scale_window.hpp"
#include "cadfit/search/index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Settings of `multi_start`.
struct MultiStartOptions {
  /// Initial rotations (applied to the centred source). Default: the 24 of the cube group.
  std::vector<Eigen::Matrix3d> rotations = cube_rotations();
  /// When not empty: the initial guesses themselves (T_target_source), used instead of the
  /// centred `rotations` (a refinement of earlier fits, say with a tighter gate);
  /// `Start::rotation_index` then indexes this list. The scale window is computed as usual.
  std::vector<Similarity3d> initial_guesses{};
  /// Inlier distance of the score, in SOURCE units (metres for a scan), whatever the target's
  /// units: a target-frame distance is divided by the result's scale before the comparison.
  /// Must be > 0. The tools default it to twice the source's point spacing (`scan_spacing`).
  double score_epsilon = 0.01;
  /// When set, stop launching starts once one scores at least this (never the default). With
  /// several threads, starts are launched in batches of the thread count, so which starts ran
  /// depends on the thread count; the ranking of those that ran does not.
  std::optional<double> stop_at_score{};
  /// Bounds of the first scale guess for scale-estimating solvers (a guard against absurd
  /// clouds; the relative window below is what bounds the solve).
  ScaleBounds scale_guess_bounds{1e-6, 1e6};
  /// Scale-estimating solvers: the factor f of the window [s0 / f, s0 · f] around the size-ratio
  /// guess s0 that bounds every start's scale (intersected with the solver's own bounds).
  /// 4 by default (see init/scale_window.hpp for why). `std::nullopt`: the solver's own bounds
  /// only (what a caller who knows the units wants, e.g. `--scale-min/--scale-max`).
  std::optional<double> relative_scale_window = 4.0;
  /// Threads over starts (0: the machine's count). Each solve itself runs on one thread.
  int threads = 0;
};

/// One start of the multi-start driver.
struct Start {
  std::size_t rotation_index = 0;  ///< index into `MultiStartOptions::rotations`
  double score = 0.0;              ///< inlier rate of the source at `score_epsilon`
  Similarity3d initial;            ///< the initial guess of this start
  Result result;                   ///< the solve from it (transform: T_target_source)
};

/// All starts, ranked by score (descending; ties by rotation index).
struct MultiStartResult {
  std::vector<Start> starts;  ///< the starts that ran, best first
  /// Scale-estimating solvers: the bounds every start's solve was given (the relative window
  /// intersected with the solver's own); {1, 1} for solvers that keep the scale.
  ScaleBounds scale_bounds{1.0, 1.0};
  double scale_guess = 1.0;  ///< s0 of the file comment (1 for solvers that keep the scale)
  /// The best start (the first of `starts`). Throws `Error` (empty_input) when no start ran,
  /// which `multi_start` never returns (it throws first).
  [[nodiscard]] const Start& best() const {
    if (starts.empty()) throw Error(Status::empty_input, "MultiStartResult: no start ran");
    return starts.front();
  }
};

namespace detail {
/// Share of source points whose nearest target point lies within epsilon, measured in source
/// units (target-frame distance divided by the transform's scale).
template <SearchIndex TargetIndex>
double source_inlier_rate(const Eigen::Matrix3Xd& src, const TargetIndex& target,
                          const Similarity3d& T, double epsilon) {
  const double eps_target = epsilon * T.scale;
  const double eps2 = eps_target * eps_target;
  std::size_t inliers = 0;
  const Eigen::Matrix3d sR = T.scale * T.rotation;
  for (Eigen::Index i = 0; i < src.cols(); ++i) {
    const Eigen::Vector3d p = sR * src.col(i) + T.translation;
    if (index_nearest(target, p).squared_distance <= eps2) ++inliers;
  }
  return static_cast<double>(inliers) / static_cast<double>(src.cols());
}

/// The indexed points of `index` as a 3×N matrix: a kd-tree's own (no copy), else gathered.
template <SearchIndex TargetIndex>
const Eigen::Matrix3Xd& indexed_points(const TargetIndex& index,
                                       std::optional<Eigen::Matrix3Xd>& storage) {
  if constexpr (requires {
                  { index.points() } -> std::convertible_to<const Eigen::Matrix3Xd&>;
                }) {
    return index.points();
  } else {
    storage.emplace(3, static_cast<Eigen::Index>(index_size(index)));
    for (std::size_t i = 0; i < index_size(index); ++i)
      storage->col(static_cast<Eigen::Index>(i)) = index_point(index, i);
    return *storage;
  }
}
}  // namespace detail

/// A prepared target that carries a search index of its cloud (`target.index()`, e.g. ICP's
/// `BasicIcpTarget`): `multi_start` then scores with that index instead of a second one.
template <class T>
concept IndexedTarget = requires(const T& t) {
  { t.index() } -> SearchIndex;
};

/// The initial guesses `multi_start` uses (see the file comment), one per rotation.
template <bool EstimatesScale>
[[nodiscard]] std::vector<Similarity3d> centred_starts(const Eigen::Matrix3Xd& source,
                                                       const Eigen::Matrix3Xd& target,
                                                       const MultiStartOptions& options) {
  const Eigen::Vector3d cs = source.rowwise().mean(), ct = target.rowwise().mean();
  double s0 = 1.0;
  if constexpr (EstimatesScale) {
    const double ss = rms_spread(source, cs), st = rms_spread(target, ct);
    if (ss > 0.0 && st > 0.0)
      s0 = std::clamp(st / ss, options.scale_guess_bounds.lo, options.scale_guess_bounds.hi);
  }
  std::vector<Similarity3d> out;
  out.reserve(options.rotations.size());
  for (const auto& R : options.rotations) out.push_back({R, ct - s0 * (R * cs), s0});
  return out;
}

/// Runs `solver` from every start and ranks the results.
///
/// `target` is the solver's prepared target; `target_points` (any `SearchIndex` over double points)
/// indexes the same target cloud for scoring. When the prepared target carries its own index
/// (`IndexedTarget`: ICP's), call the overload without `target_points` instead. Throws `Error` for
/// an empty or non-finite source, no rotations, or score_epsilon ≤ 0; a start whose solve throws
/// gets score 0 and that error's status. Complexity: one solve per rotation. Thread safety: reads
/// everything; solves run concurrently (Registration solvers are const-callable). Results are
/// identical for any thread count (unless `stop_at_score` is set).
template <Registration Solver, PointCloud Source, SearchIndex TargetIndex>
[[nodiscard]] MultiStartResult multi_start(const Solver& solver, const Source& source,
                                           const typename Solver::Target& target,
                                           const TargetIndex& target_points,
                                           const MultiStartOptions& options = {}) {
  static_assert(std::same_as<index_scalar_t<TargetIndex>, double>,
                "multi_start: the target's search index must hold double points");
  require_valid_cloud(source, "multi_start source");
  if (options.rotations.empty() && options.initial_guesses.empty())
    throw Error(Status::invalid_argument, "multi_start: no initial rotations");
  if (!(options.score_epsilon > 0.0))
    throw Error(Status::invalid_argument, "multi_start: score_epsilon must be positive");
  // A 3xN double matrix is used in place; any other cloud is copied once (memory: the driver
  // holds at most this one copy of the source; the solver's own working set comes on top).
  std::optional<Eigen::Matrix3Xd> source_copy;
  if constexpr (!std::is_same_v<std::remove_cvref_t<Source>, Eigen::Matrix3Xd>)
    source_copy.emplace(to_matrix<double>(source));
  const Eigen::Matrix3Xd& src = [&]() -> const Eigen::Matrix3Xd& {
    if constexpr (std::is_same_v<std::remove_cvref_t<Source>, Eigen::Matrix3Xd>)
      return source;
    else
      return *source_copy;
  }();
  std::optional<Eigen::Matrix3Xd> target_copy;  // only for an index that keeps no 3xN matrix
  const Eigen::Matrix3Xd& target_matrix = detail::indexed_points(target_points, target_copy);
  MultiStartOptions opts = options;
  MultiStartResult out;
  std::optional<Solver> windowed;  // the solver with the relative window as its scale bounds
  if constexpr (Solver::estimates_scale) {
    const double guess = std::clamp(size_ratio_guess(src, target_matrix),
                                    options.scale_guess_bounds.lo, options.scale_guess_bounds.hi);
    const auto own = solver_scale_bounds(solver);
    ScaleBounds bounds = own.value_or(ScaleBounds{});
    if (options.relative_scale_window)
      bounds =
          intersect_scale_bounds(relative_scale_window(guess, *options.relative_scale_window), own);
    if (own) windowed = with_scale_bounds(solver, bounds);
    opts.scale_guess_bounds = {std::max(bounds.lo, options.scale_guess_bounds.lo),
                               std::min(bounds.hi, options.scale_guess_bounds.hi)};
    if (!(opts.scale_guess_bounds.lo <= opts.scale_guess_bounds.hi))
      opts.scale_guess_bounds = bounds;
    out.scale_bounds = bounds;
    out.scale_guess = std::clamp(guess, opts.scale_guess_bounds.lo, opts.scale_guess_bounds.hi);
  }
  const Solver& use = windowed ? *windowed : solver;
  const auto initials = options.initial_guesses.empty()
                            ? centred_starts<Solver::estimates_scale>(src, target_matrix, opts)
                            : options.initial_guesses;
  const std::size_t count = initials.size();
  std::vector<Start> starts(count);
  std::vector<char> ran(count, 0);
  const int threads = options.threads > 0 ? options.threads : max_threads();
  const std::size_t batch =
      options.stop_at_score ? static_cast<std::size_t>(std::max(threads, 1)) : count;
  for (std::size_t first = 0; first < count; first += batch) {
    const std::size_t last = std::min(count, first + batch);
    detail::parallel_for(threads, static_cast<std::ptrdiff_t>(last - first), [&](std::ptrdiff_t k) {
      const std::size_t i = first + static_cast<std::size_t>(k);
      Start& s = starts[i];
      s.rotation_index = i;
      s.initial = initials[i];
      try {
        s.result = use.solve(src, target, initials[i]);
        s.score = detail::source_inlier_rate(src, target_points, s.result.transform,
                                             options.score_epsilon);
      } catch (const Error& e) {
        s.result = Result{};
        s.result.transform = initials[i];
        s.result.status = e.status();
        s.result.message = e.what();
        s.score = 0.0;
      }
      ran[i] = 1;
    });
    if (options.stop_at_score) {
      bool reached = false;
      for (std::size_t i = first; i < last; ++i)
        reached = reached || starts[i].score >= *options.stop_at_score;
      if (reached) break;
    }
  }
  for (std::size_t i = 0; i < count; ++i)
    if (ran[i]) out.starts.push_back(std::move(starts[i]));
  std::stable_sort(out.starts.begin(), out.starts.end(), [](const Start& a, const Start& b) {
    return a.score > b.score || (a.score == b.score && a.rotation_index < b.rotation_index);
  });
  return out;
}

/// `multi_start` for a solver whose prepared target carries its own search index (ICP, scale-ICP):
/// every result is scored with `target.index()`, the index the solver matches against (one index
/// of the target, not two). Same contract as the overload above.
template <Registration Solver, PointCloud Source>
requires IndexedTarget<typename Solver::Target>
[[nodiscard]] MultiStartResult multi_start(const Solver& solver, const Source& source,
                                           const typename Solver::Target& target,
                                           const MultiStartOptions& options = {}) {
  return multi_start(solver, source, target, target.index(), options);
}

/// Prepares `target` for `solver`, indexes it for scoring (the prepared target's own index when
/// it has one), and runs `multi_start`.
template <Registration Solver, PointCloud Source, PointCloud TargetCloud>
[[nodiscard]] MultiStartResult multi_start_align(const Solver& solver, const Source& source,
                                                 const TargetCloud& target,
                                                 const MultiStartOptions& options = {}) {
  const auto prepared = solver.prepare(target);
  if constexpr (IndexedTarget<typename Solver::Target>) {
    return multi_start(solver, source, prepared, options);
  } else {
    const KdTree<double> tree(target);
    return multi_start(solver, source, prepared, tree, options);
  }
}

}  // namespace cadfit
