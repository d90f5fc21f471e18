// The RGB-D pipeline on real YCB-Video frames (shared/data/rgbd/ycb_video_posecnn_demo, read
// through CADFIT_REQUIRE_DATA, never copied), with masks drawn by hand from the colour images
// (tests/pipeline_rgbd/ycb_video_00000{1,2}.txt, YOLO polygons) and a library of real meshes
// per class: the YCB scan of the object (metres, so the true model → camera scale is 1) beside
// Sweet Home 3D models of the same kind in their own units. The truth is the object's identity
// and the scale 1 of its YCB mesh; the frames carry no pose here. Frame 000004 is kept out on
// purpose (the maintainers' acceptance frame).
#include "real_frames.hpp"

using namespace real_frames;

TEST_CASE("real frames: the hand-drawn masks are where the objects' depth is",
          "[pipeline_rgbd_real]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  const auto depth = cadfit::read_png_u16(d1.string());
  const auto dets = masks_of("000001");
  REQUIRE(dets.size() == 2);
  CHECK(dets[0].class_id == 0);
  CHECK(dets[1].class_id == 1);
  // Both objects stand 0.75-1.0 m from the camera (SOURCES.md: median frame depth ≈ 0.96 m) and
  // are about 7 cm wide: the masks cover thousands of pixels with valid depth there.
  for (const auto& d : dets) {
    const cadfit::Mask m = mask_of(d);
    std::vector<double> z;
    for (int v = 0; v < 480; ++v)
      for (int u = 0; u < 640; ++u)
        if (m.at(u, v) && depth(u, v, 0) > 0) z.push_back(depth(u, v, 0) * ycb_depth_scale);
    REQUIRE(z.size() > 3000);
    std::nth_element(z.begin(), z.begin() + static_cast<std::ptrdiff_t>(z.size() / 2), z.end());
    CHECK(z[z.size() / 2] > 0.7);
    CHECK(z[z.size() / 2] < 1.1);
  }
}

TEST_CASE("real frames, scale-ICP with view evidence: the YCB mesh first, scale within 3%",
          "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2}) {
    const Outcome o = run_case(c, make_sicp(), 600, 800, true);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
    // The parts of the score are reported and the placed model explains the view.
    CHECK(o.silhouette > 0.8);
    CHECK(o.free_space > 0.9);
    CHECK(o.visibility > 0.7);
    if (c.ycb == mustard_1.ycb) {
      // The mustard bottle against bottles of other shapes: a clear winner, not flagged. (The
      // lying can has a plastic cup within 1-2% of it: flagged, so not asserted either way.)
      CHECK(o.margin > 0.2);
      CHECK_FALSE(o.ambiguous);
    }
  }
}

