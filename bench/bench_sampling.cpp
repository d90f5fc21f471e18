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

namespace {

/// UV sphere of radius 1: 2·slices·(stacks−1) triangles.
cadfit::TriangleMeshD make_sphere(int stacks, int slices) {
  cadfit::TriangleMeshD m;
  const int rings = stacks - 1;
  m.vertices.resize(3, 2 + rings * slices);
  m.vertices.col(0) << 0, 0, 1;
  m.vertices.col(1) << 0, 0, -1;
  for (int k = 0; k < rings; ++k)
    for (int s = 0; s < slices; ++s) {
      const double th = std::numbers::pi * (k + 1) / stacks,
                   ph = 2.0 * std::numbers::pi * s / slices;
      m.vertices.col(2 + k * slices + s) << std::sin(th) * std::cos(ph),
          std::sin(th) * std::sin(ph), std::cos(th);
    }
  const auto v = [&](int k, int s) {
    return static_cast<std::uint32_t>(2 + k * slices + (s % slices));
  };
  m.triangles.resize(3, 2 * slices * rings);
  int t = 0;
  for (int s = 0; s < slices; ++s) {
    m.triangles.col(t++) << 0, v(0, s), v(0, s + 1);
    m.triangles.col(t++) << 1, v(rings - 1, s + 1), v(rings - 1, s);
  }
  for (int k = 0; k + 1 < rings; ++k)
    for (int s = 0; s < slices; ++s) {
      m.triangles.col(t++) << v(k, s), v(k + 1, s), v(k + 1, s + 1);
      m.triangles.col(t++) << v(k, s), v(k + 1, s + 1), v(k, s + 1);
    }
  return m;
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
