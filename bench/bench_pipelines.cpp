// The pipelines' stages at 1 and 2 threads (issue 17): what a user waits for, beside the kernel
// benchmarks of bench_icp / bench_cpd / bench_kdtree.
//
// RGB-D (pipeline/rgbd.hpp), on cadfit-demo's frame (examples/sim tabletop, seed 1, 3 objects;
// 15 cups/mugs + 15 bottles in millimetres, so 15 models of the detected class):
//   BM_RgbdObjectCloud/threads        stage 1: back-projection, outlier removal, voxel grid
//   BM_RgbdLibrary<method>/threads    sampling the 30 models (800 points for scale-ICP, 150 CPD)
//   BM_RgbdDetection<method>/threads  stage 2: fit_detection, 15 models x 24 starts, with the
//                                     demo's solvers and its default scoring (inlier rate x depth
//                                     consistency, 3 refined starts); one iteration = one
//                                     detection, the 3 objects in turn (Iterations(3): the mean
//                                     per detection); counter top1 = share of right models;
//                                     <method>_halving: the same with MultiStartOptions::halving
//   BM_RgbdDetectionIndexed<method>_<cold|warm>/threads  BM_RgbdDetection with every model's
//                                     cell index built inside the detection (cold: a library
//                                     used once) or before it (warm: a library reused)
//   BM_RgbdRefineVisible/threads      refine_visible of object 0 against its true model from a
//                                     start 3 deg / 4 mm / 5% off (serial kernel: the 2-thread
//                                     row shows that nothing else runs)
//   BM_RgbdScanInlier/threads         the scan inlier rate of one pose (every start's score)
//   BM_RgbdPoseScore/threads          the render-and-compare score of one pose (view evidence x
//                                     depth consistency, one rendering for both), as every start
//                                     and every score-search move pays it
//   BM_RgbdStarts<index>/threads      one model's first pass: the demo's scale-ICP from the 24
//                                     starts of object 0 against its true model in the first
//                                     pass's scale window, scored, with
//                                     the model's kd-tree (kdtree) or its cell index (cells) as
//                                     the target's index (the same solves; cells: fit_detection's)
//   BM_RgbdStartsGrid/reach/max_candidates  the cells case (1 thread) with other grid layouts
// Planes (pipeline/planes.hpp), on the real Kinect frame pcl/office1.pcd (254,456 points, 640 x
// 480) with the Sweet Home 3D models and manifest of tests/pipeline_planes/test_office1.cpp:
//   BM_PlanesLevel, BM_PlanesExtract, BM_PlanesHypotheses, BM_PlanesFit (fit_hypotheses +
//   resolve_overlaps), BM_PlanesMap (make_hybrid_map), BM_PlanesModels (load_furniture_models:
//   reading, preparing and grid-sampling the 6 meshes), BM_PlanesPipeline (level_scan +
//   run_planes_pipeline: the whole pipeline as cadfit-planes runs it, with free space).
// Mesh sampling and PLY reading, the problems bench/peers times against Open3D and PCL:
//   BM_SampleUniform/N/threads   sample_mesh_random of the Stanford bunny (bun_zipper.ply)
//   BM_SampleGrid/threads        sample_mesh_grid of the bunny at 1 mm
//   BM_ReadPly<file>/threads     read_cloud<float> of bun000.ply (ascii, 40,256 vertices) and a
//                                generated 200k-point binary PLY with normals (in /tmp)
//   (the samplers and readers are serial: their 2-thread rows show that nothing else runs.)
// Threads: cadfit::set_threads(t) (OpenMP's default team, which the stages without a policy
// argument use) and, for the RGB-D fits, MultiStartOptions::threads = t (fit_detection then runs
// the 15 models on the t threads, FitOptions::parallel_models, each model's starts on one). Times:
// wall ("Time") and the CPU time of the whole process, all threads ("CPU"). Run with
// OMP_WAIT_POLICY=passive so an idle OpenMP thread does not spin into the CPU column.
#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include <benchmark/benchmark.h>
#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/pipeline/planes.hpp"
#include "cadfit/pipeline/rgbd.hpp"
#include "cadfit/scene/level.hpp"
#include "cadfit/sim/tabletop.hpp"
#include "random_cloud_file.hpp"
#include "rgbd_common.hpp"
#include "support/sh3d_manifest.hpp"

