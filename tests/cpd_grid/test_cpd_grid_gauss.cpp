// GridGauss (grid fast Gauss transform) against ExactGauss: the stated accuracy bound as a
// function of kappa and spline degree, thread invariance, buffer reuse, isolated points with
// c = 0, the lattice guard, bad settings; AutoGauss's choice; exact vs grid vs auto solves.
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <Eigen/Core>

#include "cadfit/cpd/cpd.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/grid_gauss.hpp"
#include "cadfit/cpd/truncated_gauss.hpp"
#include "cpd/cpd_test_util.hpp"
#include "support/catch.hpp"
#include "support/status.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

/// Two different samplings of the asymmetric patch, normalised as `Cpd` does (target centroid
/// and RMS radius), so σ² is in units of the set's squared radius.
void normalised_pair(int n, int m, unsigned seed, Eigen::Matrix3Xd& X, Eigen::Matrix3Xd& Y) {
  X = cpd_test::asymmetric_surface(n, seed);
  Y = cpd_test::asymmetric_surface(m, seed + 100);
  const Eigen::Vector3d mu = X.rowwise().mean();
  X.colwise() -= mu;
  Y.colwise() -= mu;
  const double scale = std::sqrt(X.squaredNorm() / n);
  X /= scale;
  Y /= scale;
}

double rel_max(const Eigen::MatrixXd& approx, const Eigen::MatrixXd& exact) {
  return (approx - exact).cwiseAbs().maxCoeff() / exact.cwiseAbs().maxCoeff();
}

/// a_n = Σ_m K_mn recovered from Pt1 = a/(a + c).
Eigen::VectorXd kernel_sums(const cadfit::GaussTerms& t, double c) {
  return (c * t.Pt1.array() / (1.0 - t.Pt1.array())).matrix();
}

double rot_err_deg(const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
  return cadfit::rotation_distance(a.rotation, b.rotation) * 180.0 / std::numbers::pi;
}

}  // namespace

static_assert(cadfit::CpdGauss<cadfit::GridGauss>);
static_assert(cadfit::Registration<cadfit::Cpd<cadfit::RigidTransform, cadfit::GridGauss>>);

TEST_CASE("GridGauss agrees with ExactGauss within its stated bound", "[cpd][gauss][grid]") {
  Eigen::Matrix3Xd X, Y;
  normalised_pair(3000, 2500, 11, X, Y);
  for (const double sigma2 : {0.5, 0.05, 0.005}) {
    // c comparable to the kernel sums keeps a_n = c·Pt1/(1 − Pt1) well conditioned.
    cadfit::GaussTerms e;
    cadfit::ExactGauss{}.compute(X, Y, sigma2, 1.0, e);
    const double c = kernel_sums(e, 1.0).mean();
    cadfit::ExactGauss{}.compute(X, Y, sigma2, c, e);
    const Eigen::VectorXd a_exact = kernel_sums(e, c);
    for (const int degree : {1, 2, 3}) {
      for (const double kappa : {1.0, 1.5, 2.0, 3.0}) {
        cadfit::GridGauss grid;
        grid.degree = degree;
        grid.kappa = kappa;
        grid.max_cells = std::size_t{1} << 23;  // keep the grid path (no fallback on the exact sum)
        grid.max_taps_per_pair = std::numeric_limits<double>::infinity();
        cadfit::GaussTerms t;
        grid.compute(X, Y, sigma2, c, t);
        REQUIRE(t.approximate);
        const double bound = grid.relative_error_bound();
        INFO("sigma2 " << sigma2 << ", degree " << degree << ", kappa " << kappa << ", bound "
                       << bound);
        CHECK(rel_max(kernel_sums(t, c), a_exact) <= bound);
        CHECK(rel_max(t.P1, e.P1) <= bound);
        CHECK(rel_max(t.PX, e.PX) <= bound);
        CHECK((t.Pt1 - e.Pt1).cwiseAbs().maxCoeff() <= bound);
        CHECK(std::abs(t.sum_log_s - e.sum_log_s) <= bound * 3000);
        CHECK(t.Np == Approx(t.P1.sum()).epsilon(1e-9));  // symmetric effective kernel
        CHECK(t.P1.minCoeff() >= 0.0);
      }
    }
  }
  // The bound shrinks with kappa (cubic): finer lattices are more accurate.
  cadfit::GridGauss g;
  g.kappa = 1.0;
  const double b1 = g.relative_error_bound();
  g.kappa = 2.0;
  CHECK(g.relative_error_bound() < b1 / 10);
}

