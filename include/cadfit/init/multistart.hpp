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
#include <numbers>
#include <optional>
#include <string>
#include <type_traits>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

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

/// Successive halving over the starts (coarse to fine), an option of `multi_start`.
///
/// Round r = 0 .. rounds−1 runs every start still in the race for `round_iterations` solver
/// iterations on a subsample of min(N, first_points · points_growth^r) source points (evenly
/// strided over the source's order, the same for every start), each round continuing from the
/// transform the previous one reached, and scores it by the inlier rate of that subsample. The
/// best ⌈keep_fraction · alive⌉ (at least `min_survivors`; ties by start index) go on, less any
/// whose score is below `catch_up_ratio` × the round's best (a start that far behind after the
/// same work does not catch up). The survivors then finish: the full solver (its own
/// `max_iterations` and convergence tests) on all source points, from their last transform.
/// The idea is successive halving (Jamieson & Talwalkar, "Non-stochastic best arm
/// identification and hyperparameter optimization", AISTATS 2016) applied to the starts of a
/// multi-start registration: most starts fall into a wrong basin within a few iterations on a
/// few hundred points, so the full solve is spent on the few that may win. Decisions are taken
/// after each round has run to the end, so the result is identical for any thread count.
struct HalvingSchedule {
  /// Source points in round 0 (the whole source when it has fewer). 128: enough for a stable
  /// inlier rate (±4% at a rate of 0.5) at a fifth of a 600-point object cloud's cost.
  std::size_t first_points = 128;
  /// Factor on the subsample from one round to the next (≥ 1).
  double points_growth = 4.0;
  /// Solver iterations per start and round (≥ 1; applied where the solver has
  /// `options.max_iterations`, capped by it). 15: on 40 random problems of
  /// tests/init/test_halving.cpp's kind (scale-ICP, 600-point scans, 24 starts) 15 lost the
  /// oracle's winner in none, 12 in 4 and 8 in 11; the rounds cost about 1/8 of the oracle.
  int round_iterations = 15;
  /// Partial rounds before the survivors finish (≥ 1). 2: 24 starts → 6 → 2 at the defaults.
  int rounds = 2;
  /// Share of the racing starts kept after each round, in (0, 1].
  double keep_fraction = 0.25;
  /// Starts kept after each round at least (≥ 1): the best and a runner-up, so a pair of
  /// near-symmetric poses both finish.
  std::size_t min_survivors = 2;
  /// A start whose round score is below this share of the round's best is dropped even when it
  /// is within `keep_fraction`, in [0, 1]. 0.5 by default; 0 turns the rule off.
  double catch_up_ratio = 0.5;
};

/// Merging of starts that coincide, an option of `multi_start` (solvers that run in steps,
/// `SteppedRegistration`: ICP, scale-ICP, CPD).
///
/// The starts of one model fall into a few basins, and after a few iterations the starts of a
/// basin sit at one pose and follow one path. Every start runs `every` iterations at a time, all
/// in lockstep; after each such phase, a start still running whose pose agrees with an earlier
/// start's (lower index, not itself merged; running or stopped) within every tolerance below is
/// stopped and merged into it. A survivor runs to its end exactly as it would alone (its state is
/// never touched), so its result is the unmerged solve's, bit for bit; a merged start reports
/// its survivor's result and score and names it (`Start::merged_into`). Decisions are taken
/// after each phase has run to the end, in index order, so the result is the same for any
/// thread count. Two poses agree when the rotation between them is below `rotation_deg`, the
/// source's centroid lands within `translation` × (the source's RMS radius × scale) of itself,
/// the scales differ by less than `scale` (relative) and, for CPD, the variances σ² by less than
/// `spread` (relative).
struct StartMerging {
  int every = 5;              ///< iterations between comparisons (≥ 1)
  double rotation_deg = 1.0;  ///< rotation tolerance, degrees (> 0)
  double translation = 0.01;  ///< translation tolerance, relative to the source's extent (> 0)
  double scale = 0.01;        ///< scale tolerance, relative (> 0)
  double spread = 0.05;       ///< σ² tolerance, relative (> 0; ICP's σ² is 0)
  /// When set (a unit axis of the target frame, through its origin): poses that differ by a
  /// turn Q about it also coincide (the axis direction under the two rotations within
  /// `rotation_deg`, the source's centroid of one within `translation` of the other's turned by
  /// Q), and a start merged so reports its survivor's result turned by Q, T_target_source =
  /// Q·T_survivor, scored at that pose (RMSE, fitness and status the survivor's). For a target
  /// that is a body of revolution about the axis (a library model's z axis, the up axis of the
  /// class convention, for cups and bottles) the turned solve is the survivor's solve carried by
  /// the symmetry; for a target that is only about symmetric (a mug: its handle) it is an
  /// approximation. None (the default): only poses that agree coincide.
  std::optional<Eigen::Vector3d> turn_axis{};
  /// Pruning of starts that lag (0: off, the default; the same bits as without it): from the
  /// comparison at which every start has run at least this many iterations on, a start still
  /// running whose source inlier rate (at `MultiStartOptions::score_epsilon`, at its current
  /// pose) is below `prune_ratio` × the best rate of the starts not merged (running or stopped)
  /// is stopped there and reports that pose (status not_converged, its message naming the
  /// pruning); the starts merged into it report it too. The decisions are taken as the merging's
  /// are (after each phase, in index order), so the result does not depend on the thread count.
  int prune_after = 0;
  /// See `prune_after`: the share of the best inlier rate below which a start is pruned, in
  /// (0, 1].
  double prune_ratio = 0.5;
};

