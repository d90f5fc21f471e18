#pragma once
/// \file
/// `TruncatedGauss`: the CPD Gauss transform restricted to pairs closer than k·σ, found with a
/// kd-tree; cost about linear in N + M once σ is small against the point spacing.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/gauss.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Truncated Gauss transform: for each fixed point x_n only the moving points whose kernel is
/// within a factor ε = exp(−k²/2) of the largest one (k = `cutoff_sigmas`) enter s_n, P1, Pt1 and
/// PX: a nearest query gives d_min, then a radius query takes every moving point closer than
/// √(d_min² + k²σ²). (k = 5 gives ε = 3.7e-6.)
///
/// Accuracy bound: every dropped kernel is below ε times the largest kept one, so the kernel
/// sum Σ_m K_mn of each fixed point, and hence s_n, is underestimated by a relative error of at
/// most ε·(dropped count)/(kept count weighted) ≤ ε·M; every posterior, Pt1_n and each PX entry
/// relative to its scale is off by at most about ε·max(M, N) (the test checks this bound). The
/// cut being relative to the best kernel, the bound holds for isolated fixed points too.
///
/// Index choice (measured, see bench/bench_cpd.cpp): the tree is built over the *moving*
/// points each call (O(M log M), about the cost of one radius sweep) and queried once per
/// fixed point; this keeps s_n a gather (no scatter into a shared array before the
/// normalisation is known), lets an empty neighbourhood fall back on the nearest moving point,
/// and serves affine and non-rigid motions, under which a tree over the original source would
/// not preserve distances. The fixed set therefore needs no index of its own.
///
/// Complexity: O(M log M + N·(2·log M + neighbours)) per call. Threads: OpenMP over fixed-order
/// chunks of fixed points (bit-identical for any thread count). `compute` is const and
/// re-entrant. Allocates the tree once per call (never per point).
struct TruncatedGauss {
  double cutoff_sigmas = 5.0;  ///< k: pairs farther than k·σ are dropped (k > 0)
  int leaf_size = 16;          ///< kd-tree leaf size

  /// Fills `terms` for fixed X (3×N), moving Y (3×M), variance `sigma2` > 0, outlier constant
  /// `c` ≥ 0. Throws `Error(invalid_argument)` when `cutoff_sigmas` ≤ 0.
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               GaussTerms& terms) const {
    if (!(cutoff_sigmas > 0.0))
      throw Error(Status::invalid_argument, "TruncatedGauss: cutoff_sigmas must be positive");
    const Eigen::Index n = X.cols();
    const Eigen::Index m = Y.cols();
    const Eigen::Index chunks = detail::gauss_chunk_count(n);
    detail::prepare_gauss_terms(terms, m, n, chunks, 0);
    const KdTree<double> tree(Y, leaf_size);
    const double cut2 = cutoff_sigmas * cutoff_sigmas * sigma2;
    const double inv_two_sigma2 = 1.0 / (2.0 * sigma2);
    const double log_c = c > 0.0 ? std::log(c) : -std::numeric_limits<double>::infinity();
    Eigen::VectorXd log_s(n);
    std::vector<std::size_t> pairs(static_cast<std::size_t>(chunks), 0);
    const Eigen::Index per_chunk = (n + chunks - 1) / chunks;
#ifdef _OPENMP
#pragma omp parallel for schedule(dynamic, 1)
#endif
    for (Eigen::Index k = 0; k < chunks; ++k) {
      const auto ku = static_cast<std::size_t>(k);
      auto& nb = terms.chunk_neighbors[ku];
      auto& e = terms.chunk_buffer[ku];
      auto& p1 = terms.chunk_p1[ku];
      auto& px = terms.chunk_px[ku];
      const Eigen::Index end = std::min(n, (k + 1) * per_chunk);
      for (Eigen::Index j = k * per_chunk; j < end; ++j) {
        const Eigen::Vector3d x = X.col(j);
        const Neighbor<double> nearest = tree.nearest(x);
        const double d2_min = nearest.squared_distance;
        // Keep every pair within k·σ of the best kernel (relative cut), plus a hair for rounding.
        tree.radius(x, std::sqrt(d2_min + cut2) * (1.0 + 1e-12), nb, /*sorted=*/false);
        if (nb.empty()) nb.push_back(nearest);
        const auto count = static_cast<Eigen::Index>(nb.size());
        if (e.size() < count) e.resize(std::max<Eigen::Index>(count, 2 * e.size()));
        double shifted_sum = 0.0;
        for (Eigen::Index i = 0; i < count; ++i) {
          e(i) = std::exp((nb[static_cast<std::size_t>(i)].squared_distance - d2_min) * (-inv_two_sigma2));
          shifted_sum += e(i);
        }
        double factor = 0.0;
        double pt1 = 0.0;
        log_s(j) = detail::gauss_normalise(-d2_min * inv_two_sigma2, shifted_sum, log_c, factor, pt1);
        terms.Pt1(j) = pt1;
        pairs[ku] += nb.size();
        if (factor == 0.0) continue;
        for (Eigen::Index i = 0; i < count; ++i) {
          const double p = e(i) * factor;
          const Eigen::Index row = nb[static_cast<std::size_t>(i)].index;
          p1(row) += p;
          px(row, 0) += p * x(0);
          px(row, 1) += p * x(1);
          px(row, 2) += p * x(2);
        }
      }
    }
    detail::reduce_gauss_chunks(terms, chunks);
    terms.sum_log_s = log_s.sum();
    terms.pairs_evaluated = 0;
    for (const std::size_t p : pairs) terms.pairs_evaluated += p;
  }
};

/// Chooses per call between `ExactGauss` and `TruncatedGauss`: exact while M·N is at most
/// `exact_max_pairs`, or while the cut radius k·σ is at least `dense_fraction` of the fixed
/// set's bounding-box diagonal (then nearly every pair is inside the cut and the tree only adds
/// cost); truncated otherwise. The decision depends on the data and σ only, never on threads.
/// Accuracy: that of the branch taken (see `TruncatedGauss`). Complexity: O(N) for the choice.
struct AutoGauss {
  ExactGauss exact;                          ///< used while σ is large or the problem small
  TruncatedGauss truncated;                  ///< used once σ is small
  double exact_max_pairs = 4.0e6;            ///< M·N at or below this: always exact
  double dense_fraction = 0.5;               ///< k·σ ≥ this × diagonal: exact

  /// True when `compute` would take the exact branch for these arguments.
  [[nodiscard]] bool uses_exact(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2) const {
    const double pairs = static_cast<double>(X.cols()) * static_cast<double>(Y.cols());
    if (pairs <= exact_max_pairs) return true;
    const double diagonal = (X.rowwise().maxCoeff() - X.rowwise().minCoeff()).norm();
    return truncated.cutoff_sigmas * std::sqrt(sigma2) >= dense_fraction * diagonal;
  }

  /// Fills `terms` through the branch `uses_exact` picks.
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               GaussTerms& terms) const {
    if (uses_exact(X, Y, sigma2))
      exact.compute(X, Y, sigma2, c, terms);
    else
      truncated.compute(X, Y, sigma2, c, terms);
  }
};

}  // namespace cadfit
