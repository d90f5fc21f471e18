// The planes pipeline on a real Kinect frame, pcl/office1.pcd (an office: a desk along the left
// wall with monitors and a keyboard, an office chair seen from behind, a storage box and a bag
// by the wardrobes, a door in the back wall), with the Sweet Home 3D furniture as users have it
// (y up, centimetres, origin wherever the file has it), described by a manifest.
//
// Ground truth, measured by hand from the scan in the frame of `level_scan` (x: camera right made
// horizontal, y forward, z up, floor at 0; see scene/level.hpp), independently of the pipeline:
// * desk: top at z = 0.678 (median of the top's points); front edge (the room side; max x of the
//   top's points in 5 cm bins of y over 2.45–3.45, line fit, residual ≤ 6 cm from clutter)
//   x = −0.2319 − 0.3081·y, i.e. the desk's long axis at yaw 107.1°, x = −1.141 at y = 2.95.
//   Its near end is outside the image: about 1.1 m of its length is in view. Re-measured
//   (tests/pipeline_planes/README.md): the same fit gives 107.4° and x = −1.142; the edge is
//   not straight in the scan (its near half 105.7°, its far half 114.3°), and the desk's front
//   apron (a vertical patch 6 cm behind the edge) runs at 104.6°.
// * chair, seen from behind: its backrest (plane fit of the upright patch at 0.34–0.86 m:
//   centroid (−0.494, 2.336), horizontal direction of its width (xy PCA) 22.0°) and, beside
//   it, 0.045 m² of its seat at 0.43 m (x −0.88…−0.70, y 2.44…2.72); its legs are hidden by the
//   desk's side. The seat lies behind the backrest as seen from the camera.
// * storage box (top at 0.55 m, xy ≈ (0.9, 2.6), closed sides down to 0.13 m) and a soft bag
//   (xy ≈ (0.8, 3.2), top ≈ 0.33 m): no desk, table or chair, so nothing may be accepted there.
#include <cadfit/camera/backproject.hpp>
#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/planes.hpp>
#include <cadfit/scene/level.hpp>

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/sh3d_manifest.hpp"
#include "support/transform.hpp"

namespace fs = std::filesystem;

namespace {
using cadfit_test::yaw_deg;
}  // namespace

namespace {

/// The pipeline run on office1, once per test executable (empty `models` when data is absent).
struct Office1 {
  std::size_t planes_fixed = 0;
  cadfit::LevelResult level;
  std::vector<cadfit::FurnitureModel> models;
  cadfit::PlanesPipelineResult r;
  double cpu_s = 0.0;
};

const Office1& office1() {
  static const Office1 run = [] {
    Office1 o;
    const fs::path pcd = cadfit_test::data_path("pcl/office1.pcd");
    const fs::path desk = cadfit_test::data_path("meshes/sweethome3d/furniture/desk/desk.obj");
    if (!fs::exists(pcd) || !fs::exists(desk)) return o;
    const cadfit::CloudD raw = cadfit::read_cloud<double>(pcd);
    // Kinect v1 noise (σ ≈ 1.5e-3·z², Khoshelham & Elberink 2012); the camera at the origin.
    cadfit::LevelOptions lo;
    lo.planes.range_noise_per_m2 = 0.0015;
    o.level = cadfit::level_scan(raw.points, lo);
    const Eigen::Matrix3Xd scan =
        (o.level.T_level_scan.rotation * raw.points).colwise() + o.level.T_level_scan.translation;
    // The fixed 2 cm threshold cuts the far wall into depth-quantisation slabs.
    cadfit::PlaneExtractionOptions fixed;
    fixed.merge_coplanar = false;
    o.planes_fixed = cadfit::extract_planes(scan, fixed).planes.size();
    cadfit::PlanesPipelineOptions options;
    options.planes.range_noise_per_m2 = 0.0015;
    options.planes.sensor = o.level.T_level_scan.translation;  // the camera: T · 0
    const fs::path manifest = cadfit_test::write_sh3d_manifest(fs::path(CADFIT_TEST_BINARY_DIR) /
                                                               "office1-sh3d-models.txt");
    o.models = cadfit::load_furniture_models(desk.parent_path().parent_path(), 0.02, {}, manifest);
    const std::clock_t c0 = std::clock();
    o.r = cadfit::run_planes_pipeline(scan, o.models, cadfit::default_rules(), options);
    o.cpu_s = static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC;
    std::printf(
        "office1: %zu planes with a fixed threshold, %zu with the noise model and merging; "
        "stages (wall s) planes %.2f, hypotheses %.4f, fits %.2f, map %.2f; CPU %.2f s\n",
        o.planes_fixed, o.r.segmentation.planes.size(), o.r.seconds_planes, o.r.seconds_hypotheses,
        o.r.seconds_fits, o.r.seconds_map, o.cpu_s);
    for (const auto& f : o.r.fits) {
      const Eigen::Vector3d t = f.T_scene_model.translation;
      std::printf("office1: %-6s %-46s at (%.3f, %.3f, %.3f) yaw %7.2f coverage %.3f %s\n",
                  o.r.hypotheses[f.hypothesis].class_name.c_str(), o.models[f.model].name.c_str(),
                  t.x(), t.y(), t.z(), yaw_deg(f.T_scene_model.rotation), f.coverage.coverage,
                  f.accepted ? "accepted" : "rejected");
    }
    return o;
  }();
  return run;
}

double yaw_error_deg(double yaw, double truth) {  // modulo 180°
  double d = std::fmod(std::abs(yaw - truth), 180.0);
  return std::min(d, 180.0 - d);
}

/// The fitted desk model's front edge at y = 2.95: the largest x of its posed top-surface samples
/// within 2.5 cm of that y.
double front_edge_x(const cadfit::FurnitureFit& f, const cadfit::FurnitureModel& m) {
  double edge = -1e9;
  for (Eigen::Index i = 0; i < m.samples.points.cols(); ++i) {
    if (std::abs(m.samples.points(2, i)) > 0.02) continue;
    const Eigen::Vector3d p = f.T_scene_model * Eigen::Vector3d(m.samples.points.col(i));
    if (std::abs(p.y() - 2.95) < 0.025) edge = std::max(edge, p.x());
  }
  return edge;
}

}  // namespace