namespace {

namespace fs = std::filesystem;
namespace ex = cadfit_examples;

const std::string data_dir = CADFIT_DATA_DIR;

/// Skips the case (visibly) when a data file is missing; true when it may run.
bool have(benchmark::State& state, const fs::path& p) {
  if (fs::exists(p)) return true;
  state.SkipWithError(("missing data file " + p.string()).c_str());
  return false;
}

void thread_args(benchmark::internal::Benchmark* b) {
  b->Arg(1)->Arg(2)->ArgName("threads");
  b->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();
}

// ---------------------------------------------------------------------------------------------
// RGB-D

/// cadfit-demo's seed-1 frame and model families (examples/demo/main.cpp).
struct Tabletop {
  std::vector<cadfit::NamedMesh> all;
  cadfit::TabletopFrame frame;
  Tabletop() {
    const std::uint64_t seed = 1;
    all = cadfit::make_cup_family(seed * 7919 + 11);
    for (auto& b : cadfit::make_bottle_family(seed * 7919 + 13)) all.push_back(std::move(b));
    std::vector<cadfit::TriangleMeshD> meshes;
    for (const auto& m : all) meshes.push_back(m.mesh);
    cadfit::TabletopOptions topt;
    topt.object_count = 3;
    frame = cadfit::make_tabletop_frame(meshes, seed, topt);
    if (frame.objects.empty()) throw std::runtime_error("bench_pipelines: the frame has no object");
  }
  /// 0 for cups, 1 for bottles.
  [[nodiscard]] std::size_t class_of(std::size_t object) const {
    return all[frame.objects[object].model_index].category == "cup" ? 0 : 1;
  }
  /// The two class libraries, each model sampled to `points` (as the demo does).
  [[nodiscard]] std::vector<cadfit::ModelLibrary> libraries(std::size_t points) const {
    cadfit::SamplingSpec spec;
    spec.target_points = points;
    std::vector<cadfit::ModelLibrary> libs(2);
    for (const auto& m : all) libs[m.category == "cup" ? 0 : 1].add(m.name, m.mesh, spec);
    return libs;
  }
  [[nodiscard]] cadfit::ObjectCloud<double> cloud(std::size_t object, std::size_t points) const {
    cadfit::ObjectCloudOptions copt;
    copt.depth.depth_scale = 0.001;
    copt.target_points = points;
    return cadfit::object_cloud(frame.depth_mm, frame.objects[object].detection, frame.intrinsics,
                                copt);
  }
};

const Tabletop& tabletop() {
  static const Tabletop t;
  return t;
}

/// The demo's sizes: scale-ICP clouds of 600 points against 800-point models, CPD 100 / 150.
struct MethodSizes {
  std::size_t cloud, model;
};
MethodSizes sizes_of(const std::string& method) {
  return method == "cpd" ? MethodSizes{100, 150} : MethodSizes{600, 800};
}

/// Per method: the libraries and the object clouds, made once.
struct RgbdInputs {
  std::vector<cadfit::ModelLibrary> libraries;
  std::vector<cadfit::ObjectCloud<double>> clouds;
};
const RgbdInputs& rgbd_inputs(const std::string& method) {
  static std::unique_ptr<RgbdInputs> sicp, cpd;
  auto& slot = method == "cpd" ? cpd : sicp;
  if (!slot) {
    const Tabletop& t = tabletop();
    const MethodSizes s = sizes_of(method);
    slot = std::make_unique<RgbdInputs>();
    slot->libraries = t.libraries(s.model);
    for (std::size_t i = 0; i < t.frame.objects.size(); ++i)
      slot->clouds.push_back(t.cloud(i, s.cloud));
  }
  return *slot;
}

void BM_RgbdObjectCloud(benchmark::State& state) {
  const Tabletop& t = tabletop();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t k = 0, points = 0;
  for (auto _ : state) {
    const auto c = t.cloud(k++ % t.frame.objects.size(), 600);
    points = c.cloud.size();
    benchmark::DoNotOptimize(c.cloud.points.data());
  }
  state.counters["points"] = static_cast<double>(points);
}
BENCHMARK(BM_RgbdObjectCloud)->Apply(thread_args);

void BM_RgbdLibrary(benchmark::State& state, const std::string& method) {
  const Tabletop& t = tabletop();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    const auto libs = t.libraries(sizes_of(method).model);
    benchmark::DoNotOptimize(libs.data());
  }
  state.counters["models"] = static_cast<double>(t.all.size());
}
BENCHMARK_CAPTURE(BM_RgbdLibrary, sicp, std::string("sicp"))->Apply(thread_args);
BENCHMARK_CAPTURE(BM_RgbdLibrary, cpd, std::string("cpd"))->Apply(thread_args);

