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

}  // namespace cadfit
