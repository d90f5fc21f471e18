#pragma once
/// \file
/// The Gauss-transform role of Coherent Point Drift (Myronenko and Song, "Point Set
/// Registration: Coherent Point Drift", TPAMI 2010, eqs. 6-7 and Fig. 2): `GaussTerms`, what
/// one E-step produces, and the `CpdGauss` concept every back end (`ExactGauss`,
/// `TruncatedGauss`, `AutoGauss`) models.
///
/// Definitions (X: N fixed points x_n, Y: M moving points y_m, all 3-D, σ² the common variance,
/// c the outlier constant c = w/(1−w) · M/N · (2πσ²)^{D/2}):
///   K_mn  = exp(−‖x_n − y_m‖² / 2σ²)
///   s_n   = Σ_m K_mn + c                     (never formed as K_mn/s_n in full: no M×N matrix)
///   P1_m  = Σ_n K_mn / s_n                   (M)
///   Pt1_n = 1 − c / s_n  = Σ_m K_mn / s_n    (N)
///   PX_m  = Σ_n (K_mn / s_n) · x_n           (3×M, one column per moving point)
///   Σ_n log s_n                              (the data part of the negative log-likelihood)

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// The outputs of one CPD E-step (see the file comment for the formulas), plus the buffers a
/// back end reuses between iterations. A solve allocates one `GaussTerms` and passes it to every
/// `compute` call, so iterations do not allocate (except a back end's per-iteration index).
struct GaussTerms {
  Eigen::VectorXd P1;      ///< M: Σ_n posterior(m | x_n)
  Eigen::VectorXd Pt1;     ///< N: Σ_m posterior(m | x_n) = 1 − c/s_n
  Eigen::Matrix3Xd PX;     ///< 3×M: Σ_n posterior(m | x_n) · x_n
  double sum_log_s = 0.0;  ///< Σ_n log s_n (finite whenever every s_n > 0)
  double Np = 0.0;         ///< Σ_m P1_m = Σ_n Pt1_n (filled by the back end)

  /// Back-end scratch (per-chunk partial sums and per-chunk buffers); not part of the result.
  std::vector<Eigen::VectorXd> chunk_p1;                       ///< per chunk: partial P1 (M)
  std::vector<Eigen::MatrixX3d> chunk_px;                      ///< per chunk: partial PXᵀ (M×3)
  std::vector<Eigen::ArrayXd> chunk_buffer;                    ///< per chunk: kernel values
  std::vector<std::vector<Neighbor<double>>> chunk_neighbors;  ///< per chunk: radius results
  Eigen::MatrixX3d y_soa;                                      ///< Y with contiguous coordinates
  std::size_t pairs_evaluated = 0;  ///< kernel evaluations of the last call (diagnostics)

  /// True when the last `compute` approximated the kernel beyond the exact/truncated back ends'
  /// bounds (the grid transform); `Cpd` then does not accept convergence on that E-step.
  bool approximate = false;
  /// Set by `Cpd` once EM has converged on an approximate E-step: `AutoGauss` then keeps to
  /// its accurate branches (exact or truncated) for the rest of the solve.
  bool accurate_only = false;
  /// Scratch of `GridGauss` (grid values, per-point spline footprints); grows geometrically,
  /// so a solve reallocates it a few times at most.
  struct GridScratch {
    std::vector<double> a, b;                  ///< ping-pong grids (cells × channels)
    std::vector<double> weights_x, weights_y;  ///< per point and axis: the spline weights
    std::vector<int> base_x, base_y;           ///< per point: first grid index per axis
    std::vector<int> order_x, order_y;         ///< points sorted by first z plane (stable)
    std::vector<int> start_x, start_y;         ///< per z plane: first entry in order_*
    std::vector<double> kernel;                ///< 1-D blur weights
    std::vector<double> values;                ///< per fixed point: 1/s_n, x_n/s_n (4 each)
    std::vector<int> isolated;                 ///< fixed points with s_n = 0 (done exactly)
  } grid;                                      ///< `GridGauss`'s scratch
  /// `TruncatedGauss`: the fixed points' Morton (Z-order) keys and query order.
  std::vector<std::pair<std::uint64_t, Eigen::Index>> query_order;
  /// `AutoGauss`'s branch of the last call: 0 exact, 1 grid, 2 truncated (diagnostics).
  int branch = -1;
  /// Threads the back end may use: `Cpd` sets it from its `Parallel` policy before every call;
  /// 0 (the default, for a back end called directly): OpenMP's current count. The count never
  /// changes a result (fixed-order chunks).
  int threads = 0;
};

