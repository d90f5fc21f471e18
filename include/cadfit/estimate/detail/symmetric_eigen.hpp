#pragma once
/// \file
/// Eigen-decomposition of a small fixed-size symmetric matrix by the cyclic Jacobi method
/// (Golub and Van Loan, "Matrix Computations", §8.5). It replaces
/// `Eigen::SelfAdjointEigenSolver` for the 6×6 point-to-plane normal equations: the same
/// accuracy (Jacobi is, if anything, more accurate in relative terms on graded matrices), a
/// fraction of the compile time (Eigen's tridiagonal-QR solver for a fixed 6×6 matrix costs a
/// translation unit several seconds to instantiate), and no allocation.

#include <cmath>
#include <cstddef>
#include <limits>
#include <utility>

#include <Eigen/Core>

namespace cadfit::detail {

/// Eigenvalues (ascending) and orthonormal eigenvectors (columns, same order) of a symmetric
/// N×N matrix.
template <typename Scalar, int N>
struct SymmetricEigen {
  Eigen::Matrix<Scalar, N, 1> values;
  Eigen::Matrix<Scalar, N, N> vectors;
};

/// Decomposes the symmetric matrix `a` (only its values are read; the lower and upper triangles
/// must agree) as a = V·diag(λ)·Vᵀ with λ ascending. Cyclic Jacobi sweeps until the off-diagonal
/// mass is below rounding relative to the diagonal, at most 50 sweeps (quadratic convergence:
/// 6×6 takes 5-8). Non-finite input gives all-NaN output; the caller checks. O(N³) a sweep.
template <typename Scalar, int N>
[[nodiscard]] SymmetricEigen<Scalar, N> symmetric_eigen(const Eigen::Matrix<Scalar, N, N>& a) {
  static_assert(N > 0, "symmetric_eigen: fixed-size matrices only");
  if (!a.allFinite()) {  // NaN out, for the caller to reject (and no rotations on garbage)
    const Scalar nan = std::numeric_limits<Scalar>::quiet_NaN();
    return {Eigen::Matrix<Scalar, N, 1>::Constant(nan), Eigen::Matrix<Scalar, N, N>::Constant(nan)};
  }
  Eigen::Matrix<Scalar, N, N> m = a;
  Eigen::Matrix<Scalar, N, N> v = Eigen::Matrix<Scalar, N, N>::Identity();
  for (int sweep = 0; sweep < 50; ++sweep) {
    Scalar off = 0, diag = 0;
    for (int p = 0; p < N; ++p) {
      diag += m(p, p) * m(p, p);
      for (int q = p + 1; q < N; ++q) off += m(p, q) * m(p, q);
    }
    if (!(off > Scalar(1e-36) * diag)) break;  // also exits on a zero matrix
    for (int p = 0; p < N - 1; ++p) {
      for (int q = p + 1; q < N; ++q) {
        const Scalar apq = m(p, q);
        if (apq == Scalar(0)) continue;
        // Rotation angle that zeroes m(p, q): t = tan θ, the smaller root of t² + 2τt − 1 = 0.
        const Scalar tau = (m(q, q) - m(p, p)) / (Scalar(2) * apq);
        const Scalar t = (tau >= 0 ? Scalar(1) : Scalar(-1)) /
                         (std::abs(tau) + std::sqrt(Scalar(1) + tau * tau));
        const Scalar c = Scalar(1) / std::sqrt(Scalar(1) + t * t);
        const Scalar s = t * c;
        for (int k = 0; k < N; ++k) {  // m ← m·J (columns p, q)
          const Scalar mkp = m(k, p), mkq = m(k, q);
          m(k, p) = c * mkp - s * mkq;
          m(k, q) = s * mkp + c * mkq;
        }
        for (int k = 0; k < N; ++k) {  // m ← Jᵀ·m (rows p, q)
          const Scalar mpk = m(p, k), mqk = m(q, k);
          m(p, k) = c * mpk - s * mqk;
          m(q, k) = s * mpk + c * mqk;
        }
        m(p, q) = m(q, p) = Scalar(0);
        for (int k = 0; k < N; ++k) {  // v ← v·J
          const Scalar vkp = v(k, p), vkq = v(k, q);
          v(k, p) = c * vkp - s * vkq;
          v(k, q) = s * vkp + c * vkq;
        }
      }
    }
  }
  // Sort ascending (selection sort on N ≤ a handful of entries), columns follow.
  SymmetricEigen<Scalar, N> out;
  out.values = m.diagonal();
  out.vectors = v;
  for (int i = 0; i < N - 1; ++i) {
    int best = i;
    for (int j = i + 1; j < N; ++j)
      if (out.values(j) < out.values(best)) best = j;
    if (best != i) {
      std::swap(out.values(i), out.values(best));
      out.vectors.col(i).swap(out.vectors.col(best));
    }
  }
  return out;
}

}  // namespace cadfit::detail
