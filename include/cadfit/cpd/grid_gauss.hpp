#pragma once
/// \file
/// `GridGauss`: the CPD Gauss transform on a regular grid (splat, separable blur, slice), whose
/// cost is O((M + N)·(p+1)³ + cells·taps) — independent of M·N, and cheapest exactly where the
/// kd-tree truncation degenerates: the first EM iterations, whose σ is as wide as the sets.
///
/// The scheme is the classic "gridding" fast Gauss transform (splat onto a lattice, convolve,
/// interpolate back; see e.g. A. Adams, J. Baek, M. A. Davis, "Fast High-Dimensional Filtering
/// Using the Permutohedral Lattice", Eurographics 2010, Sec. 2, for the separable-grid form),
/// with uniform B-spline splat/slice weights and the interpolation's variance removed from the
/// blur, so the effective kernel has the variance σ² of the exact one.

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/gauss.hpp"

namespace cadfit {

namespace detail {

/// The lattice of one grid transform: origin, spacing h, node counts per axis, the 1-D blur
/// radius in nodes, and the threads its loops run on (set from `GaussTerms::threads`; every
/// output is written by one thread in a fixed order, so the count never changes a bit).
struct GaussLattice {
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  double h = 1.0;
  int n[3] = {1, 1, 1};
  int radius = 0;
  int threads = 1;
  [[nodiscard]] std::size_t cells() const {
    return static_cast<std::size_t>(n[0]) * static_cast<std::size_t>(n[1]) *
           static_cast<std::size_t>(n[2]);
  }
};

/// Grows `v` to at least `size` elements (by 1.5× when it must grow, so repeated growth
/// reallocates rarely); never shrinks.
template <class T>
void grow_to(std::vector<T>& v, std::size_t size) {
  if (v.size() < size) v.resize(std::max(size, v.size() + v.size() / 2));
}

/// Uniform B-spline weights of degree P at fractional offset f: P = 1 (linear, f ∈ [0,1)),
/// P = 2 (quadratic, f ∈ [−½,½) from the middle node), P = 3 (cubic, f ∈ [0,1) from node 1).
template <int P>
inline void bspline_weights(double f, double* w) {
  if constexpr (P == 1) {
    w[0] = 1.0 - f;
    w[1] = f;
  } else if constexpr (P == 2) {
    w[0] = 0.5 * (0.5 - f) * (0.5 - f);
    w[1] = 0.75 - f * f;
    w[2] = 0.5 * (0.5 + f) * (0.5 + f);
  } else {
    const double f2 = f * f, f3 = f2 * f, g = 1.0 - f;
    w[0] = g * g * g / 6.0;
    w[1] = (3.0 * f3 - 6.0 * f2 + 4.0) / 6.0;
    w[2] = (-3.0 * f3 + 3.0 * f2 + 3.0 * f + 1.0) / 6.0;
    w[3] = f3 / 6.0;
  }
}

/// Spline footprints of the columns of `P3` on `lat`: per point the first node index per axis
/// (`base`, 3 per point) and the P+1 weights per axis (`weights`, 3·(P+1) per point), and the
/// points bucketed by first z node (`order`, `start`: a stable counting sort, so the splat can
/// run over z planes in parallel without two threads writing one node).
template <int P>
void grid_footprints(const Eigen::Matrix3Xd& P3, const GaussLattice& lat, std::vector<int>& base,
                     std::vector<double>& weights, std::vector<int>& order,
                     std::vector<int>& start) {
  const Eigen::Index count = P3.cols();
  const auto cu = static_cast<std::size_t>(count);
  grow_to(base, 3 * cu);
  grow_to(weights, 3 * (P + 1) * cu);
  grow_to(order, cu);
  grow_to(start, static_cast<std::size_t>(lat.n[2]) + 2);
  const double inv_h = 1.0 / lat.h;
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (Eigen::Index j = 0; j < count; ++j) {
    const auto ju = static_cast<std::size_t>(j);
    for (int d = 0; d < 3; ++d) {
      const double t = (P3(d, j) - lat.origin(d)) * inv_h;
      const double shift = (P - 1) / 2.0;  // first node: floor(t − (P−1)/2)
      int b = static_cast<int>(std::floor(t - shift));
      b = std::clamp(b, 0, lat.n[d] - 1 - P);
      const double f = P == 2 ? t - (b + 1) : t - b - (P == 3 ? 1 : 0);
      base[3 * ju + static_cast<std::size_t>(d)] = b;
      bspline_weights<P>(f, &weights[(3 * ju + static_cast<std::size_t>(d)) * (P + 1)]);
    }
  }
  const auto nz = static_cast<std::size_t>(lat.n[2]);
  std::fill(start.begin(), start.begin() + static_cast<std::ptrdiff_t>(nz + 1), 0);
  for (std::size_t j = 0; j < cu; ++j) ++start[static_cast<std::size_t>(base[3 * j + 2]) + 1];
  for (std::size_t z = 0; z < nz; ++z) start[z + 1] += start[z];
  // Scatter in index order (stable); `start` is restored afterwards.
  for (std::size_t j = 0; j < cu; ++j)
    order[static_cast<std::size_t>(start[static_cast<std::size_t>(base[3 * j + 2])]++)] =
        static_cast<int>(j);
  for (std::size_t z = nz; z > 0; --z) start[z] = start[z - 1];
  start[0] = 0;
}

/// One point's splat (`grid_splat`): node (x, y, z) of the footprint gets
/// (w_y·w_x)·(value·w_z), per channel, in the planes `dz_lo..dz_hi` of the footprint.
/// `plane0` is the footprint's first plane; `Aligned`: every row starts 16-byte aligned.
template <int P, int C, bool Aligned>
inline void splat_point(std::size_t nx, std::size_t plane, const double* w, std::size_t bx,
                        std::size_t by, const double* val, int dz_lo, int dz_hi, double* plane0) {
  double wxy[(P + 1) * (P + 1)];
  for (int dy = 0; dy <= P; ++dy)
    for (int dx = 0; dx <= P; ++dx) wxy[dy * (P + 1) + dx] = w[(P + 1) + dy] * w[dx];
  for (int dz = dz_lo; dz <= dz_hi; ++dz) {
    double v[C];
    for (int ch = 0; ch < C; ++ch) v[ch] = val[ch] * w[2 * (P + 1) + dz];
    double* out = plane0 + static_cast<std::size_t>(dz) * plane;
    for (int dy = 0; dy <= P; ++dy) {
      double* row = out + ((by + static_cast<std::size_t>(dy)) * nx + bx) * C;
      if constexpr (Aligned) row = std::assume_aligned<16>(row);
      // The row's (P+1)·C contributions first, then one contiguous add (the compiler
      // vectorises both loops; each node gets the same terms in the same order).
      double add[(P + 1) * C];
      for (int dx = 0; dx <= P; ++dx) {
        const double wt = wxy[dy * (P + 1) + dx];
        for (int ch = 0; ch < C; ++ch) add[dx * C + ch] = wt * v[ch];
      }
      for (int i = 0; i < (P + 1) * C; ++i) row[i] += add[i];
    }
  }
}

/// Splats `count` points with C values each (`value(j, c)`) onto `grid` (cells × C,
/// interleaved), zeroing it first. Every node sums its terms in one fixed order: by footprint
/// plane offset dz ascending (points whose first plane is the node's own first), then by point
/// order within a first plane. On one thread the points are visited once each, first planes
/// descending (which gives that order); on several, each z plane gathers the points whose
/// footprint covers it. Either way the sums do not depend on the thread count.
template <int P, int C, class Value>
void grid_splat(const GaussLattice& lat, const std::vector<int>& base,
                const std::vector<double>& weights, const std::vector<int>& order,
                const std::vector<int>& start, Value&& value, double* grid) {
  const int nz = lat.n[2];
  const auto nx = static_cast<std::size_t>(lat.n[0]);
  const std::size_t plane = nx * static_cast<std::size_t>(lat.n[1]) * C;
  // Rows of an even channel count start on a 16-byte boundary when the grid does (operator
  // new's alignment): the compiler may then use aligned vector loads and stores.
  const bool aligned = C % 2 == 0 && reinterpret_cast<std::uintptr_t>(grid) % 16 == 0;
  const auto point = [&](std::size_t j, int dz_lo, int dz_hi, double* plane0) {
    const double* w = &weights[3 * j * (P + 1)];
    const auto bx = static_cast<std::size_t>(base[3 * j]),
               by = static_cast<std::size_t>(base[3 * j + 1]);
    double val[C];
    for (int ch = 0; ch < C; ++ch) val[ch] = value(j, ch);
    if (aligned)
      splat_point<P, C, C % 2 == 0>(nx, plane, w, bx, by, val, dz_lo, dz_hi, plane0);
    else
      splat_point<P, C, false>(nx, plane, w, bx, by, val, dz_lo, dz_hi, plane0);
  };
  if (lat.threads <= 1) {
    std::fill(grid, grid + static_cast<std::size_t>(nz) * plane, 0.0);
    for (int bz = nz - 1; bz >= 0; --bz) {
      double* plane0 = grid + static_cast<std::size_t>(bz) * plane;
      for (int e = start[static_cast<std::size_t>(bz)]; e < start[static_cast<std::size_t>(bz) + 1];
           ++e)
        point(static_cast<std::size_t>(order[static_cast<std::size_t>(e)]), 0, P, plane0);
    }
    return;
  }
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (int iz = 0; iz < nz; ++iz) {
    double* out = grid + static_cast<std::size_t>(iz) * plane;
    std::fill(out, out + plane, 0.0);
    for (int dz = 0; dz <= P; ++dz) {
      const int bz = iz - dz;
      if (bz < 0) break;
      double* plane0 = grid + static_cast<std::size_t>(bz) * plane;
      for (int e = start[static_cast<std::size_t>(bz)]; e < start[static_cast<std::size_t>(bz) + 1];
           ++e)
        point(static_cast<std::size_t>(order[static_cast<std::size_t>(e)]), dz, dz, plane0);
    }
  }
}

/// Interpolates `grid` (cells × C) at `count` points; `sink(j, values)` receives the C values.
template <int P, int C, class Sink>
void grid_slice(const GaussLattice& lat, Eigen::Index count, const std::vector<int>& base,
                const std::vector<double>& weights, const double* grid, Sink&& sink) {
  const auto nx = static_cast<std::size_t>(lat.n[0]), ny = static_cast<std::size_t>(lat.n[1]);
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (Eigen::Index jj = 0; jj < count; ++jj) {
    const auto j = static_cast<std::size_t>(jj);
    const double* w = &weights[3 * j * (P + 1)];
    const auto bx = static_cast<std::size_t>(base[3 * j]),
               by = static_cast<std::size_t>(base[3 * j + 1]),
               bz = static_cast<std::size_t>(base[3 * j + 2]);
    double acc[C] = {};
    for (int dz = 0; dz <= P; ++dz) {
      for (int dy = 0; dy <= P; ++dy) {
        const double wyz = w[2 * (P + 1) + dz] * w[(P + 1) + dy];
        const double* row =
            grid +
            (((bz + static_cast<std::size_t>(dz)) * ny + by + static_cast<std::size_t>(dy)) * nx +
             bx) *
                C;
        for (int dx = 0; dx <= P; ++dx) {
          const double wt = wyz * w[dx];
          for (int ch = 0; ch < C; ++ch) acc[ch] += wt * row[dx * C + ch];
        }
      }
    }
    sink(j, acc);
  }
}

/// Separable blur of `a` (cells × C) with the symmetric 1-D kernel `k` (2R+1 taps) along x, y
/// and z; nodes beyond the lattice count as 0. Uses `b` as the second buffer; the result ends
/// in `b`. Parallel over lines/planes (each output written by one thread, fixed order).
template <int C>
void grid_blur(const GaussLattice& lat, const double* k, double* a, double* b) {
  const int nx = lat.n[0], ny = lat.n[1], nz = lat.n[2], R = lat.radius;
  const std::size_t row = static_cast<std::size_t>(nx) * C;
  const std::size_t plane = row * static_cast<std::size_t>(ny);
  // x: a → b
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (int line = 0; line < ny * nz; ++line) {
    const double* in = a + static_cast<std::size_t>(line) * row;
    double* out = b + static_cast<std::size_t>(line) * row;
    for (int ix = 0; ix < nx; ++ix) {
      double acc[C] = {};
      const int lo = std::max(-R, -ix), hi = std::min(R, nx - 1 - ix);
      for (int t = lo; t <= hi; ++t) {
        const double wt = k[t + R];
        const double* src = in + static_cast<std::size_t>(ix + t) * C;
        for (int ch = 0; ch < C; ++ch) acc[ch] += wt * src[ch];
      }
      for (int ch = 0; ch < C; ++ch)
        out[static_cast<std::size_t>(ix) * C + static_cast<std::size_t>(ch)] = acc[ch];
    }
  }
  // y: b → a (whole rows at a time: contiguous, vectorisable)
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (int iz = 0; iz < nz; ++iz) {
    const double* in = b + static_cast<std::size_t>(iz) * plane;
    double* out = a + static_cast<std::size_t>(iz) * plane;
    for (int iy = 0; iy < ny; ++iy) {
      double* o = out + static_cast<std::size_t>(iy) * row;
      std::fill(o, o + row, 0.0);
      const int lo = std::max(-R, -iy), hi = std::min(R, ny - 1 - iy);
      for (int t = lo; t <= hi; ++t) {
        const double wt = k[t + R];
        const double* src = in + static_cast<std::size_t>(iy + t) * row;
        for (std::size_t i = 0; i < row; ++i) o[i] += wt * src[i];
      }
    }
  }
  // z: a → b (whole planes)
  CADFIT_OMP(parallel for num_threads(lat.threads) schedule(static))
  for (int iz = 0; iz < nz; ++iz) {
    double* o = b + static_cast<std::size_t>(iz) * plane;
    std::fill(o, o + plane, 0.0);
    const int lo = std::max(-R, -iz), hi = std::min(R, nz - 1 - iz);
    for (int t = lo; t <= hi; ++t) {
      const double wt = k[t + R];
      const double* src = a + static_cast<std::size_t>(iz + t) * plane;
      for (std::size_t i = 0; i < plane; ++i) o[i] += wt * src[i];
    }
  }
}

}  // namespace detail

/// Grid ("gridding") fast Gauss transform for the CPD E-step: fills `GaussTerms` like
/// `ExactGauss`, at a cost independent of M·N.
///
/// Method, per call: a lattice of spacing h = σ/κ (κ = `kappa`) covers both sets. (1) The
/// moving points are splatted onto it with uniform B-spline weights of degree p (`degree`),
/// blurred by a separable sampled Gaussian of variance σ_b² = σ² − (p+1)h²/6 (the splat and the
/// slice each add a spline's variance (p+1)h²/12, so the effective kernel has variance σ²;
/// the 1-D kernel is cut at `cutoff_sigmas`·σ_b and scaled to the exact kernel's mass), and
/// sliced at the fixed points: a_n ≈ Σ_m K_mn, s_n = a_n + c. (2) The fixed points are splatted
/// with the four values (1/s_n, x_n/s_n), blurred, and sliced at the moving points: P1_m and
/// PX_m. Pt1_n = a_n/s_n, Σ log s_n and Np = Σ Pt1 as in the other back ends. The effective kernel
/// is symmetric, so Σ P1 = Σ Pt1 to rounding.
///
/// Accuracy (measured against `ExactGauss` on random surface patches of 3000 and 2500 points,
/// σ² from 0.5 to 0.005 of the normalised sets' squared radius; the largest |Δ| of a_n, P1 and PX
/// over the exact maximum): cubic (p = 3, the default) 3e-2 at κ = 1, 3.8e-3 at κ = 1.5
/// (default), 1.1e-3 at κ = 2, 1.7e-4 at κ = 3, 5.7e-5 at κ = 4 (≈ 0.03·κ^−4.5); quadratic
/// 1.9e-3 at κ = 2; linear (trilinear) 2.8e-2 at κ = 2 and 7e-3 at κ = 4 (≈ 0.14·κ^−2: its
/// spline's spectrum has only a double zero at the lattice frequency, so the sub-cell position
/// aliases; the cubic's quadruple zero makes it the best buy per tap). `relative_error_bound()`
/// states twice these. Per fixed point, |Δ log s_n| averaged about 1e-3 at κ = 1.5. The result is
/// approximate (`terms.approximate` is set), which `Cpd` uses to finish EM on an accurate back end
/// when `AutoGauss` drives the choice.
///
/// Limits: when the lattice would exceed `max_cells` nodes (σ small against the sets' extent),
/// or its blur would cost more than the direct sum (cells·(2R+1) > `max_taps_per_pair`·M·N), the
/// call falls back on `ExactGauss` (exact, O(M·N); `AutoGauss` takes the truncation there instead).
/// Fixed points whose s_n is 0 (no kernel mass and c = 0, i.e. w = 0 with a point farther than
/// about k·σ from every moving point) are evaluated exactly, O(M) each.
///
/// Complexity: O((M + N)·(p+1)³·5 + cells·3·(2R+1)·5), R = ⌈k·σ_b/h⌉ ≈ k·κ, memory 8·cells·8 bytes
/// in `terms`. Threads: OpenMP over z planes, grid lines and fixed point ranges, every value
/// written by one thread in a fixed order: bit-identical for any thread count. `compute` is
/// const and re-entrant; it allocates only when the lattice outgrows the buffers in `terms`.
struct GridGauss {
  double kappa = 1.5;          ///< σ/h: lattice nodes per σ (κ² > (p+1)/6)
  int degree = 3;              ///< splat/slice B-spline degree p: 1, 2 or 3
  double cutoff_sigmas = 5.0;  ///< the 1-D blur kernel is cut at this many σ_b (> 0)
  std::size_t max_cells = std::size_t{1} << 21;  ///< larger lattices fall back on `ExactGauss`
  double max_taps_per_pair = 2.0;  ///< blur taps per M·N pair beyond which `ExactGauss` is cheaper

