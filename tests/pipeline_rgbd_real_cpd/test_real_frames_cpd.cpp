// The RGB-D pipeline with CPD on the real YCB-Video frames of test_real_frames.cpp (same masks,
// libraries and truth; an executable of its own to keep each near 20 s in the Release build).
#include <cadfit/sim/tabletop.hpp>

#include "../pipeline_rgbd_real/real_frames.hpp"

using namespace real_frames;

namespace {
// One procedural cup, 50 samples: the library of the cheap cases below.
cadfit::ModelLibrary one_cup_library() {
  cadfit::ModelLibrary lib;
  cadfit::SamplingSpec spec;
  spec.target_points = 50;
  const auto cups = cadfit::make_cup_family(1, 1);
  lib.add(cups.at(0).name, cups.at(0).mesh, spec);
  return lib;
}
}  // namespace

// Both cases below run the library defaults: with the view evidence set, CPD's first pass also
// runs scale-ICP from the same initial guesses (FitOptions::scale_icp_starts_with_evidence), and
// a fit still unconverged is settled (FitOptions::settle_iterations).

// The lying can against a plastic cup of the same size seen from the side: at 250 cloud / 400
// model points the cup scores 0.630 and the can 0.570; at 400 / 600 the can is first (0.634,
// scale 1.026) and the cup 0.622, a margin of 2% that is flagged ambiguous.
TEST_CASE("real frames, CPD then the refinement and scale search: the lying can of 000002",
          "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d2, "rgbd/ycb_video_posecnn_demo/000002-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_2, make_cpd(), 400, 600, true);
  CHECK(o.best == can_2.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// CPD's own 24 starts all end in one wrong orientation of the mustard bottle (its section is
// not round: the YCB mesh ranked 3rd at scale 0.66, behind a medicine and a yogurt bottle, with
// scale_icp_starts_with_evidence = false; axis starts, FitOptions::axis_turns = 6, change
// nothing); the scale-ICP starts from the same initial guesses are ranked beside them (the
// default with the view evidence): YCB first, 0.988, margin 0.62.
TEST_CASE("real frames, CPD: the mustard bottle of 000001", "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  const Outcome o = run_case(mustard_1, make_cpd(), 250, 400, true);
  CHECK(o.best == mustard_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// Known shortfall, as scale-ICP's case in test_real_frames.cpp: the can of frame 000001, half
// hidden by the mustard bottle, with CPD and the library defaults (400 cloud / 600 model
// points, the view evidence), measured, not tuned: the YCB mesh first (margin 0.24) at scale
// 0.940, 6% small (scale-ICP's case: 0.929).
// (Support plane and grazing rule off, cadfit-rgbd's defaults before; its defaults now turn both
// on, the case "with the support plane and the grazing rule" below, which asserts all three.)
TEST_CASE("real frames, CPD: the occluded can of frame 000001 within 3%",
          "[pipeline_rgbd_real][heavy][!mayfail]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_1, make_cpd(), 400, 600, true);
  CAPTURE(o.best, o.scale, o.margin);
  CHECK(o.best == can_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// CPD with the support plane in a band for sinking only (tolerance 0 above the shelf, 5 mm
// into it; ViewEvidenceOptions::support_sink_tolerance). Measured (scale, the symmetric 5 mm
// band -> this): mustard 0.993 -> 0.976, the lying can of 000002 1.026 -> 1.026, the occluded
// can of 000001 0.940 -> 0.961 (it floated 0.7 mm above the shelf; now 0.1 mm). Truth is 1.
TEST_CASE("real frames, CPD with a support that forgives sinking only",
          "[pipeline_rgbd_real][heavy][support]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  const Outcome mustard = run_case(mustard_1, make_cpd(), 250, 400, true, {}, true, 0.0, 0.005);
  CHECK(mustard.best == mustard_1.ycb);
  CHECK(std::abs(mustard.scale - 1.0) < 0.03);
  const Outcome lying = run_case(can_2, make_cpd(), 400, 600, true, {}, true, 0.0, 0.005);
  CHECK(lying.best == can_2.ycb);
  CHECK(std::abs(lying.scale - 1.0) < 0.03);
  const Outcome sym = run_case(can_1, make_cpd(), 400, 600, true, {}, true, 0.005, 0.0);
  const Outcome asym = run_case(can_1, make_cpd(), 400, 600, true, {}, true, 0.0, 0.005);
  CAPTURE(sym.scale, asym.scale);
  CHECK(asym.best == can_1.ycb);
  CHECK(std::abs(asym.scale - 1.0) < std::abs(sym.scale - 1.0));
}

// The table band (table_band of ViewEvidenceOptions and ConsistencyOptions, 3 mm, with the
// support plane in cadfit-rgbd's 5 mm band): mask pixels on the shelf are not the object. The
// YCB mesh's scale and margin with the band off and on are printed (WARN) for the notes.
TEST_CASE("real frames, CPD with the table band: the YCB mesh first",
          "[pipeline_rgbd_real][heavy][support]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2, can_1}) {
    const bool mustard = c.ycb == mustard_1.ycb;
    const std::size_t cloud = mustard ? 250 : 400, model = mustard ? 400 : 600;
    const Outcome off = run_case(c, make_cpd(), cloud, model, true, {}, true);
    const Outcome on =
        run_case(c, make_cpd(), cloud, model, true, {}, true, 0.005, 0.0, false, 0, 0.003);
    WARN(c.frame << " " << c.ycb << " table band off: " << off.best << " scale " << off.scale
                 << " margin " << off.margin << "; on: " << on.best << " scale " << on.scale
                 << " margin " << on.margin);
    CHECK(on.best == c.ycb);
  }
}

// Cheap (not [heavy], so the sanitizer build runs a case of this executable too): the options
// these cases turn on are checked before any solve.
TEST_CASE(
    "fit_detection: coarse-to-fine, settle, axis and score-search options out of range are errors",
    "[pipeline_rgbd_real]") {
  const cadfit::ModelLibrary lib = one_cup_library();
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
  CHECK(rejects([](cadfit::FitOptions& f) { f.settle_overlap = 0.0; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.settle_overlap = 1.5; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.scale_icp_start_iterations = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.cross_starts = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.turn_starts = -2; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.axis_turns = -1; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_step = 0.0; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_angle = 1.5; }));
  CHECK(rejects([](cadfit::FitOptions& f) { f.score_search_levels = 0; }));
  CHECK_FALSE(rejects([](cadfit::FitOptions& f) { f.cross_starts = 2, f.turn_starts = 4; }));
  CHECK_FALSE(rejects([](cadfit::FitOptions& f) { f.axis_turns = 3, f.score_search_models = 1; }));
}

TEST_CASE("fit_detection: CPD runs the scale-ICP starts when asked or with the view evidence",
          "[pipeline_rgbd_real]") {
  const cadfit::ModelLibrary lib = one_cup_library();
  const Eigen::Matrix3Xd cloud = lib[0].samples.points.leftCols(30) * 0.001;
  // The first pass's starts: CPD's (4 rotations and 5 rounds here, to stay cheap under the
  // sanitizers), and as many scale-ICP ones from the same guesses.
  cadfit::RigidCpd cpd = make_cpd();
  cpd.options.max_iterations = 5;
  const auto starts = [&](const cadfit::FitOptions& fo) {
    const auto d = cadfit::detail::detection_scan(cloud, fo);
    return cadfit::detail::first_pass(d, lib, 0, cpd, fo).fits.starts.size();
  };
  cadfit::FitOptions fo;
  fo.multi_start.rotations.resize(4);
  fo.polish_iterations = 5;
  const std::size_t cpd_only = starts(fo);  // no evidence, not asked
  CHECK(cpd_only == 4);
  fo.scale_icp_starts = true;
  CHECK(starts(fo) == 2 * cpd_only);
  fo.scale_icp_starts = false;
  fo.evidence = [](const cadfit::LibraryModel&, const cadfit::Similarity3d&) {
    return cadfit::ViewEvidence{};
  };
  CHECK(starts(fo) == 2 * cpd_only);
  fo.scale_icp_starts_with_evidence = false;
  CHECK(starts(fo) == cpd_only);
}

// The contact band (spill_depth_agree_px, 8 px; see the scale-ICP case): measured (scale, off
// -> 8 px) mustard 0.988 -> 0.988, the lying can of 000002 1.026 -> 1.026, the occluded can of
// 000001 0.940 -> 0.958 (margin 0.243 -> 0.188); with the sink-only support band 0.961 -> 0.961.
TEST_CASE("real frames, CPD with the contact band: the YCB mesh first, the can nearer 1",
          "[pipeline_rgbd_real][heavy][contact]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(d2, "rgbd/ycb_video_posecnn_demo/000002-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome lying =
      run_case(can_2, make_cpd(), 400, 600, true, {}, false, 0.005, 0.0, false, 8);
  CHECK(lying.best == can_2.ycb);
  CHECK(std::abs(lying.scale - 1.0) < 0.03);
  const Outcome off = run_case(can_1, make_cpd(), 400, 600, true);
  const Outcome on = run_case(can_1, make_cpd(), 400, 600, true, {}, false, 0.005, 0.0, false, 8);
  CAPTURE(off.scale, on.scale);
  CHECK(on.best == can_1.ycb);
  CHECK(std::abs(on.scale - 1.0) < std::abs(off.scale - 1.0));
}

// The grazing rule (grazing_deg 60, see scale-ICP's case) with the support plane (5 mm band) and
// the contact band (8 px). Measured (scale, margin), with the table band (3 mm), grazing 0 -> 60:
// mustard 0.993 -> 0.993 (0.906 -> 0.903), lying can 1.026 -> 1.026 (0.323 -> 0.305), occluded
// can 0.958 -> 0.974 (0.233 -> 0.203), 65 deg the same scales; without the table band (as here),
// 60 deg: 0.993 (0.904), 1.026 (0.311), 0.974 (0.207); without the support plane, 60 deg: 0.996,
// 1.026, 0.974.
TEST_CASE("real frames, CPD with the support plane and the grazing rule: all within 3%",
          "[pipeline_rgbd_real][heavy][grazing]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2, can_1}) {
    const bool mustard = c.ycb == mustard_1.ycb;
    const Outcome o = run_case(c, make_cpd(), mustard ? 250 : 400, mustard ? 400 : 600, true, {},
                               true, 0.005, 0.0, false, 8, 0.0, 60.0);
    WARN(c.frame << " " << c.ycb << " grazing 60: " << o.best << " scale " << o.scale << " margin "
                 << o.margin);
    CHECK(o.support_found);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
  }
}
