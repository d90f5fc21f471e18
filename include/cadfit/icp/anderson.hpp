#pragma once
/// \file
/// Anderson acceleration of the ICP fixed-point iteration (Pavlov, Ovchinnikov, Derbyshev,
/// Tsetserukou, Oseledets, "AA-ICP: Iterative Closest Point with Anderson Acceleration", ICRA
/// 2018; Zhang, Yao, Deng, "Fast and Robust Iterative Closest Point", TPAMI 2021).
///
/// One ICP iteration is a map x ↦ G(x) on a parameterisation x of the transform; plain ICP
/// iterates x ← G(x), which converges linearly, slowly when the correspondences slide along the
/// surface (point-to-point on real scans). Anderson (type II, Walker & Ni 2011) mixes the last m
/// images instead: with residuals f_i = G(x_i) − x_i and differences ΔF, ΔG of consecutive
/// residuals and images,
///   γ = argmin_γ ‖f_k − ΔF γ‖₂,   x_{k+1} = G(x_k) − ΔG γ.
/// `Icp` parameterises a similarity relative to an anchor T_a (the transform where the history
/// started) by 7 numbers: the rotation vector of R·R_aᵀ (radians), the motion of the source's
/// centroid c, (T·c − T_a·c) / extent (so rotation and translation are both dimensionless), and
/// log(s / s_a). The safeguard (Zhang et al.): when the error at an accelerated iterate is larger
/// than at the last accepted one, the iterate is dropped, the solve goes on from the plain step
/// G(x_k) and the history restarts there; so the error of the accepted iterates never rises.

#include <algorithm>
#include <limits>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// Settings of Anderson acceleration in `Icp` (`IcpOptions::anderson`).
///
/// A run-time setting rather than a policy type: it changes only the outer loop (no per-point
/// code), costs one branch per iteration when off, and a setting lets tools and the multi-start
/// driver switch it without a second instantiation of every solver. Off by default: on the
/// bunny pair it saves iterations for point-to-point and point-to-plane, but it changes the
/// iterates (so the results of existing callers), and it is not proven never to cost
/// iterations on every input (a rejected accelerated iterate costs one matching pass).
struct Anderson {
  /// Accelerate (true) or run plain ICP (false, the default; see above).
  bool enabled = false;
  /// m, the number of past iterations mixed (1 to `max_history`). 5, as in Zhang et al.: more
  /// gains little and ill-conditions the least-squares problem.
  int history = 5;
  /// The largest `history` accepted.
  static constexpr int max_history = 8;

  /// Throws `Error(invalid_argument)` when `history` is outside [1, max_history].
  void validate() const {
    if (history < 1 || history > max_history)
      throw Error(Status::invalid_argument, "ICP anderson.history must be in [1, " +
                                                std::to_string(max_history) + "], got " +
                                                std::to_string(history));
  }
};