  /// The stated accuracy bound for these settings: the largest relative error (max |Δ| over the
  /// exact maximum) of a_n = Σ_m K_mn, P1 and PX against `ExactGauss`, an empirical envelope of
  /// measurements on smooth surface patches (twice the worst measured error, about
  /// 0.03·κ^−4.5 cubic, 0.034·κ^−3.8 quadratic, 0.14·κ^−2 linear; tests/cpd/test_cpd_grid_gauss.cpp
  /// checks it). Valid while `cutoff_sigmas` ≥ 5 (the blur cut itself adds at most e^{−k²/2}).
  [[nodiscard]] double relative_error_bound() const {
    const double cut = std::exp(-cutoff_sigmas * cutoff_sigmas / 2.0);
    if (degree == 1) return 0.3 * std::pow(kappa, -2.0) + cut;
    if (degree == 2) return 0.07 * std::pow(kappa, -3.5) + cut;
    return 0.06 * std::pow(kappa, -4.5) + cut;
  }

  /// The lattice a call would use for these sets and σ² (no allocation). O(M + N).
  [[nodiscard]] detail::GaussLattice lattice(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                                             double sigma2) const {
    validate();
    const Eigen::Vector3d lo = X.rowwise().minCoeff().cwiseMin(Y.rowwise().minCoeff());
    const Eigen::Vector3d hi = X.rowwise().maxCoeff().cwiseMax(Y.rowwise().maxCoeff());
    return lattice_of(lo, hi, sigma2);
  }