/// A start that is not solved but reported as a turned copy of another, an option of
/// `multi_start` (`MultiStartOptions::copies`): where the target is symmetric under the turn Q
/// (a body of revolution about an axis through the target frame's origin, turned about it), the
/// start Q·T puts the same surface at the same place as T, so its solve is the other's carried
/// by the symmetry.
struct StartCopy {
  std::size_t of = 0;  ///< index of the start that is solved (itself not a copy)
  /// The turn Q of the target frame (a rotation): the copy reports T_target_source = Q·T_of.
  Eigen::Matrix3d turn = Eigen::Matrix3d::Identity();
};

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
  /// Bounds of the first scale guess (the ratio of the clouds' RMS spreads) for
  /// scale-estimating solvers. Unbounded by default: the guess is finite and positive for any
  /// cloud with spread, and a fixed bound would stall a scan in nanometres against a model in
  /// metres (ratio 1e9). Set it when the units are known; the relative window below is what
  /// bounds the solve.
  ScaleBounds scale_guess_bounds{};
  /// Scale-estimating solvers: the factor f of the window [s0 / f, s0 · f] around the size-ratio
  /// guess s0 that bounds every start's scale (intersected with the solver's own bounds).
  /// 4 by default (see init/scale_window.hpp for why). `std::nullopt`: the solver's own bounds
  /// only (what a caller who knows the units wants, e.g. `--scale-min/--scale-max`).
  std::optional<double> relative_scale_window = 4.0;
  /// Threads over starts (0: the machine's count). Each solve itself runs on one thread.
  int threads = 0;
  /// When set, starts race by successive halving (see `HalvingSchedule`) instead of every start
  /// being solved to the end on all points. Off by default: it trades a small risk of dropping
  /// the winning start early for about a fifth of the work.
  std::optional<HalvingSchedule> halving{};
  /// When set, starts that coincide part-way are merged (see `StartMerging`): the survivors'
  /// results are the unmerged solves', the merged starts report theirs. Off by default (the
  /// same bits). Not with `halving` or `stop_at_score`.
  std::optional<StartMerging> merging{};
  /// When not empty (one entry per start, in the order of `initial_guesses` or `rotations`):
  /// start j with an entry is not solved; it reports start `of`'s result turned by `turn`
  /// (T_target_source = turn·T_of; RMSE, fitness, iterations and status `of`'s), scored at that
  /// pose, and names `of` as the start it was merged into (`Start::merged_into`), as a start
  /// merged by `StartMerging::turn_axis` does, from iteration 0; with `halving` it shares `of`'s
  /// rounds and whether it finished, with `stop_at_score` it ran when `of` did. Empty (the
  /// default): every start is solved. Meant for targets symmetric under the turns (see
  /// `StartCopy`); the driver does not check the symmetry.
  std::vector<std::optional<StartCopy>> copies{};
};

