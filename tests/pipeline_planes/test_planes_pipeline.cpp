// The planes-to-hypotheses pipeline (cadfit/pipeline/planes.hpp): the constrained ICP step, the
// paper's Table I experiment, the simulated office end to end, verification by coverage, the
// hybrid map and bad input.
#include <cadfit/pipeline/planes.hpp>
#include <cadfit/sim/office.hpp>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "scene/office_fixture.hpp"
#include "support/catch.hpp"

using Eigen::Vector3d;

namespace {

constexpr double deg = std::numbers::pi / 180.0;

using scene_test::angle_diff_deg;
using scene_test::yaw_deg;

/// The procedural office models, one per class, in their canonical frames.
std::vector<cadfit::FurnitureModel> office_models(const cadfit::sim::OfficeOptions& o = {}) {
  std::vector<cadfit::FurnitureModel> m;
  m.push_back(cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table(o.desk)));
  m.push_back(cadfit::make_furniture_model("conference_table", "conference_table",
                                           cadfit::sim::make_table(o.conference_table)));
  m.push_back(cadfit::make_furniture_model("chair", "chair", cadfit::sim::make_chair(o.chair)));
  m.push_back(cadfit::make_furniture_model("shelf", "shelf", cadfit::sim::make_shelf(o.shelf)));
  return m;
}

/// The default office, scanned from its three default stations at 0.5° (σ = 5 mm; the scan of
/// the scene tests' fixture, tests/scene/office_fixture.hpp), and the pipeline run on it once
/// per test executable.
struct Office {
  const cadfit::sim::OfficeScene& scene = scene_test::office().scene;
  const cadfit::sim::Scan& scan = scene_test::office().scan;
  std::vector<cadfit::FurnitureModel> models = office_models();
  cadfit::PlanesPipelineResult result = cadfit::run_planes_pipeline(scan.cloud, models);
};

const Office& office() {
  static const Office o;
  return o;
}

bool is_furniture(const std::string& c) {
  return c == "desk" || c == "conference_table" || c == "chair" || c == "shelf";
}

/// Yaw period of a class's model symmetry: tables look the same turned by 180°.
double yaw_period(const std::string& c) {
  return c == "desk" || c == "conference_table" ? 180.0 : 360.0;
}

}  // namespace

TEST_CASE("YawPointToPoint recovers a yaw + translation in one step and keeps roll/pitch",
          "[pipeline][planes]") {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix3Xd p(3, 200);
  for (Eigen::Index i = 0; i < p.cols(); ++i) p.col(i) = Vector3d(u(rng), 2 * u(rng), 0.5 * u(rng));
  for (const Vector3d& axis : std::vector<Vector3d>{Vector3d::UnitZ(), Vector3d::UnitX(),
                                                    Vector3d(1, 1, 1).normalized()}) {
    const Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, axis).toRotationMatrix();
    const Vector3d t(0.3, -0.2, 0.1);
    cadfit::CorrespondenceSums sums(p.rowwise().mean(), Vector3d::Zero());
    for (Eigen::Index i = 0; i < p.cols(); ++i) sums.add(p.col(i), R * p.col(i) + t);
    cadfit::YawPointToPoint est;
    est.axis = axis;
    const cadfit::Similarity3d T = est.update(sums, cadfit::Similarity3d::identity());
    CHECK((T.rotation - R).norm() < 1e-12);
    CHECK((T.translation - t).norm() < 1e-12);
  }
  // A target tilted about x: the step stays a pure rotation about z (the best yaw).
  const Eigen::Matrix3d tilt = Eigen::AngleAxisd(0.2, Vector3d::UnitX()).toRotationMatrix();
  cadfit::CorrespondenceSums sums(Vector3d::Zero(), Vector3d::Zero());
  for (Eigen::Index i = 0; i < p.cols(); ++i) sums.add(p.col(i), tilt * p.col(i));
  const cadfit::Similarity3d T =
      cadfit::YawPointToPoint{}.update(sums, cadfit::Similarity3d::identity());
  CHECK((T.rotation.col(2) - Vector3d::UnitZ()).norm() < 1e-12);
  CHECK(std::abs(T.rotation.determinant() - 1.0) < 1e-12);
}