void BM_RgbdDetection(benchmark::State& state, const std::string& method, bool halving) {
  const Tabletop& t = tabletop();
  const RgbdInputs& in = rgbd_inputs(method);
  const int threads = static_cast<int>(state.range(0));
  cadfit::set_threads(threads);
  ex::RgbdSolverConfig sc;  // the demo's solver settings
  sc.method = method;
  if (method == "cpd") sc.max_iterations = 30;
  cadfit::FitOptions fopt;
  fopt.multi_start.threads = threads;
  if (halving) fopt.multi_start.halving = cadfit::HalvingSchedule{};
  std::size_t k = 0, right = 0, runs = 0;
  for (auto _ : state) {
    const std::size_t i = k++ % t.frame.objects.size();
    if (in.clouds[i].status != cadfit::Status::ok) {
      state.SkipWithError(("object cloud failed: " + in.clouds[i].message).c_str());
      break;
    }
    const auto& o = t.frame.objects[i];
    fopt.rescore = ex::depth_rescore(t.frame.depth_mm, o.detection, t.frame.intrinsics, 0.001);
    const std::size_t c = t.class_of(i);
    const cadfit::DetectionFit fit = ex::fit_with(sc, in.clouds[i].cloud, in.libraries[c], fopt);
    right += fit.best().model == t.all[o.model_index].name;
    ++runs;
    benchmark::DoNotOptimize(fit.ranking.data());
  }
  state.counters["top1"] = runs ? static_cast<double>(right) / static_cast<double>(runs) : 0.0;
  state.counters["models"] = static_cast<double>(in.libraries[0].size());
  state.counters["starts"] = static_cast<double>(fopt.multi_start.rotations.size());
}
/// fit_detection per detection as BM_RgbdDetection, with the library's cell indexes (one-off per
/// model, `LibraryModel::cell_index`) either built before the timing (warm: a library reused
/// across detections) or sampled anew, untimed, for each detection and built inside it (cold:
/// every model's index built in the detection that searches it, a library used once).
void BM_RgbdDetectionIndexed(benchmark::State& state, const std::string& method, bool warm) {
  const Tabletop& t = tabletop();
  const RgbdInputs& in = rgbd_inputs(method);
  const int threads = static_cast<int>(state.range(0));
  cadfit::set_threads(threads);
  ex::RgbdSolverConfig sc;
  sc.method = method;
  if (method == "cpd") sc.max_iterations = 30;
  cadfit::FitOptions fopt;
  fopt.multi_start.threads = threads;
  const std::size_t points = sizes_of(method).model;
  std::vector<cadfit::ModelLibrary> libraries = t.libraries(points);  // indexes not built yet
  if (warm)
    for (const auto& lib : libraries)
      for (const auto& model : lib.models()) (void)model.cell_index();
  std::size_t k = 0;
  for (auto _ : state) {
    const std::size_t i = k++ % t.frame.objects.size();
    if (in.clouds[i].status != cadfit::Status::ok) {
      state.SkipWithError(("object cloud failed: " + in.clouds[i].message).c_str());
      break;
    }
    const std::size_t c = t.class_of(i);
    if (!warm) {  // the same samples, no index built
      state.PauseTiming();
      libraries = t.libraries(points);
      state.ResumeTiming();
    }
    const auto& o = t.frame.objects[i];
    fopt.rescore = ex::depth_rescore(t.frame.depth_mm, o.detection, t.frame.intrinsics, 0.001);
    const cadfit::DetectionFit fit = ex::fit_with(sc, in.clouds[i].cloud, libraries[c], fopt);
    benchmark::DoNotOptimize(fit.ranking.data());
  }
}
void detection_args(benchmark::internal::Benchmark* b) {
  thread_args(b);
  b->Iterations(3);  // the frame's 3 objects, once each
}
BENCHMARK_CAPTURE(BM_RgbdDetection, sicp, std::string("sicp"), false)->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetection, cpd, std::string("cpd"), false)->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetectionIndexed, sicp_cold, std::string("sicp"), false)
    ->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetectionIndexed, sicp_warm, std::string("sicp"), true)
    ->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetectionIndexed, cpd_cold, std::string("cpd"), false)
    ->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetectionIndexed, cpd_warm, std::string("cpd"), true)
    ->Apply(detection_args);
