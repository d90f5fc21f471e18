#pragma once
/// \file
/// `cadfit::Icp<Estimator, Matcher, Rejector, Parallel>`: iterative closest point, configured at
/// compile time by policies (icp/policies.hpp) and at run time by `IcpOptions`.
///
/// Each iteration (libpointmatcher's stage split): match every transformed source point to the
/// target (`Matcher`), gate by `max_correspondence_distance` and weight (`Rejector`), accumulate
/// the estimator's sufficient statistics over fixed blocks of points and reduce them in block
/// order (so any thread count gives bit-identical results), and solve the closed-form step
/// (`Estimator`). Stops when the change of the transform (rotation angle, translation, scale) or
/// the relative change of the RMSE falls below the thresholds, or after `max_iterations`.
///
/// Cost per iteration: N nearest-neighbour queries (warm-started from the previous match) plus
/// O(N) arithmetic; every buffer is allocated once per solve, none per iteration or per point.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/search/morton.hpp"

namespace cadfit {

namespace detail {
/// The points reordered along a Morton (Z-order) curve of their bounding box. Consecutive
/// queries then land near each other in the target's kd-tree, which keeps its nodes in cache:
/// 3.5–4.6× faster 30-iteration solves on 200k points given in random order, same matches. The
/// order is a pure function of the points (ties by index), so results stay deterministic.
inline Eigen::Matrix3Xd morton_ordered(const Eigen::Matrix3Xd& pts) {
  std::vector<std::pair<std::uint64_t, Eigen::Index>> keys;
  morton_order(pts, keys);
  Eigen::Matrix3Xd out(3, pts.cols());
  for (Eigen::Index i = 0; i < pts.cols(); ++i)
    out.col(i) = pts.col(keys[static_cast<std::size_t>(i)].second);
  return out;
}
}  // namespace detail

/// Run-time settings of `Icp`.
struct IcpOptions {
  int max_iterations = 50;
  /// Correspondences farther than this (target units) are rejected (for rejectors that use the
  /// gate); it is also the inlier distance of `Result::fitness`. Infinity: no gate.
  double max_correspondence_distance = std::numeric_limits<double>::infinity();
  double rotation_epsilon = 1e-7;      ///< radians: converged when the step rotates less …
  double translation_epsilon = 1e-7;   ///< … and moves less than this (target units) …
  double scale_epsilon = 1e-7;         ///< … and changes the scale by less than this (relative)
  double relative_rmse_epsilon = 0.0;  ///< or when |ΔRMSE| ≤ this × RMSE (0 = off)
  IterationObserver observer{};        ///< called after each iteration when set
};

/// Iterative closest point: moves `source` onto `target`; `Result::transform` is T_target_source.
///
/// Template parameters are the policy roles (each checked by its concept, so a wrong policy
/// fails at the call site naming the role): `Estimator` (PointToPoint | PointToPlane |
/// ScaledPointToPoint), `Matcher` (KdTreeMatcher | BruteForceMatcher | ReciprocalMatcher),
/// `Rejector` (NoRejection | MaxDistance | Trimmed | Robust<Huber|Tukey|GemanMcClure>),
/// `Parallel` (Serial | OpenMP). Policy settings are the members of the same name.
///
/// Models `Registration`: `prepare(target)` builds the target's kd-tree (and normals) once;
/// `solve` is const and safe to call concurrently. Bad input (empty or non-finite clouds,
/// max_iterations < 1, a negative distance, invalid scale bounds) throws `Error`; a run that
/// loses every correspondence or meets a degenerate step returns that status with the last good
/// transform.
template <IcpEstimator Estimator = PointToPoint, IcpMatcher Matcher = KdTreeMatcher,
          IcpRejector Rejector = MaxDistance, ParallelPolicy Parallel = Serial>
struct Icp {
  using Target = IcpTarget;
  static constexpr bool estimates_scale = Estimator::estimates_scale;