TEST_CASE("office1.pcd: levelled, planes merged, the desk found, nothing else",
          "[pipeline][planes][office1][data][heavy]") {
  CADFIT_REQUIRE_DATA(pcd, "pcl/office1.pcd");
  CADFIT_REQUIRE_DATA(library, "meshes/sweethome3d/furniture/desk/desk.obj");
  const Office1& o = office1();
  REQUIRE(!o.models.empty());
  CHECK(o.level.floor_points > 5000);
  CHECK(o.r.segmentation.planes.size() * 4 < o.planes_fixed);
  int desks = 0;
  for (const auto& f : o.r.fits) {
    if (!f.accepted) continue;
    const std::string& cls = o.r.hypotheses[f.hypothesis].class_name;
    const Eigen::Vector3d t = f.T_scene_model.translation;
    // Nothing where the storage box and the bag stand.
    CHECK(std::hypot(t.x() - 0.9, t.y() - 2.6) > 0.4);
    CHECK(std::hypot(t.x() - 0.8, t.y() - 3.2) > 0.4);
    // A good fit converges (the tool exits 1 on an accepted fit that did not).
    CHECK(f.status == cadfit::Status::ok);
    if (cls == "chair") {  // allowed only where the chair is
      CHECK(std::hypot(t.x() + 0.5, t.y() - 2.5) < 0.4);
      continue;
    }
    REQUIRE(cls == "desk");
    ++desks;
    CHECK(std::abs(t.z() - 0.678) < 0.05);  // the top's height
    CHECK(yaw_error_deg(yaw_deg(f.T_scene_model.rotation), 107.1) < 5.0);
    CHECK(std::abs(front_edge_x(f, o.models[f.model]) + 1.141) < 0.05);
  }
  CHECK(desks == 1);
}

// The chair seen from behind: found from its backrest and the strip of seat beside it.
TEST_CASE("office1.pcd: the chair found from its backrest",
          "[pipeline][planes][office1][data][heavy]") {
  CADFIT_REQUIRE_DATA(pcd, "pcl/office1.pcd");
  CADFIT_REQUIRE_DATA(library, "meshes/sweethome3d/furniture/chair4/chair4.obj");
  const Office1& o = office1();
  REQUIRE(!o.models.empty());
  int chairs = 0;
  for (const auto& f : o.r.fits) {
    if (!f.accepted || o.r.hypotheses[f.hypothesis].class_name != "chair") continue;
    ++chairs;
    const Eigen::Vector3d t = f.T_scene_model.translation;
    // The seat centre: within 0.4 m of the backrest, behind it as the camera sees it.
    CHECK(std::hypot(t.x() + 0.494, t.y() - 2.336) < 0.4);
    const Eigen::Vector3d sensor = o.level.T_level_scan.translation;
    CHECK((t - sensor).head<2>().norm() >
          (Eigen::Vector3d(-0.494, 2.336, 0) - sensor).head<2>().norm());
    CHECK(std::abs(t.z() - 0.43) < 0.1);  // the seat's height
    // Its width along the backrest's (model x; period 180°: the seat-side test fixes the sign).
    CHECK(yaw_error_deg(yaw_deg(f.T_scene_model.rotation), 22.0) < 10.0);
  }
  CHECK(chairs == 1);
}