// The same with MultiStartOptions::halving at its defaults (successive halving over the starts).
BENCHMARK_CAPTURE(BM_RgbdDetection, sicp_halving, std::string("sicp"), true)->Apply(detection_args);
BENCHMARK_CAPTURE(BM_RgbdDetection, cpd_halving, std::string("cpd"), true)->Apply(detection_args);

/// The kernels of one detection on object 0 against its true model (800 samples), from the
/// true pose turned by 3 deg, moved 4 mm and scaled by 1.05, as fit_detection's stages start
/// them: refine_visible (FitOptions' refinement settings, the scale window of the pipeline) and
/// the scan inlier rate that scores every start (source_inlier_rate, epsilon = 2 x spacing).
struct RgbdKernelInputs {
  const cadfit::CloudD* cloud = nullptr;
  const cadfit::LibraryModel* model = nullptr;
  cadfit::Similarity3d start;
  std::unique_ptr<cadfit::KdTree<double>> scan_tree;
  cadfit::VisibleRefineOptions refine;
  double epsilon = 0.0;
};
const RgbdKernelInputs& rgbd_kernel_inputs() {
  static const RgbdKernelInputs in = [] {
    const Tabletop& t = tabletop();
    const RgbdInputs& r = rgbd_inputs("sicp");
    RgbdKernelInputs k;
    const auto& o = t.frame.objects[0];
    const auto& lib = r.libraries[t.class_of(0)];
    for (std::size_t m = 0; m < lib.size(); ++m)
      if (lib[m].name == t.all[o.model_index].name) k.model = &lib[m];
    if (!k.model)
      throw std::runtime_error("bench_pipelines: object 0's model is not in its library");
    k.cloud = &r.clouds[0].cloud;
    k.scan_tree = std::make_unique<cadfit::KdTree<double>>(k.cloud->points);
    k.start = o.T_camera_model;
    k.start.rotation =
        Eigen::AngleAxisd(0.05, Eigen::Vector3d(1, 2, 0).normalized()).toRotationMatrix() *
        k.start.rotation;
    k.start.translation += Eigen::Vector3d(0.004, 0.0, -0.002);
    k.start.scale *= 1.05;
    k.refine = cadfit::FitOptions{}.refine;
    k.refine.scale = {0.5 * o.T_camera_model.scale, 2.0 * o.T_camera_model.scale};
    k.epsilon = 2.0 * cadfit::scan_spacing(k.cloud->points);
    return k;
  }();
  return in;
}

