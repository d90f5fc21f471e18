// The duel (metrics/view_evidence.hpp `view_duel`, fit/detection.hpp `FitOptions::duel_models`)
// on rendered frames with a known truth: a mug seen from the side with its handle in profile
// and a bottle standing upright, each in front of a wall. A pose whose handle is turned away,
// or a bottle upside down, loses to the true pose on the pixels where the two renders differ,
// and the duel stage of fit_detection turns (flips) a fit back to the truth.
#include <algorithm>
#include <cmath>
#include <limits>
#include <numbers>

#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "rendered_frame.hpp"
#include "support/catch.hpp"

using namespace rendered_frame;

namespace {

// `T` turned about the model's z axis by `deg`.
cadfit::Similarity3d turned(cadfit::Similarity3d T, double deg) {
  T.rotation =
      T.rotation * Eigen::AngleAxisd(deg * std::numbers::pi / 180, Eigen::Vector3d::UnitZ());
  return T;
}

// `T` upside down about the model's x axis through the model point `centre`.
cadfit::Similarity3d flipped(cadfit::Similarity3d T, const Eigen::Vector3d& centre) {
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).matrix();
  T.translation += T.scale * (T.rotation * (centre - Rx * centre));
  T.rotation = T.rotation * Rx;
  return T;
}

double rotation_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return cadfit::rotation_distance(a, b) * 180 / std::numbers::pi;
}

cadfit::ViewEvidenceOptions metres() {
  cadfit::ViewEvidenceOptions o;
  o.depth_scale = 1.0;
  return o;
}

const cadfit::TriangleMeshD& mug() {
  static const cadfit::TriangleMeshD m = cadfit::make_cup(cadfit::CupShape{});
  return m;
}

const cadfit::TriangleMeshD& bottle() {
  static const cadfit::TriangleMeshD m = cadfit::make_bottle(cadfit::BottleShape{});
  return m;
}

// What fit_detection's duel stage gets: the object cloud, the options with the view evidence
// and the duel, and the model's fit at `T_fit` (the incumbent).
struct Stage {
  cadfit::ModelLibrary library;
  cadfit::FitOptions options;
  cadfit::detail::DetectionScan scan;
  cadfit::detail::ModelStarts starts;
};

void set_up(Stage& s, const Frame& f, const cadfit::TriangleMeshD& mesh,
            const cadfit::Similarity3d& T_fit) {
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  s.library.add("model", mesh, spec);
  s.options.evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, metres());
  s.options.duel = cadfit::view_duel_scorer(f.depth, f.mask, K, metres());
  s.options.duel_models = 1;
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = 1.0;
  co.target_points = 600;
  const auto cloud = cadfit::object_cloud(f.depth, f.mask, K, co);
  REQUIRE(cloud.status == cadfit::Status::ok);
  s.scan = cadfit::detail::detection_scan(cloud.cloud, s.options);
  s.starts.window = cadfit::ScaleBounds{1000.0 / 1.3, 1000.0 / 0.7};
  cadfit::ModelFit& fit = s.starts.fit;
  fit.T_camera_model = T_fit;
  fit.T_model_scan = T_fit.inverse();
  fit.inlier_rate = cadfit::detail::scan_inlier(s.scan, s.library[0], fit.T_model_scan);
  fit.score = cadfit::detail::pose_score(s.options, s.library[0], T_fit, fit.inlier_rate);
}

}  // namespace

