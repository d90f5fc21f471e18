#pragma once
/// \file
/// The `Registration` concept: the interface every solver (ICP, scale-ICP, CPD) offers, so the
/// multi-start driver, model retrieval and the tools take any of them.
///
/// A solver is a small value (its policies and `Options`) with two const members:
/// * `prepare(target)` builds what a solve needs of the target once (kd-tree, normals, copies)
///   and returns a `Solver::Target`; a prepared target is immutable and may be shared by many
///   concurrent solves.
/// * `solve(source, prepared_target, T_initial)` moves `source` onto the target starting from
///   `T_initial` (T_target_source) and returns a `Result` whose transform is T_target_source.
/// and one constant: `estimates_scale` (true when the solve changes s, so the driver gives it a
/// first scale guess). `solve` must be safe to call concurrently on the same solver value.

#include <concepts>
#include <memory>

#include <Eigen/Core>

#include "cadfit/core/result.hpp"
#include "cadfit/core/similarity.hpp"

namespace cadfit {

/// A registration solver (see the file comment for the required members).
template <class S>
concept Registration = requires(const S& solver, const Eigen::Matrix3Xd& cloud,
                                const typename S::Target& target, const Similarity3d& initial) {
  typename S::Target;
  { solver.prepare(cloud) } -> std::same_as<typename S::Target>;
  { solver.solve(cloud, target, initial) } -> std::same_as<Result>;
  { S::estimates_scale } -> std::convertible_to<bool>;
};

/// A `Registration` solver whose solve also runs in steps (`Icp`, `Cpd`): `begin(source,
/// prepared_target, T_initial)` returns a `std::unique_ptr<S::Solve>`, a solve in progress with
/// `advance(k)` (at most k more iterations; returns whether it has stopped), `stopped()`,
/// `iterations()`, `transform()` (the current T_target_source), `spread()` (CPD's σ² in target
/// units², 0 for ICP) and `finish()` (the `Result`; `begin`, `advance` to the end and `finish`
/// give the bits of `solve`). The multi-start driver compares starts part-way with it.
template <class S>
concept SteppedRegistration = Registration<S> &&
    requires(const S& solver, const Eigen::Matrix3Xd& cloud, const typename S::Target& target,
             const Similarity3d& initial, typename S::Solve& run, int k) {
  { solver.begin(cloud, target, initial) } -> std::same_as<std::unique_ptr<typename S::Solve>>;
  { run.advance(k) } -> std::same_as<bool>;
  { run.stopped() } -> std::convertible_to<bool>;
  { run.iterations() } -> std::convertible_to<int>;
  { run.transform() } -> std::convertible_to<Similarity3d>;
  { run.spread() } -> std::convertible_to<double>;
  { run.finish() } -> std::same_as<Result>;
};

}  // namespace cadfit
