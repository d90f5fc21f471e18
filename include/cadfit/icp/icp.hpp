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
///
/// Memory, N source and M target points (bytes; the caller's clouds not counted):
/// - `prepare` holds the target's index: for `KdTree<double>`, its 3×M copy of the points
///   (24 M; none when `prepare(Eigen::Matrix3Xd&&)` hands the matrix over to be indexed in
///   place), nanoflann's permutation (4 M) and nodes (about 2 M / leaf_size × 50); plus the
///   normals (24 M) for point-to-plane.
/// - each `solve` holds ONE working copy of the source: its points as doubles in Morton order
///   (24 N; while ordering, 16 N of sort keys besides, freed before the first iteration; a float
///   cloud is converted in that same pass, never copied twice), and the matches (12 N: index and
///   squared distance). A rejector that reads the gated distances (`Trimmed`) adds 16 N (the
///   distances and its selection scratch); `ReciprocalMatcher` adds the source's kd-tree (~30 N).
/// - `multi_start` runs `threads` solves at once, so their working sets add up; it keeps one
///   double copy of the source itself (none for a 3×N double matrix, used in place).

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
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/icp/anderson.hpp"
#include "cadfit/icp/convergence.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/search/morton.hpp"

namespace cadfit {

namespace detail {
/// The points of `cloud` as doubles, reordered along a Morton (Z-order) curve of their bounding
/// box: ICP's one working copy of the source. Consecutive queries then land near each other in
/// the target's kd-tree, which keeps its nodes in cache: 3.5–4.6× faster 30-iteration solves on
/// 200k points given in random order, same matches. The order is a pure function of the points
/// (ties by index), so results stay deterministic. The keys are computed from the cloud itself,
/// so no unordered copy is made first (memory while ordering: 16 bytes a point of keys beside
/// the 24 of the result; afterwards the 24 only).
template <PointCloud C>
[[nodiscard]] Eigen::Matrix3Xd morton_ordered(const C& cloud) {
  const auto n = static_cast<Eigen::Index>(point_count(cloud));
  const auto at = [&cloud](Eigen::Index i) -> Eigen::Vector3d {
    return point_at(cloud, static_cast<std::size_t>(i)).template cast<double>();
  };
  Eigen::Matrix3Xd out(3, n);
  {
    std::vector<std::pair<std::uint64_t, Eigen::Index>> keys;
    morton_order(n, at, keys);
    for (Eigen::Index i = 0; i < n; ++i) out.col(i) = at(keys[static_cast<std::size_t>(i)].second);
  }
  return out;
}
}  // namespace detail

/// Run-time settings of `Icp`.
struct IcpOptions {
  /// Iteration budget: matching passes (each a full nearest-neighbour search over the source).
  /// 50: point-to-plane converges in about 10 from a 10-degree start and point-to-point with
  /// Anderson acceleration in 25 to 50; plain point-to-point on real scans may need 80 to 120
  /// (raise it, or enable `anderson`). Running out is reported as `not_converged`, not an error.
  int max_iterations = 50;
  /// Correspondences farther than this (target units) are rejected (for rejectors that use the
  /// gate); it is also the inlier distance of `Result::fitness`. Infinity (the default): no gate,
  /// which suits clouds of one object that overlap fully; set it to a few times the point
  /// spacing for partial scans (e.g. 5 mm on the Stanford scans).
  double max_correspondence_distance = std::numeric_limits<double>::infinity();
  /// The stopping test (icp/convergence.hpp): relative change of the transform and of the error,
  /// with patience.
  Convergence convergence{};
  /// Anderson acceleration of the iteration (icp/anderson.hpp); off by default.
  Anderson anderson{};
  /// Earlier releases' step test, kept for code that sets it: when any of the three is > 0, a
  /// single step that rotates less than `rotation_epsilon` (radians), moves the translation less
  /// than `translation_epsilon` (target units) and changes the scale by less than `scale_epsilon`
  /// (relative) also stops the solve; an epsilon left at 0 is not tested. Off by default.
  double rotation_epsilon = 0.0;
  double translation_epsilon = 0.0;    ///< see `rotation_epsilon`
  double scale_epsilon = 0.0;          ///< see `rotation_epsilon`
  double relative_rmse_epsilon = 0.0;  ///< also stop when |ΔRMSE| ≤ this × RMSE (0 = off)
  IterationObserver observer{};        ///< called after each iteration when set
};

/// Iterative closest point: moves `source` onto `target`; `Result::transform` is T_target_source.
///
/// Template parameters are the policy roles (each checked by its concept, so a wrong policy
/// fails at the call site naming the role): `Estimator` (PointToPoint | PointToPlane |
/// ScaledPointToPoint | ScaledPointToPlane), `Matcher` (KdTreeMatcher | BruteForceMatcher |
/// ReciprocalMatcher), `Rejector` (NoRejection | MaxDistance | Trimmed |
/// Robust<Huber|Tukey|GemanMcClure>), `Parallel` (Serial | OpenMP), and `Index`, the target's
/// `SearchIndex` (default `KdTree<double>`; any index over double points that can be built from a
/// cloud, or handed to `prepare` built). Policy settings are the members of the same name.
///
/// Models `Registration`: `prepare(target)` builds the target's kd-tree (and normals) once;
/// `solve` is const and safe to call concurrently. Bad input (empty or non-finite clouds,
/// max_iterations < 1, a negative distance, invalid scale bounds) throws `Error`; a run that
/// loses every correspondence or meets a degenerate step returns that status with the last good
/// transform.
template <IcpEstimator Estimator = PointToPoint, IcpMatcher Matcher = KdTreeMatcher,
          IcpRejector Rejector = MaxDistance, ParallelPolicy Parallel = Serial,
          SearchIndex Index = KdTree<double>>
requires IcpMatcher<Matcher, Index>
struct Icp {
  /// What `prepare` returns: the target's search index, normals (when needed) and centroid.
  using Target = BasicIcpTarget<Index>;
  /// Whether a solve changes the scale (scale-ICP), so a driver should give it a scale guess.
  static constexpr bool estimates_scale = Estimator::estimates_scale;

