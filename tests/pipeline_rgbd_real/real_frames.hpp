#pragma once
// Shared by the real-frame tests (pipeline_rgbd_real and pipeline_rgbd_real_cpd): the frames,
// hand-drawn masks, per-class libraries and one fit_detection run per case; see
// test_real_frames.cpp for what the truth is.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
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
#include "support/rgbd_solvers.hpp"

namespace real_frames {

namespace fs = std::filesystem;

// SOURCES.md: the K PoseCNN's demo uses for these files; depth factor 10000.
const cadfit::PinholeIntrinsics ycb_K{1066.778, 1067.487, 312.9869, 241.3109, 640, 480, {}};
constexpr double ycb_depth_scale = 1e-4;

using ScaleIcpT = cadfit_test::RgbdScaleIcp;

ScaleIcpT make_sicp() {
  return cadfit_test::rgbd_scale_icp(60);
}  // as cadfit-rgbd's scale-ICP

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
  double support = 0;          // the support part of the best fit (1 without a plane)
  bool support_found = false;  // with `support`: whether the frame gave the plane
  // With `turn_range`: the best fit's turn range (FitOptions::turn_range, the duel's scorer).
  bool turn_ranged = false, turn_ambiguous = false, turn_rescued = false;
  double turn_lo_deg = 0, turn_hi_deg = 0;
};

template <class Solver>
Outcome run_case(const Case& c, const Solver& solver, std::size_t cloud_points,
                 std::size_t model_points, bool evidence,
                 const std::function<void(cadfit::FitOptions&)>& tune = {}, bool support = false,
                 double support_tolerance = 0.005, double support_sink_tolerance = 0.0,
                 bool turn_range = false, int spill_agree_px = 0, double table_band = 0.0,
                 double grazing_deg = 0.0) {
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
  // The contact band below the mask (spill_depth_agree_px; 0: off) in both the rescore and the
  // evidence.
  cons.spill_depth_agree_px = spill_agree_px;
  // Mask pixels on the support plane are the shelf, not the object (table_band; 0: off), in
  // both the rescore and the evidence, with `support`.
  cons.table_band = table_band;
  // Model pixels in the mask seen at grazing incidence over depth behind them (grazing_deg; 0:
  // off) violate nothing, in both the rescore and the evidence.
  cons.grazing_deg = grazing_deg;
  fo.rescore = [&](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T, double inlier) {
    return inlier *
           cadfit::depth_consistency(depth, mask, ycb_K, m.mesh, T, cons, &occluders).score;
  };
  cadfit::ViewEvidenceOptions vo;
  vo.depth_scale = ycb_depth_scale;
  vo.spill_depth_agree_px = spill_agree_px;
  vo.grazing_deg = grazing_deg;
  bool support_found = false;
  if (support) {  // the plane the object rests on, from this frame around the detection
    cadfit::SupportPlaneOptions so;
    so.depth_scale = ycb_depth_scale;
    const cadfit::SupportPlane sp =
        cadfit::support_plane(depth, mask, occluders, ycb_K, object.cloud, so);
    UNSCOPED_INFO(c.frame << " support plane: " << (sp.found() ? "found" : sp.message) << ", "
                          << sp.inliers << " inliers, rms " << sp.rms << ", object gap " << sp.gap
                          << (sp.occluded ? ", occluded" : ""));
    support_found = sp.found();
    if (sp.found()) vo.support_plane = cons.support_plane = sp.plane;
    vo.table_band = table_band;
    // The fits of these frames sink 4-5 mm into the estimated shelf without the support (a bias
    // of the real depth); cadfit-rgbd's 5 mm tolerance absorbs it (see README), as does a
    // band for sinking only (support_sink_tolerance).
    vo.support_tolerance = support_tolerance;
    vo.support_sink_tolerance = support_sink_tolerance;
  }
  if (evidence) fo.evidence = cadfit::view_evidence_scorer(depth, mask, ycb_K, vo, 2, occluders);
  if (turn_range) {  // as cadfit-rgbd: the duel's scorer with the evidence's masks and options
    fo.duel = cadfit::view_duel_scorer(depth, mask, ycb_K, vo, 2, occluders);
    fo.turn_range = true;
  }
  if (tune) tune(fo);
  const cadfit::DetectionFit fit = cadfit::fit_detection(object.cloud, lib, solver, fo);
  const auto& b = fit.best();
  for (std::size_t r = 1; r < std::min<std::size_t>(3, fit.ranking.size()); ++r)
    UNSCOPED_INFO("  #" << r << " " << fit.ranking[r].model << " scale " << fit.ranking[r].scale()
                        << " score " << fit.ranking[r].score);
  UNSCOPED_INFO(c.frame << " " << c.ycb << ": best " << b.model << " scale " << b.scale()
                        << " score " << b.score << " margin " << fit.margin);
  UNSCOPED_INFO("  turn range " << b.turn_ranged << " [" << b.turn_lo_deg << ", " << b.turn_hi_deg
                                << "] ambiguous " << b.turn_ambiguous << " rescued "
                                << b.turn_rescued);
  return {b.model,          b.scale(),      fit.margin,    fit.ambiguous, b.silhouette,
          b.free_space,     b.visibility,   b.support,     support_found, b.turn_ranged,
          b.turn_ambiguous, b.turn_rescued, b.turn_lo_deg, b.turn_hi_deg};
}

const Case mustard_1{"000001", 0, "006_mustard_bottle", bottle_others};
const Case can_1{"000001", 1, "005_tomato_soup_can", can_others};
const Case can_2{"000002", 0, "005_tomato_soup_can", can_others};

}  // namespace real_frames
