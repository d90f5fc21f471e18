// Gauss-transform back ends of CPD: the E1 oracle (gadomski/cpd on Myronenko's fish and face),
// brute-force definitions, exact vs truncated agreement, stability for tiny σ², thread
// invariance.
#include <cmath>
#include <limits>
#include <numbers>
#include <random>

#include <Eigen/Core>

#include "cadfit/cpd/cpd.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/truncated_gauss.hpp"
#include "cpd_test_util.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

/// The definitions of ORACLES.md E1 evaluated literally (M×N matrix; test sizes only).
struct BruteTerms {
  Eigen::VectorXd P1, Pt1;
  Eigen::Matrix3Xd PX;
  double sum_log_s = 0.0;
  Eigen::MatrixXd post;  // M×N posteriors
};

BruteTerms brute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c) {
  const Eigen::Index n = X.cols(), m = Y.cols();
  BruteTerms b;
  b.post.resize(m, n);
  for (Eigen::Index j = 0; j < n; ++j) {
    double s = c;
    for (Eigen::Index i = 0; i < m; ++i) {
      b.post(i, j) = std::exp(-(X.col(j) - Y.col(i)).squaredNorm() / (2 * sigma2));
      s += b.post(i, j);
    }
    b.post.col(j) /= s;
    b.sum_log_s += std::log(s);
  }
  b.P1 = b.post.rowwise().sum();
  b.Pt1 = b.post.colwise().sum().transpose();
  b.PX = X * b.post.transpose();
  return b;
}

double outlier_constant(double w, double m, double n, double sigma2, double dim) {
  return w * m * std::pow(2 * std::numbers::pi * sigma2, dim / 2) / ((1 - w) * n);
}

}  // namespace

TEST_CASE("E1: exact Gauss transform on fish matches gadomski/cpd", "[cpd][gauss][oracle]") {
  CADFIT_REQUIRE_DATA(fx, "cpd/fish.csv");
  CADFIT_REQUIRE_DATA(fy, "cpd/fish_distorted.csv");
  CADFIT_REQUIRE_DATA(fc, "cpd/fish_correspondence.csv");
  const Eigen::Matrix3Xd X = cpd_test::read_csv(fx.string());
  const Eigen::Matrix3Xd Y = cpd_test::read_csv(fy.string());
  REQUIRE(X.cols() == 91);
  REQUIRE(Y.cols() == 91);
  const double c = outlier_constant(0.1, 91, 91, 1.0, 2.0);  // the data are 2-D: D = 2
  cadfit::GaussTerms t;
  cadfit::ExactGauss{}.compute(X, Y, 1.0, c, t);
  CHECK(t.P1(0) == Approx(0.6850).margin(1e-4));
  CHECK(t.P1(90) == Approx(1.0689).margin(1e-4));
  CHECK(t.Pt1(0) == Approx(0.9882).margin(1e-4));
  CHECK(t.Pt1(90) == Approx(0.9869).margin(1e-4));
  CHECK(t.PX(0, 0) == Approx(-0.2625).margin(1e-4));
  CHECK(t.PX(1, 90) == Approx(-0.3164).margin(1e-4));
  const double L = -t.sum_log_s + 2.0 * 91 * std::log(1.0) / 2;
  CHECK(L == Approx(-338.4930).margin(1e-3));
  CHECK(t.Np == Approx(t.P1.sum()).epsilon(1e-12));

  // Correspondence: per moving point, the fixed point with the largest posterior.
  const auto expected = cpd_test::read_ints(fc.string());
  REQUIRE(expected.size() == 91);
  const BruteTerms b = brute(X, Y, 1.0, c);
  int mismatches = 0;
  for (Eigen::Index i = 0; i < 91; ++i) {
    Eigen::Index arg = 0;
    b.post.row(i).maxCoeff(&arg);
    if (arg != expected[static_cast<std::size_t>(i)]) ++mismatches;
  }
  CHECK(mismatches == 0);
  // The back end's P1/Pt1/PX equal the literal definitions.
  CHECK((t.P1 - b.P1).cwiseAbs().maxCoeff() < 1e-12);
  CHECK((t.Pt1 - b.Pt1).cwiseAbs().maxCoeff() < 1e-12);
  CHECK((t.PX - b.PX).cwiseAbs().maxCoeff() < 1e-12);
}