// YawPointToPlane: pairs on three orthogonal faces (a box corner; the faces' normals as target
// normals), target = the source turned 0.1 rad about the axis and moved. The linearised step is
// exact in translation and first-order in the angle, so a few ICP iterations (with exact
// correspondences: the pairs are re-made at each step from the known truth) converge to it.
TEST_CASE("YawPointToPlane: the 4-DoF point-to-plane step converges to a known yaw + translation",
          "[pipeline][planes]") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Eigen::Matrix3Xd p(3, 300), n(3, 300);
  for (Eigen::Index i = 0; i < p.cols(); ++i) {
    const int face = static_cast<int>(i % 3);
    Vector3d q(u(rng), u(rng), u(rng));
    q(face) = 0.0;
    p.col(i) = q;
    n.col(i) = Vector3d::Unit(face);
  }
  for (const Vector3d& axis :
       std::vector<Vector3d>{Vector3d::UnitZ(), Vector3d(0, 1, 1).normalized()}) {
    const cadfit::Similarity3d truth = cadfit::Similarity3d::rigid(
        Eigen::AngleAxisd(0.1, axis).toRotationMatrix(), Vector3d(0.05, -0.03, 0.02));
    cadfit::YawPointToPlane est;
    est.axis = axis;
    cadfit::Similarity3d T = cadfit::Similarity3d::identity();
    for (int it = 0; it < 8; ++it) {
      cadfit::PointToPlaneSums sums(Vector3d(0.3, 0.3, 0.3));
      for (Eigen::Index i = 0; i < p.cols(); ++i)
        est.add(sums, p.col(i), T * Vector3d(p.col(i)), truth * Vector3d(p.col(i)),
                truth.rotation * Vector3d(n.col(i)), 1.0);
      T = est.update(sums, T);
    }
    CHECK((T.rotation - truth.rotation).norm() < 1e-9);
    CHECK((T.translation - truth.translation).norm() < 1e-9);
    // Only a rotation about the axis: the axis is fixed by every step.
    CHECK((T.rotation * axis - axis).norm() < 1e-12);
  }
  cadfit::PointToPlaneSums empty;
  CHECK_THROWS_AS(cadfit::YawPointToPlane{}.update(empty, cadfit::Similarity3d::identity()),
                  cadfit::Error);
}

// run_gates: the gates are run in order from where the previous one ended, iterations summed.
TEST_CASE("run_gates: coarse-to-fine gates, iterations summed, bad schedule rejected",
          "[pipeline][planes]") {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  Eigen::Matrix3Xd target(3, 500);
  for (Eigen::Index i = 0; i < target.cols(); ++i)
    target.col(i) = Vector3d(u(rng), 0.6 * u(rng), 0.3 * u(rng));
  const cadfit::Similarity3d truth = cadfit::Similarity3d::rigid(
      Eigen::AngleAxisd(0.05, Vector3d::UnitZ()).toRotationMatrix(), Vector3d(0.04, 0.02, 0.0));
  const Eigen::Matrix3Xd source = truth.inverse().rotation * target;
  const Eigen::Matrix3Xd src = source.colwise() + truth.inverse().translation;
  cadfit::Icp<cadfit::YawPointToPoint> icp;
  const auto prepared = icp.prepare(target);
  cadfit::GateSchedule schedule;
  schedule.gates = {0.5, 0.2, 0.05};
  schedule.convergence = cadfit::Convergence{};
  const cadfit::Result r =
      cadfit::run_gates(icp, src, prepared, cadfit::Similarity3d::identity(), schedule);
  CHECK(r.status == cadfit::Status::ok);
  CHECK((r.transform.rotation - truth.rotation).norm() < 1e-6);
  CHECK((r.transform.translation - truth.translation).norm() < 1e-6);
  CHECK(r.iterations >= 3);  // at least one per gate
  schedule.gates.clear();
  CHECK_THROWS_AS(cadfit::run_gates(icp, src, prepared, cadfit::Similarity3d::identity(), schedule),
                  cadfit::Error);
}

