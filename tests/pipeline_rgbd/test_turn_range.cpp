// The turn range (fit/turn_range.hpp `turn_range`, fit/detection.hpp `FitOptions::turn_range`)
// on rendered frames with a known truth: a mug whose handle points away from the camera (hidden
// behind its body) renders the same pixels over a wide range of turns, which must hold the true
// turn and be centred on it (the view is mirror-symmetric about the handle then); a mug whose
// handle is in profile pins its turn; a cup without a handle is a body of revolution.
#include <algorithm>
#include <cmath>
#include <numbers>

#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "rendered_frame.hpp"
#include "support/catch.hpp"

namespace turn_range_test {

using rendered_frame::Frame;
using rendered_frame::K;

cadfit::ViewEvidenceOptions in_metres() {
  cadfit::ViewEvidenceOptions o;
  o.depth_scale = 1.0;
  return o;
}

const cadfit::TriangleMeshD& the_mug() {
  static const cadfit::TriangleMeshD m = cadfit::make_cup(cadfit::CupShape{});
  return m;
}

double angle_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return cadfit::rotation_distance(a, b) * 180 / std::numbers::pi;
}

// The upright mug turned by 90° about its axis: its handle (+x) points away from the camera.
cadfit::Similarity3d handle_behind() {
  return cadfit::turned_about_up(rendered_frame::upright(), 90.0);
}

// The view duel of `mesh` over frame `f`, bound as `turn_range` takes it.
auto duel_over(const Frame& f, const cadfit::TriangleMeshD& mesh) {
  const auto duel = cadfit::view_duel_scorer(f.depth, f.mask, K, in_metres());
  cadfit::SamplingSpec spec;
  spec.target_points = 400;
  cadfit::ModelLibrary lib;
  lib.add("model", mesh, spec);
  return [duel, lib](const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
    return duel(lib[0], a, b);
  };
}

}  // namespace turn_range_test

using namespace turn_range_test;

TEST_CASE("turn_range: a hidden handle is ambiguous about the truth, a visible one is not",
          "[pipeline_rgbd][turn_range]") {
  // Hidden: the fit 20° off the truth, the handle still behind the body.
  const cadfit::Similarity3d T = handle_behind();
  const Frame f = rendered_frame::render(the_mug(), T);
  const auto duel = duel_over(f, the_mug());
  const cadfit::TurnRange r = cadfit::turn_range(duel, cadfit::turned_about_up(T, 20.0));
  CHECK(r.duels == 71);
  CHECK_FALSE(r.full);
  CHECK(r.ambiguous);
  CHECK(r.lo_deg <= -20.0);  // the truth's turn, relative to the fit, lies in the range
  CHECK(r.hi_deg >= -20.0);
  CHECK(std::abs(r.middle_deg() - (-20.0)) <= 10.0);  // mirror-symmetric view: centred on it
  CHECK(r.hi_deg - r.lo_deg >= 40.0);
  // A step that does not divide 180° is rounded to one that does (180 / 26 for 7°).
  cadfit::TurnRangeOptions seven;
  seven.step_deg = 7.0;
  const cadfit::TurnRange r7 = cadfit::turn_range(duel, cadfit::turned_about_up(T, 20.0), seven);
  CHECK(r7.duels == 51);
  CHECK(r7.lo_deg <= -20.0 + 180.0 / 26);
  CHECK(r7.hi_deg >= -20.0 - 180.0 / 26);
  CHECK(std::fmod(std::abs(r7.lo_deg) + 1e-9, 180.0 / 26) < 1e-6);
  // Visible: the handle in profile pins the turn; from the truth the range is narrow.
  const cadfit::Similarity3d Tv = rendered_frame::upright();
  const Frame fv = rendered_frame::render(the_mug(), Tv);
  const auto duel_v = duel_over(fv, the_mug());
  const cadfit::TurnRange v = cadfit::turn_range(duel_v, Tv);
  CHECK_FALSE(v.ambiguous);
  CHECK(v.hi_deg - v.lo_deg <= 20.0);
  CHECK(v.best_gain <= cadfit::TurnRangeOptions{}.noise_pixels);  // nothing explains it better
  // From a pose with the handle turned 100° away, the truth is the best turn (within a step)
  // and clearly better.
  const cadfit::TurnRange w = cadfit::turn_range(duel_v, cadfit::turned_about_up(Tv, 100.0));
  CHECK(std::abs(w.best_turn_deg - (-100.0)) <= 5.0);
  CHECK(w.best_gain > 50.0);
  CHECK(w.best_preference > 0.5);
  // A cup without a handle: every turn alike.
  cadfit::CupShape plain;
  plain.handle = false;
  const cadfit::TriangleMeshD cup = cadfit::make_cup(plain);
  const Frame fc = rendered_frame::render(cup, Tv);
  const cadfit::TurnRange c = cadfit::turn_range(duel_over(fc, cup), Tv);
  CHECK(c.full);
  CHECK(c.ambiguous);
  CHECK(c.lo_deg == -180.0);
  CHECK(c.hi_deg == 180.0);
  CHECK(c.middle_deg() == 0.0);
  // Bad options are refused, by turn_range and by fit_detection's check.
  for (const auto& set : {+[](cadfit::TurnRangeOptions& o) { o.step_deg = 0; },
                          +[](cadfit::TurnRangeOptions& o) { o.step_deg = 91; },
                          +[](cadfit::TurnRangeOptions& o) { o.noise_pixels = -1; },
                          +[](cadfit::TurnRangeOptions& o) { o.ambiguity_deg = -1; }}) {
    cadfit::TurnRangeOptions o;
    set(o);
    CHECK_THROWS_AS(cadfit::turn_range(duel_v, Tv, o), cadfit::Error);
    cadfit::FitOptions fo;
    fo.turn = o;
    CHECK_THROWS_AS(cadfit::detail::check_fit_options(fo), cadfit::Error);
  }
}

