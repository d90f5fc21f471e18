#pragma once
/// \file
/// `ExactGauss`: the direct O(M·N) CPD Gauss transform (Myronenko and Song, TPAMI 2010, Fig. 2
/// E-step), blocked and vectorised, threaded with OpenMP over fixed-order chunks of the fixed
/// points, stable for tiny σ².

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <limits>

#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/cpd/gauss.hpp"

namespace cadfit {

/// The exact Gauss transform of CPD: fills `GaussTerms` (P1, Pt1, PX, Σ log s_n) with every
/// one of the M·N kernel values, evaluated on the fly (memory O(M) per chunk, never M×N).
///
/// Stability: each fixed point's kernel column is shifted by its largest exponent (a per-column
/// log-sum-exp), so posteriors stay exact when exp(−d²/2σ²) underflows for every moving point
/// (σ² tiny); the outlier constant joins through `log_add_exp`, so c = 0 (w = 0) is fine too.
///
/// Complexity: O(M·N) time, O(M·16) extra memory. Threads: OpenMP over at most 16 chunks of
/// fixed points whose partial sums are added in chunk order, so the result is bit-identical
/// for any thread count (and without OpenMP). `compute` is const and re-entrant.
struct ExactGauss {
  /// Fills `terms` for fixed X (3×N), moving Y (3×M), variance `sigma2` > 0, outlier constant
  /// `c` ≥ 0 (see gauss.hpp for the formulas).
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               GaussTerms& terms) const {
    const Eigen::Index n = X.cols();
    const Eigen::Index m = Y.cols();
    const Eigen::Index chunks = detail::gauss_chunk_count(n);
    detail::prepare_gauss_terms(terms, m, n, chunks, m);
    terms.y_soa = Y.transpose();
    const double inv_two_sigma2 = 1.0 / (2.0 * sigma2);
    const double log_c = c > 0.0 ? std::log(c) : -std::numeric_limits<double>::infinity();
    Eigen::VectorXd log_s(n);
    const Eigen::Index per_chunk = (n + chunks - 1) / chunks;
    // One chunk at a time per thread; each chunk writes only its own buffers and Pt1/log_s slots.
    detail::parallel_for_dynamic(detail::gauss_threads(terms), chunks, [&](std::ptrdiff_t k) {
      const auto ku = static_cast<std::size_t>(k);
      auto e = terms.chunk_buffer[ku].head(m);
      auto& p1 = terms.chunk_p1[ku];
      auto& px = terms.chunk_px[ku];
      const auto y0 = terms.y_soa.col(0).array();
      const auto y1 = terms.y_soa.col(1).array();
      const auto y2 = terms.y_soa.col(2).array();
      const Eigen::Index end = std::min(n, (k + 1) * per_chunk);
      for (Eigen::Index j = k * per_chunk; j < end; ++j) {
        const double x0 = X(0, j), x1 = X(1, j), x2 = X(2, j);
        e = (y0 - x0).square() + (y1 - x1).square() + (y2 - x2).square();
        const double d2_min = e.minCoeff();
        // Exponents below −600 are clamped: their kernels (< 1e-260 of the largest) change
        // nothing, and denormal arithmetic would slow the loop several-fold at small σ².
        e = ((e - d2_min) * (-inv_two_sigma2)).max(-600.0).exp();
        double factor = 0.0;
        double pt1 = 0.0;
        log_s(j) = detail::gauss_normalise(-d2_min * inv_two_sigma2, e.sum(), log_c, factor, pt1);
        terms.Pt1(j) = pt1;
        if (factor == 0.0) continue;
        e *= factor;
        p1.array() += e;
        px.col(0).array() += x0 * e;
        px.col(1).array() += x1 * e;
        px.col(2).array() += x2 * e;
      }
    });
    detail::reduce_gauss_chunks(terms, chunks);
    terms.sum_log_s = log_s.sum();
    terms.pairs_evaluated = static_cast<std::size_t>(m) * static_cast<std::size_t>(n);
  }
};

}  // namespace cadfit