// The paper's Table I: a table rotated to 12, 25, 55, 90, 125 and 160 degrees, scanned from one
// off-axis station. Günther et al. report PCA yaw errors of 3–9° and after ICP errors under 0.5°.
// Asserted here: the PCA yaw within 9° (modulo 180°, the PCA ambiguity), the fitted yaw within
// 0.5° (modulo 180°: the table is symmetric under a half turn) and the position within 2 cm.
namespace {
// One desk scanned at `yaw` degrees (0.25° scan steps), PCA's initial yaw and the fitted one.
void check_table1_yaw(const cadfit::FurnitureModel& desk, double yaw) {
  INFO("yaw " << yaw);
  const scene_test::Table1Scan t = scene_test::table1_scan(yaw);
  const auto& pose = t.pose;
  const Eigen::Matrix3Xd& pts = t.points;
  const cadfit::PlaneSegmentation seg = cadfit::extract_planes(pts);
  const auto hyps = cadfit::make_hypotheses(seg);
  const cadfit::Hypothesis* h = nullptr;
  for (const auto& x : hyps)
    if (x.class_name == "desk") h = &x;
  REQUIRE(h != nullptr);
  const double pca_error = angle_diff_deg(yaw_deg(h->initial_poses[0].rotation), yaw, 180.0);
  const cadfit::FurnitureFit fit = cadfit::fit_hypothesis(pts, *h, desk);
  const double icp_error = angle_diff_deg(yaw_deg(fit.T_scene_model.rotation), yaw, 180.0);
  const double pos_error = (fit.T_scene_model.translation - pose.translation).norm();
  std::printf(
      "table1 yaw %5.1f: PCA error %.3f deg, ICP error %.3f deg, position %.4f m, coverage "
      "%.3f\n",
      yaw, pca_error, icp_error, pos_error, fit.coverage.coverage);
  CHECK(pca_error < 9.0);
  CHECK(icp_error < 0.5);
  CHECK(pos_error < 0.02);
  CHECK(fit.accepted);
}
}  // namespace

// One yaw in every build; the other five in the release builds (about 25 s of CPU each under
// the sanitizers, where the one yaw already runs every stage).
TEST_CASE("Table I: PCA yaw, then ICP yaw within half a degree (25 deg)",
          "[pipeline][planes][table1]") {
  check_table1_yaw(cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table()), 25.0);
}

TEST_CASE("Table I: PCA yaw, then ICP yaw within half a degree (5 more yaws)",
          "[pipeline][planes][table1][heavy]") {
  const cadfit::FurnitureModel desk =
      cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table());
  for (const double yaw : {12.0, 55.0, 90.0, 125.0, 160.0}) check_table1_yaw(desk, yaw);
}

// The height gate (`FurnitureFitOptions::max_height_change`) measures from the nearest level
// the scan shows: the anchor's height or another horizontal plane in the crop box
// (`Hypothesis::level_heights`). A desk hypothesis started 0.15 m above its top sinks back
// onto it: rejected when no level is there, accepted when the top is a level, rejected again
// when the only level is somewhere else.
TEST_CASE("fit_hypothesis: the height gate counts the crop's levels", "[pipeline][planes]") {
  const cadfit::FurnitureModel desk =
      cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table());
  cadfit::sim::Room room;
  room.length = 5.0;
  room.width = 5.0;
  const auto pose = cadfit::sim::pose_xyz_yaw(2.5, 2.5, 0.72, 25.0 * deg);
  const cadfit::sim::OfficeScene scene = cadfit::sim::make_scene(
      room, {{"desk", pose, cadfit::sim::make_table(cadfit::sim::desk_size())}});
  cadfit::sim::ScannerOptions opt;
  opt.stations = {{0.9, 1.2, 1.2}};
  opt.min_elevation_deg = -60;
  opt.max_elevation_deg = 0;
  const cadfit::sim::Scan scan = cadfit::sim::scan_scene(scene, opt);
  const cadfit::PlaneSegmentation seg = cadfit::extract_planes(scan.cloud.points);
  const auto hyps = cadfit::make_hypotheses(seg);
  const cadfit::Hypothesis* found = nullptr;
  for (const auto& x : hyps)
    if (x.class_name == "desk") found = &x;
  REQUIRE(found != nullptr);
  cadfit::Hypothesis h = *found;
  for (auto& T : h.initial_poses) T.translation.z() += 0.15;
  auto fit = [&](std::vector<double> levels) {
    h.level_heights = std::move(levels);
    return cadfit::fit_hypothesis(scan.cloud.points, h, desk);
  };
  const cadfit::FurnitureFit none = fit({});
  INFO(none.message);
  // It sank from 0.87 back to the top (ending 2.8 cm from it, measured; walls in the crop).
  CHECK(std::abs(none.T_scene_model.translation.z() - 0.72) < 0.05);
  CHECK(none.coverage.accepted);
  CHECK(!none.accepted);
  const cadfit::FurnitureFit top = fit({0.72});
  CHECK(top.accepted);
  CHECK((top.T_scene_model.translation - pose.translation).norm() < 0.05);
  const cadfit::FurnitureFit elsewhere = fit({0.40});
  CHECK(!elsewhere.accepted);
}