TEST_CASE("fit_detection's turn range: centred on a hidden handle, rescued to a visible one",
          "[pipeline_rgbd][turn_range][heavy]") {
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  cadfit::ModelLibrary library;
  library.add("mug", the_mug(), spec);
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = 1.0;
  co.target_points = 600;
  // Hidden handle: a fit turned 20° from the truth. Visible: one turned 120° from it.
  for (const bool hidden : {true, false}) {
    const cadfit::Similarity3d T = hidden ? handle_behind() : rendered_frame::upright();
    const Frame f = rendered_frame::render(the_mug(), T);
    const auto cloud = cadfit::object_cloud(f.depth, f.mask, K, co);
    REQUIRE(cloud.status == cadfit::Status::ok);
    cadfit::FitOptions options;
    options.evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, in_metres());
    options.duel = cadfit::view_duel_scorer(f.depth, f.mask, K, in_metres());
    options.turn_range = true;
    options.turn_centre = true;
    const cadfit::Similarity3d start = cadfit::turned_about_up(T, hidden ? 20.0 : 120.0);
    options.multi_start.initial_guesses = {start.inverse()};
    options.multi_start.rotations = {};
    options.refine_starts = 0;
    options.settle_iterations = 0;
    const cadfit::DetectionFit fit =
        cadfit::fit_detection(cloud.cloud, library, cadfit::ScaleIcp{}, options);
    const cadfit::ModelFit& best = fit.best();
    CHECK(best.turn_ranged);
    CHECK(best.turn_ambiguous == hidden);
    CHECK(best.turn_centred == hidden);
    CHECK(best.turn_rescued == !hidden);
    CHECK(angle_deg(best.T_camera_model.rotation, T.rotation) < (hidden ? 10.0 : 4.0));
    CHECK(best.turn_lo_deg <= 0.0);
    CHECK(best.turn_hi_deg >= 0.0);
    if (hidden) CHECK(best.turn_hi_deg + best.turn_lo_deg == Approx(0.0).margin(1e-9));
    CHECK(std::abs(best.turn_shift_deg) > 20.0);
    // The score and evidence belong to the pose reported.
    const double inlier = cadfit::detail::scan_inlier(
        cadfit::detail::detection_scan(cloud.cloud, options), library[0], best.T_model_scan);
    CHECK(best.score ==
          Approx(cadfit::detail::pose_score(options, library[0], best.T_camera_model, inlier)));
  }
}