TEST_CASE("GridGauss is bit-identical for any thread count and reuses its buffers",
          "[cpd][gauss][grid]") {
  Eigen::Matrix3Xd X, Y;
  normalised_pair(4000, 3000, 12, X, Y);
  const cadfit::GridGauss grid;
  cadfit::GaussTerms a, b;
#ifdef _OPENMP
  const int saved = omp_get_max_threads();
  omp_set_num_threads(1);
  grid.compute(X, Y, 0.02, 1e-3, a);
  omp_set_num_threads(3);
  grid.compute(X, Y, 0.02, 1e-3, b);
  omp_set_num_threads(saved);
#else
  grid.compute(X, Y, 0.02, 1e-3, a);
  grid.compute(X, Y, 0.02, 1e-3, b);
#endif
  CHECK((a.P1.array() == b.P1.array()).all());
  CHECK((a.PX.array() == b.PX.array()).all());
  CHECK((a.Pt1.array() == b.Pt1.array()).all());
  CHECK(a.sum_log_s == b.sum_log_s);
  // A second call of the same (or a smaller) size allocates nothing.
  const double* grid_buffer = b.grid.a.data();
  const double* weights = b.grid.weights_x.data();
  grid.compute(X, Y, 0.03, 1e-3, b);
  CHECK(b.grid.a.data() == grid_buffer);
  CHECK(b.grid.weights_x.data() == weights);
  CHECK(b.pairs_evaluated > 0);
}

TEST_CASE("GridGauss: isolated fixed points with c = 0 are exact, the lattice guard falls back",
          "[cpd][gauss][grid]") {
  Eigen::Matrix3Xd X, Y;
  normalised_pair(800, 700, 13, X, Y);
  X.col(5) = Eigen::Vector3d(40.0, 0.0, 0.0);  // far beyond the blur cut from every moving point
  const double sigma2 = 0.5;
  cadfit::GaussTerms e, t;
  cadfit::ExactGauss{}.compute(X, Y, sigma2, 0.0, e);
  cadfit::GridGauss grid;
  grid.max_cells = std::size_t{1} << 23;
  grid.max_taps_per_pair = std::numeric_limits<double>::infinity();
  grid.compute(X, Y, sigma2, 0.0, t);
  REQUIRE(std::isfinite(t.sum_log_s));
  CHECK(t.Pt1(5) == 1.0);
  CHECK(rel_max(t.P1, e.P1) <= grid.relative_error_bound());
  CHECK(rel_max(t.PX, e.PX) <= grid.relative_error_bound());
  CHECK(std::abs(t.sum_log_s - e.sum_log_s) <= grid.relative_error_bound() * 800);

  // A lattice beyond max_cells: the exact sum, bit for bit.
  cadfit::GridGauss tiny;
  tiny.max_cells = 1000;
  cadfit::GaussTerms f;
  tiny.compute(X, Y, 1e-3, 1e-3, f);
  cadfit::ExactGauss{}.compute(X, Y, 1e-3, 1e-3, e);
  CHECK_FALSE(f.approximate);
  CHECK((f.P1.array() == e.P1.array()).all());
  CHECK(tiny.lattice(X, Y, 1e-3).n[0] == 0);
}

TEST_CASE("GridGauss rejects settings out of range", "[cpd][gauss][grid][errors]") {
  Eigen::Matrix3Xd X, Y;
  normalised_pair(50, 40, 14, X, Y);
  cadfit::GaussTerms t;
  const auto status_of = [&](cadfit::GridGauss g) {
    return cadfit_test::status_of([&] { g.compute(X, Y, 0.1, 1e-3, t); });
  };
  cadfit::GridGauss g;
  g.degree = 4;
  CHECK(status_of(g) == cadfit::Status::invalid_argument);
  g = {};
  g.kappa = 0.5;  // κ² = 0.25 < (p+1)/6: the interpolation alone is wider than σ
  CHECK(status_of(g) == cadfit::Status::invalid_argument);
  g = {};
  g.cutoff_sigmas = 0.0;
  CHECK(status_of(g) == cadfit::Status::invalid_argument);
  CHECK(status_of(cadfit::GridGauss{}) == cadfit::Status::ok);
}

TEST_CASE("AutoGauss picks exact when tiny, the grid for wide sigma, truncation for small sigma",
          "[cpd][gauss][grid]") {
  using Branch = cadfit::AutoGauss::Branch;
  Eigen::Matrix3Xd X, Y;
  normalised_pair(20000, 20000, 15, X, Y);
  const cadfit::AutoGauss g;
  CHECK(g.choose(X, Y, 0.5) == Branch::grid);
  CHECK(g.choose(X, Y, 0.01) == Branch::grid);
  CHECK(g.choose(X, Y, 1e-5) == Branch::truncated);
  // Once the solve asks for accuracy, never the grid: exact while the kernel is dense.
  CHECK(g.choose(X, Y, 0.5, /*accurate_only=*/true) == Branch::exact);
  CHECK(g.choose(X, Y, 1e-5, true) == Branch::truncated);
  // At or below exact_max_pairs (1e4) the direct sum; above it the cost model: a 200 x 200
  // pair at a wide sigma goes to the grid (bench_cpd BM_EstepDetection: the grid is 2-4x
  // faster than the direct sum there), a 1,000-point model against a 100-point scan at a
  // small sigma to the truncation (2-3x faster than either).
  Eigen::Matrix3Xd Xs, Ys;
  normalised_pair(80, 80, 16, Xs, Ys);
  CHECK(g.choose(Xs, Ys, 0.5) == Branch::exact);
  normalised_pair(200, 200, 16, Xs, Ys);
  CHECK(g.choose(Xs, Ys, 0.5) == Branch::grid);
  CHECK(g.choose(Xs, Ys, 0.5, /*accurate_only=*/true) == Branch::exact);
  normalised_pair(1000, 100, 17, Xs, Ys);
  CHECK(g.choose(Xs, Ys, 0.005) == Branch::truncated);
  // The branch taken is recorded; the result is that branch's.
  cadfit::GaussTerms t, r;
  g.compute(X, Y, 0.5, 1e-3, t);
  CHECK(t.branch == static_cast<int>(Branch::grid));
  g.grid.compute(X, Y, 0.5, 1e-3, r);
  CHECK((t.P1.array() == r.P1.array()).all());
}