TEST_CASE("E1: exact Gauss transform on face matches gadomski/cpd", "[cpd][gauss][oracle]") {
  CADFIT_REQUIRE_DATA(fx, "cpd/face.csv");
  CADFIT_REQUIRE_DATA(fy, "cpd/face_distorted.csv");
  const Eigen::Matrix3Xd X = cpd_test::read_csv(fx.string());
  const Eigen::Matrix3Xd Y = cpd_test::read_csv(fy.string());
  REQUIRE(X.cols() == 392);
  REQUIRE(Y.cols() == 392);
  const double c = outlier_constant(0.1, 392, 392, 1.0, 3.0);
  cadfit::GaussTerms t;
  cadfit::ExactGauss{}.compute(X, Y, 1.0, c, t);
  CHECK(t.P1(0) == Approx(0.6171).margin(1e-4));
  CHECK(t.P1(391) == Approx(0.4869).margin(1e-4));
  CHECK(t.Pt1(0) == Approx(0.9850).margin(1e-4));
  CHECK(t.Pt1(391) == Approx(0.9823).margin(1e-4));
  CHECK(t.PX(0, 0) == Approx(-0.2361).margin(1e-4));
  CHECK(t.PX(2, 391) == Approx(-0.0271).margin(1e-4));
  CHECK(-t.sum_log_s == Approx(-2039.7).margin(0.1));
}

TEST_CASE("Exact Gauss equals the definitions and survives tiny sigma^2", "[cpd][gauss]") {
  const Eigen::Matrix3Xd X = cpd_test::asymmetric_surface(300, 1);
  Eigen::Matrix3Xd Y = cpd_test::asymmetric_surface(200, 2);
  for (const double sigma2 : {0.5, 0.01, 1e-3}) {
    const double c = outlier_constant(0.2, 200, 300, sigma2, 3.0);
    cadfit::GaussTerms t;
    cadfit::ExactGauss{}.compute(X, Y, sigma2, c, t);
    const BruteTerms b = brute(X, Y, sigma2, c);
    CHECK((t.P1 - b.P1).cwiseAbs().maxCoeff() < 1e-10);
    CHECK((t.Pt1 - b.Pt1).cwiseAbs().maxCoeff() < 1e-12);
    CHECK((t.PX - b.PX).cwiseAbs().maxCoeff() < 1e-10);
    CHECK(t.sum_log_s == Approx(b.sum_log_s).epsilon(1e-12));
  }
  // σ² so small that every kernel underflows in double: the literal formula gives 0/0, the
  // stabilised one keeps the nearest-point posteriors and a finite log-likelihood.
  const double sigma2 = 1e-8;
  for (const double w : {0.0, 1e-3}) {
    cadfit::GaussTerms t;
    const double c = outlier_constant(w, 200, 300, sigma2, 3.0);
    cadfit::ExactGauss{}.compute(X, Y, sigma2, c, t);
    REQUIRE(t.P1.allFinite());
    REQUIRE(t.PX.allFinite());
    REQUIRE(std::isfinite(t.sum_log_s));
    if (w == 0.0) {
      // Every fixed point gives its whole mass to its nearest moving point.
      CHECK(t.Np == Approx(300.0).epsilon(1e-12));
      CHECK(t.Pt1.minCoeff() == Approx(1.0).epsilon(1e-12));
    } else {
      // c = w/(1−w)·M/N·(2πσ²)^{3/2} ≈ 1e-14 beats exp(−d²/2σ²) for every pair farther than about
      // √(2σ²·32) ≈ 8e-4: all posteriors are outliers, and they are finite.
      CHECK(t.Pt1.maxCoeff() <= 1.0);
      CHECK(t.Pt1.minCoeff() >= 0.0);
    }
  }
}

