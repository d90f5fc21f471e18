// cadfit beside PCL and Open3D on the same problems, in one process (issue 17; CMake option
// CADFIT_BENCH_PEERS, off by default and not in CI; cmake/bench_peers.sh configures, builds and
// runs it). Every library gets the same input points, the same start, the same correspondence
// gate and exactly 30 iterations (all stopping tests switched off), and the timed call includes
// what the library builds itself: the target's kd-tree, and for point-to-plane the target normals
// (k = 10 nearest neighbours in all three).
//
// Problems:
//   scans  the Stanford scan pair bun045 -> bun000 (40,097 -> 40,256 points), started 10 degrees
//          (seeded random axis) and 1 cm off the bun.conf truth (bench_icp's start 0), gate 5 mm.
//   200k   200,000 points drawn uniformly over the bunny's mesh (bun_zipper.ply, seed 1); source =
//          target under a known motion (10 degrees, 2 cm; for scale-ICP also scale 1.2), start at
//          the identity, gate 1 m (no point is farther).
//          Open3D's search is a hybrid (radius = gate, 1 neighbour): measured 2026-12-17, its
//          200k rows cost 5-8x the CPU per point of its scans rows (cadfit's: 1.8x), so part of
//          the 200k ratios may be the 1 m gate rather than the cloud size (not separated yet).
// Cases (Args: problem 0 = scans, 1 = 200k; threads):
//   BM_P2P<lib>, BM_P2Plane<lib>    point-to-point / point-to-plane ICP
//                                   (PCL IterativeClosestPoint / IterativeClosestPointWithNormals,
//                                   Open3D RegistrationICP with PointToPoint / PointToPlane)
//   BM_ScaleIcp<lib>/200k           scale-ICP (Open3D PointToPoint(with_scaling = true), PCL's
//                                   TransformationEstimationSVDScale)
//   BM_Sample<lib>                  200,000 points uniformly on bun_zipper.ply (cadfit
//                                   sample_mesh_random, Open3D SamplePointsUniformly with the
//                                   triangle normals, which Open3D computes once beforehand)
//   BM_ReadPly<lib>/file            bun000.ply (ascii) and a generated 200k-point binary PLY with
//                                   normals (PCL into PointNormal, Open3D and cadfit with normals)
//                                   (PCL reads bun000's range_grid too: an organized cloud of
//                                   512 x 400 = 204,800 points, NaN where the scanner saw nothing)
// Counters: deg / mm = rotation / translation error of the result against the truth, so the rows
// show that each library solved the same problem; ran_all (PCL) = 1 when the 30 iterations ran.
// Threads: cadfit::set_threads(t) sets OpenMP's default team, which Open3D's parallel loops use
// too; cadfit's solvers get OpenMP{t}; PCL's ICP is serial, its normal estimation gets t
// threads (NormalEstimationOMP), but PCL's rows run at 1 thread only (its ICP loop is serial).
// Precision: cadfit and Open3D in double, PCL in float.
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <memory>
#include <numbers>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/sample.hpp"
#include "random_cloud_file.hpp"
#include "support/bun_conf.hpp"

#if CADFIT_PEERS_OPEN3D
#include <open3d/geometry/KDTreeSearchParam.h>
#include <open3d/geometry/PointCloud.h>
#include <open3d/geometry/TriangleMesh.h>
#include <open3d/io/PointCloudIO.h>
#include <open3d/io/TriangleMeshIO.h>
#include <open3d/pipelines/registration/Registration.h>
#include <open3d/pipelines/registration/TransformationEstimation.h>
#endif
#if CADFIT_PEERS_PCL
#include <pcl/common/io.h>
#include <pcl/console/print.h>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/io/ply_io.h>
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#include <pcl/registration/transformation_estimation_svd_scale.h>
#endif