// Known shortfall (see the rgbd note): the can of frame 000001 is half hidden by the mustard
// bottle and its lid has no depth. With the bottle's mask as a known occluder, the mask border
// ring and unobserved pixels no longer contradicting, cadfit-rgbd's 9-model run gives 0.941
// (was 0.902): the silhouette of the hand-drawn mask at the fitted depth peaks at 0.94-0.96.
// Stage by stage (the YCB mesh alone, 400/600 points): first pass 0.923, refinement and polish
// 0.923, scale search 0.929, settle 0.929 (score 0.768); the score search would give 0.938. It
// is the score's choice, not the search's: with the pose re-searched on the score at each fixed
// scale (translation and rotation), the score peaks at 0.94 (0.776) and falls to 0.736 at 1.0,
// where depth consistency (0.951 -> 0.918: model pixels below the can over the shelf at its
// depth) and the silhouette (spill 47 -> 244 pixels) lose. The mask agrees with the depth edges
// (its bottom within 1-3 px of the contact line where the depth turns from can to shelf, its
// right side at the last can pixel), and the scale-1.0 model extends 5-11 px below it: at the
// fitted depth the frame shows the can ~3-5% smaller than its mesh. A 2 px wider border (4 px)
// gives 0.929, the mask dilated by 2 px 0.949: neither reaches 3%.
// Probed further: the estimated shelf agrees with the table near the contact (median residual
// at most 1.1 mm within 8 px of the mask, 0.6 mm farther out) and the can's observed top lies
// 101.3 mm above it (99th percentile; mesh 101.9 mm), so neither the plane nor the frame's metric
// scale explains the 7% (a depth factor 3% larger scales every fit by 3%: mustard 0.982 -> 1.011,
// lying can 1.021 -> 1.051, this can 0.929 -> 0.971). At scale 1 the model must sink ~4 mm into the
// shelf to match the observed surface. The lying can of 000002 shows it without a model or a mask
// edge: a circle fitted to its body's depth across its axis (the middle 60% of its length, 5084
// points) has radius 32.6 mm (mesh body 32.9 mm: the metric scale holds to 1%) and its centre
// 30.1 mm above the plane, so the can's depth lies 2.5 mm into the table's (circle rms 2.8 mm).
// Across the middle half of its height this can's depth ends 3 px (median over 68 rows; the lying
// can's 4 px) inside the mask's right edge, with no depth or the background between: the depth
// loses the outer ~2.5 mm of the silhouette that the colour image shows. The
// colour edges lie 1-2 px above the depth edges in 000001 (the colour gradient at the depth edges
// peaks at a (+1, -2) px shift; 000002 (0, -1), flat): the masks moved onto the depth give 0.963
// here (CPD 0.956; mustard 1.001, lying can 1.012), but one pixel more either way gives
// 0.934-0.964, and the shift estimated from the edges was not stable (from (0, 0) to (3, 0) px with
// the edge threshold), so nothing applies it.
// Probed again (issue 15, contact band 8 as cadfit-rgbd; probes in a scratch build, not in the
// library). Registration: per row, the last pixel of continuous depth (steps < 25 mm) against
// the mask's edge, the other detection's side left out: the depth ends inside the mask on
// *every* free side (median px: mustard left 2, right 3, top 4; this can right 3, top 3; the
// lying can of 000002 right 1, top 1), so the depth silhouette is eroded, not shifted (a shift
// would put the two sides of the mustard apart). The colour edges (largest grey step within
// 6 px) sit at the mask on the mustard's left (0 px) and 2 px inside on its right, and 4 px
// inside this can's right edge (rows 320-360: can to white background at 452-456, mask to
// 457-461): the hand-drawn mask is loose there by 3-5 px, which pulls a fit larger, not
// smaller. The lid: the google16k mesh is not flat at rim height (rim 101.9 mm, lid 95.5-98.6
// mm: recessed 3-6 mm); the lid rows (247-274) have depth on 624 of their 1554 mask pixels, and
// the observed depth's normals there (neighbours 2 px away, 359 pixels) meet the ray at 44 deg
// (10-90%: 20-63 deg; the body 35 deg), far below the 65-73 deg of the geometry: the sensor's
// smoothing hides the grazing view, so no rule on the observed normal finds the lid. The
// occluder side: 4 px of can depth inside the mustard's mask (row 300, x 400-403), which every
// scale covers alike. Rules tried (scale-ICP mustard / lying can / this can; off: 1.012 / 1.021
// / 0.964; CPD off: 0.988 / 1.026 / 0.958): free space and rescore disagreements not counted
// where the observed depth lies within 3 px behind a nearer one (> 20 mm): 1.012 / 1.021 /
// 0.964 (no fit moves; margins +0.001..0.005; with score_search_models 1 this can 0.964 ->
// 0.955), CPD 0.988 / 1.026 / 0.958; a step either way, 3 px: no fit moves; within k px of a
// step either way (> 20 mm) or of a pixel without depth: k = 1 1.012 / 1.028 / 0.956, k = 2
// 1.004 / 1.053 / 0.985 (CPD 0.988 / 1.026 / 0.993), k = 3 1.011 / 1.067 / 0.985; of a pixel
// without depth only, k = 2: 1.004 / 1.053 / 0.956; observed depth at grazing incidence (its
// normal from neighbours 2 px away more than 60 / 70 deg from the ray) taken as none: 1.004 /
// 1.043 / 0.964 and 1.012 / 1.043 / 0.964; inside the mask only, depth within k px of a pixel
// without depth taken as none: k = 2 1.012 / plastic cup first / 0.956, k = 3 0.982 / plastic
// cup / 0.971; inside the mask only, a model pixel whose rendered surface meets the ray more
// than 60 / 65 / 70 deg from its normal (the model's outline too) over depth behind it violates
// nothing: 1.004 / 1.043 / 0.978, 1.004 / 1.045 / 0.978, 1.004 / 1.020 / 0.956 (CPD, 60 deg:
// 0.996 / 1.026 / 0.974, all three within 3%; the outline left out, 60 / 65 deg: 1.011 / 1.051
// / 0.978, 1.004 / 1.043 / 0.971). As with incidence_cap and normal_contradiction_deg (branch
// h-can), what forgives this can's lid and rim forgives scale-ICP's lying can too (1.021 ->
// 1.043-1.053, the last one scale-search step up), and this can's score is flat enough (0.956,
// 0.964, 0.978, 0.985 from rules a few pixels apart) that none of these is a fix alone. With
// the support plane (5 mm band) the last one (grazing_deg) holds the lying can at 1.023 and
// brings all three within 3% with both methods (the grazing case below).
// (Support plane and grazing rule off, cadfit-rgbd's defaults before; its defaults now turn both
// on, the case "with the support plane and the grazing rule" below, which asserts all three.)
TEST_CASE("real frames, scale-ICP: the occluded can of frame 000001 within 3%",
          "[pipeline_rgbd_real][heavy][!mayfail]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_1, make_sicp(), 400, 600, true);
  CHECK(o.best == can_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// The support plane (camera/support_plane.hpp) from each frame around its detection: the shelf
// the objects stand on (the lying can of 000002 rests on its side), in the view evidence with
// cadfit-rgbd's 5 mm tolerance. Measured (scale, without -> with): mustard 0.982 -> 0.982, can of
// 000002 1.021 -> 1.015, the occluded can of 000001 0.929 -> 0.929. Without the tolerance the
// fits shrink to touch the shelf (0.955, 0.950; the occluded can 0.946): these fits sink 4-5 mm
// into the estimated plane without the support, a bias of the real depth that the synthetic
// frames do not have.
TEST_CASE("real frames, scale-ICP with the support plane: the plane found, the YCB mesh first",
          "[pipeline_rgbd_real][heavy][support]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2, can_1}) {
    const bool occluded_can = c.ycb == can_1.ycb && c.frame == can_1.frame;
    const Outcome o = run_case(c, make_sicp(), occluded_can ? 400 : 600, occluded_can ? 600 : 800,
                               true, {}, true);
    UNSCOPED_INFO("support " << o.support);
    CHECK(o.support_found);
    CHECK(o.best == c.ycb);
    CHECK(o.support > 0.5);
    if (!occluded_can) CHECK(std::abs(o.scale - 1.0) < 0.03);
  }
}

// The table band (table_band of ViewEvidenceOptions and ConsistencyOptions, 3 mm, with the
// support plane in cadfit-rgbd's 5 mm band): mask pixels on the shelf are not the object. The
// YCB mesh's scale and margin with the band off and on are printed (WARN) for the notes.
TEST_CASE("real frames, scale-ICP with the table band: the YCB mesh first",
          "[pipeline_rgbd_real][heavy][support]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2, can_1}) {
    const bool occluded_can = c.ycb == can_1.ycb && c.frame == can_1.frame;
    const std::size_t cloud = occluded_can ? 400 : 600, model = occluded_can ? 600 : 800;
    const Outcome off = run_case(c, make_sicp(), cloud, model, true, {}, true);
    const Outcome on =
        run_case(c, make_sicp(), cloud, model, true, {}, true, 0.005, 0.0, false, 0, 0.003);
    WARN(c.frame << " " << c.ycb << " table band off: " << off.best << " scale " << off.scale
                 << " margin " << off.margin << "; on: " << on.best << " scale " << on.scale
                 << " margin " << on.margin);
    CHECK(on.best == c.ycb);
    if (!occluded_can) CHECK(std::abs(on.scale - 1.0) < 0.03);
  }
}