/// refine_visible, as fit_detection calls it (the model's samples tree built per call).
void BM_RgbdRefineVisible(benchmark::State& state) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  int iterations = 0;
  for (auto _ : state) {
    const auto r =
        cadfit::refine_visible(k.cloud->points, *k.scan_tree, k.model->samples, k.start, k.refine);
    iterations = r.iterations;
    benchmark::DoNotOptimize(r.T_camera_model.scale);
  }
  state.counters["rounds"] = iterations;
  state.counters["scan_points"] = static_cast<double>(k.cloud->size());
  state.counters["samples"] = static_cast<double>(k.model->samples.size());
}
void kernel_args(benchmark::internal::Benchmark* b) {
  thread_args(b);
  b->Unit(benchmark::kMicrosecond);
}
BENCHMARK(BM_RgbdRefineVisible)->Apply(kernel_args);

/// The scan inlier rate of one pose (every start and every refined pose is scored by it).
void BM_RgbdScanInlier(benchmark::State& state) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  const cadfit::Similarity3d T_model_scan = k.start.inverse();
  double rate = 0.0;
  for (auto _ : state) {
    rate = cadfit::detail::source_inlier_rate(k.cloud->points, *k.model->tree, T_model_scan,
                                              k.epsilon);
    benchmark::DoNotOptimize(rate);
  }
  state.counters["inlier_rate"] = rate;
}
BENCHMARK(BM_RgbdScanInlier)->Apply(kernel_args);

/// One pose's render-and-compare score, as every start and every score-search move pays it
/// (`detail::pose_score` with the demo's scoring: the view evidence of object 0's detection,
/// which renders the model in the window around its mask, times the depth-consistency rescore,
/// which reads that rendering), of the true model at the kernel inputs' start; the other
/// detections are known occluders, as in the demo.
void BM_RgbdPoseScore(benchmark::State& state) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  const Tabletop& t = tabletop();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::vector<cadfit::Mask> masks;
  for (const auto& o : t.frame.objects) masks.push_back(o.detection);
  const cadfit::Mask occluders = cadfit::other_detections(masks, 0);
  const auto& o = t.frame.objects[0];
  cadfit::FitOptions fopt;
  fopt.evidence =
      ex::view_evidence_of(t.frame.depth_mm, o.detection, t.frame.intrinsics, 0.001, occluders);
  fopt.rescore =
      ex::depth_rescore(t.frame.depth_mm, o.detection, t.frame.intrinsics, 0.001, occluders);
  double score = 0.0;
  for (auto _ : state) {
    score = cadfit::detail::pose_score(fopt, *k.model, k.start, 1.0);
    benchmark::DoNotOptimize(score);
  }
  state.counters["score"] = score;
  state.counters["triangles"] = static_cast<double>(k.model->mesh.triangles.cols());
}
BENCHMARK(BM_RgbdPoseScore)->Apply(kernel_args);

/// The first pass's scale window for the kernel inputs: FitOptions' defaults times the model
/// diagonal over the scan diagonal, as `fit_detection` sets it.
cadfit::ScaleBounds first_pass_window(const RgbdKernelInputs& k) {
  const cadfit::FitOptions fo;
  const double rho = cadfit::detail::diagonal_of(k.model->samples.points) /
                     cadfit::detail::diagonal_of(k.cloud->points);
  return {fo.scale_window_lo * rho, fo.scale_window_hi * rho};
}

/// cadfit-rgbd's scale-ICP (`--method sicp` at its defaults).
auto demo_scale_icp() {
  ex::RgbdSolverConfig sc;
  sc.method = "sicp";
  return ex::make_scale_icp(sc);
}

/// One model's 24 starts (the first pass's kernel) through the kd-tree or the cell index.
void BM_RgbdStarts(benchmark::State& state, bool cells) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  const int threads = static_cast<int>(state.range(0));
  cadfit::set_threads(threads);
  const cadfit::ScaleBounds window = first_pass_window(k);
  const auto kd = cadfit::with_scale_bounds(demo_scale_icp(), window);
  const auto cell = cadfit::with_index<cadfit::CellIndex<double>>(kd);
  cadfit::MultiStartOptions mo;
  mo.threads = threads;
  mo.score_epsilon = k.epsilon;
  mo.scale_guess_bounds = window;
  (void)k.model->cell_index();  // built once, outside the timing (as the library keeps it)
  std::size_t starts = 0;
  for (auto _ : state) {
    const cadfit::MultiStartResult r =
        cells ? cadfit::multi_start(cell, k.cloud->points, cell.prepare(k.model->cell_index()),
                                    *k.model->cell_index(), mo)
              : cadfit::multi_start(kd, k.cloud->points, kd.prepare(k.model->tree), *k.model->tree,
                                    mo);
    starts = r.starts.size();
    benchmark::DoNotOptimize(r.starts.data());
  }
  state.counters["starts"] = static_cast<double>(starts);
  state.counters["grid_kB"] = static_cast<double>(k.model->cell_index()->memory_bytes()) / 1024.0;
}
BENCHMARK_CAPTURE(BM_RgbdStarts, kdtree, false)->Apply(kernel_args);
BENCHMARK_CAPTURE(BM_RgbdStarts, cells, true)->Apply(kernel_args);

