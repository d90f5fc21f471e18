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
#include <string>

#include <Eigen/Core>
#include <Eigen/QR>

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

/// Type-II Anderson mixing of 7-vectors with a history of up to `Anderson::max_history`, on
/// fixed-size storage (no allocation). A class template (on the scalar) so that the QR solve is
/// compiled only where a solver uses it: as a plain class, every translation unit that includes
/// icp.hpp instantiated Eigen's ColPivHouseholderQR (about 6 s of compile time each).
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
    const Block F = dF_.leftCols(count_);
    const Eigen::ColPivHouseholderQR<Block> qr(F);
    const Eigen::Matrix<Scalar, Eigen::Dynamic, 1, 0, Anderson::max_history, 1> gamma = qr.solve(f);
    if (!gamma.allFinite()) return g;
    const Vector out = g - dG_.leftCols(count_) * gamma;
    if (!out.allFinite()) return g;
    mixed_ = true;
    return out;
  }

  /// Whether the last `mix` returned a mix (true) or the plain image (false).
  [[nodiscard]] bool mixed() const { return mixed_; }

 private:
  using Block = Eigen::Matrix<Scalar, 7, Eigen::Dynamic, 0, 7, Anderson::max_history>;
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