TEST_CASE("view_duel: the true handle and the upright bottle win where the renders differ",
          "[pipeline_rgbd][duel]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  const cadfit::Mask inner = cadfit::erode_mask(f.mask, 2), outer = cadfit::dilate_mask(f.mask, 2);
  // The handle turned behind the body (90°) against the truth: the truth explains the handle's
  // pixels, the turned pose leaves them uncovered.
  const auto d =
      cadfit::view_duel(f.depth, inner, outer, K, mug(), turned(T, 90), mug(), T, metres());
  CHECK(d.differing > 50);
  CHECK(d.cost_b < 0.1 * d.cost_a);
  CHECK(d.preference > 0.5);
  const auto back =
      cadfit::view_duel(f.depth, inner, outer, K, mug(), T, mug(), turned(T, 90), metres());
  CHECK(back.differing == d.differing);
  CHECK(back.preference == Approx(-d.preference));
  // The same pose twice: nothing differs, no preference.
  const auto same = cadfit::view_duel(f.depth, inner, outer, K, mug(), T, mug(), T, metres());
  CHECK(same.differing == 0);
  CHECK(same.preference == 0.0);
  // A cup without a handle is a body of revolution: a turn changes (almost) no pixel.
  cadfit::CupShape plain;
  plain.handle = false;
  const cadfit::TriangleMeshD cup = cadfit::make_cup(plain);
  const Frame fc = render(cup, T);
  const auto c =
      cadfit::view_duel(fc.depth, cadfit::erode_mask(fc.mask, 2), cadfit::dilate_mask(fc.mask, 2),
                        K, cup, turned(T, 37), cup, T, metres());
  CHECK(static_cast<double>(c.differing) < 0.02 * static_cast<double>(fc.mask.count()));
  // A bottle upside down (about its centre) against the upright truth.
  const cadfit::Similarity3d Tb = upright(0.12);
  const Frame fb = render(bottle(), Tb);
  const Eigen::Vector3d centre(0, 0, 0.5 * bottle().bounding_box().max().z());
  const auto b =
      cadfit::view_duel(fb.depth, cadfit::erode_mask(fb.mask, 2), cadfit::dilate_mask(fb.mask, 2),
                        K, bottle(), flipped(Tb, centre), bottle(), Tb, metres());
  CHECK(b.preference > 0.5);
  // Bad input: a mask of another size, a scorer with a negative border.
  const cadfit::Mask small(10, 10);
  CHECK_THROWS_AS(cadfit::view_duel(f.depth, small, outer, K, mug(), T, mug(), T, metres()),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::view_duel_scorer(f.depth, f.mask, K, metres(), -1), cadfit::Error);
  cadfit::FitOptions bad;
  bad.duel_turns = 0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_turns = 12;
  bad.duel_margin = 1.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_margin = 0.1;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
  bad.duel_min_score_share = 1.5;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_min_score_share = -0.1;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_min_score_share = 0.8;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}

TEST_CASE("fit_detection's duel turns a mug's handle back to the truth",
          "[pipeline_rgbd][duel][heavy]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  for (const double wrong : {90.0, 150.0}) {
    Stage s;
    set_up(s, f, mug(), turned(T, wrong));
    REQUIRE(cadfit::detail::duel_stage(s.scan, s.library[0], s.options, s.starts));
    const cadfit::ModelFit& fit = s.starts.fit;
    CHECK(fit.dueled);
    CHECK_FALSE(fit.duel_flipped);
    CHECK(std::fmod(wrong + fit.duel_turn_deg, 360.0) == Approx(0.0).margin(1e-6));
    CHECK(rotation_deg(fit.T_camera_model.rotation, T.rotation) < 1.0);
    CHECK(fit.duel_preference > s.options.duel_margin);
  }
  // At the true pose no rival wins, whichever incumbent meets the flipped ones
  // (FitOptions::duel_keep_unsettled).
  for (const bool keep : {false, true}) {
    CAPTURE(keep);
    Stage s;
    s.options.duel_keep_unsettled = keep;
    set_up(s, f, mug(), T);
    CHECK_FALSE(cadfit::detail::duel_stage(s.scan, s.library[0], s.options, s.starts));
    CHECK_FALSE(s.starts.fit.dueled);
  }
}