// The asymmetric band (ViewEvidenceOptions::support_sink_tolerance): a fit sunk into the shelf
// by up to 5 mm is forgiven, one floating above it is not (tolerance 0). Measured (scale, the
// symmetric 5 mm band -> this): mustard 0.982 -> 0.982, the lying can of 000002 1.015 -> 1.015,
// the occluded can of 000001 0.929 -> 0.946 (it floated 1.0 mm above the shelf; now 0.2 mm).
// Truth is scale 1: the occluded can comes closer to it, the other two stay within 3%.
TEST_CASE("real frames, scale-ICP with a support that forgives sinking only",
          "[pipeline_rgbd_real][heavy][support]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2}) {
    const Outcome o = run_case(c, make_sicp(), 600, 800, true, {}, true, 0.0, 0.005);
    CHECK(o.support_found);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
  }
  const Outcome sym = run_case(can_1, make_sicp(), 400, 600, true, {}, true, 0.005, 0.0);
  const Outcome asym = run_case(can_1, make_sicp(), 400, 600, true, {}, true, 0.0, 0.005);
  CAPTURE(sym.scale, asym.scale);
  CHECK(asym.best == can_1.ycb);
  CHECK(std::abs(asym.scale - 1.0) < std::abs(sym.scale - 1.0));
}