  /// The lattice for the bounding box [lo, hi] and σ²; n = 0 on every axis when it would exceed
  /// `max_cells` (or σ² is not positive and finite).
  [[nodiscard]] detail::GaussLattice lattice_of(const Eigen::Vector3d& lo,
                                                const Eigen::Vector3d& hi, double sigma2) const {
    detail::GaussLattice lat;
    const double sigma = std::sqrt(sigma2);
    lat.h = sigma / kappa;
    const int pad = degree / 2 + 1;
    double cells = 1.0;
    double dims[3];
    for (int d = 0; d < 3; ++d) {
      dims[d] = std::floor((hi(d) - lo(d)) / lat.h) + 2.0 * pad + 1.0;
      cells *= dims[d];
      lat.origin(d) = lo(d) - pad * lat.h;
    }
    if (!(sigma2 > 0.0) || !std::isfinite(cells) || cells > static_cast<double>(max_cells)) {
      lat.n[0] = lat.n[1] = lat.n[2] = 0;
      return lat;
    }
    for (int d = 0; d < 3; ++d) lat.n[d] = static_cast<int>(dims[d]);
    const double sigma_b = sigma * std::sqrt(1.0 - (degree + 1) / (6.0 * kappa * kappa));
    lat.radius = static_cast<int>(std::ceil(cutoff_sigmas * sigma_b / lat.h));
    return lat;
  }