TEST_CASE("Rigid CPD: exact, grid and auto back ends recover the same similarity",
          "[cpd][rigid][grid]") {
  // Tolerances: auto ends on accurate E-steps, so it matches exact to the solve's own
  // convergence (1e-3 degrees, 1e-4 translation, 1e-5 relative scale); the grid alone stops on
  // approximate E-steps, so it agrees to its kernel error (1e-2 degrees, 1e-3, 1e-4).
  for (const unsigned seed : {21u, 22u}) {
    std::mt19937 rng(seed);
    const Eigen::Matrix3Xd source = cpd_test::asymmetric_surface(1500, seed);
    cadfit::Similarity3d truth;
    truth.rotation = cpd_test::random_rotation(rng, 60.0 * std::numbers::pi / 180.0);
    truth.translation = Eigen::Vector3d(0.3, -0.2, 0.4);
    truth.scale = 1.25;
    Eigen::Matrix3Xd target = cpd_test::apply(truth, source);
    std::normal_distribution<double> noise(0.0, 0.003);
    for (Eigen::Index i = 0; i < target.size(); ++i) target.data()[i] += noise(rng);
    target = target.rowwise().reverse().eval();

    cadfit::Cpd<cadfit::RigidTransform, cadfit::ExactGauss> exact;
    cadfit::Cpd<cadfit::RigidTransform, cadfit::GridGauss> grid;
    cadfit::Cpd<cadfit::RigidTransform, cadfit::AutoGauss> automatic;
    automatic.gauss.exact_max_pairs = 0;  // no exact shortcut: grid and truncation only
    const auto re = exact.solve(source, exact.prepare(target));
    const auto rg = grid.solve(source, grid.prepare(target));
    const auto ra = automatic.solve(source, automatic.prepare(target));
    INFO("seed " << seed << ": iterations exact " << re.iterations << ", grid " << rg.iterations
                 << ", auto " << ra.iterations);
    REQUIRE(re.status == cadfit::Status::ok);
    REQUIRE(rg.status == cadfit::Status::ok);
    REQUIRE(ra.status == cadfit::Status::ok);
    CHECK(rot_err_deg(re.transform, truth) < 0.1);
    CHECK(rot_err_deg(ra.transform, re.transform) < 1e-3);
    CHECK((ra.transform.translation - re.transform.translation).norm() < 1e-4);
    CHECK(ra.transform.scale == Approx(re.transform.scale).epsilon(1e-5));
    CHECK(rot_err_deg(rg.transform, re.transform) < 1e-2);
    CHECK((rg.transform.translation - re.transform.translation).norm() < 1e-3);
    CHECK(rg.transform.scale == Approx(re.transform.scale).epsilon(1e-4));
  }
}

TEST_CASE("Rigid CPD with scale, AutoGauss, N = 20k noiseless: recovered to 1e-5",
          "[cpd][rigid][grid]") {
  std::mt19937 rng(31);
  const Eigen::Matrix3Xd source = cpd_test::asymmetric_surface(20000, 31);
  cadfit::Similarity3d truth;
  truth.rotation = cpd_test::random_rotation(rng, 70.0 * std::numbers::pi / 180.0);
  truth.translation = Eigen::Vector3d(0.5, 0.2, -0.4);
  truth.scale = 0.8;
  const Eigen::Matrix3Xd target = cpd_test::apply(truth, source).rowwise().reverse();
  cadfit::RigidCpd cpd;  // default back end: AutoGauss
  const auto prepared = cpd.prepare(target);
  const auto r = cpd.solve(source, prepared);
  INFO("iterations " << r.iterations);
  REQUIRE(r.status == cadfit::Status::ok);
  CHECK(rot_err_deg(r.transform, truth) < 1e-5 * 180.0 / std::numbers::pi);
  CHECK((r.transform.translation - truth.translation).norm() < 1e-5);
  CHECK(std::abs(r.transform.scale - truth.scale) < 1e-5);
}