// The contact band (spill_depth_agree_px of ViewEvidenceOptions and ConsistencyOptions, 8 px):
// model pixels at most 8 px below the mask over observed depth at the model's own (the shelf at
// the contact line, which the hand-drawn masks cut 1-3 px high) are neither spill nor
// disagreements. Measured (scale, off -> 8 px): mustard 0.982 -> 1.012, the lying can of 000002
// 1.021 -> 1.021, the occluded can of 000001 0.929 -> 0.964 (score 0.768 -> 0.775, margin 0.154 ->
// 0.111; 0.943 at 3 px, 0.964 at 5-32 px); with the support plane (5 mm band) 0.982 -> 0.989,
// 1.015 -> 1.023, 0.929 -> 0.964; with the sink-only band 0.946 -> 0.968 for the occluded can.
// What keeps the occluded can near 0.96 with the band (probes, not in the library): without the
// "below the mask" limit (every agreeing model pixel outside the mask left out) still 0.964;
// with the score search (score_search_models 1) 0.964 (score 0.787; off 0.938, 0.776), plus 5
// scale-search steps 0.964, and unlimited 0.969 (0.795): the score is flat from 0.96 to 1.0
// (the hand probe's 0.797 at 0.99-1.00), so the frame no longer pulls the can small but does not
// pull it to 1 either.
TEST_CASE("real frames, scale-ICP with the contact band: the YCB mesh first, the can nearer 1",
          "[pipeline_rgbd_real][heavy][contact]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2}) {
    const Outcome o = run_case(c, make_sicp(), 600, 800, true, {}, false, 0.005, 0.0, false, 8);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
  }
  const Outcome off = run_case(can_1, make_sicp(), 400, 600, true);
  const Outcome on = run_case(can_1, make_sicp(), 400, 600, true, {}, false, 0.005, 0.0, false, 8);
  CAPTURE(off.scale, on.scale);
  CHECK(on.best == can_1.ycb);
  CHECK(std::abs(on.scale - 1.0) < std::abs(off.scale - 1.0));
}

