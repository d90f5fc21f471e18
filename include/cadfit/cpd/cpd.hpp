#pragma once
/// \file
/// `Cpd<Transform, Gauss>`: Coherent Point Drift registration (Myronenko and Song, "Point Set
/// Registration: Coherent Point Drift", TPAMI 2010), a model of `cadfit::Registration`.
///
/// The moving set (source, Y, M points) is the centroids of a Gaussian mixture with one
/// isotropic variance σ², plus a uniform component of weight w for outliers; the fixed set
/// (target, X, N points) is the data. EM alternates the E-step (soft correspondences, computed by
/// the `Gauss` back end without an M×N matrix) with the closed-form M-step of the `Transform`
/// (motion and σ²), until the relative change of the negative log-likelihood
///   L = −Σ_n log(Σ_m exp(−‖x_n − T(y_m)‖²/2σ²) + c) + N·D/2·log σ² + penalty(T),
///   c = w/(1−w)·M/N·(2πσ²)^{D/2},  D = 3 (or 2, see `CpdOptions::dimension`),
/// falls below `tolerance`.

#include <cmath>
#include <cstddef>
#include <limits>
#include <numbers>
#include <string>
#include <utility>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/gauss.hpp"
#include "cadfit/cpd/transforms.hpp"
#include "cadfit/cpd/truncated_gauss.hpp"

namespace cadfit {

/// Run-time settings of a CPD solve.
struct CpdOptions {
  double w = 0.1;            ///< outlier weight, in [0, 1)
  int max_iterations = 150;  ///< EM iterations at most (≥ 1)
  double tolerance = 1e-5;  ///< stop when |ΔL| ≤ tolerance·|L| (relative change of the NLL), ≥ 0
  /// Initial σ² in target units² (> 0), or 0: computed from the data,
  /// (M·tr(XᵀX) + N·tr(YᵀY) − 2·(ΣX)ᵀ(ΣY)) / (D·M·N) in the normalised frame.
  double sigma2_initial = 0.0;
  /// σ² guard in the normalised frame (> 0): a step that would bring σ² below it ends the solve
  /// as converged (the moving set fits the fixed set to within this variance).
  double sigma2_min = 1e-12;
  /// Centre both sets on the target's centroid and divide both by the target's RMS radius
  /// before EM (one common similarity, so T_initial is kept as the start and σ², β, λ are in
  /// units of the target's size; the reference implementations centre each set on its own
  /// centroid, which CPD's first, wide-σ iterations do anyway); results are mapped back.
  bool normalize = true;
  /// D of the mixture (3; 2 for planar sets embedded at z = 0, which then reproduces 2-D CPD
  /// exactly: the normaliser (2πσ²)^{D/2} and the σ² update divide by D).
  int dimension = 3;
  IterationObserver observer;  ///< optional, called after each iteration (sigma2 in target units²)
};

/// The detailed outcome of a CPD solve, for motions that are not similarities.
struct CpdResult {
  /// Status, iterations, convergence; `transform` is T_target_source for rigid CPD and the
  /// least-squares similarity from the source to `moved` for affine and non-rigid CPD.
  /// `rmse` = √(D·σ²) (the posterior-weighted RMS residual), `fitness` = Np/N (the share of
  /// target points the mixture explains, 1 − the outlier share).
  Result result;
  Eigen::Matrix3Xd moved;  ///< the source under the found motion, target frame (3×M)
  Eigen::Matrix3d linear =
      Eigen::Matrix3d::Identity();  ///< x ≈ linear·y + translation: s·R (rigid), B (affine),
                                    ///< least-squares fit (non-rigid)
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();  ///< see `linear`
  Eigen::MatrixX3d
      coefficients;     ///< non-rigid: W (M×3, normalised frame; moved = Y + G·W); else empty
  double sigma2 = 0.0;  ///< final σ² in target units²
};

/// The prepared fixed set of a CPD solve: a normalised copy of the points (double), its centroid
/// and scale. Immutable; share it among concurrent solves. (The truncated back end indexes the
/// *moving* points, so the fixed set needs no kd-tree; see `TruncatedGauss`.)
struct CpdTarget {
  Eigen::Matrix3Xd points;                             ///< (x − centroid)/scale, 3×N
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< subtracted before scaling
  double scale = 1.0;  ///< RMS radius about the centroid (1 without normalisation)
};

/// Coherent Point Drift with motion model `Transform` (`RigidTransform`, `AffineTransform`,
/// `NonrigidTransform`), Gauss-transform back end `Gauss` (`ExactGauss`, `TruncatedGauss`,
/// `AutoGauss`) and `Parallel` policy (`Serial`, `OpenMP`: the same policies as `Icp`, see
/// core/parallel.hpp). Models `cadfit::Registration`.
///
/// Frames: `source` (moving) moves onto `target` (fixed); results are T_target_source,
/// x_target ≈ s·R·y_source + t. `T_initial` is applied to the source first; the returned transform
/// includes it. Float and double clouds both work (computation is in double).
///
/// Errors: throws `Error` for empty or non-finite clouds (`empty_input`, `non_finite_input`),
/// fewer than `Transform::min_points` points in a set (`too_few_points`), options out of range
/// (`invalid_argument`), and sets whose initial σ² is 0 (all points coincide: `degenerate_input`).
/// At run time: `not_converged` when the iteration budget runs out, `numerical_failure` when the
/// likelihood or σ² turns NaN/Inf or every posterior vanishes (the transform is then the last
/// good one). Never loops past `max_iterations`.
///
/// Complexity: per iteration, the back end's cost (O(M·N) exact) plus the M-step (O(M + N) rigid
/// and affine, O(M³) non-rigid, O(M·k²) low-rank). Thread safety: `solve` is const and may run
/// concurrently on one solver and one prepared target. Threads: the E-step runs on
/// `parallel.threads()` threads; results are bit-identical for any count.
template <CpdTransform Transform = RigidTransform, CpdGauss Gauss = AutoGauss,
          ParallelPolicy Parallel = OpenMP>
struct Cpd {
  Transform transform;  ///< motion model and its settings
  Gauss gauss;          ///< E-step back end and its settings
  CpdOptions options;   ///< run-time settings
  /// Threads of the E-step. Default `OpenMP` with thread_count 0 (OpenMP's current count): the
  /// E-step is CPD's whole cost and ran on every thread before the policy existed; `Serial` for
  /// one thread (e.g. under a multi-start driver that runs starts in parallel).
  Parallel parallel{};