  /// Fills `terms` for fixed X (3×N), moving Y (3×M), variance `sigma2` > 0, outlier constant
  /// `c` ≥ 0 (see gauss.hpp). Throws `Error(invalid_argument)` for settings out of range.
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               GaussTerms& terms) const {
    const detail::GaussLattice lat = lattice(X, Y, sigma2);
    const double blur_taps = static_cast<double>(lat.cells()) * (2.0 * lat.radius + 1.0);
    if (lat.n[0] == 0 || blur_taps > max_taps_per_pair * static_cast<double>(X.cols()) *
                                         static_cast<double>(Y.cols())) {
      ExactGauss{}.compute(X, Y, sigma2, c, terms);
      return;
    }
    switch (degree) {
      case 1:
        run<1>(lat, X, Y, sigma2, c, terms);
        break;
      case 2:
        run<2>(lat, X, Y, sigma2, c, terms);
        break;
      default:
        run<3>(lat, X, Y, sigma2, c, terms);
        break;
    }
  }

 private:
  void validate() const {
    if (degree < 1 || degree > 3)
      throw Error(Status::invalid_argument, "GridGauss: degree must be 1, 2 or 3");
    if (!(kappa * kappa * 6.0 > degree + 1.0) || !std::isfinite(kappa))
      throw Error(Status::invalid_argument, "GridGauss: kappa must satisfy kappa^2 > (degree+1)/6");
    if (!(cutoff_sigmas > 0.0))
      throw Error(Status::invalid_argument, "GridGauss: cutoff_sigmas must be positive");
  }