TEST_CASE("Truncated Gauss agrees with exact within its stated bound", "[cpd][gauss]") {
  const Eigen::Matrix3Xd X = cpd_test::asymmetric_surface(3000, 3);
  const Eigen::Matrix3Xd Y = cpd_test::asymmetric_surface(2500, 4);
  for (const double k : {4.0, 5.0, 6.0}) {
    for (const double sigma2 : {1e-2, 1e-3, 1e-4}) {
      const double c = outlier_constant(0.1, 2500, 3000, sigma2, 3.0);
      cadfit::GaussTerms e, t;
      cadfit::ExactGauss{}.compute(X, Y, sigma2, c, e);
      cadfit::TruncatedGauss tg;
      tg.cutoff_sigmas = k;
      tg.compute(X, Y, sigma2, c, t);
      // Stated bound (truncated_gauss.hpp): dropped kernels are below ε = exp(−k²/2) times the
      // largest kept one, so normalised quantities are off by at most ε·max(M, N).
      const double eps = std::exp(-k * k / 2);
      const double bound = eps * 3000;
      const double rel_p1 = (e.P1 - t.P1).cwiseAbs().maxCoeff() / e.P1.cwiseAbs().maxCoeff();
      const double rel_pt1 = (e.Pt1 - t.Pt1).cwiseAbs().maxCoeff();
      const double rel_px = (e.PX - t.PX).cwiseAbs().maxCoeff() / e.PX.cwiseAbs().maxCoeff();
      INFO("k = " << k << ", sigma2 = " << sigma2 << ", bound " << bound);
      CHECK(rel_p1 <= bound);
      CHECK(rel_pt1 <= bound);
      CHECK(rel_px <= bound);
      CHECK(std::abs(e.sum_log_s - t.sum_log_s) <= bound * 3000);
      CHECK(t.pairs_evaluated < e.pairs_evaluated);
    }
  }
}

TEST_CASE("Auto Gauss picks exact for small problems and truncated for small sigma",
          "[cpd][gauss]") {
  const Eigen::Matrix3Xd X = cpd_test::asymmetric_surface(3000, 5);
  const Eigen::Matrix3Xd Y = cpd_test::asymmetric_surface(3000, 6);
  cadfit::AutoGauss g;
  g.use_grid =
      false;  // the choice between the two accurate branches (the grid: test_cpd_grid_gauss.cpp)
  CHECK(g.uses_exact(X, Y, 1.0));
  CHECK_FALSE(g.uses_exact(X, Y, 1e-4));
  g.exact_max_pairs = 1e8;
  CHECK(g.uses_exact(X, Y, 1e-4));
}

TEST_CASE("Gauss back ends are bit-identical for any thread count", "[cpd][gauss]") {
#ifdef _OPENMP
  const Eigen::Matrix3Xd X = cpd_test::asymmetric_surface(5000, 7);
  const Eigen::Matrix3Xd Y = cpd_test::asymmetric_surface(4000, 8);
  const int saved = omp_get_max_threads();
  cadfit::GaussTerms a, b, c, d;
  omp_set_num_threads(1);
  cadfit::ExactGauss{}.compute(X, Y, 1e-2, 1e-3, a);
  cadfit::TruncatedGauss{}.compute(X, Y, 1e-3, 1e-3, c);
  omp_set_num_threads(3);
  cadfit::ExactGauss{}.compute(X, Y, 1e-2, 1e-3, b);
  cadfit::TruncatedGauss{}.compute(X, Y, 1e-3, 1e-3, d);
  omp_set_num_threads(saved);
  CHECK((a.P1.array() == b.P1.array()).all());
  CHECK((a.PX.array() == b.PX.array()).all());
  CHECK(a.sum_log_s == b.sum_log_s);
  CHECK((c.P1.array() == d.P1.array()).all());
  CHECK((c.PX.array() == d.PX.array()).all());
  CHECK(c.sum_log_s == d.sum_log_s);
  CHECK((a.Pt1.array() == b.Pt1.array()).all());
  CHECK((c.Pt1.array() == d.Pt1.array()).all());
  CHECK(a.pairs_evaluated == b.pairs_evaluated);
  CHECK(c.pairs_evaluated == d.pairs_evaluated);
  CHECK(c.pairs_evaluated > 0);
#else
  WARN("built without OpenMP: thread invariance is trivially true");
#endif
}