  /// The prepared fixed set.
  using Target = CpdTarget;
  /// Whether a solve may change the scale (from the motion model).
  static constexpr bool estimates_scale = Transform::estimates_scale;

  /// Copies and normalises the fixed set. Throws `Error` for an empty or non-finite cloud, fewer
  /// than `Transform::min_points` points, or all points coincident (with normalisation). O(N).
  template <PointCloud C>
  [[nodiscard]] Target prepare(const C& target) const {
    require_valid_cloud(target, "Cpd::prepare: target");
    const std::size_t n = point_count(target);
    if (n < Transform::min_points)
      throw Error(Status::too_few_points,
                  "Cpd::prepare: target has " + std::to_string(n) + " points, at least " +
                      std::to_string(Transform::min_points) + " are needed");
    Target out;
    out.points = to_matrix<double>(target);
    if (options.normalize) {
      out.centroid = out.points.rowwise().mean();
      out.points.colwise() -= out.centroid;
      out.scale = std::sqrt(out.points.squaredNorm() / static_cast<double>(n));
      if (!(out.scale > 0.0))
        throw Error(Status::degenerate_input, "Cpd::prepare: all target points coincide");
      out.points /= out.scale;
    }
    return out;
  }

  /// Moves `source` onto the prepared `target` from `T_initial` (T_target_source); returns the
  /// shared `Result` (see `solve_detailed` for the motion itself).
  template <PointCloud C>
  [[nodiscard]] Result solve(const C& source, const Target& target,
                             const Similarity3d& T_initial = {}) const {
    return solve_detailed(source, target, T_initial).result;
  }