/// BM_RgbdStarts' cells case with a cell index of other layouts (reach, max_candidates; 1 thread):
/// what a grid covering more of the kd-tree's fallbacks (hollow interiors, queries off the
/// surface) buys and costs in memory.
void BM_RgbdStartsGrid(benchmark::State& state) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  cadfit::set_threads(1);
  const cadfit::ScaleBounds window = first_pass_window(k);
  const auto cell = cadfit::with_index<cadfit::CellIndex<double>>(
      cadfit::with_scale_bounds(demo_scale_icp(), window));
  cadfit::CellIndexOptions co;
  co.reach = static_cast<int>(state.range(0));
  co.max_candidates = static_cast<std::size_t>(state.range(1));
  const auto index = std::make_shared<const cadfit::CellIndex<double>>(k.model->tree, co);
  cadfit::MultiStartOptions mo;
  mo.threads = 1;
  mo.score_epsilon = k.epsilon;
  mo.scale_guess_bounds = window;
  for (auto _ : state) {
    const cadfit::MultiStartResult r =
        cadfit::multi_start(cell, k.cloud->points, cell.prepare(index), *index, mo);
    benchmark::DoNotOptimize(r.starts.data());
  }
  state.counters["grid_kB"] = static_cast<double>(index->memory_bytes()) / 1024.0;
}
BENCHMARK(BM_RgbdStartsGrid)
    ->ArgNames({"reach", "max_candidates"})
    ->Args({1, 32})
    ->Args({2, 32})
    ->Args({1, 64})
    ->Args({2, 64})
    ->Args({3, 128})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

/// The one-off build of a library model's cell index (default options, the kd-tree built once
/// outside the loop): the grid's candidate lists, once per model per library.
void BM_CellIndexBuild(benchmark::State& state) {
  const RgbdKernelInputs& k = rgbd_kernel_inputs();
  for (auto _ : state) {
    const cadfit::CellIndex<double> index(k.model->tree);
    benchmark::DoNotOptimize(index.candidate_count());
  }
  const cadfit::CellIndex<double> index(k.model->tree);
  state.counters["points"] = static_cast<double>(index.size());
  state.counters["cells"] = static_cast<double>(index.dims().prod());
  state.counters["candidates"] = static_cast<double>(index.candidate_count());
}
BENCHMARK(BM_CellIndexBuild)->Unit(benchmark::kMillisecond)->MeasureProcessCPUTime()->UseRealTime();

// ---------------------------------------------------------------------------------------------
// Planes

const fs::path office1_pcd = fs::path(data_dir) / "pcl/office1.pcd";
const fs::path sh3d_root = fs::path(data_dir) / "meshes/sweethome3d/furniture";

/// The Sweet Home 3D manifest the real-scan planes tests use (tests/support/sh3d_manifest.hpp).
fs::path sh3d_manifest() {
  return cadfit_test::write_sh3d_manifest(fs::temp_directory_path() /
                                          "cadfit_bench_office1-sh3d-models.txt");
}