// End to end on the simulated office. Tolerances: every desk, conference table, chair and the
// shelf has exactly one accepted fit of its class within 3 cm of the true position; its yaw
// within 1° of the truth (modulo 180° for tables, whose model is symmetric; exactly for chairs
// and the shelf, whose backs break the symmetry); nothing else is accepted.
TEST_CASE("office: every piece of furniture found at its pose", "[pipeline][planes][office]") {
  const Office& o = office();
  const auto& r = o.result;
  std::printf(
      "office: %zu points, %zu planes, %zu hypotheses, %zu fits; seconds planes %.2f hyp %.3f fits "
      "%.2f map %.2f\n",
      o.scan.cloud.size(), r.segmentation.planes.size(), r.hypotheses.size(), r.fits.size(),
      r.seconds_planes, r.seconds_hypotheses, r.seconds_fits, r.seconds_map);
  std::map<std::size_t, int> matched;  // ground-truth object -> accepted fits near it
  for (const auto& f : r.fits) {
    const std::string& cls = r.hypotheses[f.hypothesis].class_name;
    std::printf(
        "  fit %-16s coverage %.3f rmse %.4f iters %3d crop %6zu accepted %d at (%.3f %.3f %.3f) "
        "yaw %.2f\n",
        cls.c_str(), f.coverage.coverage, f.rmse, f.iterations, f.crop_points, f.accepted ? 1 : 0,
        f.T_scene_model.translation.x(), f.T_scene_model.translation.y(),
        f.T_scene_model.translation.z(), yaw_deg(f.T_scene_model.rotation));
    if (!f.accepted) continue;
    CHECK(o.models[f.model].class_name == cls);
    // The nearest ground-truth object of the same class.
    std::size_t best = 0;
    double best_d = std::numeric_limits<double>::infinity();
    for (std::size_t k = 0; k < o.scene.objects.size(); ++k) {
      if (o.scene.objects[k].class_name != cls) continue;
      const double d = (o.scene.objects[k].pose.translation - f.T_scene_model.translation).norm();
      if (d < best_d) {
        best_d = d;
        best = k;
      }
    }
    INFO("fit of class " << cls << " at " << f.T_scene_model.translation.transpose());
    CHECK(best_d < 0.03);
    const double yaw_error =
        angle_diff_deg(yaw_deg(f.T_scene_model.rotation),
                       yaw_deg(o.scene.objects[best].pose.rotation), yaw_period(cls));
    CHECK(yaw_error < 1.0);
    CHECK((f.T_scene_model.rotation.col(2) - Vector3d::UnitZ()).norm() < 1e-9);
    if (best_d < 0.03) ++matched[best];
  }
  for (std::size_t k = 0; k < o.scene.objects.size(); ++k) {
    if (!is_furniture(o.scene.objects[k].class_name)) continue;
    INFO("object " << k << " " << o.scene.objects[k].class_name);
    CHECK(matched[k] == 1);
  }
}

TEST_CASE("office: a wrong model is rejected by coverage, the right one accepted",
          "[pipeline][planes][office]") {
  const Office& o = office();
  const auto& hyps = o.result.hypotheses;
  int chairs = 0, tables = 0;
  for (const auto& h : hyps) {
    if (h.class_name == "chair") {
      ++chairs;
      const cadfit::FurnitureFit wrong =
          cadfit::fit_hypothesis(o.scan.cloud, h, o.models[0]);  // desk on a chair
      const cadfit::FurnitureFit right = cadfit::fit_hypothesis(o.scan.cloud, h, o.models[2]);
      std::printf("chair hypothesis: desk model coverage %.3f, chair model coverage %.3f\n",
                  wrong.coverage.coverage, right.coverage.coverage);
      CHECK_FALSE(wrong.accepted);
      CHECK(right.accepted);
      CHECK(right.coverage.coverage > wrong.coverage.coverage);
    } else if (h.class_name == "desk") {
      ++tables;
      const cadfit::FurnitureFit wrong =
          cadfit::fit_hypothesis(o.scan.cloud, h, o.models[1]);  // conference table
      std::printf("desk hypothesis: conference-table model coverage %.3f\n",
                  wrong.coverage.coverage);
      CHECK_FALSE(wrong.accepted);
    }
  }
  CHECK(chairs == 5);
  CHECK(tables == 3);
}

