// Rigid CPD with scale: time per E-step (one Gauss transform) and per full solve for
// M = N = 1k ... 100k, each back end (exact, truncated, grid, auto), 1 and 2 threads; the
// full-solve counters report the iterations and the error against the known similarity.
// Reference (gadomski/cpd, 1 thread, w = 0.1, tol 1e-5): 0.31 s at 1k, 1.5 s at 2k, 10 s at 5k,
// 44 s at 10k. Run with --benchmark_repetitions=3 --benchmark_report_aggregates_only=true.
// Skipped because they would take minutes: exact beyond 20k (E-step) / 5k (solve); truncated
// at wide σ beyond 20k and solves beyond 5k (their first iterations are O(M·N)); grid solves
// beyond 5k (GridGauss alone falls back on the exact sum once σ is small).
#include <benchmark/benchmark.h>

#include <cmath>
#include <numbers>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cpd/cpd.hpp"
#include "cadfit/cpd/grid_gauss.hpp"

#ifdef _OPENMP
#include <omp.h>
#endif

namespace {

Eigen::Matrix3Xd surface(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-1.0, 1.4), uy(-0.8, 1.0);
  Eigen::Matrix3Xd m(3, count);
  for (int i = 0; i < count; ++i) {
    const double x = ux(rng), y = uy(rng);
    m.col(i) << x, y, 0.35 * x * x + 0.25 * x * y - 0.2 * y * y * y + 0.15 * std::sin(2.5 * x);
  }
  return m;
}

cadfit::Similarity3d truth() {
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(0.5, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
  T.translation = Eigen::Vector3d(0.2, -0.1, 0.3);
  T.scale = 1.3;
  return T;
}

void set_threads(int t) {
#ifdef _OPENMP
  omp_set_num_threads(t);
#else
  (void)t;
#endif
}

template <class Gauss>
void BM_Estep(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  set_threads(static_cast<int>(st.range(1)));
  const double sigma2 = static_cast<double>(st.range(2)) * 1e-4;  // normalised units
  const Eigen::Matrix3Xd X = surface(n, 1) / 0.9;
  const Eigen::Matrix3Xd Y = surface(n, 2) / 0.9;
  cadfit::GaussTerms terms;
  const Gauss g{};
  for (auto _ : st) {
    g.compute(X, Y, sigma2, 1e-3, terms);
    benchmark::DoNotOptimize(terms.sum_log_s);
  }
  st.counters["pairs"] = static_cast<double>(terms.pairs_evaluated);
  st.counters["branch"] = terms.branch;  // AutoGauss: 0 exact, 1 grid, 2 truncated
  set_threads(2);
}

// The RGB-D pipeline's shape (fit/detection.hpp, cadfit-demo): the model is the fixed set (N =
// 300-2,000 grid samples), the 100-point scan cloud moves; one thread.
template <class Gauss>
void BM_EstepDetection(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  set_threads(1);
  const double sigma2 = static_cast<double>(st.range(1)) * 1e-3;  // normalised units
  const Eigen::Matrix3Xd X = surface(n, 1) / 0.9;
  const Eigen::Matrix3Xd Y = surface(100, 2) / 0.9;
  cadfit::GaussTerms terms;
  const Gauss g{};
  for (auto _ : st) {
    g.compute(X, Y, sigma2, 1e-1, terms);
    benchmark::DoNotOptimize(terms.sum_log_s);
  }
  st.counters["branch"] = terms.branch;  // AutoGauss: 0 exact, 1 grid, 2 truncated
  set_threads(2);
}

/// `GridGauss` with quadratic splines (27 taps per point instead of the cubic's 64).
struct QuadraticGridGauss {
  cadfit::GridGauss grid{.degree = 2};
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               cadfit::GaussTerms& terms) const {
    grid.compute(X, Y, sigma2, c, terms);
  }
};