// The turn range on (cadfit-rgbd's default): the fits keep their model and scale (the rescue,
// which must also raise the score, moves none of them: before that rule scale-ICP's lying can
// of 000002 was turned by -45 deg to a lower score and lost to the plastic cup), and the mustard
// bottle, whose shape is no body of revolution, has its turn pinned.
TEST_CASE(
    "real frames, scale-ICP with the turn range: the YCB mesh first, the bottle's turn pinned",
    "[pipeline_rgbd_real][heavy][turn_range]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2}) {
    const Outcome o = run_case(c, make_sicp(), 600, 800, true, {}, false, 0.005, 0.0, true);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
    CHECK(o.turn_ranged);
    CHECK(o.turn_lo_deg <= 0.0);
    CHECK(o.turn_hi_deg >= 0.0);
    CHECK_FALSE(o.turn_rescued);
    if (c.ycb == mustard_1.ycb) {
      CHECK_FALSE(o.turn_ambiguous);
      CHECK(o.turn_hi_deg - o.turn_lo_deg <= 10.0);
    }
  }
}

TEST_CASE("real frames: two models that explain the view equally are flagged ambiguous",
          "[pipeline_rgbd_real][heavy]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  // The same model twice (a copy under another name) cannot be told apart: margin 0, flagged.
  const auto depth = cadfit::read_png_u16(d1.string());
  const cadfit::Mask mask = mask_of(masks_of("000001").at(0));
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = ycb_depth_scale;
  co.target_points = 300;
  const auto object = cadfit::object_cloud(depth, mask, ycb_K, co);
  cadfit::SamplingSpec spec;
  spec.target_points = 400;
  const auto mesh = cadfit::read_mesh<double>(m1);
  cadfit::ModelLibrary lib;
  lib.add("a", mesh, spec);
  lib.add("b", mesh, spec);
  cadfit::ViewEvidenceOptions vo;
  vo.depth_scale = ycb_depth_scale;
  cadfit::FitOptions fo;
  fo.evidence = cadfit::view_evidence_scorer(depth, mask, ycb_K, vo);
  const auto fit = cadfit::fit_detection(object.cloud, lib, make_sicp(), fo);
  CHECK(fit.margin == Approx(0.0).margin(1e-12));
  CHECK(fit.ambiguous);
}

// Model pixels inside the mask seen at grazing incidence over depth behind them violate nothing
// (grazing_deg of ViewEvidenceOptions and ConsistencyOptions, 60 deg), with the support plane
// in cadfit-rgbd's 5 mm band and its contact band (8 px): the lid of the occluded can, seen
// 65-73 deg from its normal, reads 5-15 mm behind the mesh's at scale 1 and no longer pulls the
// can down and small. Measured (scale, margin), support and contact band on, with the table
// band (3 mm), grazing 0 -> 60: mustard 0.989 -> 0.989 (0.704 -> 0.703), lying can 1.023 ->
// 1.023 (0.298 -> 0.263), occluded can 0.964 -> 0.978 (0.155 -> 0.123), 55 and 65 deg the same
// scales; without the table band (as here), 60 deg: 0.989 (0.705), 1.023 (0.267), 0.978 (0.124).
// Without the support plane the lying can grows (60 deg: 1.043; 70 deg: 1.020 but the occluded
// can 0.956). The scales and margins are printed (WARN) for the notes.
TEST_CASE("real frames, scale-ICP with the support plane and the grazing rule: all within 3%",
          "[pipeline_rgbd_real][heavy][grazing]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  CADFIT_REQUIRE_DATA(s1, "meshes/sweethome3d/cups/plasticCup/plasticCup.obj");
  for (const Case& c : {mustard_1, can_2, can_1}) {
    const bool occluded_can = c.ycb == can_1.ycb && c.frame == can_1.frame;
    const Outcome o = run_case(c, make_sicp(), occluded_can ? 400 : 600, occluded_can ? 600 : 800,
                               true, {}, true, 0.005, 0.0, false, 8, 0.0, 60.0);
    WARN(c.frame << " " << c.ycb << " grazing 60: " << o.best << " scale " << o.scale << " margin "
                 << o.margin);
    CHECK(o.support_found);
    CHECK(o.best == c.ycb);
    CHECK(std::abs(o.scale - 1.0) < 0.03);
  }
}
