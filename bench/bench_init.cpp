// Initialisation cost (issue #6): the 24-start scale-ICP of the multi-start driver on a
// 2,000-point partial scan against a 5,000-point model, and retrieval of that scan over a
// library of 15 procedural models of different proportions.
//
// Models: tapered, lopsided UV ellipsoids (semi-axes a, b, c; the x and y radii shrink linearly
// along z and the −x half is flatter, so no rotation maps a model onto itself). The scan: points
// drawn uniformly over one model, the ones facing a viewing direction (a partial view), moved by a
// known similarity (scale 0.8, 35°, a translation). Solver: ScaleIcp, 30 iterations at most,
// default epsilons; starts: the cube group's 24 rotations; threads over starts 1 or 2 (each solve
// is serial). Times: wall ("Time") and whole-process CPU time of all threads ("CPU").
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <numbers>
#include <string>

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/mesh/sample.hpp"
#include "support/meshes.hpp"

namespace {

/// Tapered, lopsided UV ellipsoid: x = a'·(1 − taper·cosθ)·sinθ cosφ, y = b·(1 − taper·cosθ)·sinθ
/// sinφ, z = c·cosθ, with a' = a on the +x side and 0.7·a on the −x side (the taper breaks the
/// half-turns about x and y, the lopsidedness the half-turn about z, so the pose is unique);
/// 2·slices·(stacks − 1) triangles, counter-clockwise seen from outside.
cadfit::TriangleMeshD make_ellipsoid(double a, double b, double c, double taper, int stacks = 24,
                                     int slices = 32) {
  return cadfit_test::make_uv_mesh<double>(stacks, slices, [&](double th, double ph) {
    const double z = c * std::cos(th), shrink = 1.0 - taper * std::cos(th);
    const double ax = std::cos(ph) >= 0.0 ? a : 0.7 * a;
    return Eigen::Vector3d(ax * shrink * std::sin(th) * std::cos(ph),
                           b * shrink * std::sin(th) * std::sin(ph), z);
  });
}

/// Model k of the library (k = 0..14): proportions from squat to elongated.
cadfit::TriangleMeshD library_mesh(int k) {
  const double a = 0.30 + 0.04 * (k % 5);
  const double b = 0.12 + 0.05 * (k / 5);
  const double c = 0.20 + 0.03 * ((k * 2) % 7);
  return make_ellipsoid(a, b, c, 0.3);
}

constexpr int model_count = 15;
constexpr int scan_model = 7;

/// The scan's known pose: T_scan_model.
cadfit::Similarity3d scan_motion() {
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(35.0 * std::numbers::pi / 180.0,
                                 Eigen::Vector3d(0.2, 0.5, 1.0).normalized())
                   .toRotationMatrix();
  T.translation = Eigen::Vector3d(0.5, -0.3, 1.2);
  T.scale = 0.8;
  return T;
}

/// `count` points of `mesh` facing direction `view` (a partial view), mapped by `T`.
Eigen::Matrix3Xd partial_scan(const cadfit::TriangleMeshD& mesh, std::size_t count,
                              const cadfit::Similarity3d& T) {
  const cadfit::CloudD dense = cadfit::sample_mesh_random(mesh, 4 * count, 11);
  const Eigen::Vector3d view = Eigen::Vector3d(1.0, 0.6, 0.4).normalized();
  Eigen::Matrix3Xd scan(3, static_cast<Eigen::Index>(count));
  Eigen::Index k = 0;
  for (std::size_t i = 0; i < dense.size() && k < scan.cols(); ++i)
    if (dense.normal(i).dot(view) > 0.1) scan.col(k++) = T * dense.point(i);
  scan.conservativeResize(3, k);
  return scan;
}

cadfit::ScaleIcp make_solver(double relative_rmse_epsilon = 0.0) {
  cadfit::ScaleIcp icp;
  icp.options.max_iterations = 30;
  icp.options.relative_rmse_epsilon = relative_rmse_epsilon;
  return icp;
}

cadfit::MultiStartOptions start_options(int threads) {
  cadfit::MultiStartOptions o;
  o.threads = threads;
  o.score_epsilon = 0.02;  // scan units (the scan is about 0.6 across; model spacing ~0.01)
  return o;
}

struct InitFixture {
  cadfit::TriangleMeshD mesh = library_mesh(scan_model);
  Eigen::Matrix3Xd model = cadfit::sample_mesh_random(mesh, 5'000, 3).points;
  Eigen::Matrix3Xd scan = partial_scan(mesh, 2'000, scan_motion());
  cadfit::ScaleIcp solver = make_solver();
  cadfit::IcpTarget target = solver.prepare(model);
};
const InitFixture& init_fixture() {
  static const InitFixture f;
  return f;
}

/// Error of T_model_scan against the truth: rotation (degrees) and scale (relative).
void report_fit(benchmark::State& state, const cadfit::Start& best) {
  const cadfit::Similarity3d E = best.result.transform * scan_motion();  // identity when exact
  state.counters["best_score"] = best.score;
  state.counters["rot_err_deg"] = E.rotation_angle() * 180.0 / std::numbers::pi;
  state.counters["scale_err"] = std::abs(E.scale - 1.0);
}

// Args: threads over starts; relative-RMSE stop in units of 1e-6 (0: off, the default; the
// step thresholds stay at 1e-7 either way); halving (1: MultiStartOptions::halving at its
// defaults, 0: every start solved to the end on all points).
void BM_MultiStartScaleIcp(benchmark::State& state) {
  const InitFixture& f = init_fixture();
  auto options = start_options(static_cast<int>(state.range(0)));
  if (state.range(2) != 0) options.halving = cadfit::HalvingSchedule{};
  const cadfit::ScaleIcp solver = make_solver(1e-6 * static_cast<double>(state.range(1)));
  cadfit::MultiStartResult r;
  for (auto _ : state) {
    r = cadfit::multi_start(solver, f.scan, f.target, *f.target.tree, options);
    benchmark::DoNotOptimize(r.starts.data());
  }
  report_fit(state, r.best());
  std::size_t iterations = 0;
  for (const auto& s : r.starts) iterations += static_cast<std::size_t>(s.result.iterations);
  state.counters["starts"] = static_cast<double>(r.starts.size());
  state.counters["icp_iters"] = static_cast<double>(iterations);
  state.counters["scan_points"] = static_cast<double>(f.scan.cols());
}
BENCHMARK(BM_MultiStartScaleIcp)
    ->Args({1, 0, 0})
    ->Args({2, 0, 0})
    ->Args({1, 100, 0})
    ->Args({1, 0, 1})
    ->Args({2, 0, 1})
    ->ArgNames({"threads", "rel_rmse_eps_1e-6", "halving"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

struct RetrievalFixture {
  cadfit::ModelLibrary library;
  Eigen::Matrix3Xd scan;
  RetrievalFixture() {
    for (int k = 0; k < model_count; ++k)
      library.add("model_" + std::to_string(k), library_mesh(k));
    scan = partial_scan(library_mesh(scan_model), 2'000, scan_motion());
  }
};
const RetrievalFixture& retrieval_fixture() {
  static const RetrievalFixture f;
  return f;
}

/// Building the 15-model library (grid sampling to about 3,000 points and a kd-tree each).
void BM_LibraryBuild(benchmark::State& state) {
  for (auto _ : state) {
    cadfit::ModelLibrary lib;
    for (int k = 0; k < model_count; ++k) lib.add("model_" + std::to_string(k), library_mesh(k));
    benchmark::DoNotOptimize(lib.models().data());
  }
}
BENCHMARK(BM_LibraryBuild)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

// Args: threads over starts; halving (as BM_MultiStartScaleIcp's). 15 models × 24 starts.
void BM_Retrieve15(benchmark::State& state) {
  const RetrievalFixture& f = retrieval_fixture();
  const auto solver = make_solver();
  auto options = start_options(static_cast<int>(state.range(0)));
  if (state.range(1) != 0) options.halving = cadfit::HalvingSchedule{};
  std::vector<cadfit::RetrievalEntry> ranking;
  for (auto _ : state) {
    ranking = cadfit::retrieve(f.scan, f.library, solver, options);
    benchmark::DoNotOptimize(ranking.data());
  }
  std::size_t rank = 0;
  while (rank < ranking.size() && ranking[rank].model_index != static_cast<std::size_t>(scan_model))
    ++rank;
  state.counters["true_model_rank"] = static_cast<double>(rank + 1);  // 1 = retrieved correctly
  state.counters["best_score"] = ranking.front().score;
  report_fit(state, ranking[std::min(rank, ranking.size() - 1)].fits.best());
}
BENCHMARK(BM_Retrieve15)
    ->Args({1, 0})
    ->Args({2, 0})
    ->Args({1, 1})
    ->Args({2, 1})
    ->ArgNames({"threads", "halving"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime()
    ->Iterations(1);

}  // namespace

BENCHMARK_MAIN();
