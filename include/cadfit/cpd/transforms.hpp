#pragma once
/// \file
/// The motion models of Coherent Point Drift (Myronenko and Song, "Point Set Registration:
/// Coherent Point Drift", TPAMI 2010): `RigidTransform` (rotation, translation and optional
/// scale, Fig. 2), `AffineTransform` (Fig. 3) and `NonrigidTransform` (motion coherence with a
/// Gaussian kernel, Fig. 4), and the `CpdTransform` concept they model.
///
/// All of them work in the solver's normalised frame: fixed X (3×N) and moving Y (3×M) centred
/// and divided by one common scale, D = 3. Each M-step returns the new σ²; the closed forms are
/// the paper's, with P the posterior matrix never formed (only P1, Pt1, PX from `GaussTerms`).
///
/// Compile time: the M-steps are function templates (over the E-step terms' type `Terms`, which
/// is `GaussTerms` in the solver, and over the point matrices), so that a translation unit
/// instantiates the SVDs, eigen-solvers and LU factorisations of only the motion models it
/// uses. As plain inline functions they cost every file that includes cadfit.hpp ~20 s of g++.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <limits>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/QR>
#include <Eigen/SVD>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/cpd/gauss.hpp"

namespace cadfit {

/// A CPD motion model. Required members:
/// * `typename T::State` with a member `Eigen::Matrix3Xd moved` (the moving points under the
///   current motion, normalised frame);
/// * `static constexpr bool estimates_scale` and `static constexpr std::size_t min_points`
///   (the fewest points of each set the model needs);
/// * `void init(State&, const Eigen::Matrix3Xd& Y, double initial_scale) const` — identity motion
///   (`initial_scale` is the scale the caller already applied, for scale bounds);
/// * `double m_step(State&, X, Y, const GaussTerms&, double sigma2, int dimension) const` — the
///   closed-form M-step (D = `dimension`, 3, or 2 for planar data at z = 0); updates the motion and
///   `moved`, returns the new σ² (may be ≤ 0 or NaN when the step degenerates; the solver checks);
/// * `double penalty(const State&) const` — regularisation term of the negative log-likelihood;
/// * `Eigen::Matrix<double, 3, 4> affine(const State&, Y) const` — [A | t] of the motion's
///   affine part (the least-squares one for non-rigid);
/// * `Similarity3d similarity(const State&, Y) const` — the motion (rigid) or the
///   least-squares similarity from Y to `moved` (affine, non-rigid).
/// Models: `RigidTransform`, `AffineTransform`, `NonrigidTransform`.
template <class T>
concept CpdTransform = requires(const T& t, typename T::State& state,
                                const typename T::State& cstate, const Eigen::Matrix3Xd& X,
                                const Eigen::Matrix3Xd& Y, const GaussTerms& terms, double sigma2,
                                int dimension) {
  typename T::State;
  { T::estimates_scale } -> std::convertible_to<bool>;
  { T::min_points } -> std::convertible_to<std::size_t>;
  { cstate.moved } -> std::convertible_to<const Eigen::Matrix3Xd&>;
  { t.init(state, Y, sigma2) } -> std::same_as<void>;
  { t.m_step(state, X, Y, terms, sigma2, dimension) } -> std::same_as<double>;
  { t.penalty(cstate) } -> std::convertible_to<double>;
  { t.affine(cstate, Y) } -> std::convertible_to<Eigen::Matrix<double, 3, 4>>;
  { t.similarity(cstate, Y) } -> std::same_as<Similarity3d>;
};

namespace detail {

/// The weighted moments every linear M-step needs (Myronenko and Song, Fig. 2/3):
/// μx = Xᵀ·Pt1/Np, μy = Yᵀ·P1/Np, A = X̂ᵀPᵀŶ = PX·Yᵀ − Np·μx·μyᵀ (3×3, maps y to x),
/// xPx = tr(X̂ᵀ d(Pt1) X̂), yPy = tr(Ŷᵀ d(P1) Ŷ), Syy = Ŷᵀ d(P1) Ŷ.
struct CpdMoments {
  double Np = 0.0;
  Eigen::Vector3d mu_x, mu_y;
  Eigen::Matrix3d A, Syy;
  double xPx = 0.0, yPy = 0.0;
};

/// Computes `CpdMoments` from the E-step terms. O(M + N).
template <class Terms>
CpdMoments cpd_moments(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, const Terms& terms) {
  CpdMoments mo;
  mo.Np = terms.Np;
  mo.mu_x = X * terms.Pt1 / mo.Np;
  mo.mu_y = Y * terms.P1 / mo.Np;
  mo.A = terms.PX * Y.transpose() - mo.Np * mo.mu_x * mo.mu_y.transpose();
  mo.Syy = Y * terms.P1.asDiagonal() * Y.transpose() - mo.Np * mo.mu_y * mo.mu_y.transpose();
  mo.xPx = X.colwise().squaredNorm().dot(terms.Pt1) - mo.Np * mo.mu_x.squaredNorm();
  mo.yPy = mo.Syy.trace();
  return mo;
}

/// One rigid CPD M-step (Myronenko and Song, Fig. 2). R = U·diag(1,1,det(UVᵀ))·Vᵀ from the SVD
/// of A; with `estimate_scale`, s = clamp(tr(AᵀR)/yPy, lo, hi) (the objective is quadratic in s
/// for fixed R, so the clamp is the exact constrained minimiser), else s = 1; t = μx − s·R·μy;
/// σ² = (xPx − 2·s·tr(AᵀR) + s²·yPy)/(Np·D), which is the paper's (xPx − s·tr(AᵀR))/(Np·D) when s
/// is not clamped and (xPx − 2·tr(AᵀR) + yPy)/(Np·D) without scale. `dimension` is D (3 for
/// cadfit's clouds; 2 reproduces a planar set's 2-D CPD for the same data embedded at z = 0).
struct RigidStep {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  double s = 1.0;
  double sigma2 = 0.0;
};

template <class Terms>
RigidStep rigid_m_step(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, const Terms& terms,
                       bool estimate_scale, double scale_lo, double scale_hi, int dimension = 3) {
  const CpdMoments mo = cpd_moments(X, Y, terms);
  RigidStep step;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(mo.A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d c(1.0, 1.0,
                    (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  step.R = svd.matrixU() * c.asDiagonal() * svd.matrixV().transpose();
  const double tr_AR = (mo.A.transpose() * step.R).trace();
  step.s = 1.0;
  if (estimate_scale) step.s = std::clamp(tr_AR / mo.yPy, scale_lo, scale_hi);
  step.t = mo.mu_x - step.s * step.R * mo.mu_y;
  step.sigma2 = (mo.xPx - 2.0 * step.s * tr_AR + step.s * step.s * mo.yPy) / (mo.Np * dimension);
  return step;
}

/// The least-squares similarity b ≈ s·R·a + t over equally weighted column pairs (Umeyama,
/// "Least-squares estimation of transformation parameters between two point patterns", TPAMI
/// 1991). Returns the identity when `a` has no spread.
template <class MatrixA, class MatrixB>
Similarity3d least_squares_similarity(const MatrixA& a, const MatrixB& b) {
  const double n = static_cast<double>(a.cols());
  const Eigen::Vector3d mu_a = a.rowwise().mean();
  const Eigen::Vector3d mu_b = b.rowwise().mean();
  const Eigen::Matrix3d cov = (b.colwise() - mu_b) * (a.colwise() - mu_a).transpose() / n;
  const double var_a = (a.colwise() - mu_a).squaredNorm() / n;
  Similarity3d out;
  if (!(var_a > 0.0)) return out;
  const Eigen::JacobiSVD<Eigen::Matrix3d> svd(cov, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Vector3d c(1.0, 1.0,
                    (svd.matrixU() * svd.matrixV().transpose()).determinant() < 0.0 ? -1.0 : 1.0);
  out.rotation = svd.matrixU() * c.asDiagonal() * svd.matrixV().transpose();
  out.scale = svd.singularValues().dot(c) / var_a;
  if (!(out.scale > 0.0)) out.scale = 1.0;
  out.translation = mu_b - out.scale * out.rotation * mu_a;
  return out;
}

/// σ² for a general motion: (Σ Pt1_n‖x_n‖² − 2·Σ_m PX_m·ty_m + Σ_m P1_m‖ty_m‖²)/(Np·D)
/// (Myronenko and Song, Fig. 4).
template <class Terms>
double general_sigma2(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& moved, const Terms& terms,
                      int dimension = 3) {
  const double xx = X.colwise().squaredNorm().dot(terms.Pt1);
  const double xy = (terms.PX.array() * moved.array()).sum();
  const double yy = moved.colwise().squaredNorm().dot(terms.P1);
  return (xx - 2.0 * xy + yy) / (terms.Np * dimension);
}

}  // namespace detail

/// Rigid CPD motion y ↦ s·R·y + t (Myronenko and Song, Fig. 2), with optional scale.
///
/// Scale bounds: the solve's *total* scale (this step's times the initial guess's) is clamped to
/// [`scale_min`, `scale_max`], exactly as scale-ICP clamps: for a fixed R the objective is a
/// quadratic in s, so the clamp is the constrained optimum. Needs at least 3 points per set.
struct RigidTransform {
  bool estimate_scale = true;                                  ///< estimate s (else s = 1)
  double scale_min = 0.0;                                      ///< lower bound of the total scale
  double scale_max = std::numeric_limits<double>::infinity();  ///< upper bound of the total scale

  /// True: a rigid CPD may change the scale (when `estimate_scale`, the default).
  static constexpr bool estimates_scale = true;
  /// At least 3 points in each set.
  static constexpr std::size_t min_points = 3;

  /// Per-solve state.
  struct State {
    Eigen::Matrix3Xd moved;                           ///< s·R·Y + t
    Eigen::Matrix3d R = Eigen::Matrix3d::Identity();  ///< rotation (starts at none)
    Eigen::Vector3d t = Eigen::Vector3d::Zero();      ///< translation, normalised frame
    double s = 1.0;                                   ///< scale of this solve's step
    double initial_scale = 1.0;                       ///< T_initial's scale (bounds are total)
  };

  /// Starts from the identity.
  void init(State& state, const Eigen::Matrix3Xd& Y, double initial_scale) const {
    if (!(scale_min >= 0.0) || !(scale_max >= scale_min) || std::isnan(scale_max))
      throw Error(Status::invalid_argument, "RigidTransform: need 0 <= scale_min <= scale_max");
    state = State{};
    state.moved = Y;
    state.initial_scale = initial_scale;
  }

  /// Fig. 2 M-step (see `detail::rigid_m_step`).
  template <class Terms>
  double m_step(State& state, const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                const Terms& terms, double /*sigma2*/, int dimension) const {
    const detail::RigidStep step =
        detail::rigid_m_step(X, Y, terms, estimate_scale, scale_min / state.initial_scale,
                             scale_max / state.initial_scale, dimension);
    state.R = step.R;
    state.t = step.t;
    state.s = step.s;
    state.moved = (step.s * step.R) * Y;
    state.moved.colwise() += step.t;
    return step.sigma2;
  }

  /// No regularisation.
  [[nodiscard]] double penalty(const State& /*state*/) const { return 0.0; }

  /// [s·R | t].
  [[nodiscard]] Eigen::Matrix<double, 3, 4> affine(const State& state,
                                                   const Eigen::Matrix3Xd& /*Y*/) const {
    Eigen::Matrix<double, 3, 4> m;
    m << state.s * state.R, state.t;
    return m;
  }

  /// (R, t, s).
  [[nodiscard]] Similarity3d similarity(const State& state, const Eigen::Matrix3Xd& /*Y*/) const {
    return {state.R, state.t, state.s};
  }
};

/// Affine CPD motion y ↦ B·y + t (Myronenko and Song, Fig. 3): B = A·Syy⁻¹, t = μx − B·μy,
/// σ² = (xPx − tr(A·Bᵀ))/(Np·D). When the moving set is flat (Syy singular, e.g. a planar set),
/// B acts as the identity on the null directions of Syy (B = A·Syy⁺ + I − Syy⁺·Syy), which leaves
/// the fit unchanged and keeps B invertible. The `Result` similarity is the least-squares
/// similarity from the source to its affinely moved copy. Needs at least 4 points per set.
struct AffineTransform {
  /// True: the linear part changes size.
  static constexpr bool estimates_scale = true;
  /// At least 4 points in each set.
  static constexpr std::size_t min_points = 4;

  /// Per-solve state.
  struct State {
    Eigen::Matrix3Xd moved;                           ///< B·Y + t
    Eigen::Matrix3d B = Eigen::Matrix3d::Identity();  ///< linear part (starts at identity)
    Eigen::Vector3d t = Eigen::Vector3d::Zero();      ///< translation, normalised frame
  };

  /// Starts from the identity.
  void init(State& state, const Eigen::Matrix3Xd& Y, double /*initial_scale*/) const {
    state = State{};
    state.moved = Y;
  }

  /// Fig. 3 M-step.
  template <class Terms>
  double m_step(State& state, const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                const Terms& terms, double /*sigma2*/, int dimension) const {
    const detail::CpdMoments mo = detail::cpd_moments(X, Y, terms);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(mo.Syy);
    const Eigen::Vector3d ev = eig.eigenvalues();
    const double cut =
        1e-12 * std::max(ev.cwiseAbs().maxCoeff(), std::numeric_limits<double>::min());
    Eigen::Vector3d inv = Eigen::Vector3d::Zero();
    Eigen::Vector3d null = Eigen::Vector3d::Zero();
    for (int i = 0; i < 3; ++i) {
      if (ev(i) > cut)
        inv(i) = 1.0 / ev(i);
      else
        null(i) = 1.0;
    }
    const Eigen::Matrix3d V = eig.eigenvectors();
    state.B = mo.A * V * inv.asDiagonal() * V.transpose() + V * null.asDiagonal() * V.transpose();
    state.t = mo.mu_x - state.B * mo.mu_y;
    state.moved = state.B * Y;
    state.moved.colwise() += state.t;
    return (mo.xPx - (mo.A * state.B.transpose()).trace()) / (mo.Np * dimension);
  }

  /// No regularisation.
  [[nodiscard]] double penalty(const State& /*state*/) const { return 0.0; }

  /// [B | t].
  [[nodiscard]] Eigen::Matrix<double, 3, 4> affine(const State& state,
                                                   const Eigen::Matrix3Xd& /*Y*/) const {
    Eigen::Matrix<double, 3, 4> m;
    m << state.B, state.t;
    return m;
  }

  /// Least-squares similarity Y → B·Y + t.
  template <class MatrixY>
  [[nodiscard]] Similarity3d similarity(const State& state, const MatrixY& Y) const {
    return detail::least_squares_similarity(Y, state.moved);
  }
};

/// Non-rigid CPD motion y_m ↦ y_m + Σ_j G_mj·w_j with the Gaussian kernel G_ij = exp(−‖y_i −
/// y_j‖²/2β²) over the (normalised) moving points (Myronenko and Song, Fig. 4): each M-step solves
/// (d(P1)·G + λσ²·I)·W = PX − d(P1)·Y for W (M×3), which minimises the negative log-likelihood plus
/// λ/2·tr(WᵀGW). `beta` and `lambda` are in the solver's normalised units.
///
/// Low rank (`rank` > 0): G ≈ Q·Λ·Qᵀ with its `rank` largest eigenpairs, and the solve uses the
/// Woodbury identity: W = (F − d(P1)Q·(λσ²Λ⁻¹ + Qᵀd(P1)Q)⁻¹·QᵀF)/(λσ²), O(M·rank²) per iteration
/// instead of O(M³) (the eigendecomposition is O(M³) once per solve).
/// Memory O(M²) for G. The `Result` similarity is the least-squares similarity Y → moved.
/// Needs at least 4 points per set.
struct NonrigidTransform {
  double beta = 3.0;    ///< kernel width β > 0 (normalised units)
  double lambda = 3.0;  ///< smoothness weight λ > 0
  int rank = 0;         ///< 0: full G; k > 0: the k-eigenvector approximation (k < M)

  /// True: a deformation can change the size.
  static constexpr bool estimates_scale = true;
  /// At least 4 points in each set.
  static constexpr std::size_t min_points = 4;

  /// Per-solve state.
  struct State {
    Eigen::Matrix3Xd moved;  ///< Y + (G·W)ᵀ
    Eigen::MatrixXd G;       ///< M×M kernel (full) or M×k eigenvectors Q (low rank)
    Eigen::VectorXd Lambda;  ///< low rank: the k eigenvalues
    Eigen::MatrixX3d W;      ///< M×3 coefficients
  };

  /// Builds G (or its top-`rank` eigenpairs) and starts from W = 0.
  template <class MatrixY>
  void init(State& state, const MatrixY& Y, double /*initial_scale*/) const {
    if (!(beta > 0.0) || !(lambda > 0.0))
      throw Error(Status::invalid_argument, "NonrigidTransform: beta and lambda must be positive");
    const Eigen::Index m = Y.cols();
    if (rank < 0 || rank >= m)
      throw Error(Status::invalid_argument,
                  "NonrigidTransform: rank must be in [0, M) (0 = full kernel)");
    state = State{};
    state.moved = Y;
    state.W.setZero(m, 3);
    Eigen::MatrixXd G(m, m);
    const double inv = -1.0 / (2.0 * beta * beta);
    for (Eigen::Index j = 0; j < m; ++j)
      for (Eigen::Index i = 0; i < m; ++i)
        G(i, j) = std::exp((Y.col(i) - Y.col(j)).squaredNorm() * inv);
    if (rank == 0) {
      state.G = std::move(G);
      return;
    }
    const Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(G);
    state.G = eig.eigenvectors().rightCols(rank);  // ascending order: the largest are last
    state.Lambda = eig.eigenvalues().tail(rank);
  }

  /// Fig. 4 M-step (full or low-rank solve), then σ² from the general formula.
  template <class Terms>
  double m_step(State& state, const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y,
                const Terms& terms, double sigma2, int dimension) const {
    const Eigen::MatrixX3d F = terms.PX.transpose() - terms.P1.asDiagonal() * Y.transpose();
    const double ls = lambda * sigma2;
    Eigen::MatrixX3d GW;
    if (rank == 0) {
      Eigen::MatrixXd A = terms.P1.asDiagonal() * state.G;
      A.diagonal().array() += ls;
      state.W = A.partialPivLu().solve(F);
      GW = state.G * state.W;
    } else {
      const Eigen::MatrixXd& Q = state.G;
      const Eigen::MatrixXd dPQ = terms.P1.asDiagonal() * Q;
      Eigen::MatrixXd inner = Q.transpose() * dPQ;
      inner.diagonal().array() += ls / state.Lambda.array();
      state.W = (F - dPQ * inner.partialPivLu().solve(Q.transpose() * F)) / ls;
      GW = Q * (state.Lambda.asDiagonal() * (Q.transpose() * state.W));
    }
    state.moved = Y + GW.transpose();
    return detail::general_sigma2(X, state.moved, terms, dimension);
  }

  /// λ/2·tr(WᵀGW).
  template <class StateT>
  [[nodiscard]] double penalty(const StateT& state) const {
    if (rank == 0) return 0.5 * lambda * (state.W.transpose() * state.G * state.W).trace();
    const Eigen::MatrixX3d QtW = state.G.transpose() * state.W;
    return 0.5 * lambda * (QtW.transpose() * state.Lambda.asDiagonal() * QtW).trace();
  }

  /// The least-squares affine map Y → moved.
  template <class MatrixY>
  [[nodiscard]] Eigen::Matrix<double, 3, 4> affine(const State& state, const MatrixY& Y) const {
    const Eigen::Vector3d mu_y = Y.rowwise().mean();
    const Eigen::Vector3d mu_m = state.moved.rowwise().mean();
    const Eigen::Matrix3Xd yc = Y.colwise() - mu_y;
    const Eigen::Matrix3d B =
        ((state.moved.colwise() - mu_m) * yc.transpose()) *
        (yc * yc.transpose()).completeOrthogonalDecomposition().pseudoInverse();
    Eigen::Matrix<double, 3, 4> m;
    m << B, mu_m - B * mu_y;
    return m;
  }

  /// Least-squares similarity Y → moved.
  template <class MatrixY>
  [[nodiscard]] Similarity3d similarity(const State& state, const MatrixY& Y) const {
    return detail::least_squares_similarity(Y, state.moved);
  }
};

static_assert(CpdTransform<RigidTransform>);
static_assert(CpdTransform<AffineTransform>);
static_assert(CpdTransform<NonrigidTransform>);

}  // namespace cadfit
