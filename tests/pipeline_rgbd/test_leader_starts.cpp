// The leader starts (fit/detection.hpp `FitOptions::leader_starts`) on a rendered frame with a
// known truth: a bottle standing upright before a wall, whose own fit ended upside down and
// 10 cm off (as CPD's true bottle did on cadfit-demo seed 4), while a shorter, slimmer bottle
// (another model of the class) sits upright where the object is. The leader's pose, rescaled to
// the true model's height and solved on by scale-ICP, gives the true model its true pose and
// size; a model is never started from its own pose, and bad options are named.
#include <algorithm>
#include <cmath>
#include <numbers>

#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "rendered_frame.hpp"
#include "support/catch.hpp"

using namespace rendered_frame;

namespace {

double leader_up_deg(const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
  const double c = std::clamp(a.rotation.col(2).dot(b.rotation.col(2)), -1.0, 1.0);
  return std::acos(c) * 180 / std::numbers::pi;
}

}  // namespace

TEST_CASE("leader starts give a lost true model the pose a similar model found",
          "[pipeline_rgbd][leader]") {
  const cadfit::TriangleMeshD bottle = cadfit::make_bottle(cadfit::BottleShape{});
  cadfit::BottleShape other_shape;
  other_shape.height = 200;
  other_shape.body_radius = 34;
  other_shape.body_height = 120;
  const cadfit::TriangleMeshD other = cadfit::make_bottle(other_shape);
  const cadfit::Similarity3d T = upright(0.12);
  const Frame f = render(bottle, T);
  cadfit::ModelLibrary library;
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  library.add("other", other, spec);
  library.add("bottle", bottle, spec);
  const cadfit::LibraryModel& model = library[1];

  cadfit::FitOptions options;
  cadfit::ViewEvidenceOptions metres;
  metres.depth_scale = 1.0;
  options.evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, metres);
  options.leader_starts = 1;
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = 1.0;
  co.target_points = 600;
  const auto cloud = cadfit::object_cloud(f.depth, f.mask, K, co);
  REQUIRE(cloud.status == cadfit::Status::ok);
  const cadfit::detail::DetectionScan scan = cadfit::detail::detection_scan(cloud.cloud, options);

  // The true model's fit: upside down, 10 cm off along the camera's x.
  cadfit::detail::ModelStarts m;
  m.window = cadfit::ScaleBounds{1000.0 / 1.3, 1000.0 / 0.7};
  cadfit::Similarity3d lost = cadfit::detail::flipped_pose(model, T);
  lost.translation += Eigen::Vector3d(0.10, 0.0, 0.0);
  m.fit.model_index = 1;
  m.fit.T_camera_model = lost;
  m.fit.T_model_scan = lost.inverse();
  m.fit.inlier_rate = cadfit::detail::scan_inlier(scan, model, m.fit.T_model_scan);
  m.fit.score = cadfit::detail::pose_score(options, model, lost, m.fit.inlier_rate);
  const double before = m.fit.score;

  // The leader: the other bottle upright on the object's base, its height the object's (as a
  // wrong model at the size that fills the view).
  const double h_true = cadfit::detail::sample_height(model);
  const double h_other = cadfit::detail::sample_height(library[0]);
  REQUIRE(h_other < 0.9 * h_true);
  cadfit::Similarity3d lead = T;
  lead.scale = T.scale * h_true / h_other;
  cadfit::detail::FinalLeaders leaders;
  leaders.poses = {lead};
  leaders.index = {0};
  leaders.heights = {h_other};
  leaders.best_score = 1.0;

  REQUIRE(cadfit::detail::leader_starts_model(scan, model, 1, options, leaders, m));
  const cadfit::ModelFit& fit = m.fit;
  CHECK(fit.leader_started);
  CHECK(fit.score > before);
  CHECK(leader_up_deg(fit.T_camera_model, T) < 3.0);
  CHECK(std::abs(fit.scale() / T.scale - 1.0) < 0.03);
  CHECK((fit.T_camera_model.translation - T.translation).norm() < 0.010);  // the demo's gross bar

  // The leader itself is not started from its own pose.
  cadfit::detail::ModelStarts own;
  own.window = m.window;
  own.fit.model_index = 0;
  own.fit.T_camera_model = lost;
  own.fit.T_model_scan = lost.inverse();
  own.fit.score = 0.0;
  CHECK_FALSE(cadfit::detail::leader_starts_model(scan, library[0], 0, options, leaders, own));
  CHECK((own.fit.T_camera_model.translation - lost.translation).norm() == 0.0);

  // final_leaders: the best-scoring models' poses, best first.
  std::vector<cadfit::detail::ModelStarts> models(2);
  models[0].fit.score = 0.3;
  models[0].fit.T_camera_model = lost;
  models[1].fit.score = 0.6;
  models[1].fit.T_camera_model = T;
  const cadfit::detail::FinalLeaders top = cadfit::detail::final_leaders(models, library, options);
  REQUIRE(top.index.size() == 1);
  CHECK(top.index.front() == 1);
  CHECK(top.best_score == 0.6);
  CHECK(top.heights.front() == h_true);
  CHECK((top.poses.front().translation - T.translation).norm() == 0.0);

  cadfit::FitOptions bad;
  bad.leader_search_within = -0.1;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.leader_search_within = 1.5;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.leader_search_within = 0.2;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}