/// A CPD Gauss-transform back end: fills `terms` from the fixed set X (3×N), the current moving
/// set Y (3×M), the variance σ² > 0 and the outlier constant c ≥ 0, never holding an M×N
/// matrix. Requirements: a const `compute(X, Y, sigma2, c, terms)`; the results do not depend
/// on the thread count (bit-identical); `compute` is safe to call concurrently with distinct
/// `terms`. Models: `ExactGauss`, `TruncatedGauss`, `AutoGauss`.
template <class G>
concept CpdGauss = requires(const G& g, const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                            double sigma2, double c, GaussTerms& terms) {
  { g.compute(X, Y, sigma2, c, terms) } -> std::same_as<void>;
};

namespace detail {

/// The threads a back end runs on for `terms` (≥ 1, at most `thread_cap()`).
inline int gauss_threads(const GaussTerms& terms) {
  return std::max(1, terms.threads > 0 ? std::min(terms.threads, thread_cap()) : max_threads());
}

/// log(exp(a) + exp(b)) without overflow; handles −∞ arguments.
inline double log_add_exp(double a, double b) {
  if (a < b) std::swap(a, b);
  if (b == -std::numeric_limits<double>::infinity()) return a;
  return a + std::log1p(std::exp(b - a));
}

/// Number of fixed-order chunks the N fixed points are split into. It depends on N only, never
/// on the thread count, so partial sums are added in the same order whatever the threads.
inline Eigen::Index gauss_chunk_count(Eigen::Index n) {
  return std::clamp<Eigen::Index>(n / 256, 1, 16);
}

/// Sizes the per-chunk buffers of `terms` for M moving points, N fixed points and `chunks`
/// chunks (allocates only when a size grows or changes).
inline void prepare_gauss_terms(GaussTerms& terms, Eigen::Index m, Eigen::Index n,
                                Eigen::Index chunks, Eigen::Index buffer_size) {
  terms.P1.resize(m);
  terms.Pt1.resize(n);
  terms.PX.resize(3, m);
  terms.approximate = false;
  const auto k = static_cast<std::size_t>(chunks);
  if (terms.chunk_p1.size() != k) {
    terms.chunk_p1.resize(k);
    terms.chunk_px.resize(k);
    terms.chunk_buffer.resize(k);
    terms.chunk_neighbors.resize(k);
  }
  for (std::size_t i = 0; i < k; ++i) {
    terms.chunk_p1[i].setZero(m);
    terms.chunk_px[i].setZero(m, 3);
    if (terms.chunk_buffer[i].size() < buffer_size) terms.chunk_buffer[i].resize(buffer_size);
  }
}

/// Sums the per-chunk partials of `terms` into P1 and PX in chunk order, and fills Np.
inline void reduce_gauss_chunks(GaussTerms& terms, Eigen::Index chunks) {
  for (Eigen::Index i = 1; i < chunks; ++i) {
    terms.chunk_p1[0] += terms.chunk_p1[static_cast<std::size_t>(i)];
    terms.chunk_px[0] += terms.chunk_px[static_cast<std::size_t>(i)];
  }
  terms.P1 = terms.chunk_p1[0];
  terms.PX = terms.chunk_px[0].transpose();
  terms.Np = terms.Pt1.sum();
}

/// Per-fixed-point posterior normalisation, stable for tiny σ²: given the kernel exponents'
/// maximum a = −d²_min/2σ² and the shifted kernel sum S' = Σ_m exp(−d²_m/2σ² − a) ≥ 1,
/// returns log s_n = log(exp(a)·S' + c) and writes the factor f = exp(a − log s_n) by which the
/// shifted kernels are multiplied to give the posteriors, and Pt1_n = S'·f.
inline double gauss_normalise(double a, double shifted_sum, double log_c, double& factor,
                              double& pt1) {
  const double log_s = log_add_exp(a + std::log(shifted_sum), log_c);
  factor = std::exp(a - log_s);
  pt1 = shifted_sum * factor;
  return log_s;
}

}  // namespace detail
}  // namespace cadfit