namespace {

namespace fs = std::filesystem;
const fs::path data_dir = CADFIT_DATA_DIR;
const fs::path bunny_mesh = data_dir / "stanford_bunny/reconstruction/bun_zipper.ply";
const fs::path scans_dir = data_dir / "stanford_bunny/scans";
constexpr int iterations = 30;

/// One registration problem: source, target, start, gate and the truth T_target_source.
struct Problem {
  Eigen::Matrix3Xd source, target;
  cadfit::Similarity3d start, truth;
  double gate = 0.0;
};

cadfit::Similarity3d conf_pose(const std::string& file) {
  const auto p = cadfit_test::bun_conf_pose(scans_dir / "bun.conf", file);
  if (!p) throw std::runtime_error("bench_peers: no pose for " + file + " in bun.conf");
  return *p;
}

Problem make_scans() {
  Problem p;
  p.source = cadfit::read_cloud<double>(scans_dir / "bun045.ply").points;
  p.target = cadfit::read_cloud<double>(scans_dir / "bun000.ply").points;
  p.truth = conf_pose("bun000.ply").inverse() * conf_pose("bun045.ply");
  std::mt19937_64 rng(42);  // bench_icp's (and tests/icp_oracles') start 0
  std::normal_distribution<double> g;
  const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
  p.start =
      cadfit::Similarity3d::rigid(
          Eigen::AngleAxisd(10.0 * std::numbers::pi / 180.0, axis).toRotationMatrix(), 0.01 * dir) *
      p.truth;
  p.gate = 0.005;
  return p;
}

/// source = M · target, so the truth T_target_source is M⁻¹.
Problem make_200k(double scale) {
  Problem p;
  p.target = cadfit::sample_mesh_random(cadfit::read_mesh<double>(bunny_mesh), 200'000, 1).points;
  cadfit::Similarity3d M;
  M.rotation = Eigen::AngleAxisd(10.0 * std::numbers::pi / 180.0,
                                 Eigen::Vector3d(0.3, 1.0, 0.2).normalized())
                   .toRotationMatrix();
  M.translation = 0.02 * Eigen::Vector3d(1.0, -1.0, 0.5).normalized();
  M.scale = scale;
  p.source.resize(3, p.target.cols());
  for (Eigen::Index i = 0; i < p.target.cols(); ++i)
    p.source.col(i) = M * Eigen::Vector3d(p.target.col(i));
  p.truth = M.inverse();
  p.gate = 1.0;
  return p;
}

const Problem& problem(long which, bool scaled = false) {
  static const Problem scans = make_scans(), rigid = make_200k(1.0), with_scale = make_200k(1.2);
  if (scaled) return with_scale;
  return which == 0 ? scans : rigid;
}

Eigen::Matrix4d matrix_of(const cadfit::Similarity3d& T) {
  Eigen::Matrix4d m = Eigen::Matrix4d::Identity();
  m.topLeftCorner<3, 3>() = T.scale * T.rotation;
  m.topRightCorner<3, 1>() = T.translation;
  return m;
}

/// Rotation (degrees), translation (mm) and relative scale error of a 4x4 result.
void report(benchmark::State& state, const Problem& p, const Eigen::Matrix4d& m) {
  const Eigen::Matrix3d A = m.topLeftCorner<3, 3>();
  const double s = std::cbrt(A.determinant());
  const Eigen::Matrix3d R = A / s;
  state.counters["deg"] = cadfit::rotation_distance(R, p.truth.rotation) * 180.0 / std::numbers::pi;
  state.counters["mm"] = (m.topRightCorner<3, 1>() - p.truth.translation).norm() * 1000.0;
  state.counters["scale_err"] = std::abs(s / p.truth.scale - 1.0);
}

void args_problems(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{0, 1}, {1, 2}})->ArgNames({"problem", "threads"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
void args_threads(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{1, 2}})->ArgNames({"threads"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
void args_files(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{0, 1}})->ArgNames({"file"});  // single-threaded readers
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}

// ---------------------------------------------------------------------------------------------
// cadfit

template <class Estimator>
cadfit::Icp<Estimator, cadfit::KdTreeMatcher, cadfit::MaxDistance, cadfit::OpenMP> cadfit_icp(
    const Problem& p, int threads) {
  cadfit::Icp<Estimator, cadfit::KdTreeMatcher, cadfit::MaxDistance, cadfit::OpenMP> icp;
  icp.options.max_iterations = iterations;
  icp.options.max_correspondence_distance = p.gate;
  icp.options.convergence = {0.0, 0.0, 0.0, 0.0, 1};  // zero tolerances: all 30 iterations run
  icp.parallel.thread_count = threads;
  return icp;
}

template <class Estimator>
void run_cadfit(benchmark::State& state, const Problem& p) {
  const int threads = static_cast<int>(state.range(1));
  cadfit::set_threads(threads);
  const auto icp = cadfit_icp<Estimator>(p, threads);
  cadfit::Result r;
  for (auto _ : state) {
    r = icp.align(p.source, p.target, p.start);  // prepare (kd-tree, normals) + 30 iterations
    benchmark::DoNotOptimize(r.rmse);
  }
  report(state, p, matrix_of(r.transform));
  state.counters["iters"] = r.iterations;
}

void BM_P2P_cadfit(benchmark::State& s) {
  run_cadfit<cadfit::PointToPoint>(s, problem(s.range(0)));
}
void BM_P2Plane_cadfit(benchmark::State& s) {
  run_cadfit<cadfit::PointToPlane>(s, problem(s.range(0)));
}
void BM_ScaleIcp_cadfit(benchmark::State& s) {
  run_cadfit<cadfit::ScaledPointToPoint>(s, problem(1, true));
}
BENCHMARK(BM_P2P_cadfit)->Apply(args_problems);
BENCHMARK(BM_P2Plane_cadfit)->Apply(args_problems);
BENCHMARK(BM_ScaleIcp_cadfit)
    ->ArgsProduct({{1}, {1, 2}})
    ->ArgNames({"problem", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

void BM_Sample_cadfit(benchmark::State& state) {
  cadfit::set_threads(static_cast<int>(state.range(0)));
  const cadfit::TriangleMeshD mesh = cadfit::read_mesh<double>(bunny_mesh);
  for (auto _ : state) {
    const cadfit::CloudD c = cadfit::sample_mesh_random(mesh, 200'000, 42);
    benchmark::DoNotOptimize(c.points.data());
  }
}
BENCHMARK(BM_Sample_cadfit)->Apply(args_threads);

/// bun000.ply (0) or a generated 200k binary PLY with float normals (1).
const fs::path& ply_file(long which) {
  static const fs::path scan = scans_dir / "bun000.ply";
  static const fs::path generated = cadfit_bench::write_random_cloud(
      "cadfit_bench_peers_200k_binary.ply", 200'000, 5, 0.5f, cadfit::Encoding::binary);
  return which == 0 ? scan : generated;
}

void BM_ReadPly_cadfit(benchmark::State& state) {
  const fs::path& path = ply_file(state.range(0));
  std::size_t n = 0;
  for (auto _ : state) {
    const auto c = cadfit::read_cloud<float>(path);
    n = c.size();
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["points"] = static_cast<double>(n);
}
BENCHMARK(BM_ReadPly_cadfit)->Apply(args_files);

// ---------------------------------------------------------------------------------------------
// Open3D

#if CADFIT_PEERS_OPEN3D
namespace o3 = open3d;
namespace o3r = open3d::pipelines::registration;

o3::geometry::PointCloud o3_cloud(const Eigen::Matrix3Xd& p) {
  o3::geometry::PointCloud c;
  c.points_.resize(static_cast<std::size_t>(p.cols()));
  for (Eigen::Index i = 0; i < p.cols(); ++i) c.points_[static_cast<std::size_t>(i)] = p.col(i);
  return c;
}

void run_open3d(benchmark::State& state, const Problem& p, bool plane, bool scaling) {
  cadfit::set_threads(static_cast<int>(state.range(1)));
  const o3::geometry::PointCloud source = o3_cloud(p.source), target0 = o3_cloud(p.target);
  const o3r::ICPConvergenceCriteria criteria(0.0, 0.0, iterations);  // never stops early
  o3r::RegistrationResult r;
  for (auto _ : state) {
    if (plane) {
      o3::geometry::PointCloud target = target0;  // copy: 0.2 ms for 200k, outside neither
      target.EstimateNormals(o3::geometry::KDTreeSearchParamKNN(10));
      r = o3r::RegistrationICP(source, target, p.gate, matrix_of(p.start),
                               o3r::TransformationEstimationPointToPlane(), criteria);
    } else {
      r = o3r::RegistrationICP(source, target0, p.gate, matrix_of(p.start),
                               o3r::TransformationEstimationPointToPoint(scaling), criteria);
    }
    benchmark::DoNotOptimize(r.inlier_rmse_);
  }
  report(state, p, r.transformation_);
}

void BM_P2P_open3d(benchmark::State& s) {
  run_open3d(s, problem(s.range(0)), false, false);
}
void BM_P2Plane_open3d(benchmark::State& s) {
  run_open3d(s, problem(s.range(0)), true, false);
}
void BM_ScaleIcp_open3d(benchmark::State& s) {
  run_open3d(s, problem(1, true), false, true);
}
BENCHMARK(BM_P2P_open3d)->Apply(args_problems);
BENCHMARK(BM_P2Plane_open3d)->Apply(args_problems);
BENCHMARK(BM_ScaleIcp_open3d)
    ->ArgsProduct({{1}, {1, 2}})
    ->ArgNames({"problem", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

void BM_Sample_open3d(benchmark::State& state) {
  cadfit::set_threads(static_cast<int>(state.range(0)));
  o3::geometry::TriangleMesh mesh;
  if (!o3::io::ReadTriangleMesh(bunny_mesh.string(), mesh)) {
    state.SkipWithError("Open3D could not read bun_zipper.ply");
    return;
  }
  mesh.ComputeTriangleNormals();
  for (auto _ : state) {
    const auto c = mesh.SamplePointsUniformly(200'000, true);
    benchmark::DoNotOptimize(c->points_.data());
  }
}
BENCHMARK(BM_Sample_open3d)->Apply(args_threads);

void BM_ReadPly_open3d(benchmark::State& state) {
  const fs::path& path = ply_file(state.range(0));
  std::size_t n = 0;
  for (auto _ : state) {
    o3::geometry::PointCloud c;
    o3::io::ReadPointCloud(path.string(), c);
    n = c.points_.size();
    benchmark::DoNotOptimize(c.points_.data());
  }
  state.counters["points"] = static_cast<double>(n);
}
BENCHMARK(BM_ReadPly_open3d)->Apply(args_files);
#endif

// ---------------------------------------------------------------------------------------------
// PCL

#if CADFIT_PEERS_PCL
template <class Point>
typename pcl::PointCloud<Point>::Ptr pcl_cloud(const Eigen::Matrix3Xd& p) {
  auto c = std::make_shared<pcl::PointCloud<Point>>();
  c->resize(static_cast<std::size_t>(p.cols()));
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    auto& q = (*c)[static_cast<std::size_t>(i)];
    q.x = static_cast<float>(p(0, i));
    q.y = static_cast<float>(p(1, i));
    q.z = static_cast<float>(p(2, i));
  }
  return c;
}

template <class Icp>
void configure(Icp& icp, const Problem& p) {
  icp.setMaximumIterations(iterations);
  icp.setMaxCorrespondenceDistance(p.gate);
  icp.setTransformationEpsilon(0.0);               // translation test <= 0, rotation test cos >= 1
  icp.setEuclideanFitnessEpsilon(0.0);             // relative MSE change < 0: never
  icp.getConvergeCriteria()->setAbsoluteMSE(0.0);  // MSE < 0: never
}

template <class Icp>
void count_iterations(benchmark::State& state, Icp& icp) {
  state.counters["ran_all"] =
      icp.getConvergeCriteria()->getConvergenceState() ==
              pcl::registration::DefaultConvergenceCriteria<float>::CONVERGENCE_CRITERIA_ITERATIONS
          ? 1.0
          : 0.0;
}

void run_pcl_point(benchmark::State& state, const Problem& p, bool scaling) {
  const auto source = pcl_cloud<pcl::PointXYZ>(p.source);
  const auto target = pcl_cloud<pcl::PointXYZ>(p.target);
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  if (scaling)
    icp.setTransformationEstimation(
        std::make_shared<
            pcl::registration::TransformationEstimationSVDScale<pcl::PointXYZ, pcl::PointXYZ>>());
  configure(icp, p);
  pcl::PointCloud<pcl::PointXYZ> out;
  const Eigen::Matrix4f start = matrix_of(p.start).cast<float>();
  for (auto _ : state) {
    icp.setInputSource(source);
    icp.setInputTarget(target);  // a new target: align builds its kd-tree again
    icp.align(out, start);
    benchmark::DoNotOptimize(out.data());
  }
  report(state, p, icp.getFinalTransformation().cast<double>());
  count_iterations(state, icp);
}

void run_pcl_plane(benchmark::State& state, const Problem& p) {
  const int threads = static_cast<int>(state.range(1));
  const auto source = pcl_cloud<pcl::PointNormal>(p.source);
  const auto target_xyz = pcl_cloud<pcl::PointXYZ>(p.target);
  pcl::IterativeClosestPointWithNormals<pcl::PointNormal, pcl::PointNormal> icp;
  configure(icp, p);
  pcl::PointCloud<pcl::PointNormal> out;
  const Eigen::Matrix4f start = matrix_of(p.start).cast<float>();
  for (auto _ : state) {
    pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne(static_cast<unsigned>(threads));
    ne.setInputCloud(target_xyz);
    ne.setKSearch(10);
    pcl::PointCloud<pcl::Normal> normals;
    ne.compute(normals);
    auto target = std::make_shared<pcl::PointCloud<pcl::PointNormal>>();
    pcl::concatenateFields(*target_xyz, normals, *target);
    icp.setInputSource(source);
    icp.setInputTarget(target);
    icp.align(out, start);
    benchmark::DoNotOptimize(out.data());
  }
  report(state, p, icp.getFinalTransformation().cast<double>());
  count_iterations(state, icp);
}

void BM_P2P_pcl(benchmark::State& s) {
  run_pcl_point(s, problem(s.range(0)), false);
}
void BM_P2Plane_pcl(benchmark::State& s) {
  run_pcl_plane(s, problem(s.range(0)));
}
void BM_ScaleIcp_pcl(benchmark::State& s) {
  run_pcl_point(s, problem(1, true), true);
}
/// PCL's ICP loop is serial: its rows run at 1 thread only (the 200k ones take 40 s of CPU each).
void args_pcl(benchmark::internal::Benchmark* b) {
  b->ArgsProduct({{0, 1}, {1}})->ArgNames({"problem", "threads"});
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}
BENCHMARK(BM_P2P_pcl)->Apply(args_pcl);
BENCHMARK(BM_P2Plane_pcl)->Apply(args_pcl);
BENCHMARK(BM_ScaleIcp_pcl)
    ->ArgsProduct({{1}, {1}})
    ->ArgNames({"problem", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

void BM_ReadPly_pcl(benchmark::State& state) {
  const fs::path& path = ply_file(state.range(0));
  pcl::console::setVerbosityLevel(pcl::console::L_ERROR);  // "no field 'curvature'" per read
  std::size_t n = 0;
  for (auto _ : state) {
    pcl::PointCloud<pcl::PointNormal> c;
    pcl::io::loadPLYFile(path.string(), c);
    n = c.size();
    benchmark::DoNotOptimize(c.data());
  }
  state.counters["points"] = static_cast<double>(n);
}
BENCHMARK(BM_ReadPly_pcl)->Apply(args_files);
#endif

}  // namespace

BENCHMARK_MAIN();