TEST_CASE("office: the hybrid map keeps walls and floor, drops the fitted furniture",
          "[pipeline][planes][office]") {
  const Office& o = office();
  const cadfit::HybridMap& map = o.result.map;
  std::map<std::string, std::pair<std::size_t, std::size_t>>
      per_class;  // class -> (points, residual)
  for (std::size_t i = 0; i < o.scan.cloud.size(); ++i)
    ++per_class[o.scene.objects[o.scan.object_ids[i]].class_name].first;
  for (const auto i : map.residual_indices)
    ++per_class[o.scene.objects[o.scan.object_ids[i]].class_name].second;
  for (const auto& [cls, c] : per_class) {
    const double share = static_cast<double>(c.second) / static_cast<double>(c.first);
    std::printf("hybrid map: %-16s %7zu points, %.4f left in the residual\n", cls.c_str(), c.first,
                share);
    INFO(cls);
    if (is_furniture(cls))
      CHECK(share < 0.03);
    else
      CHECK(share > 0.98);  // the floor right under the legs is explained
  }
  // The residual is exactly the listed points, in order.
  REQUIRE(static_cast<std::size_t>(map.residual.points.cols()) == map.residual_indices.size());
  for (std::size_t k = 0; k < map.residual_indices.size(); k += 997)
    CHECK(map.residual.point(k) == o.scan.cloud.point(map.residual_indices[k]));
  // Placed meshes: every accepted fit's model, posed.
  std::size_t triangles = 0;
  for (const auto& f : o.result.fits)
    if (f.accepted) triangles += o.models[f.model].mesh.triangle_count();
  CHECK(map.objects.triangle_count() == triangles);
  const cadfit::TriangleMeshD merged = cadfit::hybrid_map_mesh(map);
  CHECK(merged.vertex_count() == map.objects.vertex_count() + map.residual.size());
}

