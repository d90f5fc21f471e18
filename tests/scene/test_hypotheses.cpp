// Rules → hypotheses → initial poses (cadfit/scene/hypotheses.hpp) on the simulated office.
#include <cadfit/scene/hypotheses.hpp>

#include <cmath>
#include <map>
#include <numbers>
#include <string>

#include "office_fixture.hpp"
#include "support/catch.hpp"

using Eigen::Vector3d;
using scene_test::angle_diff_deg;
using scene_test::majority_object;
using scene_test::yaw_deg;

namespace {

/// The hypotheses of the default office, with the ground-truth object of each anchor plane.
struct Matched {
  std::vector<cadfit::Hypothesis> hyps;
  std::vector<std::uint32_t> object;  // per hypothesis: majority object of its anchor plane
};

Matched office_hypotheses(const cadfit::RuleSet& rules = cadfit::default_rules()) {
  const auto& f = scene_test::office();
  Matched m;
  m.hyps = cadfit::make_hypotheses(f.seg, rules);
  for (const auto& h : m.hyps)
    m.object.push_back(majority_object(f.seg.planes[h.anchor_plane], f.scan.object_ids).first);
  return m;
}

}  // namespace

TEST_CASE("office: one hypothesis of the right class per piece of furniture",
          "[scene][hypotheses]") {
  const auto& f = scene_test::office();
  const Matched m = office_hypotheses();
  std::map<std::uint32_t, std::vector<std::size_t>> per_object;
  std::map<std::string, int> per_class;
  for (std::size_t k = 0; k < m.hyps.size(); ++k) {
    per_object[m.object[k]].push_back(k);
    ++per_class[m.hyps[k].class_name];
    // Every hypothesis's class is its anchor object's class: in particular no table from a seat.
    INFO("hypothesis " << k << " " << m.hyps[k].class_name);
    CHECK(m.hyps[k].class_name == f.scene.objects[m.object[k]].class_name);
  }
  for (std::size_t obj = 0; obj < f.scene.objects.size(); ++obj) {
    INFO("object " << obj << " " << f.scene.objects[obj].class_name);
    CHECK(per_object[static_cast<std::uint32_t>(obj)].size() == 1);
  }
  CHECK(per_class["floor"] == 1);
  CHECK(per_class["wall"] == 4);
  CHECK(per_class["desk"] == 3);
  CHECK(per_class["conference_table"] == 1);
  CHECK(per_class["chair"] == 5);
  CHECK(per_class["shelf"] == 1);
  CHECK(per_class.count("ceiling") == 0);
  // The shelf's hypothesis gathered its boards.
  for (const auto& h : m.hyps)
    if (h.class_name == "shelf") CHECK(h.support_planes.size() >= 2);
}

// Pose tolerances: translation within 5 cm horizontally (20 cm for chairs, whose seats are partly
// hidden by the desks in front of them, which shifts the seen seat's centre) and 2 cm vertically
// of the truth; PCA yaw within 5° modulo 180° (one of the two candidates within 5°); backrest yaw
// within 5° (not modulo 180°).
TEST_CASE("office: initial poses and crop boxes match the ground truth", "[scene][hypotheses]") {
  const auto& f = scene_test::office();
  const Matched m = office_hypotheses();
  for (std::size_t k = 0; k < m.hyps.size(); ++k) {
    const cadfit::Hypothesis& h = m.hyps[k];
    if (h.class_name == "floor" || h.class_name == "wall") continue;
    INFO("hypothesis " << k << " " << h.class_name);
    const cadfit::sim::SceneObject& truth = f.scene.objects[m.object[k]];
    const double true_yaw = yaw_deg(truth.pose.rotation);
    REQUIRE(!h.initial_poses.empty());
    for (const auto& T : h.initial_poses) {
      CHECK((T.rotation.col(2) - Vector3d::UnitZ()).norm() < 1e-12);  // model z = up
      CHECK(std::abs(T.rotation.determinant() - 1.0) < 1e-12);
      CHECK(T.scale == 1.0);
      const Vector3d dt = T.translation - truth.pose.translation;
      CHECK(std::hypot(dt.x(), dt.y()) < (h.class_name == "chair" ? 0.2 : 0.05));
      CHECK(std::abs(dt.z()) < 0.02);
    }
    if (h.class_name == "chair") {
      REQUIRE(h.initial_poses.size() == 1);  // the backrest resolves the direction
      CHECK(angle_diff_deg(yaw_deg(h.initial_poses[0].rotation), true_yaw) < 5.0);
    } else {
      // PCA's two, then a pair per wall direction (HypothesisOptions::wall_yaw_candidates).
      REQUIRE(h.initial_poses.size() >= 2);
      REQUIRE(h.initial_poses.size() % 2 == 0);
      for (std::size_t c = 0; c < h.initial_poses.size(); c += 2)
        CHECK(angle_diff_deg(yaw_deg(h.initial_poses[c].rotation),
                             yaw_deg(h.initial_poses[c + 1].rotation)) ==
              Approx(180.0).margin(1e-9));
      // The room's walls run along x and y: wall-aligned candidates are square to them.
      for (std::size_t c = 2; c < h.initial_poses.size(); ++c)
        CHECK(angle_diff_deg(yaw_deg(h.initial_poses[c].rotation), 0.0, 90.0) < 2.0);
      const double y0 = yaw_deg(h.initial_poses[0].rotation),
                   y1 = yaw_deg(h.initial_poses[1].rotation);
      CHECK(std::min(angle_diff_deg(y0, true_yaw), angle_diff_deg(y1, true_yaw)) < 5.0);
    }
    // The crop box holds nearly all the object's scan points (legs included).
    std::size_t total = 0, inside = 0;
    for (std::size_t i = 0; i < f.scan.cloud.size(); ++i) {
      if (f.scan.object_ids[i] != m.object[k]) continue;
      ++total;
      inside += h.crop_box.contains(f.scan.cloud.point(i)) ? 1 : 0;
    }
    CHECK(static_cast<double>(inside) >= 0.95 * static_cast<double>(total));
    // ... and no floor point (it starts 2 cm above the ground).
    const auto in_box = cadfit::points_in_box(f.scan.cloud, h.crop_box);
    for (const auto i : in_box) CHECK(f.scan.cloud.point(i).z() > 0.0);
  }
}