  Estimator estimator{};
  Matcher matcher{};
  Rejector rejector{};
  Parallel parallel{};
  IcpOptions options{};

  /// Prepares a target: kd-tree, centroid, and normals when the estimator needs them (taken from
  /// the cloud when it has them, else estimated). Throws `Error` for an empty or non-finite cloud.
  template <PointCloud C>
  [[nodiscard]] Target prepare(const C& target) const {
    require_valid_cloud(target, "ICP target");
    Target t;
    t.tree = std::make_shared<const KdTree<double>>(target);
    t.centroid = t.tree->points().rowwise().mean();
    if constexpr (Estimator::needs_target_normals) {
      bool have = false;
      if constexpr (NormalCloud<C>) {
        if (has_normals(target)) {
          t.normals.resize(3, static_cast<Eigen::Index>(point_count(target)));
          for (std::size_t i = 0; i < point_count(target); ++i)
            t.normals.col(static_cast<Eigen::Index>(i)) =
                normal_at(target, i).template cast<double>().normalized();
          have = t.normals.allFinite();
        }
      }
      if (!have) t.normals = estimate_normals(*t.tree, estimator.normals);
    }
    return t;
  }

  /// Prepares a target from an existing shared kd-tree (e.g. a model indexed once for many
  /// scans). Normals, when needed, are estimated from the tree's points.
  [[nodiscard]] Target prepare(std::shared_ptr<const KdTree<double>> tree) const {
    if (!tree) throw Error(Status::invalid_argument, "ICP target: null kd-tree");
    Target t;
    t.tree = std::move(tree);
    t.centroid = t.tree->points().rowwise().mean();
    if constexpr (Estimator::needs_target_normals)
      t.normals = estimate_normals(*t.tree, estimator.normals);
    return t;
  }

  /// Moves `source` onto the prepared `target` from `T_initial` (T_target_source).
  template <PointCloud C>
  [[nodiscard]] Result solve(const C& source, const Target& target,
                             const Similarity3d& T_initial = {}) const {
    validate(target);
    require_valid_cloud(source, "ICP source");
    return run(detail::morton_ordered(to_matrix<double>(source)), target, T_initial);
  }

  /// Prepares `target` and solves (one-off use).
  template <PointCloud A, PointCloud B>
  [[nodiscard]] Result align(const A& source, const B& target,
                             const Similarity3d& T_initial = {}) const {
    return solve(source, prepare(target), T_initial);
  }

 private:
  static constexpr Eigen::Index block_size = 256;

  void validate(const Target& target) const {
    if (!target.tree) throw Error(Status::invalid_argument, "ICP: target was not prepared");
    if (options.max_iterations < 1)
      throw Error(Status::invalid_argument, "ICP: max_iterations must be at least 1");
    if (!(options.max_correspondence_distance > 0.0))
      throw Error(Status::invalid_argument, "ICP: max_correspondence_distance must be positive");
    if constexpr (Estimator::needs_target_normals) {
      if (target.normals.cols() != static_cast<Eigen::Index>(target.tree->size()))
        throw Error(Status::invalid_argument, "ICP: the point-to-plane target has no normals");
    }
    if constexpr (requires { estimator.bounds; }) {
      if (!(estimator.bounds.lo >= 0.0 && estimator.bounds.lo <= estimator.bounds.hi))
        throw Error(Status::invalid_argument, "scale-ICP: scale bounds need 0 <= lo <= hi, got [" +
                                                  std::to_string(estimator.bounds.lo) + ", " +
                                                  std::to_string(estimator.bounds.hi) + "]");
    }
  }

  struct Pass {
    double rmse = 0.0;
    double fitness = 0.0;
    std::size_t accepted = 0;
  };