/// One start of the multi-start driver.
struct Start {
  std::size_t rotation_index = 0;  ///< index into `MultiStartOptions::rotations`
  double score = 0.0;              ///< inlier rate of the source at `score_epsilon`
  Similarity3d initial;            ///< the initial guess of this start
  /// The solve from it (transform: T_target_source). With `MultiStartOptions::halving`,
  /// `result.iterations` counts the iterations of every round this start ran.
  Result result;
  /// False for a start that the halving schedule dropped before it finished: its result is the
  /// result of its last round (usually status not_converged), its score the inlier rate of the
  /// whole source there, so it ranks with the rest.
  bool finished = true;
  /// Halving rounds this start took part in (0 without a schedule).
  int rounds = 0;
  /// With `MultiStartOptions::merging`: the rotation index of the start this one coincided with
  /// part-way and was merged into (its result and score are that start's); none when it ran to
  /// its own end.
  std::optional<std::size_t> merged_into{};
};

/// All starts, ranked: finished starts by score (descending; ties by rotation index), then the
/// starts the halving schedule dropped, ranked the same way.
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
    if (index_any_within(target, p, eps2)) ++inliers;
  }
  return static_cast<double>(inliers) / static_cast<double>(src.cols());
}

/// Throws `Error` (invalid_argument) naming the first setting of `h` out of its range.
inline void check_halving(const HalvingSchedule& h) {
  const auto bad = [](const char* what) {
    throw Error(Status::invalid_argument, std::string("multi_start: halving ") + what);
  };
  if (h.first_points < 3) bad("first_points must be >= 3");
  if (!(h.points_growth >= 1.0) || !std::isfinite(h.points_growth))
    bad("points_growth must be finite and >= 1");
  if (h.round_iterations < 1) bad("round_iterations must be >= 1");
  if (h.rounds < 1) bad("rounds must be >= 1");
  if (!(h.keep_fraction > 0.0 && h.keep_fraction <= 1.0)) bad("keep_fraction must be in (0, 1]");
  if (h.min_survivors < 1) bad("min_survivors must be >= 1");
  if (!(h.catch_up_ratio >= 0.0 && h.catch_up_ratio <= 1.0))
    bad("catch_up_ratio must be in [0, 1]");
}

/// Throws `Error` (invalid_argument) naming the first setting of `m` out of its range.
inline void check_merging(const StartMerging& m, const char* who = "multi_start") {
  const auto bad = [who](const char* what) {
    throw Error(Status::invalid_argument, std::string(who) + ": merging " + what);
  };
  if (m.every < 1) bad("every must be >= 1");
  if (!(m.rotation_deg > 0.0 && m.rotation_deg < 180.0)) bad("rotation_deg must be in (0, 180)");
  if (!(m.translation > 0.0) || !std::isfinite(m.translation))
    bad("translation must be finite and > 0");
  if (!(m.scale > 0.0) || !std::isfinite(m.scale)) bad("scale must be finite and > 0");
  if (!(m.spread > 0.0) || !std::isfinite(m.spread)) bad("spread must be finite and > 0");
  if (m.turn_axis && !(m.turn_axis->allFinite() && m.turn_axis->norm() > 0.0))
    bad("turn_axis must be finite and non-zero");
  if (m.prune_after < 0) bad("prune_after must be >= 0");
  if (!(m.prune_ratio > 0.0 && m.prune_ratio <= 1.0)) bad("prune_ratio must be in (0, 1]");
}

/// Throws `Error` (invalid_argument) unless `copies` is empty or holds one entry per start
/// (`count`), each naming another start that is itself no copy, with a finite rotation as its
/// turn.
inline void check_copies(const std::vector<std::optional<StartCopy>>& copies, std::size_t count) {
  if (copies.empty()) return;
  const auto bad = [](const std::string& what) {
    throw Error(Status::invalid_argument, "multi_start: copies " + what);
  };
  if (copies.size() != count)
    bad("must hold one entry per start (" + std::to_string(count) + "), got " +
        std::to_string(copies.size()));
  for (std::size_t j = 0; j < count; ++j) {
    if (!copies[j]) continue;
    const StartCopy& c = *copies[j];
    if (c.of >= count || c.of == j || copies[c.of])
      bad("entry " + std::to_string(j) + " must name another start that is no copy");
    if (!c.turn.allFinite() ||
        !((c.turn.transpose() * c.turn - Eigen::Matrix3d::Identity()).norm() <= 1e-9) ||
        !(c.turn.determinant() > 0.0))
      bad("entry " + std::to_string(j) + ": turn must be a rotation");
  }
}