  /// As `solve`, and also returns the moved source, the affine part, the non-rigid coefficients
  /// and σ².
  template <PointCloud C>
  [[nodiscard]] CpdResult solve_detailed(const C& source, const Target& target,
                                         const Similarity3d& T_initial = {}) const {
    validate_options();
    require_valid_cloud(source, "Cpd::solve: source");
    const std::size_t m_count = point_count(source);
    if (m_count < Transform::min_points)
      throw Error(Status::too_few_points,
                  "Cpd::solve: source has " + std::to_string(m_count) + " points, at least " +
                      std::to_string(Transform::min_points) + " are needed");
    const Eigen::Index n = target.points.cols();
    if (static_cast<std::size_t>(n) < Transform::min_points)
      throw Error(Status::too_few_points, "Cpd::solve: the prepared target has too few points");
    if (!(T_initial.scale > 0.0) || !T_initial.rotation.allFinite() ||
        !T_initial.translation.allFinite())
      throw Error(Status::invalid_argument,
                  "Cpd::solve: T_initial is not a finite similarity with s > 0");

    const double D = static_cast<double>(options.dimension);
    const double M = static_cast<double>(m_count);
    const double N = static_cast<double>(n);
    const Eigen::Matrix3Xd& X = target.points;

    // Source under T_initial, then into the target's normalised frame (the target's centroid and
    // scale for both sets, so the identity there is T_initial itself: a partial source keeps its
    // initial placement instead of being moved onto the target's centroid).
    Eigen::Matrix3Xd Y = to_matrix<double>(source);
    Y = (T_initial.scale * T_initial.rotation) * Y;
    Y.colwise() += T_initial.translation;
    const Eigen::Vector3d mu_y = target.centroid;
    Y.colwise() -= mu_y;
    Y /= target.scale;

    double sigma2 = options.sigma2_initial > 0.0
                        ? options.sigma2_initial / (target.scale * target.scale)
                        : (M * X.squaredNorm() + N * Y.squaredNorm() -
                           2.0 * X.rowwise().sum().dot(Y.rowwise().sum())) /
                              (D * M * N);
    if (!(sigma2 > 0.0) || !std::isfinite(sigma2))
      throw Error(Status::degenerate_input,
                  "Cpd::solve: initial sigma^2 is 0 (all points coincide)");

    // Maps a normalised-frame similarity to T_target_source (composed with T_initial).
    const auto to_target = [&](const Similarity3d& T) {
      Similarity3d out = T;
      out.translation =
          target.scale * T.translation + target.centroid - T.scale * T.rotation * mu_y;
      return out * T_initial;
    };

    typename Transform::State state;
    transform.init(state, Y, T_initial.scale);
    GaussTerms terms;
    terms.threads = parallel.threads();
    CpdResult out;
    out.result.transform = T_initial;
    out.result.status = Status::not_converged;
    double L_old = std::numeric_limits<double>::quiet_NaN();
    // Snapshot of the last good iterate (O(M) per iteration; the state itself may be large).
    Eigen::Matrix3Xd good_moved = state.moved;
    Similarity3d good_similarity = transform.similarity(state, Y);
    Eigen::Matrix<double, 3, 4> good_affine = transform.affine(state, Y);
    Eigen::MatrixX3d good_coefficients;
    if constexpr (requires { state.W; }) good_coefficients = state.W;
    double good_sigma2 = sigma2;
    const double outlier_ratio = options.w / (1.0 - options.w) * M / N;
    for (int it = 1; it <= options.max_iterations; ++it) {
      const double c = outlier_ratio * std::pow(2.0 * std::numbers::pi * sigma2, D / 2.0);
      gauss.compute(X, state.moved, sigma2, c, terms);
      const double L = -terms.sum_log_s + N * D / 2.0 * std::log(sigma2) + transform.penalty(state);
      if (!std::isfinite(L) || !(terms.Np > 0.0) || !std::isfinite(terms.Np)) {
        out.result.status = Status::numerical_failure;
        out.result.message = "Cpd: at iteration " + std::to_string(it) +
                             (std::isfinite(L) ? " every posterior vanished (sum of P is " +
                                                     std::to_string(terms.Np) + ")"
                                               : " the likelihood is not finite");
        break;
      }
      double new_sigma2 = transform.m_step(state, X, Y, terms, sigma2, options.dimension);
      out.result.iterations = it;
      if (std::isnan(new_sigma2) || !state.moved.allFinite()) {
        out.result.status = Status::numerical_failure;
        out.result.message = "Cpd: the M-step at iteration " + std::to_string(it) +
                             " gave a non-finite sigma^2 or moved set";
        break;
      }
      bool done = false;
      if (!(new_sigma2 > options.sigma2_min)) {  // exact fit: σ² collapsed onto the guard
        new_sigma2 = options.sigma2_min;
        done = true;
      }
      sigma2 = new_sigma2;
      good_moved = state.moved;
      good_similarity = transform.similarity(state, Y);
      good_affine = transform.affine(state, Y);
      if constexpr (requires { state.W; }) good_coefficients = state.W;
      good_sigma2 = sigma2;
      if (options.observer) {
        IterationInfo info;
        info.iteration = it;
        info.sigma2 = sigma2 * target.scale * target.scale;
        info.rmse = std::sqrt(D * info.sigma2);
        info.transform = to_target(good_similarity);
        info.correspondences = m_count;
        options.observer(info);
      }
      if (std::isfinite(L_old) && std::abs(L - L_old) <= options.tolerance * std::abs(L))
        done = true;
      L_old = L;
      if (done && terms.approximate && !terms.accurate_only) {
        // Converged on an approximate (grid) E-step: finish on accurate ones (AutoGauss honours
        // accurate_only), with the same stopping rule between two accurate likelihoods.
        terms.accurate_only = true;
        done = false;
        L_old = std::numeric_limits<double>::quiet_NaN();
      }
      if (done) {
        out.result.status = Status::ok;
        out.result.converged = true;
        break;
      }
    }
    if (out.result.status == Status::not_converged)
      out.result.message = "Cpd: not converged after " + std::to_string(options.max_iterations) +
                           " iterations (relative likelihood change above " +
                           std::to_string(options.tolerance) + ")";
    // Report the last good state.
    out.result.transform = to_target(good_similarity);
    out.sigma2 = good_sigma2 * target.scale * target.scale;
    out.result.rmse = std::sqrt(D * out.sigma2);
    out.result.fitness =
        terms.Np > 0.0 && std::isfinite(terms.Np) ? std::min(1.0, terms.Np / N) : 0.0;
    out.moved = good_moved * target.scale;
    out.moved.colwise() += target.centroid;
    // Affine part in target units: x = scale·(A·y_n + t_n) + μx with y_n = (T_init·y − μy)/scale.
    const Eigen::Matrix3d A = good_affine.template leftCols<3>();
    const Eigen::Matrix3d Ri = T_initial.scale * T_initial.rotation;
    out.linear = A * Ri;
    out.translation =
        A * (T_initial.translation - mu_y) + target.scale * good_affine.col(3) + target.centroid;
    out.coefficients = std::move(good_coefficients);
    return out;
  }