/// office1 read, levelled, and each stage's input computed once (on the default team).
struct Office1 {
  Eigen::Matrix3Xd raw, scan;
  cadfit::LevelOptions level_options;
  cadfit::PlanesPipelineOptions options;
  std::vector<cadfit::FurnitureModel> models;
  cadfit::PlaneSegmentation segmentation;
  std::vector<cadfit::Hypothesis> hypotheses;
  std::vector<cadfit::FurnitureFit> fits;
  Office1() {
    raw = cadfit::read_cloud<double>(office1_pcd).points;
    level_options.planes.range_noise_per_m2 = 0.0015;  // Kinect v1 (as the test)
    const cadfit::LevelResult level = cadfit::level_scan(raw, level_options);
    scan = (level.T_level_scan.rotation * raw).colwise() + level.T_level_scan.translation;
    options.planes.range_noise_per_m2 = 0.0015;
    options.planes.sensor = level.T_level_scan.translation;
    models = cadfit::load_furniture_models(sh3d_root, 0.02, {}, sh3d_manifest());
    segmentation = cadfit::extract_planes(scan, options.planes);
    hypotheses = cadfit::make_hypotheses(segmentation, cadfit::default_rules());
    fits = cadfit::fit_hypotheses(scan, hypotheses, models, options.fit, segmentation.up);
    cadfit::resolve_overlaps(fits, models, options.max_footprint_overlap);
  }
};

const Office1* office1(benchmark::State& state) {
  if (!have(state, office1_pcd) || !have(state, sh3d_root / "desk/desk.obj")) return nullptr;
  static const Office1 o;
  return &o;
}

void BM_PlanesLevel(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  for (auto _ : state) benchmark::DoNotOptimize(cadfit::level_scan(o->raw, o->level_options));
  state.counters["points"] = static_cast<double>(o->raw.cols());
}
BENCHMARK(BM_PlanesLevel)->Apply(thread_args);

void BM_PlanesExtract(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t planes = 0;
  for (auto _ : state) {
    const auto seg = cadfit::extract_planes(o->scan, o->options.planes);
    planes = seg.planes.size();
    benchmark::DoNotOptimize(seg.planes.data());
  }
  state.counters["planes"] = static_cast<double>(planes);
}
BENCHMARK(BM_PlanesExtract)->Apply(thread_args);

void BM_PlanesHypotheses(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  for (auto _ : state)
    benchmark::DoNotOptimize(cadfit::make_hypotheses(o->segmentation, cadfit::default_rules()));
  state.counters["hypotheses"] = static_cast<double>(o->hypotheses.size());
}
BENCHMARK(BM_PlanesHypotheses)->Apply(thread_args);

void BM_PlanesFit(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t accepted = 0;
  for (auto _ : state) {
    auto fits = cadfit::fit_hypotheses(o->scan, o->hypotheses, o->models, o->options.fit,
                                       o->segmentation.up);
    cadfit::resolve_overlaps(fits, o->models, o->options.max_footprint_overlap);
    accepted = static_cast<std::size_t>(
        std::count_if(fits.begin(), fits.end(), [](const auto& f) { return f.accepted; }));
    benchmark::DoNotOptimize(fits.data());
  }
  state.counters["fits"] = static_cast<double>(o->fits.size());
  state.counters["accepted"] = static_cast<double>(accepted);
}
BENCHMARK(BM_PlanesFit)->Apply(thread_args);

void BM_PlanesMap(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  for (auto _ : state) {
    const auto map =
        cadfit::make_hybrid_map(o->scan, o->fits, o->models, o->options.explain_distance);
    benchmark::DoNotOptimize(map.residual.points.data());
  }
}
BENCHMARK(BM_PlanesMap)->Apply(thread_args);

