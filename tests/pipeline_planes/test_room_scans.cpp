// The planes pipeline on the two 360° laser scans of one room (pcl_data_repo/room_scan1.pcd and
// room_scan2.pcd: z up, floor at z ≈ −1.35, the scanner at the origin), with the Sweet Home 3D
// furniture as users have it (y up, centimetres), described by a manifest.
//
// Ground truth, measured by hand from room_scan1 (tests/pipeline_planes/README.md has how; the
// pipeline shares only the plane segmentation with these measurements):
// * desk along the wall at y = −1.46: top at z = −0.539, front edge (room side, largest y of
//   the top's points in 5 cm bins of x) y = −0.773 − 0.0154·x, so yaw −0.9° (mod 180°) and
//   y = −0.775 at x = 0.2; monitors hide the back of the top (0.44 m² of it visible);
// * table along the wall at x = −2.6: top at z = −0.581, yaw 88.3° (the top plane's room-side
//   points, largest x per 5 cm bin of y); its room-side edge is the top's front face, a vertical
//   plane 6 cm high just under the top (z −0.58…−0.64, y −0.46…0.57) at x = −1.368 (−1.369 at
//   y = −0.45); the top plane's own points stop 7 cm short of it (x −1.44: the last strip is
//   left out of the plane or given to the face), which an earlier measurement took for the edge;
// * chair in front of it, facing +y (backrest on the −y side, reclined): seat at z = −0.769;
//   the seat's front and back edges and the backrest's lower part run at −8.8°, −10.4° and
//   −6.3°, so the model's yaw (x along the width, backrest at model +y) is 171.5°; the seat's
//   front edge (largest y per 5 cm bin of x) at y = −0.521 for x = −1.07, its sides at
//   x ≈ −1.24 and −0.87 (centre −1.055).
// room_scan2 (measured the same way, README): no table top is half visible (the largest
// horizontal patches at table height are 0.17–0.23 m²), but one chair is, seen from the front
// at xy ≈ (0.45, 1.1): seat plane at z = −0.82 (0.45 m above the floor at −1.27), backrest on
// its +y side (front faces −y), reclined, 0.46 m wide, from 0.29 to 0.75 in x; its left and
// right edges (5 cm slices of z over −0.50…−0.15) give the width's direction at −5.6° (median;
// so the model's yaw is −5.6°) and the backrest's centre at x = 0.491.
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/planes.hpp>

#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/sh3d_manifest.hpp"
#include "support/transform.hpp"

namespace fs = std::filesystem;

#if defined(__SANITIZE_ADDRESS__)
#define CADFIT_ROOM_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define CADFIT_ROOM_SANITIZED 1
#endif
#endif
#ifndef CADFIT_ROOM_SANITIZED
#define CADFIT_ROOM_SANITIZED 0
#endif

namespace {

using cadfit_test::yaw_deg;

double angle_error_deg(double yaw, double truth, double period) {
  double d = std::fmod(std::abs(yaw - truth), period);
  return std::min(d, period - d);
}

struct RoomRun {
  std::vector<cadfit::FurnitureModel> models;
  cadfit::PlanesPipelineResult r;
};

/// The pipeline on one laser scan (empty `models` when the data is absent).
RoomRun run_room(const std::string& scan_name) {
  RoomRun o;
  const fs::path pcd = cadfit_test::data_path("pcl_data_repo/" + scan_name);
  const fs::path desk = cadfit_test::data_path("meshes/sweethome3d/furniture/desk/desk.obj");
  if (!fs::exists(pcd) || !fs::exists(desk)) return o;
  const cadfit::CloudD scan = cadfit::read_cloud<double>(pcd);
  const fs::path manifest =
      cadfit_test::write_sh3d_manifest(fs::path(CADFIT_TEST_BINARY_DIR) / "room-sh3d-models.txt");
  o.models = cadfit::load_furniture_models(desk.parent_path().parent_path(), 0.02, {}, manifest);
  cadfit::PlanesPipelineOptions options;            // a laser: fixed thresholds
  options.planes.sensor = Eigen::Vector3d::Zero();  // one station: free space is evidence
  const std::clock_t c0 = std::clock();
  o.r = cadfit::run_planes_pipeline(scan, o.models, cadfit::default_rules(), options);
  std::printf("%s: %zu planes, %zu hypotheses; wall s: planes %.2f, fits %.2f; CPU %.2f s\n",
              scan_name.c_str(), o.r.segmentation.planes.size(), o.r.hypotheses.size(),
              o.r.seconds_planes, o.r.seconds_fits,
              static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC);
  for (const auto& f : o.r.fits) {
    const Eigen::Vector3d t = f.T_scene_model.translation;
    std::printf("%s: %-6s %-44s at (%.3f, %.3f, %.3f) yaw %7.2f coverage %.3f%s %s\n",
                scan_name.c_str(), o.r.hypotheses[f.hypothesis].class_name.c_str(),
                o.models[f.model].name.c_str(), t.x(), t.y(), t.z(),
                yaw_deg(f.T_scene_model.rotation), f.coverage.coverage,
                f.snapped_to_room ? " squared" : "", f.message.c_str());
  }
  return o;
}

/// The largest `axis` coordinate of the posed model's samples at its origin's height (the top
/// surface or the seat, model z within 2 cm of 0) whose `other` coordinate lies within 2.5 cm of
/// `at`: the model's edge on that side.
double edge(const cadfit::FurnitureFit& f, const cadfit::FurnitureModel& m, int axis, int other,
            double at) {
  double e = -1e9;
  for (Eigen::Index i = 0; i < m.samples.points.cols(); ++i) {
    if (std::abs(m.samples.points(2, i)) > 0.02) continue;
    const Eigen::Vector3d p = f.T_scene_model * Eigen::Vector3d(m.samples.points.col(i));
    if (std::abs(p(other) - at) < 0.025) e = std::max(e, p(axis));
  }
  return e;
}

}  // namespace