TEST_CASE("fit_detection's duel puts an upside-down bottle upright, its size found again",
          "[pipeline_rgbd][duel][heavy]") {
  const cadfit::Similarity3d T = upright(0.12);
  const Frame f = render(bottle(), T);
  const Eigen::Vector3d centre(0, 0, 0.5 * bottle().bounding_box().max().z());
  cadfit::Similarity3d wrong = flipped(T, centre);
  wrong.scale *= 1.08;  // an upside-down fit's scale is off as well
  // FitOptions::duel_keep_unsettled: the upside-down fit's re-settled twin, or the fit itself
  // where the twin scores lower, meets the rivals; either way the upright rival wins.
  for (const bool keep : {false, true}) {
    CAPTURE(keep);
    Stage s;
    s.options.duel_keep_unsettled = keep;
    set_up(s, f, bottle(), wrong);
    REQUIRE(cadfit::detail::duel_stage(s.scan, s.library[0], s.options, s.starts));
    const cadfit::ModelFit& fit = s.starts.fit;
    CHECK(fit.duel_flipped);
    const double up =
        std::acos(std::clamp(fit.T_camera_model.rotation.col(2).dot(T.rotation.col(2)), -1.0, 1.0));
    CHECK(up * 180 / std::numbers::pi < 3.0);
    CHECK(std::abs(fit.scale() / T.scale - 1.0) < 0.03);
    CHECK((fit.T_camera_model.translation - T.translation).norm() < 0.005);
  }
}

TEST_CASE("score search: a fit a few millimetres off and too small comes back toward the truth",
          "[pipeline_rgbd][duel]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  // The true mug 6 mm off along the camera's x and 4% small, where the support of the view
  // evidence has fallen away: demo seed 2's mug_04 sat 7.8 mm off at scale 0.956 and ranked
  // 10th of 15 until every model's fit went through the score search.
  cadfit::Similarity3d off = T;
  off.translation += Eigen::Vector3d(0.006, 0.0, 0.0);
  off.scale *= 0.96;
  Stage s;
  set_up(s, f, mug(), off);
  const double before = s.starts.fit.score;
  const double at_truth = cadfit::detail::pose_score(
      s.options, s.library[0], T, cadfit::detail::scan_inlier(s.scan, s.library[0], T.inverse()));
  REQUIRE(at_truth > before);
  cadfit::detail::score_search_stage(s.scan, s.library[0], s.options, s.starts);
  const cadfit::ModelFit& fit = s.starts.fit;
  CHECK(fit.score_searched);
  CHECK(fit.score > before);
  CHECK(fit.score <= at_truth);
  const double err_before = (off.translation - T.translation).norm();
  const double err_after = (fit.T_camera_model.translation - T.translation).norm();
  CHECK(err_after < 0.5 * err_before);
  CHECK(std::abs(fit.scale() / T.scale - 1.0) < std::abs(off.scale / T.scale - 1.0));
  CHECK(rotation_deg(fit.T_camera_model.rotation, T.rotation) < 5.0);

  // The leader starts' pre-search (FitOptions::leader_presearch_levels): the stage with its
  // `levels` given is the stage with FitOptions::score_search_levels set so, bit for bit, and
  // one level already climbs toward the truth.
  Stage one, given;
  set_up(one, f, mug(), off);
  set_up(given, f, mug(), off);
  one.options.score_search_levels = 1;
  cadfit::detail::score_search_stage(one.scan, one.library[0], one.options, one.starts);
  cadfit::detail::score_search_stage(given.scan, given.library[0], given.options, given.starts, 1);
  CHECK(given.starts.fit.score == one.starts.fit.score);
  CHECK((given.starts.fit.T_camera_model.translation - one.starts.fit.T_camera_model.translation)
            .norm() == 0.0);
  CHECK(given.starts.fit.scale() == one.starts.fit.scale());
  CHECK(given.starts.fit.score > before);
  CHECK(given.starts.fit.score <= fit.score);
  cadfit::FitOptions bad;
  bad.leader_presearch_levels = -1;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.leader_presearch_levels = 1;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}