/// `st` as the copy of `root` turned by `Q` (see `MultiStartOptions::copies`): its result, turned,
/// scored at the turned pose.
template <SearchIndex TargetIndex>
void turned_copy(const Start& root, const Eigen::Matrix3d& Q, const Eigen::Matrix3Xd& src,
                 const TargetIndex& target_points, double epsilon, Start& st) {
  st.result = root.result;
  st.merged_into = root.rotation_index;
  st.finished = root.finished;
  st.rounds = root.rounds;
  st.result.transform.rotation = Q * st.result.transform.rotation;
  st.result.transform.translation = Q * st.result.transform.translation;
  st.score = source_inlier_rate(src, target_points, st.result.transform, epsilon);
}

/// Whether poses `a` and `b` (T_target_source) of a source with centroid `c` and RMS radius
/// `radius` agree within `m`'s tolerances, with variances `va`, `vb` (0 for ICP): the turn Q of
/// the target frame with b ≈ Q·a (the identity without `StartMerging::turn_axis`), or none.
[[nodiscard]] inline std::optional<Eigen::Matrix3d> starts_coincide(
    const StartMerging& m, const Similarity3d& a, double va, const Similarity3d& b, double vb,
    const Eigen::Vector3d& c, double radius) {
  const double mean_scale = 0.5 * (a.scale + b.scale);
  if (!(std::abs(a.scale - b.scale) <= m.scale * mean_scale)) return std::nullopt;
  if (!(std::abs(va - vb) <= m.spread * 0.5 * (va + vb))) return std::nullopt;
  const double cos_tolerance = std::cos(m.rotation_deg * std::numbers::pi / 180.0);
  Eigen::Matrix3d Q = Eigen::Matrix3d::Identity();
  if (m.turn_axis) {
    const Eigen::Vector3d axis = m.turn_axis->normalized();
    if (!((a.rotation.transpose() * axis).dot(b.rotation.transpose() * axis) >= cos_tolerance))
      return std::nullopt;
    const Eigen::Matrix3d delta = b.rotation * a.rotation.transpose();
    const Eigen::Vector3d w(delta(2, 1) - delta(1, 2), delta(0, 2) - delta(2, 0),
                            delta(1, 0) - delta(0, 1));
    const double angle =
        std::atan2(0.5 * axis.dot(w), 0.5 * (delta.trace() - axis.dot(delta * axis)));
    Q = Eigen::AngleAxisd(angle, axis).toRotationMatrix();
  } else {
    const double cos_angle = 0.5 * ((a.rotation * b.rotation.transpose()).trace() - 1.0);
    if (!(cos_angle >= cos_tolerance)) return std::nullopt;
  }
  if (!((b * c - Q * (a * c)).norm() <= m.translation * radius * mean_scale)) return std::nullopt;
  return Q;
}

/// n columns of `x` evenly strided over its order (column ⌊(2k+1)·N / 2n⌋ for k < n ≤ N).
inline Eigen::Matrix3Xd strided_columns(const Eigen::Matrix3Xd& x, std::size_t n) {
  const auto N = static_cast<std::size_t>(x.cols());
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(n));
  for (std::size_t k = 0; k < n; ++k)
    out.col(static_cast<Eigen::Index>(k)) =
        x.col(static_cast<Eigen::Index>((2 * k + 1) * N / (2 * n)));
  return out;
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

