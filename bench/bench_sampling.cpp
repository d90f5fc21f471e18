// Throughput of the mesh samplers and the fit metrics on a procedural UV sphere of 200k
// triangles (no file I/O, so the numbers do not depend on a reader).
#include <cmath>
#include <cstdint>
#include <numbers>

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/metrics/cube_coverage.hpp"
#include "cadfit/metrics/inlier_rate.hpp"
#include "support/meshes.hpp"

namespace {

/// UV sphere of radius 1: 2·slices·(stacks−1) triangles.
cadfit::TriangleMeshD make_sphere(int stacks, int slices) {
  return cadfit_test::make_uv_mesh<double>(stacks, slices, [](double th, double ph) {
    return Eigen::Vector3d(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph), std::cos(th));
  });
}

const cadfit::TriangleMeshD& sphere() {
  static const cadfit::TriangleMeshD m = make_sphere(251, 400);  // 200,000 triangles
  return m;
}

void BM_SampleMeshGrid(benchmark::State& state) {
  const double d = 1.0 / static_cast<double>(state.range(0));
  cadfit::GridSampleOptions o;
  o.merge_fraction = state.range(1) ? 1e-3 : 0.0;
  std::size_t points = 0;
  for (auto _ : state) {
    const cadfit::CloudD c = cadfit::sample_mesh_grid(sphere(), d, o);
    points = c.size();
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["points"] = static_cast<double>(points);
  state.counters["points_per_s"] = benchmark::Counter(
      static_cast<double>(points), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_SampleMeshGrid)
    ->Args({100, 1})
    ->Args({300, 1})
    ->Args({300, 0})
    ->Unit(benchmark::kMillisecond);

void BM_SampleMeshRandom(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  for (auto _ : state) {
    const cadfit::CloudD c = cadfit::sample_mesh_random(sphere(), n, 42);
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["points_per_s"] =
      benchmark::Counter(static_cast<double>(n), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_SampleMeshRandom)->Arg(1'000'000)->Unit(benchmark::kMillisecond);

struct MetricFixture {
  cadfit::CloudD model = cadfit::sample_mesh_grid(sphere(), 1.0 / 150);  // ~240k points
  cadfit::KdTree<double> tree{model.points};
  Eigen::Matrix3Xd scan;
  cadfit::Similarity3d T;
  MetricFixture() {
    T.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()).toRotationMatrix();
    T.translation = Eigen::Vector3d(0.1, -0.2, 1.5);
    T.scale = 1.2;
    const cadfit::CloudD s = cadfit::sample_mesh_random(sphere(), 100'000, 7);
    scan.resize(3, static_cast<Eigen::Index>(s.size()));
    for (std::size_t i = 0; i < s.size(); ++i)
      scan.col(static_cast<Eigen::Index>(i)) = T * s.point(i);
  }
};
const MetricFixture& metric_fixture() {
  static const MetricFixture f;
  return f;
}

void BM_InlierScore(benchmark::State& state) {
  const MetricFixture& f = metric_fixture();
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::inlier_score(f.scan, f.tree, f.T, 0.01));
  state.counters["scan_points_per_s"] = benchmark::Counter(
      static_cast<double>(f.scan.cols()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_InlierScore)->Unit(benchmark::kMillisecond);

void BM_CubeCoverage(benchmark::State& state) {
  const MetricFixture& f = metric_fixture();
  cadfit::CoverageOptions o;
  o.cube_edge = 0.1;
  o.support_distance = 0.01;
  o.min_support = 3;
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::cube_coverage(f.scan, f.tree, f.T, o));
  state.counters["scan_points_per_s"] = benchmark::Counter(
      static_cast<double>(f.scan.cols()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_CubeCoverage)->Unit(benchmark::kMillisecond);

void BM_ScanSpacing(benchmark::State& state) {
  const MetricFixture& f = metric_fixture();
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::scan_spacing(f.scan));
}
BENCHMARK(BM_ScanSpacing)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