 private:
  void validate_options() const {
    if (!(options.w >= 0.0 && options.w < 1.0))
      throw Error(Status::invalid_argument, "Cpd: options.w must be in [0, 1)");
    if (options.max_iterations < 1)
      throw Error(Status::invalid_argument, "Cpd: options.max_iterations must be >= 1");
    if (!(options.tolerance >= 0.0))
      throw Error(Status::invalid_argument, "Cpd: options.tolerance must be >= 0");
    if (!(options.sigma2_initial >= 0.0) || !std::isfinite(options.sigma2_initial))
      throw Error(Status::invalid_argument,
                  "Cpd: options.sigma2_initial must be >= 0 (0 = from the data)");
    if (options.dimension != 2 && options.dimension != 3)
      throw Error(Status::invalid_argument, "Cpd: options.dimension must be 2 or 3");
    if (!(options.sigma2_min > 0.0))
      throw Error(Status::invalid_argument, "Cpd: options.sigma2_min must be > 0");
  }
};

/// Rigid CPD with scale (by default), automatic back end.
using RigidCpd = Cpd<RigidTransform, AutoGauss>;
/// Affine CPD, automatic back end.
using AffineCpd = Cpd<AffineTransform, AutoGauss>;
/// Non-rigid CPD, automatic back end.
using NonrigidCpd = Cpd<NonrigidTransform, AutoGauss>;

static_assert(Registration<RigidCpd>);
static_assert(Registration<AffineCpd>);
static_assert(Registration<NonrigidCpd>);

}  // namespace cadfit