namespace detail {

/// The least-squares solution γ of min ‖f − F γ‖₂ for the first `k` columns of `F` (7 rows, at
/// most `Anderson::max_history` columns; the rest of γ is zero): Householder QR with column
/// pivoting (Golub & Van Loan, Matrix Computations, 5.4.2), on fixed-size storage. Columns left
/// once the remaining norms are at most 8ε times the largest column norm (rank deficiency), and
/// those past the seventh pivot (k > 7 rows), get γ = 0: the basic solution, as Eigen's
/// ColPivHouseholderQR::solve gives. Written out rather than Eigen's solver because that one,
/// instantiated for this 7 × dynamic shape, cost about 6.8 s of Clang front-end time in every
/// translation unit that runs a solver (fit/detection.hpp's 15.6 s syntax-only check was 43% this);
/// this one costs almost nothing. γ is non-finite only when F or f is.
template <class Scalar>
[[nodiscard]] Eigen::Matrix<Scalar, Anderson::max_history, 1> pivoted_least_squares(
    const Eigen::Matrix<Scalar, 7, Anderson::max_history>& F, int k,
    const Eigen::Matrix<Scalar, 7, 1>& f) {
  constexpr int rows = 7;
  Eigen::Matrix<Scalar, 7, Anderson::max_history> A = F;
  Eigen::Matrix<Scalar, 7, 1> b = f;
  Eigen::Matrix<Scalar, Anderson::max_history, 1> gamma =
      Eigen::Matrix<Scalar, Anderson::max_history, 1>::Zero();
  k = std::clamp(k, 0, Anderson::max_history);
  int perm[Anderson::max_history];
  for (int c = 0; c < Anderson::max_history; ++c) perm[c] = c;
  Scalar largest = 0;
  for (int c = 0; c < k; ++c) largest = std::max(largest, A.col(c).norm());
  const Scalar cutoff = largest * std::numeric_limits<Scalar>::epsilon() * Scalar(8);
  int rank = 0;
  for (int j = 0; j < std::min(rows, k); ++j) {
    // The pivot: the column with the largest norm below row j (recomputed, 7 × 8 is tiny).
    int p = j;
    Scalar best = -1;
    for (int c = j; c < k; ++c) {
      const Scalar n = A.col(c).tail(rows - j).norm();
      if (n > best) best = n, p = c;
    }
    if (!(best > cutoff)) break;  // the rest is rank deficient (non-finite input: below)
    if (p != j) {
      A.col(j).swap(A.col(p));
      std::swap(perm[j], perm[p]);
    }
    // Householder reflection H = I − 2 v vᵀ / vᵀv taking A(j:, j) to (β, 0, ..., 0).
    const Scalar beta = A(j, j) >= 0 ? -best : best;
    Eigen::Matrix<Scalar, 7, 1> v = Eigen::Matrix<Scalar, 7, 1>::Zero();
    v.tail(rows - j) = A.col(j).tail(rows - j);
    v(j) -= beta;
    const Scalar vv = v.squaredNorm();
    if (vv > 0) {
      for (int c = j + 1; c < k; ++c) A.col(c) -= v * (Scalar(2) * v.dot(A.col(c)) / vv);
      b -= v * (Scalar(2) * v.dot(b) / vv);
    }
    A(j, j) = beta;
    rank = j + 1;
  }
  // Back substitution on the leading rank × rank block of R.
  Scalar y[Anderson::max_history] = {};
  for (int i = rank - 1; i >= 0; --i) {
    Scalar s = b(i);
    for (int c = i + 1; c < rank; ++c) s -= A(i, c) * y[c];
    y[i] = s / A(i, i);
  }
  for (int i = 0; i < rank; ++i) gamma(perm[i]) = y[i];
  if (!F.leftCols(k).allFinite() || !f.allFinite())
    gamma.setConstant(std::numeric_limits<Scalar>::quiet_NaN());
  return gamma;
}

/// Type-II Anderson mixing of 7-vectors with a history of up to `Anderson::max_history`, on
/// fixed-size storage (no allocation); the least-squares problem by `pivoted_least_squares`.
template <class Scalar>
class BasicAndersonMixer {
 public:
  using Vector = Eigen::Matrix<Scalar, 7, 1>;

  /// Forgets the history; later calls mix at most `m` past iterations.
  void reset(int m) {
    m_ = std::clamp(m, 1, Anderson::max_history);
    count_ = 0;
    next_ = 0;
    have_previous_ = false;
  }

  /// Given the iterate x and its image g = G(x), returns the next iterate: g itself on the first
  /// call after a reset or when the least-squares problem gives no finite answer, else the
  /// Anderson mix. `mixed()` tells which.
  [[nodiscard]] Vector mix(const Vector& x, const Vector& g) {
    const Vector f = g - x;
    if (have_previous_) {
      dF_.col(next_) = f - f_previous_;
      dG_.col(next_) = g - g_previous_;
      next_ = (next_ + 1) % m_;
      count_ = std::min(count_ + 1, m_);
    }
    f_previous_ = f;
    g_previous_ = g;
    have_previous_ = true;
    mixed_ = false;
    if (count_ == 0) return g;
    const auto gamma = pivoted_least_squares(dF_, count_, f);
    if (!gamma.head(count_).allFinite()) return g;
    Vector out = g;
    for (int c = 0; c < count_; ++c) out -= gamma(c) * dG_.col(c);
    if (!out.allFinite()) return g;
    mixed_ = true;
    return out;
  }

  /// Whether the last `mix` returned a mix (true) or the plain image (false).
  [[nodiscard]] bool mixed() const { return mixed_; }

 private:
  Eigen::Matrix<Scalar, 7, Anderson::max_history> dF_ =
      Eigen::Matrix<Scalar, 7, Anderson::max_history>::Zero();
  Eigen::Matrix<Scalar, 7, Anderson::max_history> dG_ =
      Eigen::Matrix<Scalar, 7, Anderson::max_history>::Zero();
  Vector f_previous_ = Vector::Zero();
  Vector g_previous_ = Vector::Zero();
  int m_ = 5;
  int count_ = 0;
  int next_ = 0;
  bool have_previous_ = false;
  bool mixed_ = false;
};

/// The mixer `Icp` uses (double precision).
using AndersonMixer = BasicAndersonMixer<double>;

}  // namespace detail
}  // namespace cadfit