// rgbd/sun_open3d/SUN_depth.png: a real SUN3D frame of an office corridor, 640 × 480, 251,188
// pixels with depth (1.06–9.87 m, median 2.72 m), back-projected with the PrimeSense defaults
// (SOURCES.md gives none of its own) and levelled like office1. Measured by hand from the
// levelled frame's planes (tests/pipeline_planes/README.md): the corridor's floor (4.7 m² seen)
// and walls, the ceiling 2.89 m up, and along the right wall at (0.9, 3.0) a cabinet or shelf
// with horizontal surfaces at 0.73 m (0.08 m²), 1.37 m and 1.70 m. No desk, table or chair is
// half visible (the one patch at table height is a tenth of the smallest table top of the
// library, 0.77 m²), so nothing may be accepted.
TEST_CASE("sun_open3d SUN frame: a corridor, nothing half visible, nothing accepted",
          "[pipeline][planes][rgbd][data][heavy]") {
  CADFIT_REQUIRE_DATA(png, "rgbd/sun_open3d/SUN_depth.png");
  CADFIT_REQUIRE_DATA(library, "meshes/sweethome3d/furniture/desk/desk.obj");
  cadfit::Image<std::uint16_t> depth = cadfit::read_png_u16(png.string());
  for (auto& d : depth.data)  // SUN3D stores depth bits rotated (Open3D's SUN reader)
    d = static_cast<std::uint16_t>((d >> 3) | (d << 13));
  cadfit::PinholeIntrinsics K;
  K.fx = K.fy = 525.0;
  K.cx = 319.5;
  K.cy = 239.5;
  K.width = depth.width;
  K.height = depth.height;
  const cadfit::DepthCloud<double> dc = cadfit::backproject(depth, K);
  REQUIRE(dc.cloud.size() == 251188);
  cadfit::LevelOptions lo;
  lo.planes.range_noise_per_m2 = 0.0015;
  const cadfit::LevelResult level = cadfit::level_scan(dc.cloud.points, lo);
  const Eigen::Matrix3Xd scan =
      (level.T_level_scan.rotation * dc.cloud.points).colwise() + level.T_level_scan.translation;
  cadfit::PlanesPipelineOptions options;
  options.planes.range_noise_per_m2 = 0.0015;
  options.planes.sensor = level.T_level_scan.translation;
  const fs::path manifest =
      cadfit_test::write_sh3d_manifest(fs::path(CADFIT_TEST_BINARY_DIR) / "sun-sh3d-models.txt");
  const auto models =
      cadfit::load_furniture_models(library.parent_path().parent_path(), 0.02, {}, manifest);
  const std::clock_t c0 = std::clock();
  const cadfit::PlanesPipelineResult r =
      cadfit::run_planes_pipeline(scan, models, cadfit::default_rules(), options);
  std::printf(
      "sun_open3d: %zu planes, %zu hypotheses, %zu fits; wall s planes %.2f, fits %.2f; "
      "CPU %.2f s\n",
      r.segmentation.planes.size(), r.hypotheses.size(), r.fits.size(), r.seconds_planes,
      r.seconds_fits, static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
  REQUIRE(r.segmentation.ground);
  CHECK(r.segmentation.planes[*r.segmentation.ground].area > 3.0);
  double table_height_area = 0.0;  // the largest horizontal patch 0.3-1.0 m up
  for (const auto& p : r.segmentation.planes)
    if (p.orientation == cadfit::PlaneOrientation::horizontal && p.height > 0.3 && p.height < 1.0)
      table_height_area = std::max(table_height_area, p.area);
  CHECK(table_height_area < 0.2);
  for (const auto& f : r.fits) {
    UNSCOPED_INFO(r.hypotheses[f.hypothesis].class_name << ": " << f.message);
    CHECK(!f.accepted);
  }
}