/// The whole pipeline on office1 as cadfit-planes runs it, reading and model loading aside:
/// `level_scan`, then `run_planes_pipeline` (planes, hypotheses, `fit_stage` with the camera's
/// free space, hybrid map). Issue 17's bar: under 5 s wall on 2 cores.
void BM_PlanesPipeline(benchmark::State& state) {
  const Office1* o = office1(state);
  if (!o) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t accepted = 0;
  for (auto _ : state) {
    const cadfit::LevelResult level = cadfit::level_scan(o->raw, o->level_options);
    const Eigen::Matrix3Xd scan =
        (level.T_level_scan.rotation * o->raw).colwise() + level.T_level_scan.translation;
    cadfit::PlanesPipelineOptions options = o->options;
    options.planes.sensor = level.T_level_scan.translation;
    const auto r = cadfit::run_planes_pipeline(scan, o->models, cadfit::default_rules(), options);
    accepted = static_cast<std::size_t>(
        std::count_if(r.fits.begin(), r.fits.end(), [](const auto& f) { return f.accepted; }));
    benchmark::DoNotOptimize(r.map.residual.points.data());
  }
  state.counters["accepted"] = static_cast<double>(accepted);
}
BENCHMARK(BM_PlanesPipeline)->Apply(thread_args);

void BM_PlanesModels(benchmark::State& state) {
  if (!have(state, sh3d_root / "desk/desk.obj")) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  const fs::path manifest = sh3d_manifest();
  std::size_t models = 0;
  for (auto _ : state) {
    const auto m = cadfit::load_furniture_models(sh3d_root, 0.02, {}, manifest);
    models = m.size();
    benchmark::DoNotOptimize(m.data());
  }
  state.counters["models"] = static_cast<double>(models);
}
BENCHMARK(BM_PlanesModels)->Apply(thread_args);

// ---------------------------------------------------------------------------------------------
// Mesh sampling and PLY reading (the peers' problems)

const fs::path bunny_mesh = fs::path(data_dir) / "stanford_bunny/reconstruction/bun_zipper.ply";
const fs::path bun000 = fs::path(data_dir) / "stanford_bunny/scans/bun000.ply";

const cadfit::TriangleMeshD& bunny() {
  static const cadfit::TriangleMeshD m = cadfit::read_mesh<double>(bunny_mesh);
  return m;
}

// Args: N, threads.
void BM_SampleUniform(benchmark::State& state) {
  if (!have(state, bunny_mesh)) return;
  const cadfit::TriangleMeshD& m = bunny();
  cadfit::set_threads(static_cast<int>(state.range(1)));
  const auto n = static_cast<std::size_t>(state.range(0));
  for (auto _ : state) {
    const cadfit::CloudD c = cadfit::sample_mesh_random(m, n, 42);
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["triangles"] = static_cast<double>(m.triangles.cols());
}
BENCHMARK(BM_SampleUniform)
    ->ArgsProduct({{200'000}, {1, 2}})
    ->ArgNames({"N", "threads"})
    ->Unit(benchmark::kMillisecond)
    ->MeasureProcessCPUTime()
    ->UseRealTime();

void BM_SampleGrid(benchmark::State& state) {
  if (!have(state, bunny_mesh)) return;
  const cadfit::TriangleMeshD& m = bunny();
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t points = 0;
  for (auto _ : state) {
    const cadfit::CloudD c = cadfit::sample_mesh_grid(m, 0.001);
    points = c.size();
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["points"] = static_cast<double>(points);
}
BENCHMARK(BM_SampleGrid)->Apply(thread_args);

/// A 200,000-point binary PLY with normals (float), uniform in a 1 m cube, written once.
const fs::path& generated_ply() {
  static const fs::path p = cadfit_bench::write_random_cloud(
      "cadfit_bench_200k_binary.ply", 200'000, 5, 0.5f, cadfit::Encoding::binary);
  return p;
}

void BM_ReadPly(benchmark::State& state, int which) {
  const fs::path path = which == 0 ? bun000 : generated_ply();
  if (!have(state, path)) return;
  cadfit::set_threads(static_cast<int>(state.range(0)));
  std::size_t points = 0;
  for (auto _ : state) {
    const auto c = cadfit::read_cloud<float>(path);
    points = c.size();
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["points"] = static_cast<double>(points);
  state.counters["bytes"] = static_cast<double>(fs::file_size(path));
}
BENCHMARK_CAPTURE(BM_ReadPly, bun000_ascii, 0)->Apply(thread_args);
BENCHMARK_CAPTURE(BM_ReadPly, generated_200k_binary, 1)->Apply(thread_args);

}  // namespace

BENCHMARK_MAIN();