TEST_CASE("duel search turns: a mug whose handle and body are both off comes back to the truth",
          "[pipeline_rgbd][duel][heavy]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  // The handle turned 90 deg off and the body 5 mm off with it (demo seed 11's mug_04: 80 deg
  // and 7.3 mm): a rival turned as it is keeps the body where the fit put it.
  cadfit::Similarity3d wrong = turned(T, 90.0);
  wrong.translation += Eigen::Vector3d(0.005, 0.0, 0.0);
  Stage s;
  s.options.duel_search_turns = 2;
  set_up(s, f, mug(), wrong);
  const double before = s.starts.fit.score;
  REQUIRE(cadfit::detail::duel_stage(s.scan, s.library[0], s.options, s.starts));
  const cadfit::ModelFit& fit = s.starts.fit;
  CHECK(fit.dueled);
  CHECK(fit.score > before);
  CHECK(rotation_deg(fit.T_camera_model.rotation, T.rotation) < 10.0);
  CHECK((fit.T_camera_model.translation - T.translation).norm() < 0.0025);
  // Without the searched turns the duel turns the handle back but leaves the body where it was.
  Stage as_is;
  set_up(as_is, f, mug(), wrong);
  REQUIRE(cadfit::detail::duel_stage(as_is.scan, as_is.library[0], as_is.options, as_is.starts));
  CHECK((as_is.starts.fit.T_camera_model.translation - T.translation).norm() > 0.004);
  CHECK(fit.score > as_is.starts.fit.score);
  // From the true pose the fit stays at the truth (a turn the view cannot tell is not taken).
  Stage at;
  at.options.duel_search_turns = 2;
  set_up(at, f, mug(), T);
  (void)cadfit::detail::duel_stage(at.scan, at.library[0], at.options, at.starts);
  CHECK(rotation_deg(at.starts.fit.T_camera_model.rotation, T.rotation) < 3.0);
  CHECK((at.starts.fit.T_camera_model.translation - T.translation).norm() < 0.0015);
  cadfit::FitOptions bad;
  bad.duel_search_turns = -1;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_search_turns = 17;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.duel_search_turns = 16;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}

TEST_CASE("axis search: a mug tilted off the cloud's axis comes back upright",
          "[pipeline_rgbd][duel][heavy]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  // The truth tilted 20 deg about the model's x axis (through its samples' centre) and 4 mm
  // off: demo seed 11's mug_04 with CPD, 17 deg from the cloud's axis after its score search.
  const auto tilted = [&](const cadfit::Similarity3d& P, double deg) {
    const Eigen::Vector3d c = P * Eigen::Vector3d(0, 0, 0.5 * mug().bounding_box().max().z());
    const Eigen::Matrix3d Q =
        Eigen::AngleAxisd(deg * std::numbers::pi / 180, P.rotation.col(0)).matrix();
    cadfit::Similarity3d U = P;
    U.rotation = Q * P.rotation;
    U.translation = c - Q * (c - P.translation);
    return U;
  };
  cadfit::Similarity3d wrong = tilted(T, 20.0);
  wrong.translation += Eigen::Vector3d(0.004, 0.0, 0.0);
  const auto up_deg = [](const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
    return std::acos(std::clamp(a.rotation.col(2).dot(b.rotation.col(2)), -1.0, 1.0)) * 180 /
           std::numbers::pi;
  };
  Stage s;
  s.options.axis_search_deg = 10.0;
  set_up(s, f, mug(), wrong);
  REQUIRE(s.scan.axis);
  // The cloud's axis (either sign) lies near the truth's up.
  CHECK(std::abs(s.scan.axis->dot(T.rotation.col(2))) > std::cos(5.0 * std::numbers::pi / 180));
  const double before = s.starts.fit.score;
  REQUIRE(cadfit::detail::axis_search_stage(s.scan, s.library[0], s.options, s.starts));
  const cadfit::ModelFit& fit = s.starts.fit;
  CHECK(fit.axis_searched);
  CHECK(fit.score > before);
  CHECK(up_deg(fit.T_camera_model, T) < 5.0);
  CHECK((fit.T_camera_model.translation - T.translation).norm() < 0.003);
  // The score search alone from the tilted pose stays farther from upright.
  Stage alone;
  alone.options.axis_search_deg = 10.0;
  set_up(alone, f, mug(), wrong);
  cadfit::detail::score_search_stage(alone.scan, alone.library[0], alone.options, alone.starts);
  CHECK(fit.score > alone.starts.fit.score);
  // A fit within the threshold of the axis is left as it is.
  Stage at;
  at.options.axis_search_deg = 10.0;
  set_up(at, f, mug(), T);
  CHECK_FALSE(cadfit::detail::axis_search_stage(at.scan, at.library[0], at.options, at.starts));
  CHECK((at.starts.fit.T_camera_model.translation - T.translation).norm() == 0.0);
  // Off (0, the default): no axis estimated, nothing searched.
  Stage off;
  set_up(off, f, mug(), wrong);
  CHECK_FALSE(off.scan.axis);
  CHECK_FALSE(cadfit::detail::axis_search_stage(off.scan, off.library[0], off.options, off.starts));
  cadfit::FitOptions bad;
  bad.axis_search_deg = -1.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.axis_search_deg = 91.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.axis_search_deg = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.axis_search_deg = 90.0;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}