TEST_CASE("rules from text give the same hypotheses; a user class replaces a built-in one",
          "[scene][hypotheses]") {
  const Matched builtin = office_hypotheses();
  const Matched from_text =
      office_hypotheses(cadfit::parse_rules(cadfit::to_text(cadfit::default_rules())));
  REQUIRE(from_text.hyps.size() == builtin.hyps.size());
  for (std::size_t k = 0; k < builtin.hyps.size(); ++k) {
    CHECK(from_text.hyps[k].class_name == builtin.hyps[k].class_name);
    CHECK(from_text.hyps[k].anchor_plane == builtin.hyps[k].anchor_plane);
  }
  // Rename the chair to "office_chair" through text, and drop the shelf: its boards go unclaimed.
  std::string text = cadfit::to_text(cadfit::default_rules());
  text.replace(text.find("class chair"), 11, "class office_chair");
  const auto begin = text.find("class shelf"), end = text.find("end\n", begin) + 4;
  text.erase(begin, end - begin);
  const Matched edited = office_hypotheses(cadfit::parse_rules(text));
  std::map<std::string, int> per_class;
  for (const auto& h : edited.hyps) ++per_class[h.class_name];
  CHECK(per_class["office_chair"] == 5);
  CHECK(per_class.count("chair") == 0);
  CHECK(per_class.count("shelf") == 0);
  CHECK(per_class["desk"] == 3);
}

// The paper's Table I experiment: a table top rotated to 12, 25, 55, 90, 125 and 160 degrees,
// its yaw estimated by PCA of the scanned top. Günther et al. report PCA errors of 3–9°; the
// density-independent PCA over occupied cells keeps the error modulo 180° under 3° here.
// One angle runs in every build, the other five in the release build only ([heavy]: the six
// took 58 s under the sanitizers), as the pipeline's Table I cases.
namespace {
void check_table1_pca_yaw(double yaw) {
  INFO("yaw " << yaw);
  const Eigen::Matrix3Xd pts = scene_test::table1_scan(yaw).points;
  const cadfit::PlaneSegmentation seg = cadfit::extract_planes(pts);
  const auto hyps = cadfit::make_hypotheses(seg);
  const cadfit::Hypothesis* desk = nullptr;
  for (const auto& h : hyps)
    if (h.class_name == "desk") desk = &h;
  REQUIRE(desk != nullptr);
  REQUIRE(desk->initial_poses.size() == 2);
  const double error = angle_diff_deg(yaw_deg(desk->initial_poses[0].rotation), yaw, 180.0);
  CHECK(error < 3.0);
  // Opt-in wall-aligned candidates: the walls were cut away, so there are none.
  cadfit::HypothesisOptions walls;
  walls.wall_yaw_candidates = 1;
  for (const auto& h : cadfit::make_hypotheses(seg, cadfit::default_rules(), walls))
    if (h.class_name == "desk") CHECK(h.initial_poses.size() == 2);
}
}  // namespace

TEST_CASE("PCA yaw of a scanned table top at Table I's 25 degrees", "[scene][hypotheses][table1]") {
  check_table1_pca_yaw(25.0);
}

TEST_CASE("PCA yaw of a scanned table top at the paper's other Table I angles",
          "[scene][hypotheses][table1][heavy]") {
  for (const double yaw : {12.0, 55.0, 90.0, 125.0, 160.0}) check_table1_pca_yaw(yaw);
}

// Opt-in wall-aligned candidates on the simulated office (walls along x and y): PCA-yaw
// hypotheses get a pair square to the walls after PCA's two, unless PCA's axis already is.
TEST_CASE("wall-aligned yaw candidates are square to the walls", "[scene][hypotheses]") {
  const auto& f = scene_test::office();
  cadfit::HypothesisOptions walls;
  walls.wall_yaw_candidates = 1;
  const auto plain = cadfit::make_hypotheses(f.seg);
  const auto with_walls = cadfit::make_hypotheses(f.seg, cadfit::default_rules(), walls);
  REQUIRE(plain.size() == with_walls.size());
  std::size_t extra = 0;
  for (std::size_t k = 0; k < plain.size(); ++k) {
    const auto& h = with_walls[k];
    INFO("hypothesis " << k << " " << h.class_name);
    REQUIRE(h.initial_poses.size() >= plain[k].initial_poses.size());
    for (std::size_t c = 0; c < plain[k].initial_poses.size(); ++c)
      CHECK((h.initial_poses[c].rotation - plain[k].initial_poses[c].rotation).norm() == 0.0);
    const double pca = yaw_deg(plain[k].initial_poses[0].rotation);
    if (plain[k].initial_poses.size() == 2 && angle_diff_deg(pca, 0.0, 90.0) > 15.0)
      CHECK(h.initial_poses.size() == 4);
    for (std::size_t c = plain[k].initial_poses.size(); c < h.initial_poses.size(); ++c) {
      ++extra;
      CHECK(angle_diff_deg(yaw_deg(h.initial_poses[c].rotation), 0.0, 90.0) < 1.0);
    }
  }
  INFO("wall-aligned candidates: " << extra);
  CHECK(extra % 2 == 0);
}