  template <int P>
  void run(const detail::GaussLattice& lattice_of_call, const Eigen::Matrix3Xd& X,
           const Eigen::Matrix3Xd& Y, double sigma2, double c, GaussTerms& terms) const {
    detail::GaussLattice lat = lattice_of_call;
    lat.threads = detail::gauss_threads(terms);
    const Eigen::Index n = X.cols();
    const Eigen::Index m = Y.cols();
    auto& g = terms.grid;
    terms.P1.resize(m);
    terms.Pt1.resize(n);
    terms.PX.resize(3, m);
    const std::size_t cells = lat.cells();
    detail::grow_to(g.a, 4 * cells);
    detail::grow_to(g.b, 4 * cells);
    detail::grow_to(g.values, 4 * static_cast<std::size_t>(n));

    // 1-D blur weights, scaled so the lattice kernel has the exact kernel's mass √(2π)·σ/h.
    const double sigma_b2 = sigma2 * (1.0 - (P + 1) / (6.0 * kappa * kappa));
    const int R = lat.radius;
    detail::grow_to(g.kernel, static_cast<std::size_t>(2 * R + 1));
    double mass = 0.0;
    for (int t = -R; t <= R; ++t) {
      const double u = t * lat.h;
      g.kernel[static_cast<std::size_t>(t + R)] = std::exp(-u * u / (2.0 * sigma_b2));
      mass += g.kernel[static_cast<std::size_t>(t + R)];
    }
    const double scale = std::sqrt(2.0 * std::numbers::pi * sigma2) / lat.h / mass;
    for (int t = 0; t <= 2 * R; ++t) g.kernel[static_cast<std::size_t>(t)] *= scale;

    detail::grid_footprints<P>(X, lat, g.base_x, g.weights_x, g.order_x, g.start_x);
    detail::grid_footprints<P>(Y, lat, g.base_y, g.weights_y, g.order_y, g.start_y);

    // Pass 1 (Y → X, one channel): a_n = Σ_m K(x_n, y_m).
    detail::grid_splat<P, 1>(
        lat, g.base_y, g.weights_y, g.order_y, g.start_y, [](std::size_t, int) { return 1.0; },
        g.a.data());
    detail::grid_blur<1>(lat, g.kernel.data(), g.a.data(), g.b.data());
    Eigen::VectorXd& a = terms.Pt1;  // a_n, then Pt1_n in place
    detail::grid_slice<P, 1>(
        lat, n, g.base_x, g.weights_x, g.b.data(),
        [&](std::size_t j, const double* v) { a(static_cast<Eigen::Index>(j)) = v[0]; });

    // s_n, Pt1, Σ log s (fixed order), and the values splatted in pass 2.
    g.isolated.clear();
    double sum_log_s = 0.0;
    for (Eigen::Index j = 0; j < n; ++j) {
      const auto ju = static_cast<std::size_t>(j);
      const double s = a(j) + c;
      if (!(s > 0.0)) {
        g.isolated.push_back(static_cast<int>(j));
        for (int ch = 0; ch < 4; ++ch) g.values[4 * ju + static_cast<std::size_t>(ch)] = 0.0;
        continue;
      }
      const double inv = 1.0 / s;
      sum_log_s += std::log(s);
      a(j) *= inv;
      g.values[4 * ju] = inv;
      g.values[4 * ju + 1] = X(0, j) * inv;
      g.values[4 * ju + 2] = X(1, j) * inv;
      g.values[4 * ju + 3] = X(2, j) * inv;
    }

    // Pass 2 (X → Y, four channels): P1_m = Σ_n K/s_n, PX_m = Σ_n K·x_n/s_n.
    const double* vals = g.values.data();
    detail::grid_splat<P, 4>(
        lat, g.base_x, g.weights_x, g.order_x, g.start_x,
        [vals](std::size_t j, int ch) { return vals[4 * j + static_cast<std::size_t>(ch)]; },
        g.a.data());
    detail::grid_blur<4>(lat, g.kernel.data(), g.a.data(), g.b.data());
    detail::grid_slice<P, 4>(lat, m, g.base_y, g.weights_y, g.b.data(),
                             [&](std::size_t j, const double* v) {
                               const auto jj = static_cast<Eigen::Index>(j);
                               terms.P1(jj) = v[0];
                               terms.PX(0, jj) = v[1];
                               terms.PX(1, jj) = v[2];
                               terms.PX(2, jj) = v[3];
                             });

    // Isolated fixed points (s_n = 0 on the lattice, c = 0): exact posteriors, O(M) each.
    const double inv_two_sigma2 = 1.0 / (2.0 * sigma2);
    for (const int jj : g.isolated) {
      const Eigen::Index j = jj;
      const double d2_min = (Y.colwise() - X.col(j)).colwise().squaredNorm().minCoeff();
      double shifted = 0.0;
      for (Eigen::Index i = 0; i < m; ++i)
        shifted += std::exp(((Y.col(i) - X.col(j)).squaredNorm() - d2_min) * -inv_two_sigma2);
      sum_log_s += -d2_min * inv_two_sigma2 + std::log(shifted);
      terms.Pt1(j) = 1.0;
      for (Eigen::Index i = 0; i < m; ++i) {
        const double p =
            std::exp(((Y.col(i) - X.col(j)).squaredNorm() - d2_min) * -inv_two_sigma2) / shifted;
        terms.P1(i) += p;
        terms.PX.col(i) += p * X.col(j);
      }
    }

    terms.sum_log_s = sum_log_s;
    terms.Np = terms.Pt1.sum();
    const auto taps = static_cast<std::size_t>((P + 1) * (P + 1) * (P + 1));
    terms.pairs_evaluated = 2 * static_cast<std::size_t>(n + m) * taps +
                            2 * 3 * cells * static_cast<std::size_t>(2 * R + 1);
    terms.approximate = true;
  }
};

}  // namespace cadfit