  /// The step solver and its settings (default PointToPoint: the classic Besl–McKay ICP, needs
  /// no normals).
  Estimator estimator{};
  /// How correspondences are found (default KdTreeMatcher: exact nearest neighbours, warm
  /// started; the others are for tests and mutual matching).
  Matcher matcher{};
  /// How correspondences are weighted after the gate (default MaxDistance: keep everything
  /// within `options.max_correspondence_distance`, weight 1).
  Rejector rejector{};
  /// Threads for matching and accumulation (default Serial; OpenMP gives the same bits, see
  /// core/parallel.hpp).
  Parallel parallel{};
  /// Iteration budget, gate, stopping test, acceleration and observer.
  IcpOptions options{};

  /// Prepares a target: kd-tree, centroid, and normals when the estimator needs them (taken from
  /// the cloud when it has them, else estimated). Throws `Error` for an empty or non-finite cloud.
  template <PointCloud C>
  [[nodiscard]] Target prepare(const C& target) const {
    require_valid_cloud(target, "ICP target");
    Target t;
    t.tree = std::make_shared<const Index>(target);
    t.centroid = index_centroid(*t.tree);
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

  /// Prepares a target from its points given as a 3×N matrix the caller gives up: the index is
  /// built over the matrix in place (no copy of the target; memory: 24 bytes a point less than
  /// `prepare(const C&)`, which copies it). Same result and errors as that overload.
  [[nodiscard]] Target prepare(
      Eigen::Matrix3Xd&& target) const requires std::constructible_from<Index, Eigen::Matrix3Xd&&> {
    require_valid_cloud(target, "ICP target");
    return prepare(std::make_shared<const Index>(std::move(target)));
  }

  /// Prepares a target from an existing shared index (e.g. a model indexed once for many
  /// scans). Normals, when needed, are estimated from the index's points.
  [[nodiscard]] Target prepare(std::shared_ptr<const Index> tree) const {
    if (!tree) throw Error(Status::invalid_argument, "ICP target: null kd-tree");
    Target t;
    t.tree = std::move(tree);
    t.centroid = index_centroid(*t.tree);
    if constexpr (Estimator::needs_target_normals)
      t.normals = estimate_normals(*t.tree, estimator.normals);
    return t;
  }

  /// Prepares a target from an existing shared index and its known unit normals (column i for
  /// the index's point i, target frame; e.g. a mesh's face normals), for an estimator that needs
  /// normals: none are estimated. Throws `Error` for a null index, a normal count that is not
  /// the index's point count, or non-finite normals.
  [[nodiscard]] Target prepare(std::shared_ptr<const Index> tree,
                               const Eigen::Matrix3Xd& normals) const
      requires(Estimator::needs_target_normals) {
    if (!tree) throw Error(Status::invalid_argument, "ICP target: null kd-tree");
    if (normals.cols() != static_cast<Eigen::Index>(index_size(*tree)))
      throw Error(Status::invalid_argument, "ICP target: " + std::to_string(normals.cols()) +
                                                " normals for " +
                                                std::to_string(index_size(*tree)) + " points");
    if (!normals.allFinite())
      throw Error(Status::non_finite_input, "ICP target: non-finite normals");
    Target t;
    t.tree = std::move(tree);
    t.centroid = index_centroid(*t.tree);
    t.normals = normals;
    return t;
  }

  /// Moves `source` onto the prepared `target` from `T_initial` (T_target_source).
  template <PointCloud C>
  [[nodiscard]] Result solve(const C& source, const Target& target,
                             const Similarity3d& T_initial = {}) const {
    const std::unique_ptr<Solve> run = begin(source, target, T_initial);
    run->advance(options.max_iterations);
    return run->finish();
  }

  /// Prepares `target` and solves (one-off use).
  template <PointCloud A, PointCloud B>
  [[nodiscard]] Result align(const A& source, const B& target,
                             const Similarity3d& T_initial = {}) const {
    return solve(source, prepare(target), T_initial);
  }

 private:
  static constexpr Eigen::Index block_size = 256;

  /// Mean of the indexed points. A kd-tree's 3×N matrix is reduced by Eigen (the bits every
  /// earlier result was computed with); another index is summed point by point.
  [[nodiscard]] static Eigen::Vector3d index_centroid(const Index& index) {
    if constexpr (requires { index.points().rowwise().mean(); }) {
      return index.points().rowwise().mean();
    } else {
      Eigen::Vector3d sum = Eigen::Vector3d::Zero();
      for (std::size_t i = 0; i < index_size(index); ++i) sum += index_point(index, i);
      return sum / static_cast<double>(index_size(index));
    }
  }
  using Sums = typename Estimator::Sums;

  void validate(const Target& target) const {
    if (!target.tree) throw Error(Status::invalid_argument, "ICP: target was not prepared");
    if (options.max_iterations < 1)
      throw Error(Status::invalid_argument, "ICP: max_iterations must be at least 1");
    if (!(options.max_correspondence_distance > 0.0))
      throw Error(Status::invalid_argument, "ICP: max_correspondence_distance must be positive");
    options.convergence.validate();
    options.anderson.validate();
    if constexpr (Estimator::needs_target_normals) {
      if (target.normals.cols() != static_cast<Eigen::Index>(index_size(target.index())))
        throw Error(Status::invalid_argument, "ICP: the point-to-plane target has no normals");
    }
    if constexpr (requires { estimator.point_weight; }) {
      if (!(estimator.point_weight >= 0.0) || !std::isfinite(estimator.point_weight))
        throw Error(Status::invalid_argument,
                    "ICP: the estimator's point_weight must be >= 0, got " +
                        std::to_string(estimator.point_weight));
    }
    if constexpr (requires { estimator.bounds; }) {
      if (!(estimator.bounds.lo >= 0.0 && estimator.bounds.lo <= estimator.bounds.hi))
        throw Error(Status::invalid_argument, "scale-ICP: scale bounds need 0 <= lo <= hi, got [" +
                                                  std::to_string(estimator.bounds.lo) + ", " +
                                                  std::to_string(estimator.bounds.hi) + "]");
    }
  }

  /// The statistics of one pass over the correspondences at a transform.
  struct Pass {
    double rmse = 0.0;         ///< RMS distance of the accepted correspondences
    double fitness = 0.0;      ///< share of source points within the inlier distance
    std::size_t accepted = 0;  ///< correspondences with a positive weight
    /// The error of the convergence test: sqrt(Σ min(r², gate²) / matched) over every matched
    /// point, r the estimator's residual (`residual2` when it has one, else the distance). A point
    /// crossing the gate changes it continuously, unlike `rmse`.
    double error = 0.0;
  };

  /// Per-block statistics: Σd², accepted, inliers, Σ min(r², gate²), matched.
  using Stats = Eigen::Matrix<double, 5, 1>;

  /// One block's share of a pass: the estimator's sums and its `Stats`.
  struct BlockSums {
    Sums sums{};
    Stats stats = Stats::Zero();
  };

  /// Everything a solve needs besides the target, allocated once per solve: the source, its
  /// optional index, the matches, the rejector's state and the per-block partial sums.
  struct Workspace {
    const Eigen::Matrix3Xd& src;
    Eigen::Vector3d source_centroid;
    double source_radius;  // RMS distance of the source points from their centroid
    std::optional<KdTree<double>> source_tree;
    // The matches as two arrays (12 bytes a point; a Neighbor<double> is 16 with its padding).
    std::vector<std::uint32_t> match_index;  // target index, no_match for none
    std::vector<double> match_d2;            // its squared distance, target units
    std::vector<double> gated;               // squared distances of gated matches, for the rejector
    std::vector<double> scratch;             // the rejector's scratch
    std::vector<BlockSums> blocks;
    Rejector rejector;
    double gate2;    // squared gate applied before the rejector (∞ when it does not gate)
    double inlier2;  // squared inlier distance of `fitness`
    int threads;
  };

  [[nodiscard]] Workspace make_workspace(const Eigen::Matrix3Xd& src) const {
    // Evaluated into a local first: Eigen's reduction order depends on the destination's
    // alignment, and this keeps the bits of the centroid (hence of every result) as they were.
    const Eigen::Vector3d source_centroid = src.rowwise().mean();
    const double d2 = options.max_correspondence_distance * options.max_correspondence_distance;
    const double radius = std::sqrt((src.colwise() - source_centroid).squaredNorm() /
                                    static_cast<double>(src.cols()));
    Workspace w{src,
                source_centroid,
                radius,
                std::nullopt,
                std::vector<std::uint32_t>(static_cast<std::size_t>(src.cols()), no_match),
                std::vector<double>(static_cast<std::size_t>(src.cols()), 0.0),
                {},
                {},
                {},
                rejector,
                Rejector::uses_max_distance ? d2 : std::numeric_limits<double>::infinity(),
                d2,
                parallel.threads()};
    if constexpr (Matcher::needs_source_index) w.source_tree.emplace(src);
    if constexpr (rejector_reads_distances<Rejector>)
      w.gated.reserve(static_cast<std::size_t>(src.cols()));
    return w;
  }

  /// Matching: the target point of every source point under T (warm-started from the last
  /// match), in parallel; each index writes only its own slot.
  void match_all(Workspace& w, const Target& target, const Similarity3d& T) const {
    const Similarity3d T_inv = T.inverse();
    const BasicMatchContext<Index> ctx{target, w.source_tree ? &*w.source_tree : nullptr, T, T_inv};
    const Eigen::Matrix3d sR = T.scale * T.rotation;
    detail::parallel_for(w.threads, w.src.cols(), [&](std::ptrdiff_t i) {
      const Eigen::Vector3d p = sR * w.src.col(i) + T.translation;
      const auto idx = static_cast<std::size_t>(i);
      const Neighbor<double> m = matcher.match(ctx, idx, p, w.match_index[idx]);
      w.match_index[idx] = m.index;
      w.match_d2[idx] = m.squared_distance;
    });
  }

  /// Rejection and gating: the rejector sees the squared distances of the matches within the
  /// gate (in source order) once per iteration, e.g. to find the trimming threshold.
  void prepare_rejector(Workspace& w) const {
    w.gated.clear();
    if constexpr (!rejector_reads_distances<Rejector>) {
      w.rejector.prepare(w.gated, w.scratch);  // it ignores them: none gathered
      return;
    } else if constexpr (requires { w.rejector.needs_distances(); }) {
      if (!w.rejector.needs_distances()) {  // e.g. Trimmed keeping every match
        w.rejector.prepare(w.gated, w.scratch);
        return;
      }
    }
    for (std::size_t i = 0; i < w.match_index.size(); ++i)
      if (w.match_index[i] != no_match && w.match_d2[i] <= w.gate2)
        w.gated.push_back(w.match_d2[i]);
    w.rejector.prepare(w.gated, w.scratch);
  }

  /// Blocked accumulation with ordered reduction: the estimator's sums and the pass statistics
  /// over blocks of `block_size` points, reduced in block order (same bits for any thread count).
  [[nodiscard]] std::pair<Sums, Pass> accumulate(Workspace& w, const Target& target,
                                                 const Similarity3d& T) const {
    const Eigen::Matrix3d sR = T.scale * T.rotation;
    const Eigen::Index n = w.src.cols();
    BlockSums total{estimator.make_sums(w.source_centroid, target.centroid, T), Stats::Zero()};
    detail::blocked_reduce(
        w.threads, n, block_size, w.blocks, total,
        [&](std::ptrdiff_t begin, std::ptrdiff_t end) {
          BlockSums part{estimator.make_sums(w.source_centroid, target.centroid, T), Stats::Zero()};
          for (Eigen::Index i = begin; i < end; ++i) add_point(w, target, sR, T, i, part);
          return part;
        },
        [](BlockSums& into, const BlockSums& from) {
          into.sums.merge(from.sums);
          into.stats += from.stats;
        });
    Pass pass;
    pass.accepted = static_cast<std::size_t>(total.stats(1));
    pass.rmse = pass.accepted ? std::sqrt(total.stats(0) / total.stats(1)) : 0.0;
    pass.fitness = total.stats(2) / static_cast<double>(n);
    pass.error = total.stats(4) > 0.0 ? std::sqrt(total.stats(3) / total.stats(4)) : 0.0;
    return {std::move(total.sums), pass};
  }

  /// One source point's contribution: counted as an inlier within the inlier distance, added to
  /// the estimator's sums with the rejector's weight when within the gate and weighted > 0.
  void add_point(const Workspace& w, const Target& target, const Eigen::Matrix3d& sR,
                 const Similarity3d& T, Eigen::Index i, BlockSums& part) const {
    const Neighbor<double> m{w.match_index[static_cast<std::size_t>(i)],
                             w.match_d2[static_cast<std::size_t>(i)]};
    if (m.index == no_match) return;
    part.stats(4) += 1.0;
    if (m.squared_distance <= w.inlier2) part.stats(2) += 1.0;
    if (m.squared_distance > w.gate2) {
      part.stats(3) += w.gate2;
      return;
    }
    const Eigen::Vector3d p = w.src.col(i);
    const Eigen::Vector3d pt = sR * p + T.translation;
    const Eigen::Vector3d q = index_point(target.index(), m.index);
    Eigen::Vector3d normal = Eigen::Vector3d::Zero();
    if constexpr (Estimator::needs_target_normals) normal = target.normals.col(m.index);
    if constexpr (requires { estimator.residual2(pt, q, normal); }) {
      part.stats(3) += estimator.residual2(pt, q, normal);
    } else {
      part.stats(3) += m.squared_distance;
    }
    const double weight = w.rejector.weight(m.squared_distance);
    if (!(weight > 0.0)) return;
    estimator.add(part.sums, p, pt, q, normal, weight);
    part.stats(0) += m.squared_distance;
    part.stats(1) += 1.0;
  }

  /// One full pass at T: matching, rejection, accumulation.
  [[nodiscard]] std::pair<Sums, Pass> correspond(Workspace& w, const Target& target,
                                                 const Similarity3d& T) const {
    match_all(w, target, T);
    prepare_rejector(w);
    return accumulate(w, target, T);
  }

  /// NaN guard: a usable step is a finite similarity with a positive scale.
  [[nodiscard]] static bool finite_similarity(const Similarity3d& T) {
    return T.rotation.allFinite() && T.translation.allFinite() && std::isfinite(T.scale) &&
           T.scale > 0.0;
  }

  /// Ends `result` with `status` and `message` at the last good transform T.
  static Result& fail(Result& result, Status status, std::string message, const Similarity3d& T) {
    result.status = status;
    result.message = std::move(message);
    result.transform = T;
    return result;
  }

  /// What the step T → next changed (the input of the convergence test); `error` is the error
  /// at T.
  [[nodiscard]] static IcpStep measure(const Workspace& w, const Similarity3d& T,
                                       const Similarity3d& next, double error) {
    IcpStep step;
    step.rotation = (next * T.inverse()).rotation_angle();
    step.extent = w.source_radius * T.scale;
    const double moved = (next * w.source_centroid - T * w.source_centroid).norm();
    step.translation = step.extent > 0.0 ? moved / step.extent : moved;
    step.scale = std::abs(next.scale - T.scale) / T.scale;
    step.error = error;
    return step;
  }

  /// The step test of earlier releases (`IcpOptions::rotation_epsilon`, ...), when enabled: a
  /// step that rotates, moves and rescales less than the epsilons that are set, or (when
  /// relative_rmse_epsilon > 0) a relative RMSE change below it.
  [[nodiscard]] bool legacy_converged(const Similarity3d& T, const Similarity3d& next, double rmse,
                                      double previous_rmse) const {
    const Similarity3d delta = next * T.inverse();
    const double step_angle = delta.rotation_angle();
    const double step_translation = (next.translation - T.translation).norm();
    const double step_scale = std::abs(next.scale - T.scale) / T.scale;
    const auto below = [](double value, double epsilon) {
      return epsilon <= 0.0 || value < epsilon;
    };
    const bool enabled = options.rotation_epsilon > 0.0 || options.translation_epsilon > 0.0 ||
                         options.scale_epsilon > 0.0;
    const bool small_step = enabled && below(step_angle, options.rotation_epsilon) &&
                            below(step_translation, options.translation_epsilon) &&
                            below(step_scale, options.scale_epsilon);
    const bool flat_rmse =
        options.relative_rmse_epsilon > 0.0 && std::isfinite(previous_rmse) &&
        std::abs(previous_rmse - rmse) <= options.relative_rmse_epsilon * previous_rmse;
    return small_step || flat_rmse;
  }

  /// Final statistics: RMSE and fitness at the returned transform (one more pass).
  void finish(Result& result, Workspace& w, const Target& target, const Similarity3d& T) const {
    const Pass final_pass = correspond(w, target, T).second;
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
  }

  /// The chart Anderson acceleration mixes in (icp/anderson.hpp): a similarity as 7 numbers
  /// relative to the anchor T_a where the history started.
  struct AndersonChart {
    Similarity3d anchor;
    Eigen::Vector3d centroid;  // source centroid, source frame
    double extent = 1.0;       // source RMS radius × anchor scale (target units), > 0

    [[nodiscard]] detail::AndersonMixer::Vector to_params(const Similarity3d& T) const {
      detail::AndersonMixer::Vector x;
      const Eigen::AngleAxisd aa(Eigen::Matrix3d(T.rotation * anchor.rotation.transpose()));
      x.head<3>() = aa.angle() * aa.axis();
      x.segment<3>(3) = (T * centroid - anchor * centroid) / extent;
      x(6) = std::log(T.scale / anchor.scale);
      return x;
    }
    /// Projects x onto the estimator's scale bounds (log(s / s_a) clamped to
    /// [log(lo / s_a), log(hi / s_a)]), so an accelerated iterate never leaves them: the mix
    /// extrapolates, and the plain step it replaces is inside them by construction.
    void clamp_scale(detail::AndersonMixer::Vector& x, const ScaleBounds& bounds) const {
      x(6) =
          std::clamp(x(6), std::log(bounds.lo / anchor.scale), std::log(bounds.hi / anchor.scale));
    }
    [[nodiscard]] Similarity3d from_params(const detail::AndersonMixer::Vector& x) const {
      Similarity3d T;
      const Eigen::Vector3d omega = x.head<3>();
      const double angle = omega.norm();
      const Eigen::Matrix3d dR = angle > 0.0
                                     ? Eigen::AngleAxisd(angle, omega / angle).toRotationMatrix()
                                     : Eigen::Matrix3d::Identity();
      T.rotation = dR * anchor.rotation;
      T.scale = anchor.scale * std::exp(x(6));
      const Eigen::Vector3d moved_centroid = anchor * centroid + extent * x.segment<3>(3);
      T.translation = moved_centroid - T.scale * (T.rotation * centroid);
      return T;
    }
  };

  [[nodiscard]] static AndersonChart chart_at(const Workspace& w, const Similarity3d& T) {
    const double extent = w.source_radius * T.scale;
    return AndersonChart{T, w.source_centroid, extent > 0.0 ? extent : 1.0};
  }

 public:
  /// One solve in progress, run an iteration at a time: `begin` makes it, `advance` runs
  /// iterations, `finish` gives the `Result`. `solve` is `begin`, `advance` to the end and
  /// `finish`, so a solve advanced in several calls (k iterations, then the rest) returns the
  /// same bits as one uninterrupted solve: the state between calls is the whole state of the
  /// loop (pose, matches that warm-start the next search, convergence counters, Anderson history).
  /// `multi_start` uses it to compare starts part-way (`MultiStartOptions::merging`). Holds
  /// pointers to the solver and the prepared target, which must outlive it; not thread-safe
  /// itself (distinct solves run concurrently).
  class Solve {
   public:
    /// Starts a solve of `source` (Morton-ordered here, as `solve` does) from `T_initial`.
    Solve(const Icp& icp, const Target& target, Eigen::Matrix3Xd&& source,
          const Similarity3d& T_initial)
        : icp_(&icp),
          target_(&target),
          src_(std::move(source)),
          w_(icp.make_workspace(src_)),
          T_(T_initial),
          chart_(chart_at(w_, T_initial)),
          fallback_(T_initial) {
      result_.transform = T_;
      result_.status = Status::not_converged;
      mixer_.reset(icp.options.anderson.history);
    }
    Solve(const Solve&) = delete;             ///< holds its workspace's source: not copied
    Solve& operator=(const Solve&) = delete;  ///< see the copy constructor
    ~Solve() = default;                       ///< frees the working set

    /// Runs at most `iterations` more iterations (fewer when the solve stops: converged, a
    /// failure, or the iteration budget spent). Returns whether it has stopped.
    bool advance(int iterations) {
      for (int k = 0; k < iterations && !stopped_; ++k) iterate();
      return stopped_;
    }
    /// Whether the solve has stopped (further `advance` calls do nothing).
    [[nodiscard]] bool stopped() const { return stopped_; }
    /// Iterations run so far.
    [[nodiscard]] int iterations() const { return it_; }
    /// The pose the next iteration starts from (T_target_source; with Anderson acceleration the
    /// accelerated iterate).
    [[nodiscard]] const Similarity3d& transform() const { return T_; }
    /// The spread of the correspondences: 0 for ICP (CPD reports its σ²); for `multi_start`'s
    /// comparison of two solves.
    [[nodiscard]] double spread() const { return 0.0; }
    /// Ends the solve (one more matching pass for the final RMSE and fitness unless it failed)
    /// and returns its result. Call once.
    [[nodiscard]] Result finish() {
      if (failed_) return std::move(result_);
      if (accelerated_) T_ = fallback_;
      icp_->finish(result_, w_, *target_, T_);
      return std::move(result_);
    }

   private:
    void stop_failed(Status status, std::string message) {
      fail(result_, status, std::move(message), T_);
      stopped_ = failed_ = true;
    }
    void reject(double rmse, std::size_t accepted) {
      T_ = fallback_;
      accelerated_ = false;
      mixer_.reset(icp_->options.anderson.history);
      chart_ = chart_at(w_, T_);
      if (icp_->options.observer)
        icp_->options.observer(IterationInfo{it_, rmse, T_, accepted, 0.0});
    }
    void iterate() {
      const Icp& icp = *icp_;
      const IcpOptions& options = icp.options;
      const int it = ++it_;
      if (it >= options.max_iterations) stopped_ = true;  // the budget is spent after this one
      auto [sums, pass] = icp.correspond(w_, *target_, T_);
      result_.iterations = it;
      result_.rmse = pass.rmse;
      result_.fitness = pass.fitness;
      // Safeguard: an accelerated iterate that raised the error (or lost the correspondences)
      // is dropped for the plain step it was mixed from.
      if (accelerated_ && (pass.accepted < 3 || !(pass.error <= accepted_error_))) {
        reject(pass.rmse, pass.accepted);
        return;
      }
      if (pass.accepted < 3)
        return stop_failed(
            Status::no_correspondences,
            "ICP: " + std::to_string(pass.accepted) + " correspondences accepted at iteration " +
                std::to_string(it) + " (max_correspondence_distance " +
                std::to_string(options.max_correspondence_distance) + "), at least 3 are needed");
      Similarity3d next;
      try {
        next = icp.estimator.update(sums, T_);
      } catch (const Error& e) {
        if (accelerated_) return reject(pass.rmse, pass.accepted);
        // The estimator names what went wrong (degenerate_input, too_few_points, ...): keep it.
        return stop_failed(e.status(), "ICP iteration " + std::to_string(it) + ": " + e.what());
      }
      if (!finite_similarity(next)) {
        if (accelerated_) return reject(pass.rmse, pass.accepted);
        return stop_failed(Status::numerical_failure,
                           "ICP iteration " + std::to_string(it) +
                               ": the estimator's step is not a finite similarity with s > 0");
      }
      const bool done =
          options.convergence.update(convergence_, measure(w_, T_, next, pass.error)) ||
          icp.legacy_converged(T_, next, pass.rmse, previous_rmse_);
      previous_rmse_ = pass.rmse;
      accepted_error_ = pass.error;
      accelerated_ = false;
      if (options.anderson.enabled && !done) {
        detail::AndersonMixer::Vector x = mixer_.mix(chart_.to_params(T_), chart_.to_params(next));
        if constexpr (requires { icp.estimator.bounds; })
          chart_.clamp_scale(x, icp.estimator.bounds);
        const Similarity3d mixed = chart_.from_params(x);
        fallback_ = next;
        if (mixer_.mixed() && finite_similarity(mixed)) {
          T_ = mixed;
          accelerated_ = true;
        } else {
          T_ = next;
        }
      } else {
        T_ = next;
      }
      if (options.observer) options.observer(IterationInfo{it, pass.rmse, T_, pass.accepted, 0.0});
      if (done) {
        result_.converged = true;
        result_.status = Status::ok;
        stopped_ = true;
      }
    }

    const Icp* icp_;
    const Target* target_;
    Eigen::Matrix3Xd src_;  // before `w_`, which refers to it
    Workspace w_;
    Similarity3d T_;
    Result result_;
    int it_ = 0;
    bool stopped_ = false, failed_ = false;
    double previous_rmse_ = std::numeric_limits<double>::infinity();
    Convergence::State convergence_;
    // Anderson acceleration: the mixer, its chart, and what to fall back to when an accelerated
    // iterate is worse than the last accepted one (the plain step from that one).
    detail::AndersonMixer mixer_;
    AndersonChart chart_;
    bool accelerated_ = false;
    Similarity3d fallback_;
    double accepted_error_ = std::numeric_limits<double>::infinity();
  };

  /// Starts a solve of `source` onto the prepared `target` from `T_initial` (T_target_source),
  /// to be run by `Solve::advance` and ended by `Solve::finish`; `solve` in steps. Throws as
  /// `solve` does. The solver and `target` must outlive the returned solve.
  template <PointCloud C>
  [[nodiscard]] std::unique_ptr<Solve> begin(const C& source, const Target& target,
                                             const Similarity3d& T_initial = {}) const {
    validate(target);
    require_valid_cloud(source, "ICP source");
    return std::make_unique<Solve>(*this, target, detail::morton_ordered(source), T_initial);
  }
};

/// `icp` with every policy and setting kept and `NewIndex` as the target's search index type
/// (e.g. a `CellIndex<double>` of a target searched many times): the same solves, through
/// another index (the same answers when both are exact and no nearest point ties).
template <SearchIndex NewIndex, IcpEstimator E, IcpMatcher M, IcpRejector R, ParallelPolicy P,
          SearchIndex I>
requires IcpMatcher<M, NewIndex>
[[nodiscard]] Icp<E, M, R, P, NewIndex> with_index(const Icp<E, M, R, P, I>& icp) {
  Icp<E, M, R, P, NewIndex> out;
  out.estimator = icp.estimator;
  out.matcher = icp.matcher;
  out.rejector = icp.rejector;
  out.parallel = icp.parallel;
  out.options = icp.options;
  return out;
}

/// Point-to-point ICP.
using PointToPointIcp = Icp<PointToPoint>;
/// Point-to-plane ICP.
using PointToPlaneIcp = Icp<PointToPlane>;
/// Scale-ICP (Umeyama with bounded scale).
using ScaleIcp = Icp<ScaledPointToPoint>;
/// Scale-ICP with the scaled point-to-plane step (bounded scale).
using ScalePlaneIcp = Icp<ScaledPointToPlane>;
/// Trimmed point-to-point ICP.
using TrimmedIcp = Icp<PointToPoint, KdTreeMatcher, Trimmed>;

static_assert(Registration<PointToPointIcp>);
static_assert(Registration<ScaleIcp>);
static_assert(SteppedRegistration<ScaleIcp>);
static_assert(Registration<ScalePlaneIcp>);

}  // namespace cadfit
