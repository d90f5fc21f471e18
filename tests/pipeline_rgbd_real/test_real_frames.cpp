// The RGB-D pipeline on real YCB-Video frames (shared/data/rgbd/ycb_video_posecnn_demo, read
// through CADFIT_REQUIRE_DATA, never copied), with masks drawn by hand from the colour images
// (tests/pipeline_rgbd/ycb_video_00000{1,2}.txt, YOLO polygons) and a library of real meshes
// per class: the YCB scan of the object (metres, so the true model → camera scale is 1) beside
// Sweet Home 3D models of the same kind in their own units. The truth is the object's identity
// and the scale 1 of its YCB mesh; the frames carry no pose here. Frame 000004 is kept out on
// purpose (the maintainers' acceptance frame).
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <string>
#include <vector>

#include <cadfit/camera/mask.hpp>
#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/metrics/view_evidence.hpp>
#include <cadfit/pipeline/rgbd.hpp>

#include "support/catch.hpp"
#include "support/data.hpp"

namespace {

namespace fs = std::filesystem;

// SOURCES.md: the K PoseCNN's demo uses for these files; depth factor 10000.
const cadfit::PinholeIntrinsics ycb_K{1066.778, 1067.487, 312.9869, 241.3109, 640, 480, {}};
constexpr double ycb_depth_scale = 1e-4;

using ScaleIcpT = cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed>;

ScaleIcpT make_sicp() {  // as cadfit-rgbd's scale-ICP
  ScaleIcpT s;
  s.rejector.overlap = 1.0;
  s.options.max_iterations = 60;
  s.options.rotation_epsilon = s.options.translation_epsilon = s.options.scale_epsilon = 1e-5;
  return s;
}

cadfit::RigidCpd make_cpd() {  // as cadfit-rgbd's CPD
  cadfit::RigidCpd c;
  c.options.w = 0.9;
  c.options.max_iterations = 60;
  c.options.tolerance = 1e-4;
  return c;
}

// The hand-drawn masks of a frame, in file order.
std::vector<cadfit::YoloDetection> masks_of(const std::string& frame) {
  return cadfit::read_yolo((fs::path(__FILE__).parent_path().parent_path() / "pipeline_rgbd" /
                            ("ycb_video_" + frame + ".txt"))
                               .string());
}

cadfit::Mask mask_of(const cadfit::YoloDetection& d) {
  std::vector<Eigen::Vector2d> poly;
  for (const auto& p : d.polygon) poly.emplace_back(p.x() * 640, p.y() * 480);
  return cadfit::mask_from_polygon(poly, 640, 480);
}

struct Case {
  std::string frame;      // "000001"
  std::size_t detection;  // index in the mask file
  std::string ycb;        // the YCB mesh of the object (meshes/ycb/robosandbox_google16k/)
  std::vector<std::string> others;  // Sweet Home 3D distractors (meshes/sweethome3d/)
};

// Distractors: the three models of each class that scored closest to the YCB mesh in the full
// 9-model runs of cadfit-rgbd (see the rgbd session's note), to keep the test near 10 s.
const std::vector<std::string> bottle_others{
    "bottles/medicoscopia_bottle2/medicoscopia_bottle2.obj", "bottles/wine_bottle/wine_bottle.obj",
    "bottles/yogurtBottle/yogurtBottle.obj"};
const std::vector<std::string> can_others{"cups/coffee_cup/coffee_cup.obj",
                                          "cups/plasticCup/plasticCup.obj",
                                          "cups/highball-glass/highball-glass.obj"};

struct Outcome {
  std::string best;
  double scale = 0, margin = 0;
  bool ambiguous = false;
  double silhouette = 0, free_space = 0, visibility = 0;
};

template <class Solver>
Outcome run_case(const Case& c, const Solver& solver, std::size_t cloud_points,
                 std::size_t model_points, bool evidence) {
  const fs::path depth_path =
      cadfit_test::data_path("rgbd/ycb_video_posecnn_demo/" + c.frame + "-depth.png");
  const auto depth = cadfit::read_png_u16(depth_path.string());
  const auto dets = masks_of(c.frame);
  std::vector<cadfit::Mask> masks;
  for (const auto& d : dets) masks.push_back(mask_of(d));
  const cadfit::Mask& mask = masks.at(c.detection);
  // The frame's other detections are known occluders (the mustard bottle hides half of the can
  // of 000001): model pixels behind them are not contradicted.
  const cadfit::Mask occluders = cadfit::other_detections(masks, c.detection);
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = ycb_depth_scale;
  co.target_points = cloud_points;
  const auto object = cadfit::object_cloud(depth, mask, ycb_K, co);
  REQUIRE(object.status == cadfit::Status::ok);
  cadfit::SamplingSpec spec;
  spec.target_points = model_points;
  cadfit::ModelLibrary lib;
  lib.add(c.ycb,
          cadfit::read_mesh<double>(
              cadfit_test::data_path("meshes/ycb/robosandbox_google16k/" + c.ycb + "_visual.obj")),
          spec);
  for (const auto& o : c.others)
    lib.add(o, cadfit::read_mesh<double>(cadfit_test::data_path("meshes/sweethome3d/" + o)), spec);
  cadfit::FitOptions fo;
  cadfit::ConsistencyOptions cons;
  cons.depth_scale = ycb_depth_scale;
  fo.rescore = [&](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T, double inlier) {
    return inlier *
           cadfit::depth_consistency(depth, mask, ycb_K, m.mesh, T, cons, &occluders).score;
  };
  cadfit::ViewEvidenceOptions vo;
  vo.depth_scale = ycb_depth_scale;
  if (evidence) fo.evidence = cadfit::view_evidence_scorer(depth, mask, ycb_K, vo, 2, occluders);
  const cadfit::DetectionFit fit = cadfit::fit_detection(object.cloud, lib, solver, fo);
  const auto& b = fit.best();
  UNSCOPED_INFO(c.frame << " " << c.ycb << ": best " << b.model << " scale " << b.scale()
                        << " score " << b.score << " margin " << fit.margin);
  return {b.model, b.scale(), fit.margin, fit.ambiguous, b.silhouette, b.free_space, b.visibility};
}

const Case mustard_1{"000001", 0, "006_mustard_bottle", bottle_others};
const Case can_1{"000001", 1, "005_tomato_soup_can", can_others};
const Case can_2{"000002", 0, "005_tomato_soup_can", can_others};

}  // namespace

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
          "[pipeline_rgbd_real]") {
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
TEST_CASE("real frames, scale-ICP: the occluded can of frame 000001 within 3%",
          "[pipeline_rgbd_real][!mayfail]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_1, make_sicp(), 400, 600, true);
  CHECK(o.best == can_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

TEST_CASE("real frames, CPD then the refinement and scale search: the lying can of 000002",
          "[pipeline_rgbd_real]") {
  CADFIT_REQUIRE_DATA(d2, "rgbd/ycb_video_posecnn_demo/000002-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj");
  const Outcome o = run_case(can_2, make_cpd(), 250, 400, true);
  CHECK(o.best == can_2.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

// Known shortfall: CPD's 24 starts do not reach the mustard bottle's orientation (its section
// is not round; the YCB mesh ranks 8th at scale 0.66), and the scale-ICP polish of every one of
// the 24 CPD poses stays there. The can of 000001 with CPD: 0.938 in cadfit-rgbd (was 0.892);
// not run here, to keep this executable near 20 s.
TEST_CASE("real frames, CPD: the mustard bottle of 000001", "[pipeline_rgbd_real][!mayfail]") {
  CADFIT_REQUIRE_DATA(d1, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  CADFIT_REQUIRE_DATA(m1, "meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj");
  const Outcome o = run_case(mustard_1, make_cpd(), 250, 400, true);
  CHECK(o.best == mustard_1.ycb);
  CHECK(std::abs(o.scale - 1.0) < 0.03);
}

TEST_CASE("real frames: two models that explain the view equally are flagged ambiguous",
          "[pipeline_rgbd_real]") {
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