TEST_CASE("model library from folders; bad model file, bad folder and empty scan give clear errors",
          "[pipeline][planes]") {
  namespace fs = std::filesystem;
  const fs::path root = fs::temp_directory_path() / "cadfit_test_pipeline_planes_models";
  fs::remove_all(root);
  fs::create_directories(root / "desk");
  fs::create_directories(root / "chair");
  fs::create_directories(root / "empty");
  cadfit::write_mesh((root / "desk" / "desk.ply").string(), cadfit::sim::make_table());
  cadfit::write_mesh((root / "chair" / "chair.off").string(), cadfit::sim::make_chair());
  { std::ofstream(root / "chair" / "notes.txt") << "not a mesh\n"; }
  const auto models = cadfit::load_furniture_models(root);
  REQUIRE(models.size() == 2);
  CHECK(models[0].class_name == "chair");
  CHECK(models[0].name == "chair/chair.off");
  CHECK(models[1].class_name == "desk");
  CHECK(models[1].mesh.triangle_count() == cadfit::sim::make_table().triangle_count());
  CHECK(models[1].samples.size() > 1000);

  {
    std::ofstream(root / "desk" / "broken.ply")
        << "ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n";
  }
  try {
    (void)cadfit::load_furniture_models(root);
    FAIL("a broken model file was accepted");
  } catch (const cadfit::Error& e) {
    CHECK(std::string(e.what()).find("broken.ply") != std::string::npos);
  }
  CHECK_THROWS_AS(cadfit::load_furniture_models(root / "missing"), cadfit::Error);
  CHECK_THROWS_AS(cadfit::load_furniture_models(root / "empty"), cadfit::Error);
  fs::remove_all(root);

  const Eigen::Matrix3Xd empty(3, 0);
  try {
    (void)cadfit::run_planes_pipeline(empty, models);
    FAIL("an empty scan was accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::empty_input);
    CHECK(std::string(e.what()).find("scan") != std::string::npos);
  }
  CHECK_THROWS_AS(cadfit::make_furniture_model("desk", "x", cadfit::TriangleMeshD{}),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::make_furniture_model("desk", "x", cadfit::sim::make_table(), -1.0),
                  cadfit::Error);
  cadfit::FurnitureFitOptions bad;
  bad.gates.clear();
  CHECK_THROWS_AS(cadfit::fit_hypotheses(empty, {}, models, bad), cadfit::Error);
}

// resolve_overlaps: two desks on one floor patch keep the better one; a chair under a desk and a
// desk elsewhere stay.
TEST_CASE("resolve_overlaps keeps one of two desks on the same floor", "[pipeline][planes]") {
  std::vector<cadfit::FurnitureModel> models;
  models.push_back(cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table()));
  models.push_back(cadfit::make_furniture_model("chair", "chair", cadfit::sim::make_chair()));
  auto fit = [](std::size_t model, double x, double y, double z, double yaw, double coverage) {
    cadfit::FurnitureFit f;
    f.model = model;
    f.T_scene_model = cadfit::sim::pose_xyz_yaw(x, y, z, yaw * deg);
    f.coverage.coverage = coverage;
    f.accepted = true;
    return f;
  };
  std::vector<cadfit::FurnitureFit> fits{
      fit(0, 1.0, 1.0, 0.72, 0.0, 0.5),    // desk
      fit(0, 1.2, 1.1, 0.72, 20.0, 0.6),   // the same floor, better coverage: wins
      fit(1, 1.0, 1.0, 0.45, 0.0, 0.9),    // chair under the desk: another class, kept
      fit(0, 4.0, 1.0, 0.72, 90.0, 0.4)};  // a desk elsewhere: kept
  cadfit::resolve_overlaps(fits, models);
  CHECK(!fits[0].accepted);
  REQUIRE(fits[0].suppressed_by);
  CHECK(*fits[0].suppressed_by == 1);
  CHECK(fits[1].accepted);
  CHECK(fits[2].accepted);
  CHECK(fits[3].accepted);
  // Footprint overlap is a share of the first footprint: a desk inside itself is 1, disjoint 0.
  CHECK(cadfit::footprint_overlap(fits[1], models[0], fits[1], models[0]) == 1.0);
  CHECK(cadfit::footprint_overlap(fits[1], models[0], fits[3], models[0]) == 0.0);
}

// Free space: a sensor at the origin sees a wall at y = 3. A desk model placed at y = 2 stands
// in space the sensor saw through (every sample nearer than the wall along its ray); behind the
// wall, at y = 4, it is hidden, not contradicted.
TEST_CASE("free_space_violation: in front of a seen wall vs behind it", "[pipeline][planes]") {
  std::vector<Vector3d> wall;
  for (double x = -3.0; x <= 3.0; x += 0.01)
    for (double z = -2.0; z <= 2.0; z += 0.01) wall.emplace_back(x, 3.0, z);
  Eigen::Matrix3Xd W(3, static_cast<Eigen::Index>(wall.size()));
  for (std::size_t i = 0; i < wall.size(); ++i) W.col(static_cast<Eigen::Index>(i)) = wall[i];
  const cadfit::FreeSpace free = cadfit::make_free_space(W, Vector3d::Zero(), 0.3);
  const cadfit::FurnitureModel desk =
      cadfit::make_furniture_model("desk", "desk", cadfit::sim::make_table());
  const double in_front =
      cadfit::free_space_violation(free, desk, cadfit::sim::pose_xyz_yaw(0.0, 2.0, 0.0, 0.0));
  const double behind =
      cadfit::free_space_violation(free, desk, cadfit::sim::pose_xyz_yaw(0.0, 4.0, 0.0, 0.0));
  CHECK(in_front > 0.99);
  CHECK(behind == 0.0);
  // Outside the wall's field of view nothing was seen: no evidence either way.
  CHECK(cadfit::free_space_violation(free, desk, cadfit::sim::pose_xyz_yaw(0.0, -2.0, 0.0, 0.0)) ==
        0.0);
  CHECK_THROWS_AS(cadfit::make_free_space(W, Vector3d::Zero(), 0.0), cadfit::Error);
}
