#pragma once
/// \file
/// `TruncatedGauss`: the CPD Gauss transform restricted to pairs closer than k·σ, found with a
/// kd-tree; cost about linear in N + M once σ is small against the point spacing. `AutoGauss`:
/// the per-call choice among exact, grid (`GridGauss`) and truncated by estimated cost.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/gauss.hpp"
#include "cadfit/cpd/grid_gauss.hpp"
#include "cadfit/search/kdtree.hpp"
#include "cadfit/search/morton.hpp"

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
/// Query order: the fixed points are visited along a Morton curve (sorted once per call,
/// O(N log N)), which keeps the tree walk and the scattered P1/PX writes in cache.
///
/// Complexity: O(M log M + N log N + N·(2·log M + neighbours)) per call. Threads: OpenMP over
/// fixed-order chunks of fixed points (bit-identical for any thread count). `compute` is const and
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
    // Queries in Morton order of the fixed points: consecutive queries visit the same tree
    // nodes and moving points (cache), and each chunk's writes stay local.
    detail::morton_order(X, terms.query_order);
    const double cut2 = cutoff_sigmas * cutoff_sigmas * sigma2;
    const double inv_two_sigma2 = 1.0 / (2.0 * sigma2);
    const double log_c = c > 0.0 ? std::log(c) : -std::numeric_limits<double>::infinity();
    Eigen::VectorXd log_s(n);
    std::vector<std::size_t> pairs(static_cast<std::size_t>(chunks), 0);
    const Eigen::Index per_chunk = (n + chunks - 1) / chunks;
    // Chunks of uneven cost, one at a time per thread; each writes only its own buffers.
    detail::parallel_for_dynamic(detail::gauss_threads(terms), chunks, [&](std::ptrdiff_t k) {
      const auto ku = static_cast<std::size_t>(k);
      auto& nb = terms.chunk_neighbors[ku];
      auto& e = terms.chunk_buffer[ku];
      auto& p1 = terms.chunk_p1[ku];
      auto& px = terms.chunk_px[ku];
      const Eigen::Index end = std::min(n, (k + 1) * per_chunk);
      for (Eigen::Index q = k * per_chunk; q < end; ++q) {
        const Eigen::Index j = terms.query_order[static_cast<std::size_t>(q)].second;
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
          e(i) = std::exp((nb[static_cast<std::size_t>(i)].squared_distance - d2_min) *
                          (-inv_two_sigma2));
          shifted_sum += e(i);
        }
        double factor = 0.0;
        double pt1 = 0.0;
        log_s(j) =
            detail::gauss_normalise(-d2_min * inv_two_sigma2, shifted_sum, log_c, factor, pt1);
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
    });
    detail::reduce_gauss_chunks(terms, chunks);
    terms.sum_log_s = log_s.sum();
    terms.pairs_evaluated = 0;
    for (const std::size_t p : pairs) terms.pairs_evaluated += p;
  }
};

/// Chooses per call among `ExactGauss`, `GridGauss` and `TruncatedGauss` by an estimated cost,
/// so the E-step stays about linear in M + N over the whole solve: the grid while σ is wide
/// (few lattice cells, where the kd-tree cut keeps nearly every pair), the truncation once σ is
/// small (few pairs), the direct sum for tiny problems.
///
/// Rules, in order: (1) M·N ≤ `exact_max_pairs`: exact. (2) Otherwise the cheapest candidate by
/// the cost model below, where the candidates are the truncation always, the grid when
/// `use_grid`, the lattice fits `grid.max_cells` and `terms.accurate_only` is not set, and the
/// direct sum when k·σ ≥ `dense_fraction` × the fixed set's bounding-box diagonal (k =
/// `truncated.cutoff_sigmas`: the kernel is then dense and the cut saves nothing).
///
/// Cost model (nanoseconds, measured on one core of the bench machine, default flags; only
/// ratios matter): exact `cost_exact_pair`·M·N; grid `cost_grid_point`·(M+N)·(p+1)³ +
/// `cost_grid_cell_tap`·cells·(2R+1); truncated (`cost_truncated_query` +
/// `cost_truncated_level`·log₂(1 + M/leaf))·N + `cost_truncated_pair`·(estimated pairs): a
/// query walks a tree over the M moving points (about 500 ns at M = 100, 1,500 at 20,000), the
/// pairs estimated from at most 64 fixed points (evenly strided) against at most 512 strided
/// moving points inside radius k·σ. Measured at the RGB-D pipeline's shape (bench_cpd
/// BM_EstepDetection: a model of N = 300-1,600 fixed points, a 100-point scan moving), the
/// exact sum never wins above M·N = 1e4 and the truncation is 2-3× faster than the grid at
/// σ² = 0.01 (see bench/bench_cpd.cpp).
///
/// Accuracy: the final iterations are accurate. `Cpd` does not accept convergence on a grid
/// E-step (`terms.approximate`): it sets `terms.accurate_only` and goes on, so the solve ends on
/// exact/truncated E-steps with the same stopping rule as those back ends, and reaches their
/// fixed point (see `GridGauss` and `TruncatedGauss` for the per-call bounds).
///
/// The choice depends on the data, σ and `terms.accurate_only` only, never on threads.
/// Complexity of the choice: O(M + N + 64·512). `compute` is const and re-entrant.
struct AutoGauss {
  ExactGauss exact;                 ///< tiny problems, or dense kernels once accuracy is required
  GridGauss grid;                   ///< wide σ
  TruncatedGauss truncated;         ///< small σ
  double exact_max_pairs = 1.0e4;   ///< M·N at or below this: always exact
  double dense_fraction = 0.5;      ///< exact is a candidate when k·σ ≥ this × diagonal
  bool use_grid = true;             ///< allow the grid branch
  double cost_exact_pair = 10.0;    ///< ns per kernel pair, exact
  double cost_grid_point = 2.4;     ///< ns per point and spline tap, grid (both passes)
  double cost_grid_cell_tap = 5.0;  ///< ns per lattice cell and blur tap, grid (3 axes, 5 channels)
  double cost_truncated_query = 100.0;  ///< ns per fixed point, truncated (the query's fixed part)
  double cost_truncated_level = 140.0;  ///< ns per fixed point and tree level, truncated
  double cost_truncated_pair = 15.0;    ///< ns per kept pair, truncated