namespace detail {
/// The starts of `multi_start` with `options.merging` (see `StartMerging`): `starts` holds each
/// start's `initial` and `rotation_index`; fills in every result and score.
template <SteppedRegistration Solver, SearchIndex TargetIndex>
void merged_starts(const Solver& solver, const Eigen::Matrix3Xd& src,
                   const typename Solver::Target& target, const TargetIndex& target_points,
                   const MultiStartOptions& options, int threads, std::vector<Start>& starts) {
  const StartMerging& mg = *options.merging;
  const std::size_t count = starts.size();
  const Eigen::Vector3d c = src.rowwise().mean();
  const double radius =
      std::sqrt((src.colwise() - c).squaredNorm() / static_cast<double>(src.cols()));
  std::vector<std::unique_ptr<typename Solver::Solve>> runs(count);
  std::vector<std::size_t> into(count, count);  // the survivor a start was merged into
  std::vector<Eigen::Matrix3d> turn(count, Eigen::Matrix3d::Identity());  // T_start ≈ turn·T_into
  const auto failed = [&](std::size_t i, const Error& e) {
    runs[i].reset();
    starts[i].result = Result{};
    starts[i].result.transform = starts[i].initial;
    starts[i].result.status = e.status();
    starts[i].result.message = e.what();
    starts[i].score = 0.0;
  };
  std::vector<char> copied(count, 0);  // `MultiStartOptions::copies`: merged from iteration 0
  for (std::size_t j = 0; j < options.copies.size(); ++j)
    if (options.copies[j]) {
      copied[j] = 1;
      into[j] = options.copies[j]->of;
      turn[j] = options.copies[j]->turn;
    }
  parallel_for(threads, static_cast<std::ptrdiff_t>(count), [&](std::ptrdiff_t k) {
    const auto i = static_cast<std::size_t>(k);
    if (copied[i]) return;
    try {
      runs[i] = solver.begin(src, target, starts[i].initial);
    } catch (const Error& e) {
      failed(i, e);
    }
  });
  std::vector<std::size_t> running;
  std::vector<char> pruned(count, 0);  // stopped by `StartMerging::prune_after`
  std::vector<double> rate(count, 0.0);
  std::vector<char> rated(count, 0);  // rate[i] is at start i's current pose
  int phase_iterations = 0;           // iterations every start still running has run
  for (;;) {
    running.clear();
    for (std::size_t i = 0; i < count; ++i)
      if (runs[i] && into[i] == count && !pruned[i] && !runs[i]->stopped()) running.push_back(i);
    if (running.empty()) break;
    parallel_for(threads, static_cast<std::ptrdiff_t>(running.size()), [&](std::ptrdiff_t k) {
      const std::size_t i = running[static_cast<std::size_t>(k)];
      try {
        runs[i]->advance(mg.every);
      } catch (const Error& e) {
        failed(i, e);
      }
    });
    for (const std::size_t j : running) {
      if (!runs[j] || runs[j]->stopped()) continue;
      const Similarity3d Tj = runs[j]->transform();
      const double vj = runs[j]->spread();
      for (std::size_t i = 0; i < j; ++i) {
        if (!runs[i] || into[i] != count || pruned[i]) continue;  // a pruned pose is no end
        const std::optional<Eigen::Matrix3d> Q =
            starts_coincide(mg, runs[i]->transform(), runs[i]->spread(), Tj, vj, c, radius);
        if (!Q) continue;
        into[j] = i;
        turn[j] = *Q;
        runs[j].reset();
        break;
      }
    }
    phase_iterations += mg.every;
    if (mg.prune_after > 0 && phase_iterations >= mg.prune_after) {
      // The inlier rate of every start not merged at its current pose (rated again only when
      // it moved: a stopped or pruned start keeps its pose); the running starts far below the
      // best stop where they are.
      for (const std::size_t j : running) rated[j] = 0;
      double best = 0.0;
      for (std::size_t i = 0; i < count; ++i) {
        if (!runs[i] || into[i] != count) continue;
        if (!rated[i]) {
          rate[i] =
              source_inlier_rate(src, target_points, runs[i]->transform(), options.score_epsilon);
          rated[i] = 1;
        }
        best = std::max(best, rate[i]);
      }
      for (const std::size_t j : running)
        if (runs[j] && into[j] == count && !runs[j]->stopped() && rate[j] < mg.prune_ratio * best)
          pruned[j] = 1;
    }
  }
  parallel_for(threads, static_cast<std::ptrdiff_t>(count), [&](std::ptrdiff_t k) {
    const auto i = static_cast<std::size_t>(k);
    if (!runs[i]) return;
    try {
      starts[i].result = runs[i]->finish();
      if (pruned[i])
        starts[i].result.message = "multi_start: pruned after " +
                                   std::to_string(starts[i].result.iterations) +
                                   " iterations (inlier rate below the best's share)";
      starts[i].score =
          source_inlier_rate(src, target_points, starts[i].result.transform, options.score_epsilon);
    } catch (const Error& e) {
      failed(i, e);
    }
    runs[i].reset();
  });
  parallel_for(threads, static_cast<std::ptrdiff_t>(count), [&](std::ptrdiff_t k) {
    const auto j = static_cast<std::size_t>(k);
    if (into[j] == count) return;
    Eigen::Matrix3d Q = turn[j];
    std::size_t root = into[j];
    for (; into[root] != count; root = into[root]) Q = Q * turn[root];
    Start& st = starts[j];
    if (copied[j]) {
      turned_copy(starts[root], Q, src, target_points, options.score_epsilon, st);
      return;
    }
    st.result = starts[root].result;
    st.merged_into = starts[root].rotation_index;
    if (!mg.turn_axis) {
      st.score = starts[root].score;
      return;
    }
    st.result.transform.rotation = Q * st.result.transform.rotation;
    st.result.transform.translation = Q * st.result.transform.translation;
    st.score = source_inlier_rate(src, target_points, st.result.transform, options.score_epsilon);
  });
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
/// identical for any thread count (unless `stop_at_score` is set). With `options.halving`,
/// starts race by successive halving first (see `HalvingSchedule`), and `stop_at_score` applies
/// to the survivors' final solves. With `options.merging` (solvers that run in steps,
/// `SteppedRegistration`; not with `halving` or `stop_at_score`, which throw) starts that
/// coincide part-way are merged (see `StartMerging`); every start is still returned. With
/// `options.copies`, the copies are not solved but reported turned (see
/// `MultiStartOptions::copies`; a list of the wrong size, or an entry naming itself, a copy or no
/// start, or a turn that is no rotation, throws).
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
  detail::check_copies(options.copies, count);
  std::vector<Start> starts(count);
  std::vector<char> ran(count, 0);
  const int threads = options.threads > 0 ? options.threads : max_threads();
  // One solve of start i from `from` on `cloud`, scored on `cloud`; a throwing solve scores 0.
  const auto solve_start = [&](const Solver& s, const Eigen::Matrix3Xd& cloud, std::size_t i,
                               const Similarity3d& from) {
    Start& st = starts[i];
    try {
      st.result = s.solve(cloud, target, from);
      st.score = detail::source_inlier_rate(cloud, target_points, st.result.transform,
                                            options.score_epsilon);
    } catch (const Error& e) {
      st.result = Result{};
      st.result.transform = from;
      st.result.status = e.status();
      st.result.message = e.what();
      st.score = 0.0;
    }
  };
  for (std::size_t i = 0; i < count; ++i) {
    starts[i].rotation_index = i;
    starts[i].initial = initials[i];
  }
  if (options.merging) {
    detail::check_merging(*options.merging);
    if (options.halving || options.stop_at_score)
      throw Error(Status::invalid_argument,
                  "multi_start: merging does not combine with halving or stop_at_score");
    if constexpr (SteppedRegistration<Solver>) {
      detail::merged_starts(use, src, target, target_points, options, threads, starts);
      out.starts = std::move(starts);
      std::stable_sort(out.starts.begin(), out.starts.end(), [](const Start& a, const Start& b) {
        return a.score > b.score || (a.score == b.score && a.rotation_index < b.rotation_index);
      });
      return out;
    } else {
      throw Error(Status::invalid_argument,
                  "multi_start: merging needs a solver that runs in steps (SteppedRegistration)");
    }
  }
  std::vector<std::size_t> alive;  // the starts solved: all but the copies
  alive.reserve(count);
  for (std::size_t i = 0; i < count; ++i)
    if (options.copies.empty() || !options.copies[i]) alive.push_back(i);
  std::vector<Similarity3d> from = initials;  // where each start goes on from
  std::vector<int> spent(count, 0);           // iterations of the halving rounds, per start
  if (options.halving) {
    const HalvingSchedule& h = *options.halving;
    detail::check_halving(h);
    Solver partial = use;
    if constexpr (requires { partial.options.max_iterations; })
      partial.options.max_iterations = std::min(partial.options.max_iterations, h.round_iterations);
    std::vector<Start*> dropped;
    double points = static_cast<double>(h.first_points);
    Eigen::Matrix3Xd subsample;
    for (int r = 0; r < h.rounds && alive.size() > h.min_survivors; ++r) {
      const auto n = static_cast<std::size_t>(std::min(points, static_cast<double>(src.cols())));
      const bool whole = n >= static_cast<std::size_t>(src.cols());
      if (!whole) subsample = detail::strided_columns(src, n);
      const Eigen::Matrix3Xd& cloud = whole ? src : subsample;
      detail::parallel_for(threads, static_cast<std::ptrdiff_t>(alive.size()),
                           [&](std::ptrdiff_t k) {
                             const std::size_t i = alive[static_cast<std::size_t>(k)];
                             solve_start(partial, cloud, i, from[i]);
                             from[i] = starts[i].result.transform;
                             spent[i] += starts[i].result.iterations;
                             starts[i].rounds = r + 1;
                           });
      std::stable_sort(alive.begin(), alive.end(), [&](std::size_t a, std::size_t b) {
        return starts[a].score > starts[b].score || (starts[a].score == starts[b].score && a < b);
      });
      const auto share =
          static_cast<std::size_t>(std::ceil(h.keep_fraction * static_cast<double>(alive.size())));
      const std::size_t keep = std::min(alive.size(), std::max(h.min_survivors, share));
      const double bar = h.catch_up_ratio * starts[alive.front()].score;
      std::size_t kept = 1;
      while (kept < keep && starts[alive[kept]].score >= bar) ++kept;
      for (std::size_t k = kept; k < alive.size(); ++k) {
        starts[alive[k]].finished = false;
        dropped.push_back(&starts[alive[k]]);
      }
      alive.resize(kept);
      std::sort(alive.begin(), alive.end());
      points *= h.points_growth;
    }
    // A dropped start is scored on the whole source, so its score ranks with the finished ones.
    detail::parallel_for(
        threads, static_cast<std::ptrdiff_t>(dropped.size()), [&](std::ptrdiff_t k) {
          Start& st = *dropped[static_cast<std::size_t>(k)];
          if (st.result.status == Status::ok || st.result.status == Status::not_converged)
            st.score = detail::source_inlier_rate(src, target_points, st.result.transform,
                                                  options.score_epsilon);
          ran[st.rotation_index] = 1;
        });
  }
  const std::size_t batch =
      options.stop_at_score ? static_cast<std::size_t>(std::max(threads, 1)) : alive.size();
  for (std::size_t first = 0; first < alive.size(); first += batch) {
    const std::size_t last = std::min(alive.size(), first + batch);
    detail::parallel_for(threads, static_cast<std::ptrdiff_t>(last - first), [&](std::ptrdiff_t k) {
      const std::size_t i = alive[first + static_cast<std::size_t>(k)];
      solve_start(use, src, i, from[i]);
      starts[i].result.iterations += spent[i];
      ran[i] = 1;
    });
    if (options.stop_at_score) {
      bool reached = false;
      for (std::size_t k = first; k < last; ++k)
        reached = reached || starts[alive[k]].score >= *options.stop_at_score;
      if (reached) break;
    }
  }
  if (!options.copies.empty())
    detail::parallel_for(threads, static_cast<std::ptrdiff_t>(count), [&](std::ptrdiff_t k) {
      const auto j = static_cast<std::size_t>(k);
      if (!options.copies[j] || !ran[options.copies[j]->of]) return;
      const StartCopy& c = *options.copies[j];
      detail::turned_copy(starts[c.of], c.turn, src, target_points, options.score_epsilon,
                          starts[j]);
      ran[j] = 1;
    });
  for (std::size_t i = 0; i < count; ++i)
    if (ran[i]) out.starts.push_back(std::move(starts[i]));
  std::stable_sort(out.starts.begin(), out.starts.end(), [](const Start& a, const Start& b) {
    if (a.finished != b.finished) return a.finished;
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