  Result run(const Eigen::Matrix3Xd& src, const Target& target,
             const Similarity3d& T_initial) const {
    const Eigen::Index n = src.cols();
    const int threads = parallel.threads();
    const double gate2 = Rejector::uses_max_distance ? options.max_correspondence_distance *
                                                           options.max_correspondence_distance
                                                     : std::numeric_limits<double>::infinity();
    const double inlier2 =
        options.max_correspondence_distance * options.max_correspondence_distance;
    const Eigen::Vector3d source_centroid = src.rowwise().mean();

    std::optional<KdTree<double>> source_tree;
    if constexpr (Matcher::needs_source_index) source_tree.emplace(src);

    // Buffers for the whole solve.
    std::vector<Neighbor<double>> match(static_cast<std::size_t>(n),
                                        Neighbor<double>{no_match, 0.0});
    std::vector<double> gated;  // squared distances of gated matches, for the rejector
    gated.reserve(static_cast<std::size_t>(n));
    std::vector<double> scratch;
    const Eigen::Index blocks = (n + block_size - 1) / block_size;
    using Sums = typename Estimator::Sums;
    std::vector<Sums> block_sums(static_cast<std::size_t>(blocks));
    std::vector<Eigen::Vector4d> block_stats(
        static_cast<std::size_t>(blocks));  // Σd², accepted, inliers, -

    Rejector rejector_state = rejector;
    Similarity3d T = T_initial;

    // Matches every source point under T, then gates and weights; returns the statistics.
    auto correspond = [&](const Similarity3d& T_cur) {
      const Similarity3d T_inv = T_cur.inverse();
      const MatchContext ctx{target, source_tree ? &*source_tree : nullptr, T_cur, T_inv};
      const Eigen::Matrix3d sR = T_cur.scale * T_cur.rotation;
      detail::parallel_for(threads, n, [&](std::ptrdiff_t i) {
        const Eigen::Vector3d p = sR * src.col(i) + T_cur.translation;
        const auto idx = static_cast<std::size_t>(i);
        match[idx] = matcher.match(ctx, idx, p, match[idx].index);
      });
      gated.clear();
      for (const auto& m : match)
        if (m.index != no_match && m.squared_distance <= gate2) gated.push_back(m.squared_distance);
      rejector_state.prepare(gated, scratch);
    };

    auto accumulate = [&](const Similarity3d& T_cur) {
      const Eigen::Matrix3d sR = T_cur.scale * T_cur.rotation;
      detail::parallel_for(threads, blocks, [&](std::ptrdiff_t b) {
        Sums sums = estimator.make_sums(source_centroid, target.centroid, T_cur);
        Eigen::Vector4d stats = Eigen::Vector4d::Zero();
        const Eigen::Index end = std::min<Eigen::Index>(n, (b + 1) * block_size);
        for (Eigen::Index i = b * block_size; i < end; ++i) {
          const auto& m = match[static_cast<std::size_t>(i)];
          if (m.index == no_match) continue;
          if (m.squared_distance <= inlier2) stats(2) += 1.0;
          if (m.squared_distance > gate2) continue;
          const double w = rejector_state.weight(m.squared_distance);
          if (!(w > 0.0)) continue;
          const Eigen::Vector3d p = src.col(i);
          const Eigen::Vector3d pt = sR * p + T_cur.translation;
          const Eigen::Vector3d q = target.tree->point(m.index);
          if constexpr (Estimator::needs_target_normals) {
            estimator.add(sums, p, pt, q, target.normals.col(m.index), w);
          } else {
            estimator.add(sums, p, pt, q, Eigen::Vector3d::Zero(), w);
          }
          stats(0) += m.squared_distance;
          stats(1) += 1.0;
        }
        block_sums[static_cast<std::size_t>(b)] = sums;
        block_stats[static_cast<std::size_t>(b)] = stats;
      });
      Sums total = estimator.make_sums(source_centroid, target.centroid, T_cur);
      Eigen::Vector4d stats = Eigen::Vector4d::Zero();
      for (Eigen::Index b = 0; b < blocks; ++b) {
        total.merge(block_sums[static_cast<std::size_t>(b)]);
        stats += block_stats[static_cast<std::size_t>(b)];
      }
      Pass pass;
      pass.accepted = static_cast<std::size_t>(stats(1));
      pass.rmse = pass.accepted ? std::sqrt(stats(0) / stats(1)) : 0.0;
      pass.fitness = stats(2) / static_cast<double>(n);
      return std::pair<Sums, Pass>(std::move(total), pass);
    };

    Result result;
    result.transform = T;
    result.status = Status::not_converged;
    double previous_rmse = std::numeric_limits<double>::infinity();
    for (int it = 1; it <= options.max_iterations; ++it) {
      correspond(T);
      auto [sums, pass] = accumulate(T);
      result.iterations = it;
      result.rmse = pass.rmse;
      result.fitness = pass.fitness;
      if (pass.accepted < 3) {
        result.status = Status::no_correspondences;
        result.message =
            "ICP: " + std::to_string(pass.accepted) + " correspondences accepted at iteration " +
            std::to_string(it) + " (max_correspondence_distance " +
            std::to_string(options.max_correspondence_distance) + "), at least 3 are needed";
        result.transform = T;
        return result;
      }
      Similarity3d next;
      try {
        next = estimator.update(sums, T);
      } catch (const Error& e) {
        // The estimator names what went wrong (degenerate_input, too_few_points, ...): keep it.
        result.status = e.status();
        result.message = "ICP iteration " + std::to_string(it) + ": " + e.what();
        result.transform = T;
        return result;
      }
      if (!next.rotation.allFinite() || !next.translation.allFinite() ||
          !std::isfinite(next.scale) || !(next.scale > 0.0)) {
        result.status = Status::numerical_failure;
        result.message = "ICP iteration " + std::to_string(it) +
                         ": the estimator's step is not a finite similarity with s > 0";
        result.transform = T;
        return result;
      }
      const Similarity3d delta = next * T.inverse();
      const double step_angle = delta.rotation_angle();
      const double step_translation = (next.translation - T.translation).norm();
      const double step_scale = std::abs(next.scale - T.scale) / T.scale;
      T = next;
      if (options.observer) options.observer(IterationInfo{it, pass.rmse, T, pass.accepted, 0.0});
      const bool small_step = step_angle < options.rotation_epsilon &&
                              step_translation < options.translation_epsilon &&
                              step_scale < options.scale_epsilon;
      const bool flat_rmse =
          options.relative_rmse_epsilon > 0.0 && std::isfinite(previous_rmse) &&
          std::abs(previous_rmse - pass.rmse) <= options.relative_rmse_epsilon * previous_rmse;
      previous_rmse = pass.rmse;
      if (small_step || flat_rmse) {
        result.converged = true;
        result.status = Status::ok;
        break;
      }
    }
    // Final statistics at the returned transform.
    correspond(T);
    const auto final_pass = accumulate(T).second;
    result.transform = T;
    result.rmse = final_pass.rmse;
    result.fitness = final_pass.fitness;
    if (final_pass.accepted == 0) {
      result.status = Status::no_correspondences;
      result.message = "ICP: no correspondence within max_correspondence_distance at the end";
    } else if (result.status == Status::not_converged) {
      result.message = "ICP: not converged after " + std::to_string(options.max_iterations) +
                       " iterations (max_iterations)";
    }
    return result;
  }
};

/// Point-to-point ICP.
using PointToPointIcp = Icp<PointToPoint>;
/// Point-to-plane ICP.
using PointToPlaneIcp = Icp<PointToPlane>;
/// Scale-ICP (Umeyama with bounded scale).
using ScaleIcp = Icp<ScaledPointToPoint>;
/// Trimmed point-to-point ICP.
using TrimmedIcp = Icp<PointToPoint, KdTreeMatcher, Trimmed>;

static_assert(Registration<PointToPointIcp>);
static_assert(Registration<ScaleIcp>);

}  // namespace cadfit