TEST_CASE("room_scan1.pcd: both tables and the chair, square to the room, nothing else",
          "[pipeline][planes][laser][data]") {
  CADFIT_REQUIRE_DATA(pcd, "pcl_data_repo/room_scan1.pcd");
  CADFIT_REQUIRE_DATA(library, "meshes/sweethome3d/furniture/desk/desk.obj");
  if (CADFIT_ROOM_SANITIZED) {
    WARN("room_scan1: skipped under the sanitizers (a minute per run)");
    return;
  }
  const RoomRun o = run_room("room_scan1.pcd");
  REQUIRE(!o.models.empty());
  int wall_desk = 0, side_table = 0, chairs = 0, others = 0;
  for (const auto& f : o.r.fits) {
    if (!f.accepted) continue;
    const std::string& cls = o.r.hypotheses[f.hypothesis].class_name;
    const cadfit::FurnitureModel& m = o.models[f.model];
    const Eigen::Vector3d t = f.T_scene_model.translation;
    const double yaw = yaw_deg(f.T_scene_model.rotation);
    CHECK(f.status == cadfit::Status::ok);
    if (cls == "desk" && std::hypot(t.x() - 0.31, t.y() + 1.05) < 0.5) {
      ++wall_desk;
      CHECK(std::abs(t.z() + 0.539) < 0.05);
      CHECK(angle_error_deg(yaw, -0.9, 180.0) < 5.0);
      CHECK(std::abs(edge(f, m, 1, 0, 0.2) + 0.775) < 0.05);
    } else if (cls == "desk" && std::hypot(t.x() + 1.8, t.y() + 0.45) < 0.6) {
      ++side_table;
      CHECK(std::abs(t.z() + 0.581) < 0.05);
      CHECK(angle_error_deg(yaw, 88.3, 180.0) < 5.0);
      // The edge is the top's front face (README): −1.369 at y = −0.45.
      CHECK(std::abs(edge(f, m, 0, 1, -0.45) + 1.369) < 0.05);
    } else if (cls == "chair" && std::hypot(t.x() + 1.06, t.y() + 0.7) < 0.3) {
      ++chairs;
      CHECK(std::abs(t.z() + 0.769) < 0.05);
      CHECK(angle_error_deg(yaw, 171.5, 360.0) < 5.0);  // the backrest on the −y side
      CHECK(std::abs(t.x() + 1.055) < 0.05);
      CHECK(std::abs(edge(f, m, 1, 0, -1.07) + 0.521) < 0.05);
    } else {
      ++others;
      UNSCOPED_INFO("unexpected " << cls << " " << m.name << " at " << t.transpose());
    }
  }
  CHECK(wall_desk == 1);
  CHECK(side_table == 1);
  CHECK(chairs == 1);
  CHECK(others == 0);
}

TEST_CASE("room_scan2.pcd: the chair seen from the front, nothing else",
          "[pipeline][planes][laser][data]") {
  CADFIT_REQUIRE_DATA(pcd, "pcl_data_repo/room_scan2.pcd");
  CADFIT_REQUIRE_DATA(library, "meshes/sweethome3d/furniture/desk/desk.obj");
  if (CADFIT_ROOM_SANITIZED) {
    WARN("room_scan2: skipped under the sanitizers");
    return;
  }
  const RoomRun o = run_room("room_scan2.pcd");
  REQUIRE(!o.models.empty());
  int chairs = 0, others = 0;
  for (const auto& f : o.r.fits) {
    if (!f.accepted) continue;
    const std::string& cls = o.r.hypotheses[f.hypothesis].class_name;
    const cadfit::FurnitureModel& m = o.models[f.model];
    const Eigen::Vector3d t = f.T_scene_model.translation;
    if (cls == "chair" && std::hypot(t.x() - 0.45, t.y() - 1.05) < 0.3) {
      ++chairs;
      CHECK(f.status == cadfit::Status::ok);
      CHECK(std::abs(t.z() + 0.82) < 0.05);
      CHECK(angle_error_deg(yaw_deg(f.T_scene_model.rotation), -5.6, 360.0) < 5.0);
      // The posed backrest's centre in x (samples 0.3–0.6 m above the seat): 0.491.
      double lo = 1e9, hi = -1e9;
      for (Eigen::Index i = 0; i < m.samples.points.cols(); ++i) {
        const double z = m.samples.points(2, i);
        if (z < 0.3 || z > 0.6) continue;
        const Eigen::Vector3d p = f.T_scene_model * Eigen::Vector3d(m.samples.points.col(i));
        lo = std::min(lo, p.x());
        hi = std::max(hi, p.x());
      }
      UNSCOPED_INFO("backrest x " << lo << " .. " << hi);
      CHECK(std::abs(0.5 * (lo + hi) - 0.491) < 0.05);
    } else {
      ++others;
      UNSCOPED_INFO("unexpected " << cls << " " << m.name << " at " << t.transpose());
    }
  }
  CHECK(chairs == 1);
  CHECK(others == 0);
}