  /// The branches `compute` can take.
  enum class Branch { exact, grid, truncated };

  /// The branch `compute` takes for these arguments (with `accurate_only` as in `GaussTerms`).
  [[nodiscard]] Branch choose(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2,
                              bool accurate_only = false) const {
    const double M = static_cast<double>(Y.cols()), N = static_cast<double>(X.cols());
    const double pairs = M * N;
    if (pairs <= exact_max_pairs) return Branch::exact;
    const double sigma = std::sqrt(sigma2);
    const double cut = truncated.cutoff_sigmas * sigma;
    const double levels =
        std::log2(1.0 + M / std::max(1.0, static_cast<double>(truncated.leaf_size)));
    const double diagonal = (X.rowwise().maxCoeff() - X.rowwise().minCoeff()).norm();
    const bool exact_candidate = cut >= dense_fraction * diagonal;
    // The grid's cost first: when it is below the truncation's least cost (every fixed point
    // keeps at least one pair) and below the direct sum's, the grid wins whatever the pair
    // estimate, so the estimate is skipped (the same choice as with it).
    double grid_cost = std::numeric_limits<double>::infinity();
    if (use_grid && !accurate_only) {
      const detail::GaussLattice lat = grid.lattice(X, Y, sigma2);
      if (lat.n[0] > 0)
        grid_cost =
            cost_grid_point * (M + N) * std::pow(grid.degree + 1.0, 3.0) +
            cost_grid_cell_tap * static_cast<double>(lat.cells()) * (2.0 * lat.radius + 1.0);
    }
    const double truncated_fixed = (cost_truncated_query + cost_truncated_level * levels) * N;
    if (grid_cost < truncated_fixed + cost_truncated_pair * N &&
        (!exact_candidate || grid_cost < cost_exact_pair * pairs))
      return Branch::grid;
    // Truncated: estimated pairs inside the cut from a strided sample.
    const Eigen::Index n = X.cols(), m = Y.cols();
    // At most 64 fixed and 512 moving samples (ceil strides): the estimate stays a small share
    // of the call when the transform itself is cheap.
    const Eigen::Index sx = std::max<Eigen::Index>(1, (n + 63) / 64),
                       sy = std::max<Eigen::Index>(1, (m + 511) / 512);
    double inside = 0.0, tried_x = 0.0, tried_y = 0.0;
    for (Eigen::Index i = 0; i < m; i += sy) tried_y += 1.0;
    for (Eigen::Index j = 0; j < n; j += sx) {
      tried_x += 1.0;
      for (Eigen::Index i = 0; i < m; i += sy)
        if ((Y.col(i) - X.col(j)).squaredNorm() <= cut * cut) inside += 1.0;
    }
    const double est_pairs = inside / (tried_x * tried_y) * pairs;
    Branch best = Branch::truncated;
    double best_cost = truncated_fixed + cost_truncated_pair * std::max(est_pairs, N);
    if (exact_candidate && cost_exact_pair * pairs < best_cost) {
      best = Branch::exact;
      best_cost = cost_exact_pair * pairs;
    }
    if (grid_cost < best_cost) best = Branch::grid;
    return best;
  }

  /// True when `compute` would take the exact branch for these arguments.
  [[nodiscard]] bool uses_exact(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                                double sigma2) const {
    return choose(X, Y, sigma2) == Branch::exact;
  }

  /// Fills `terms` through the branch `choose` picks (honouring `terms.accurate_only`), and
  /// records it in `terms.branch`.
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               GaussTerms& terms) const {
    const Branch b = choose(X, Y, sigma2, terms.accurate_only);
    if (b == Branch::exact)
      exact.compute(X, Y, sigma2, c, terms);
    else if (b == Branch::grid)
      grid.compute(X, Y, sigma2, c, terms);
    else
      truncated.compute(X, Y, sigma2, c, terms);
    terms.branch = static_cast<int>(b);
  }
};

}  // namespace cadfit