/// `AutoGauss` with the crossover it had before the detection-shape measurements (every
/// M·N ≤ 1e5 exact, 1,500 ns per truncated query whatever M), for before/after in one run.
struct AutoGaussBefore {
  cadfit::AutoGauss automatic{
      .exact_max_pairs = 1.0e5, .cost_truncated_query = 1500.0, .cost_truncated_level = 0.0};
  void compute(const Eigen::Matrix3Xd& X, const Eigen::Matrix3Xd& Y, double sigma2, double c,
               cadfit::GaussTerms& terms) const {
    automatic.compute(X, Y, sigma2, c, terms);
  }
};

template <class Gauss>
void BM_Solve(benchmark::State& st) {
  const int n = static_cast<int>(st.range(0));
  set_threads(static_cast<int>(st.range(1)));
  const Eigen::Matrix3Xd src = surface(n, 3);
  const cadfit::Similarity3d T = truth();
  Eigen::Matrix3Xd tgt = (T.scale * T.rotation) * src;
  tgt.colwise() += T.translation;
  cadfit::Cpd<cadfit::RigidTransform, Gauss> cpd;
  cpd.options.w = 0.1;
  cpd.options.tolerance = 1e-5;
  const auto prepared = cpd.prepare(tgt);
  cadfit::Result r;
  for (auto _ : st) {
    r = cpd.solve(src, prepared);
    benchmark::DoNotOptimize(r.rmse);
  }
  st.counters["iterations"] = r.iterations;
  st.counters["rot_err_deg"] =
      cadfit::rotation_distance(r.transform.rotation, T.rotation) * 180 / std::numbers::pi;
  st.counters["t_err"] = (r.transform.translation - T.translation).norm();
  st.counters["s_err"] = std::abs(r.transform.scale - T.scale);
  set_threads(2);
}

// E-step alone: σ² = 1e-2 (early, wide: arg 100), 1e-3 (arg 10) and 1e-4 (late, narrow: arg 1)
// in normalised units (the sets' RMS radius is about 1).
BENCHMARK_TEMPLATE(BM_Estep, cadfit::ExactGauss)
    ->ArgsProduct({{1000, 5000, 20000}, {1, 2}, {100, 1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Estep, cadfit::TruncatedGauss)
    ->ArgsProduct({{1000, 5000, 20000}, {1, 2}, {100}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Estep, cadfit::TruncatedGauss)
    ->ArgsProduct({{1000, 5000, 20000, 100000}, {1, 2}, {1}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Estep, cadfit::GridGauss)
    ->ArgsProduct({{1000, 5000, 20000, 100000}, {1, 2}, {100, 10}})
    ->Unit(benchmark::kMillisecond);
BENCHMARK_TEMPLATE(BM_Estep, cadfit::AutoGauss)
    ->ArgsProduct({{1000, 5000, 20000, 100000}, {1, 2}, {100, 10, 1}})
    ->Unit(benchmark::kMillisecond);
// The detection shape: N model points against the 100-point scan, σ² = 0.5 ... 0.01 (arg
// 500 ... 10, ×1e-3; cadfit-demo's CPD E-steps: 5% below 0.03, median 0.066, 95% below 0.67).
BENCHMARK_TEMPLATE(BM_EstepDetection, cadfit::ExactGauss)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_EstepDetection, cadfit::TruncatedGauss)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_EstepDetection, cadfit::GridGauss)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_EstepDetection, QuadraticGridGauss)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_EstepDetection, cadfit::AutoGauss)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
BENCHMARK_TEMPLATE(BM_EstepDetection, AutoGaussBefore)
    ->ArgsProduct({{300, 800, 1600}, {500, 120, 30, 10}})
    ->Unit(benchmark::kMicrosecond);
// Full rigid solves with scale.
BENCHMARK_TEMPLATE(BM_Solve, cadfit::ExactGauss)
    ->ArgsProduct({{1000, 5000}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK_TEMPLATE(BM_Solve, cadfit::TruncatedGauss)
    ->ArgsProduct({{1000, 5000}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK_TEMPLATE(BM_Solve, cadfit::GridGauss)
    ->ArgsProduct({{1000, 5000}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);
BENCHMARK_TEMPLATE(BM_Solve, cadfit::AutoGauss)
    ->ArgsProduct({{1000, 5000, 20000, 100000}, {1, 2}})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
