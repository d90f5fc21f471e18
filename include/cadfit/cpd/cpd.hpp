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
#include <memory>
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
    const std::unique_ptr<Solve> run = begin(source, target, T_initial);
    run->advance(options.max_iterations);
    return run->finish_detailed();
  }

  /// One solve in progress, run an EM iteration at a time: `begin` makes it, `advance` runs
  /// iterations, `finish` / `finish_detailed` give the result. `solve_detailed` is `begin`,
  /// `advance` to the end and `finish_detailed`, so a solve advanced in several calls (k
  /// iterations, then the rest) returns the same bits as one uninterrupted solve: the state
  /// between calls is the loop's whole state (the motion, σ², the previous likelihood, the
  /// back end's accurate-only switch, the last good iterate). `multi_start` uses it to compare
  /// starts part-way (`MultiStartOptions::merging`). Holds pointers to the solver and the
  /// prepared target, which must outlive it; not thread-safe itself.
  class Solve {
   public:
    /// Starts a solve of `source` from `T_initial`; throws as `solve` does.
    template <PointCloud C>
    Solve(const Cpd& cpd, const C& source, const Target& target, const Similarity3d& T_initial)
        : cpd_(&cpd), target_(&target), T_initial_(T_initial) {
      const CpdOptions& options = cpd.options;
      cpd.validate_options();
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

      D_ = static_cast<double>(options.dimension);
      M_ = static_cast<double>(m_count);
      N_ = static_cast<double>(n);
      const Eigen::Matrix3Xd& X = target.points;

      // Source under T_initial, then into the target's normalised frame (the target's centroid
      // and scale for both sets, so the identity there is T_initial itself: a partial source
      // keeps its initial placement instead of being moved onto the target's centroid).
      Y_ = to_matrix<double>(source);
      Y_ = (T_initial.scale * T_initial.rotation) * Y_;
      Y_.colwise() += T_initial.translation;
      Y_.colwise() -= target.centroid;
      Y_ /= target.scale;

      sigma2_ = options.sigma2_initial > 0.0
                    ? options.sigma2_initial / (target.scale * target.scale)
                    : (M_ * X.squaredNorm() + N_ * Y_.squaredNorm() -
                       2.0 * X.rowwise().sum().dot(Y_.rowwise().sum())) /
                          (D_ * M_ * N_);
      if (!(sigma2_ > 0.0) || !std::isfinite(sigma2_))
        throw Error(Status::degenerate_input,
                    "Cpd::solve: initial sigma^2 is 0 (all points coincide)");
      cpd.transform.init(state_, Y_, T_initial.scale);
      terms_.threads = cpd.parallel.threads();
      out_.result.transform = T_initial;
      out_.result.status = Status::not_converged;
      // Snapshot of the last good iterate (O(M) per iteration; the state itself may be large).
      good_moved_ = state_.moved;
      good_similarity_ = cpd.transform.similarity(state_, Y_);
      good_affine_ = cpd.transform.affine(state_, Y_);
      if constexpr (requires { state_.W; }) good_coefficients_ = state_.W;
      good_sigma2_ = sigma2_;
      outlier_ratio_ = options.w / (1.0 - options.w) * M_ / N_;
    }
    Solve(const Solve&) = delete;             ///< one solve's state: not copied
    Solve& operator=(const Solve&) = delete;  ///< see the copy constructor
    ~Solve() = default;                       ///< frees the working set

    /// Runs at most `iterations` more EM iterations (fewer when the solve stops: converged, a
    /// numerical failure, or the iteration budget spent). Returns whether it has stopped.
    bool advance(int iterations) {
      for (int k = 0; k < iterations && !stopped_; ++k) iterate();
      return stopped_;
    }
    /// Whether the solve has stopped (further `advance` calls do nothing).
    [[nodiscard]] bool stopped() const { return stopped_; }
    /// EM iterations run so far.
    [[nodiscard]] int iterations() const { return it_; }
    /// The last good iterate's transform, T_target_source (the initial guess before the first).
    [[nodiscard]] Similarity3d transform() const { return to_target(good_similarity_); }
    /// The last good iterate's σ², target units².
    [[nodiscard]] double spread() const { return good_sigma2_ * target_->scale * target_->scale; }
    /// Ends the solve and returns its `Result` (as `solve`). Call once.
    [[nodiscard]] Result finish() { return finish_detailed().result; }
    /// Ends the solve and returns the detailed result (as `solve_detailed`). Call once.
    [[nodiscard]] CpdResult finish_detailed() {
      const Target& target = *target_;
      if (out_.result.status == Status::not_converged)
        out_.result.message = "Cpd: not converged after " +
                              std::to_string(cpd_->options.max_iterations) +
                              " iterations (relative likelihood change above " +
                              std::to_string(cpd_->options.tolerance) + ")";
      // Report the last good state.
      out_.result.transform = to_target(good_similarity_);
      out_.sigma2 = good_sigma2_ * target.scale * target.scale;
      out_.result.rmse = std::sqrt(D_ * out_.sigma2);
      out_.result.fitness =
          terms_.Np > 0.0 && std::isfinite(terms_.Np) ? std::min(1.0, terms_.Np / N_) : 0.0;
      out_.moved = good_moved_ * target.scale;
      out_.moved.colwise() += target.centroid;
      // Affine part in target units: x = scale·(A·y_n + t_n) + μx with
      // y_n = (T_init·y − μy)/scale.
      const Eigen::Matrix3d A = good_affine_.template leftCols<3>();
      const Eigen::Matrix3d Ri = T_initial_.scale * T_initial_.rotation;
      out_.linear = A * Ri;
      out_.translation = A * (T_initial_.translation - target.centroid) +
                         target.scale * good_affine_.col(3) + target.centroid;
      out_.coefficients = std::move(good_coefficients_);
      return std::move(out_);
    }

   private:
    /// A normalised-frame similarity as T_target_source (composed with T_initial).
    [[nodiscard]] Similarity3d to_target(const Similarity3d& T) const {
      Similarity3d out = T;
      out.translation = target_->scale * T.translation + target_->centroid -
                        T.scale * T.rotation * target_->centroid;
      return out * T_initial_;
    }
    void iterate() {
      const Cpd& cpd = *cpd_;
      const CpdOptions& options = cpd.options;
      const Eigen::Matrix3Xd& X = target_->points;
      const int it = ++it_;
      if (it >= options.max_iterations) stopped_ = true;  // the budget is spent after this one
      const double c = outlier_ratio_ * std::pow(2.0 * std::numbers::pi * sigma2_, D_ / 2.0);
      cpd.gauss.compute(X, state_.moved, sigma2_, c, terms_);
      const double L =
          -terms_.sum_log_s + N_ * D_ / 2.0 * std::log(sigma2_) + cpd.transform.penalty(state_);
      if (!std::isfinite(L) || !(terms_.Np > 0.0) || !std::isfinite(terms_.Np)) {
        out_.result.status = Status::numerical_failure;
        out_.result.message = "Cpd: at iteration " + std::to_string(it) +
                              (std::isfinite(L) ? " every posterior vanished (sum of P is " +
                                                      std::to_string(terms_.Np) + ")"
                                                : " the likelihood is not finite");
        stopped_ = true;
        return;
      }
      double new_sigma2 = cpd.transform.m_step(state_, X, Y_, terms_, sigma2_, options.dimension);
      out_.result.iterations = it;
      if (std::isnan(new_sigma2) || !state_.moved.allFinite()) {
        out_.result.status = Status::numerical_failure;
        out_.result.message = "Cpd: the M-step at iteration " + std::to_string(it) +
                              " gave a non-finite sigma^2 or moved set";
        stopped_ = true;
        return;
      }
      bool done = false;
      if (!(new_sigma2 > options.sigma2_min)) {  // exact fit: σ² collapsed onto the guard
        new_sigma2 = options.sigma2_min;
        done = true;
      }
      sigma2_ = new_sigma2;
      good_moved_ = state_.moved;
      good_similarity_ = cpd.transform.similarity(state_, Y_);
      good_affine_ = cpd.transform.affine(state_, Y_);
      if constexpr (requires { state_.W; }) good_coefficients_ = state_.W;
      good_sigma2_ = sigma2_;
      if (options.observer) {
        IterationInfo info;
        info.iteration = it;
        info.sigma2 = sigma2_ * target_->scale * target_->scale;
        info.rmse = std::sqrt(D_ * info.sigma2);
        info.transform = to_target(good_similarity_);
        info.correspondences = static_cast<std::size_t>(M_);
        options.observer(info);
      }
      if (std::isfinite(L_old_) && std::abs(L - L_old_) <= options.tolerance * std::abs(L))
        done = true;
      L_old_ = L;
      if (done && terms_.approximate && !terms_.accurate_only) {
        // Converged on an approximate (grid) E-step: finish on accurate ones (AutoGauss honours
        // accurate_only), with the same stopping rule between two accurate likelihoods.
        terms_.accurate_only = true;
        done = false;
        L_old_ = std::numeric_limits<double>::quiet_NaN();
      }
      if (done) {
        out_.result.status = Status::ok;
        out_.result.converged = true;
        stopped_ = true;
      }
    }

    const Cpd* cpd_;
    const Target* target_;
    Similarity3d T_initial_;
    double D_ = 3.0, M_ = 0.0, N_ = 0.0;
    Eigen::Matrix3Xd Y_;  // the source under T_initial, normalised frame
    double sigma2_ = 0.0;
    typename Transform::State state_;
    GaussTerms terms_;
    CpdResult out_;
    double L_old_ = std::numeric_limits<double>::quiet_NaN();
    Eigen::Matrix3Xd good_moved_;
    Similarity3d good_similarity_;
    Eigen::Matrix<double, 3, 4> good_affine_;
    Eigen::MatrixX3d good_coefficients_;
    double good_sigma2_ = 0.0;
    double outlier_ratio_ = 0.0;
    int it_ = 0;
    bool stopped_ = false;
  };

  /// Starts a solve of `source` onto the prepared `target` from `T_initial` (T_target_source),
  /// to be run by `Solve::advance` and ended by `Solve::finish`; `solve` in steps. Throws as
  /// `solve` does. The solver and `target` must outlive the returned solve.
  template <PointCloud C>
  [[nodiscard]] std::unique_ptr<Solve> begin(const C& source, const Target& target,
                                             const Similarity3d& T_initial = {}) const {
    return std::make_unique<Solve>(*this, source, target, T_initial);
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
static_assert(SteppedRegistration<RigidCpd>);
static_assert(SteppedRegistration<NonrigidCpd>);

}  // namespace cadfit
