// The RGB-D pipeline with CPD on the real YCB-Video frames of test_real_frames.cpp (same masks,
// libraries and truth; an executable of its own to keep each near 20 s in the Release build).
#include <cadfit/sim/tabletop.hpp>

#include "../pipeline_rgbd_real/real_frames.hpp"

using namespace real_frames;

namespace {
// CPD with the scale-ICP starts from the same initial guesses (off by default) and the settle
// solve: what makes both cases below pass (measured: the mustard bottle YCB first at 0.988,
// the lying can first at 1.026).
void with_scale_icp_starts(cadfit::FitOptions& fo) {
  fo.scale_icp_starts = true;
  fo.settle_iterations = 100;
}
}  // namespace

// The lying can against a plastic cup of the same size seen from the side: at 250 cloud / 400
// model points the cup scores 0.630 and the can 0.570; at 400 / 600 the can is first (0.634,
// scale 1.026) and the cup 0.622, a margin of 2% that is flagged ambiguous.
TEST_CASE("real frames, CPD then the refinement and scale search: the lying can of 000002",
          "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d2, "rgbd/ycb_video_posecnn_demo/000002-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_2, make_cpd(), 400, 600, true, with_scale_icp_starts);
  CHECK(o.best == can_2.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// CPD's own 24 starts all end in one wrong orientation of the mustard bottle (its section is
// not round: the YCB mesh ranked 8th at scale 0.66); with FitOptions::scale_icp_starts the
// scale-ICP starts from the same initial guesses are ranked beside them (YCB first, 0.988).
// Without them (the default) the YCB mesh ranks behind a medicine bottle.
TEST_CASE("real frames, CPD: the mustard bottle of 000001", "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  const Outcome o = run_case(mustard_1, make_cpd(), 250, 400, true, with_scale_icp_starts);
  CHECK(o.best == mustard_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// Cheap (not [heavy], so the sanitizer build runs a case of this executable too): the options
// these cases turn on are checked before any solve.
TEST_CASE(
    "fit_detection: coarse-to-fine, settle, axis and score-search options out of range are errors",
    "[pipeline_rgbd_real]") {
  cadfit::ModelLibrary lib;
  cadfit::SamplingSpec spec;
  spec.target_points = 50;
  const auto cups = cadfit::make_cup_family(1, 1);
  lib.add(cups.at(0).name, cups.at(0).mesh, spec);
  Eigen::Matrix3Xd cloud = Eigen::Matrix3Xd::Random(3, 40);
  const auto rejects = [&](auto&& tune) {
    cadfit::FitOptions fo;
    tune(fo);
    try {
      (void)cadfit::fit_detection(cloud, lib, make_cpd(), fo);
    } catch (const cadfit::Error& e) {
      return e.status() == cadfit::Status::invalid_argument;
    }
    return false;
  };
  CHECK(rejects([](cadfit::FitOptions& f) { f.coarse_iterations = 0; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.fine_starts = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.settle_iterations = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.settle_tolerance = -0.1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.cross_starts = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.turn_starts = -2; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.axis_turns = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_step = 0.0; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_angle = 1.5; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_levels = 0; }));
  CHECK_FALSE(rejects([](cadfit::FitOptions& f) { f.cross_starts = 2, f.turn_starts = 4; }));
  CHECK_FALSE(rejects([](cadfit::FitOptions& f) { f.axis_turns = 3, f.score_search_models = 1; }));
}