TEST_CASE("fine search: finer levels go on from where the score search stops, toward the truth",
          "[pipeline_rgbd][duel]") {
  const cadfit::Similarity3d T = upright();
  const Frame f = render(mug(), T);
  // The true mug 3 mm off along the view and sideways and 1.5% large: the score search's last
  // step (0.5% of the scan's diagonal) leaves it short of the peak at the truth (here 0.4 mm
  // off; demo seed 8's mug_14 stopped 4.8 mm off at x1.009), which finer steps climb.
  cadfit::Similarity3d off = T;
  off.translation += Eigen::Vector3d(0.002, -0.001, 0.002);
  off.scale *= 1.015;
  Stage s;
  set_up(s, f, mug(), off);
  const double at_truth = cadfit::detail::pose_score(
      s.options, s.library[0], T, cadfit::detail::scan_inlier(s.scan, s.library[0], T.inverse()));
  cadfit::detail::score_search_stage(s.scan, s.library[0], s.options, s.starts);
  const cadfit::ModelFit coarse = s.starts.fit;
  const double err_coarse = (coarse.T_camera_model.translation - T.translation).norm();
  // Two levels finer, from the searched pose.
  cadfit::detail::score_search_stage(s.scan, s.library[0], s.options, s.starts, 2,
                                     s.options.score_search_levels);
  const cadfit::ModelFit& fine = s.starts.fit;
  const double err_fine = (fine.T_camera_model.translation - T.translation).norm();
  CHECK(fine.score > coarse.score);
  CHECK(fine.score <= at_truth);
  CHECK(err_fine < 0.75 * err_coarse);
  CHECK(std::abs(fine.scale() / T.scale - 1.0) < 0.005);
  // The up axis stays (the turn about it is the coarse levels' business: the fine steps do not
  // turn it further).
  const double up_deg =
      std::acos(std::clamp(fine.T_camera_model.rotation.col(2).dot(T.rotation.col(2)), -1.0, 1.0)) *
      180 / std::numbers::pi;
  CHECK(up_deg < 2.0);
  CHECK(rotation_deg(fine.T_camera_model.rotation, T.rotation) <
        rotation_deg(coarse.T_camera_model.rotation, T.rotation) + 1.0);
  // The levels are independent of each other but for the pose they start from: three levels
  // and then two finer ones are five levels, bit for bit.
  Stage five;
  set_up(five, f, mug(), off);
  five.options.score_search_levels = 5;
  cadfit::detail::score_search_stage(five.scan, five.library[0], five.options, five.starts);
  CHECK(five.starts.fit.score == fine.score);
  CHECK((five.starts.fit.T_camera_model.translation - fine.T_camera_model.translation).norm() ==
        0.0);
  CHECK(five.starts.fit.scale() == fine.scale());
  cadfit::FitOptions bad;
  bad.fine_search_levels = 0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.fine_search_levels = 9;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.fine_search_levels = 8;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}
