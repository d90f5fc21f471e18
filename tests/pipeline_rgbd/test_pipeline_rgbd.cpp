// End-to-end tests of the RGB-D pipeline stages (pipeline/rgbd.hpp) on rendered table-top
// frames with known ground truth: the right model and a pose within tolerance for scale-ICP
// and CPD, a half-occluded object, the depth-consistency check, and bad input.
#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "support/catch.hpp"
#include "support/rgbd_solvers.hpp"

namespace {

using ScaleIcpT = cadfit_test::RgbdScaleIcp;

ScaleIcpT make_sicp() {
  return cadfit_test::rgbd_scale_icp(100);
}

cadfit::RigidCpd make_cpd() {
  cadfit::RigidCpd c;
  c.options.w = 0.9;
  c.options.max_iterations = 40;
  c.options.tolerance = 1e-4;
  return c;
}

struct Scene {
  std::vector<cadfit::NamedMesh> models;  // 3 cups/mugs, then 3 bottles
  cadfit::TabletopFrame frame;
};

const Scene& scene() {
  static const Scene s = [] {
    Scene sc;
    sc.models = cadfit::make_cup_family(5, 3);
    for (auto& b : cadfit::make_bottle_family(5, 3)) sc.models.push_back(std::move(b));
    std::vector<cadfit::TriangleMeshD> meshes;
    for (const auto& m : sc.models) meshes.push_back(m.mesh);
    cadfit::TabletopOptions o;
    o.object_count = 3;
    sc.frame = cadfit::make_tabletop_frame(meshes, 3, o);
    return sc;
  }();
  return s;
}

cadfit::ModelLibrary class_library(const Scene& sc, const std::string& category,
                                   std::size_t points) {
  cadfit::ModelLibrary lib;
  cadfit::SamplingSpec spec;
  spec.target_points = points;
  for (const auto& m : sc.models)
    if (m.category == category) lib.add(m.name, m.mesh, spec);
  return lib;
}

/// The scene's depth (millimetres) under `mask`, back-projected and thinned to about
/// `target_points`: the object cloud the cases of this file fit.
cadfit::ObjectCloud<double> scene_cloud(const Scene& sc, const cadfit::Mask& mask,
                                        std::size_t target_points) {
  cadfit::ObjectCloudOptions copt;
  copt.depth.depth_scale = 0.001;
  copt.target_points = target_points;
  return cadfit::object_cloud(sc.frame.depth_mm, mask, sc.frame.intrinsics, copt);
}

double height(const cadfit::TriangleMeshD& m) {
  const auto b = m.bounding_box();
  return b.max().z() - b.min().z();
}

struct Errors {
  bool right_model = false;
  double up_deg = 180, translation_m = 1, size = 1;
  cadfit::Status status = cadfit::Status::not_converged;  // the best fit's
  std::string what;
};

template <class Solver>
Errors run_object(const Scene& sc, std::size_t k, const cadfit::Mask& mask, const Solver& solver,
                  std::size_t cloud_points, std::size_t model_points, int refine_starts = 3) {
  const auto& f = sc.frame;
  const auto& o = f.objects[k];
  const auto& truth = sc.models[o.model_index];
  const auto cloud = scene_cloud(sc, mask, cloud_points);
  REQUIRE(cloud.status == cadfit::Status::ok);
  const cadfit::ModelLibrary lib = class_library(sc, truth.category, model_points);
  cadfit::FitOptions fo;
  fo.refine_starts = refine_starts;
  cadfit::ConsistencyOptions co;
  fo.rescore = [&](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T, double inlier) {
    return inlier * cadfit::depth_consistency(f.depth_mm, mask, f.intrinsics, m.mesh, T, co).score;
  };
  const cadfit::DetectionFit fit = cadfit::fit_detection(cloud.cloud, lib, solver, fo);
  REQUIRE(fit.ranking.size() == lib.size());
  for (std::size_t i = 1; i < fit.ranking.size(); ++i)
    CHECK(fit.ranking[i - 1].score >= fit.ranking[i].score);
  const auto& best = fit.best();
  // The pose is the inverse of the solver's scan -> model transform.
  CHECK((best.T_camera_model * best.T_model_scan)
            .matrix()
            .isApprox(Eigen::Matrix4d::Identity(), 1e-9));
  Errors e;
  e.right_model = best.model == truth.name;
  e.status = best.status;
  e.up_deg =
      std::acos(std::clamp(
          best.T_camera_model.rotation.col(2).dot(o.T_camera_model.rotation.col(2)), -1.0, 1.0)) *
      180 / std::numbers::pi;
  e.translation_m = (best.T_camera_model.translation - o.T_camera_model.translation).norm();
  const cadfit::TriangleMeshD& best_mesh = lib[best.model_index].mesh;
  e.size =
      std::abs(best.scale() * height(best_mesh) - o.T_camera_model.scale * height(truth.mesh)) /
      (o.T_camera_model.scale * height(truth.mesh));
  e.what = "object " + std::to_string(k) + " truth " + truth.name + " best " + best.model +
           " score " + std::to_string(best.score) + " up " + std::to_string(e.up_deg) +
           " deg, translation " + std::to_string(e.translation_m) + " m, size error " +
           std::to_string(e.size) + ", status " + std::string(cadfit::to_string(e.status));
  return e;
}

}  // namespace

TEST_CASE("object_cloud: cleaned camera-frame points near the true surface, about the target count",
          "[pipeline_rgbd]") {
  const Scene& sc = scene();
  const auto& f = sc.frame;
  REQUIRE(f.objects.size() >= 2);
  for (const auto& o : f.objects) {
    const auto c = scene_cloud(sc, o.detection, 400);
    REQUIRE(c.status == cadfit::Status::ok);
    CHECK(c.cloud.size() >= 280);
    CHECK(c.cloud.size() <= 520);
    CHECK(c.eroded_pixels < c.mask_pixels);
    // Every kept point lies near the true model surface (noise, mixed pixels and table removed).
    const auto& mesh = sc.models[o.model_index].mesh;
    const auto samples = cadfit::sample_mesh_random(mesh, 20000, 1);
    Eigen::Matrix3Xd cam(3, samples.points.cols());
    for (Eigen::Index i = 0; i < cam.cols(); ++i)
      cam.col(i) = o.T_camera_model * Eigen::Vector3d(samples.points.col(i));
    const cadfit::KdTree<double> tree(cam);
    std::size_t near = 0;
    for (Eigen::Index i = 0; i < c.cloud.points.cols(); ++i)
      near += tree.nearest(Eigen::Vector3d(c.cloud.points.col(i))).squared_distance < 0.008 * 0.008
                  ? 1
                  : 0;
    CHECK(double(near) / double(c.cloud.size()) > 0.97);
  }
}

// On this frame object 0 (bottle_00) and bottle_01 have similar proportions, and object 1
// (bottle_02) is seen from one side: scan -> model scale-ICP alone ends 1.2-1.6x too large and
// 4-10 cm off (the scan shrinks onto the neck), so the right model lost. The visible-surface
// refinement (FitOptions::refine_starts, on by default) pins the scale; this case checks both the
// retrieval and the pose, and that turning the refinement off is what makes the difference.
TEST_CASE("fit_detection with scale-ICP: right model, pose within tolerance",
          "[pipeline_rgbd][heavy]") {
  const Scene& sc = scene();
  for (std::size_t k = 0; k < sc.frame.objects.size(); ++k) {
    const Errors e = run_object(sc, k, sc.frame.objects[k].detection, make_sicp(), 600, 800);
    INFO(e.what);
    CHECK(e.right_model);
    CHECK(e.up_deg < 5.0);
    CHECK(e.translation_m < 0.01);
    CHECK(e.size < 0.05);
  }
  // Without the refinement at least one object ends worse (the regression this guards).
  double worst_unrefined = 0, worst_refined = 0;
  for (std::size_t k = 0; k < sc.frame.objects.size(); ++k) {
    worst_refined = std::max(
        worst_refined,
        run_object(sc, k, sc.frame.objects[k].detection, make_sicp(), 600, 800).translation_m);
    worst_unrefined = std::max(
        worst_unrefined,
        run_object(sc, k, sc.frame.objects[k].detection, make_sicp(), 600, 800, 0).translation_m);
  }
  CHECK(worst_unrefined > 2 * worst_refined);
}

TEST_CASE("fit_detection with CPD: right model, pose within tolerance", "[pipeline_rgbd][heavy]") {
  const Scene& sc = scene();
  for (std::size_t k = 0; k < sc.frame.objects.size(); ++k) {
    const Errors e = run_object(sc, k, sc.frame.objects[k].detection, make_cpd(), 150, 250);
    INFO(e.what);
    CHECK(e.right_model);
    CHECK(e.up_deg < 5.0);
    CHECK(e.translation_m < 0.015);
    CHECK(e.size < 0.05);
  }
}

TEST_CASE("fit_detection: the chosen fit ends ok (settle); finish_models refines the leaders",
          "[pipeline_rgbd][heavy]") {
  const Scene& sc = scene();
  const auto& f = sc.frame;
  const auto& o = f.objects[0];
  const auto& truth = sc.models[o.model_index];
  const auto cloud = scene_cloud(sc, o.detection, 150);
  REQUIRE(cloud.status == cadfit::Status::ok);
  const cadfit::ModelLibrary lib = class_library(sc, truth.category, 250);
  REQUIRE(lib.size() == 3);
  cadfit::FitOptions fo;
  cadfit::ConsistencyOptions co;
  fo.rescore = [&](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T, double inlier) {
    return inlier *
           cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics, m.mesh, T, co).score;
  };
  // CPD stops at its 40 iterations; the settle solve (on by default) brings the fit to ok.
  REQUIRE(fo.settle_iterations > 0);
  const cadfit::DetectionFit all = cadfit::fit_detection(cloud.cloud, lib, make_cpd(), fo);
  CHECK(all.best().status == cadfit::Status::ok);
  const auto touched = [](const cadfit::ModelFit& m) {
    return m.refined || m.polished || m.scale_searched || m.settled;
  };
  // finish_models = the library size is the same as 0 (all): the same ranking, score for score.
  fo.finish_models = lib.size();
  const cadfit::DetectionFit same = cadfit::fit_detection(cloud.cloud, lib, make_cpd(), fo);
  REQUIRE(same.ranking.size() == all.ranking.size());
  for (std::size_t r = 0; r < all.ranking.size(); ++r) {
    CHECK(same.ranking[r].model == all.ranking[r].model);
    CHECK(same.ranking[r].score == all.ranking[r].score);
  }
  // finish_models = 1: one model at most goes through the refinement stages; every other keeps
  // its best start's fit, with the score it had before them (which the stages only raise, or
  // the settle solve lowers by at most settle_tolerance).
  fo.finish_models = 1;
  const cadfit::DetectionFit one = cadfit::fit_detection(cloud.cloud, lib, make_cpd(), fo);
  std::size_t finished = 0;
  for (const auto& m : one.ranking) finished += touched(m) ? 1 : 0;
  CHECK(finished <= 1);
  for (const auto& m : one.ranking)
    for (const auto& a : all.ranking)
      if (a.model == m.model) CHECK(m.score <= a.score / (1.0 - fo.settle_tolerance) + 1e-12);
}

TEST_CASE("a 50%-occluded object (half its mask hidden) is still fitted",
          "[pipeline_rgbd][heavy]") {
  const Scene& sc = scene();
  // The object with the largest mask; keep only the mask columns left of its median column, as
  // when an occluder hides the right half.
  std::size_t k = 0;
  for (std::size_t i = 1; i < sc.frame.objects.size(); ++i)
    if (sc.frame.objects[i].detection.count() > sc.frame.objects[k].detection.count()) k = i;
  cadfit::Mask half = sc.frame.objects[k].detection;
  std::vector<int> cols;
  for (int v = 0; v < half.height; ++v)
    for (int u = 0; u < half.width; ++u)
      if (half.at(u, v)) cols.push_back(u);
  std::nth_element(cols.begin(), cols.begin() + static_cast<std::ptrdiff_t>(cols.size() / 2),
                   cols.end());
  const int cut = cols[cols.size() / 2];
  for (int v = 0; v < half.height; ++v)
    for (int u = cut; u < half.width; ++u) half.set(u, v, false);
  const double kept = double(half.count()) / double(sc.frame.objects[k].detection.count());
  REQUIRE(kept > 0.4);
  REQUIRE(kept < 0.6);
  SECTION("scale-ICP") {
    const Errors e = run_object(sc, k, half, make_sicp(), 600, 800);
    INFO(e.what);
    CHECK(e.up_deg < 15.0);
    CHECK(e.translation_m < 0.03);
    CHECK(e.size < 0.2);
  }
  SECTION("CPD") {
    const Errors e = run_object(sc, k, half, make_cpd(), 150, 250);
    INFO(e.what);
    CHECK(e.up_deg < 30.0);
    CHECK(e.translation_m < 0.05);
    CHECK(e.size < 0.3);
  }
}

TEST_CASE("refine_visible recovers a pose from a too-large or too-small, shifted, tilted start",
          "[pipeline_rgbd]") {
  const Scene& sc = scene();
  const auto& f = sc.frame;
  // The least occluded object: its whole visible side is in the cloud.
  std::size_t k = 0;
  double best = -1;
  for (std::size_t i = 0; i < f.objects.size(); ++i) {
    const auto& o = f.objects[i];
    const double c = cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics,
                                               sc.models[o.model_index].mesh, o.T_camera_model)
                         .score;
    if (c > best) best = c, k = i;
  }
  const auto& o = f.objects[k];
  const auto& mesh = sc.models[o.model_index].mesh;
  const auto cloud = scene_cloud(sc, o.detection, 600);
  REQUIRE(cloud.status == cadfit::Status::ok);
  const cadfit::CloudD samples =
      cadfit::sample_mesh_grid(mesh, std::sqrt(mesh.surface_area() / 1500));
  REQUIRE(samples.has_normals());
  const cadfit::KdTree<double> tree(cloud.cloud.points);
  const double h = o.T_camera_model.scale * height(mesh);  // metres
  // From the truth itself (s = 1) it must stay put; from 10% off it must come back. The eroded
  // mask leaves no scan at the silhouette, so the visible-model pairs there pull slightly inwards.
  for (const double s : {1.0, 0.9, 1.1}) {
    cadfit::Similarity3d start = o.T_camera_model;
    start.scale *= s;
    if (s != 1.0) {
      start.rotation =
          Eigen::AngleAxisd(0.05, Eigen::Vector3d(1, 0, 1).normalized()).toRotationMatrix() *
          start.rotation;
      start.translation += Eigen::Vector3d(0.008, -0.006, 0.008);
    }
    cadfit::VisibleRefineOptions ro;
    ro.scale = {0.5 * o.T_camera_model.scale, 2.0 * o.T_camera_model.scale};
    ro.max_iterations =
        300;  // from this far, scale converges linearly (the pipeline refines closer starts)
    const auto r = cadfit::refine_visible(cloud.cloud, tree, samples, start, ro);
    INFO("start scale x" << s << ": " << r.iterations << " iterations, visible " << r.visible
                         << ", rmse " << r.rmse);
    CHECK(r.iterations >= 1);
    CHECK(r.iterations < ro.max_iterations);  // converged
    CHECK(r.visible > 100);
    CHECK(r.visible < samples.size());  // the back is not visible
    CHECK(std::abs(r.T_camera_model.scale / o.T_camera_model.scale - 1) < 0.025);
    // Bodies of revolution: the up axis is what is observable.
    CHECK(std::acos(std::clamp(
              r.T_camera_model.rotation.col(2).dot(o.T_camera_model.rotation.col(2)), -1.0, 1.0)) <
          0.03);
    // The model's centre (half height up its axis), which is what a partial view pins.
    const Eigen::Vector3d mid(0, 0, height(mesh) / 2);
    CHECK((r.T_camera_model * mid - o.T_camera_model * mid).norm() < 0.1 * h);
    CHECK(r.rmse < 0.005);
  }
  SECTION("the scale bounds hold exactly") {
    cadfit::VisibleRefineOptions ro;
    ro.scale = {1.1 * o.T_camera_model.scale, 1.2 * o.T_camera_model.scale};
    const auto r = cadfit::refine_visible(
        cloud.cloud, tree, samples,
        o.T_camera_model *
            cadfit::Similarity3d{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 1.15},
        ro);
    CHECK(r.T_camera_model.scale >= ro.scale.lo * (1 - 1e-12));
    CHECK(r.T_camera_model.scale <= ro.scale.hi * (1 + 1e-12));
    CHECK(r.T_camera_model.scale ==
          Approx(ro.scale.lo).epsilon(1e-9));  // the nearest bound to the truth
  }
  SECTION(
      "occlusion_test: points behind the observed surface outside the mask are hidden, inside it "
      "not") {
    const auto hidden = cadfit::occlusion_test(f.depth_mm, o.detection, f.intrinsics, 0.001);
    const auto box = cadfit::mask_bounding_box(o.detection);
    REQUIRE(box);
    std::size_t outside = 0, inside = 0;
    for (int v = 0; v < f.depth_mm.height; v += 3)
      for (int u = 0; u < f.depth_mm.width; u += 3) {
        const double z = f.depth_mm(u, v) * 0.001;
        if (!(z > 0)) continue;
        const Eigen::Vector3d far = f.intrinsics.unproject(u, v, z + 0.05),
                              near = f.intrinsics.unproject(u, v, z - 0.05);
        CHECK_FALSE(hidden(near));  // nearer than anything observed
        if (o.detection.at(u, v)) {
          CHECK_FALSE(hidden(far));  // behind the object's own surface: a misfit, not an occlusion
          ++inside;
        } else {
          CHECK(hidden(far));
          ++outside;
        }
      }
    CHECK(inside > 50);
    CHECK(outside > 1000);
    CHECK_FALSE(hidden(Eigen::Vector3d(0, 0, -1)));   // behind the camera
    CHECK_FALSE(hidden(Eigen::Vector3d(100, 0, 1)));  // outside the image
    cadfit::PinholeIntrinsics K = f.intrinsics;
    K.width /= 2;
    CHECK_THROWS_AS(cadfit::occlusion_test(f.depth_mm, o.detection, K, 0.001), cadfit::Error);
    CHECK_THROWS_AS(cadfit::occlusion_test(f.depth_mm, o.detection, f.intrinsics, 0.0),
                    cadfit::Error);
    // Used by the refinement: a model pose pushed 10 cm back behind a nearer surface keeps only
    // samples that are not hidden.
    cadfit::VisibleRefineOptions ro;
    ro.hidden = hidden;
    ro.max_iterations = 1;
    cadfit::Similarity3d back = o.T_camera_model;
    back.translation.z() += 0.1;
    const auto with = cadfit::refine_visible(cloud.cloud, tree, samples, back, ro);
    ro.hidden = {};
    const auto without = cadfit::refine_visible(cloud.cloud, tree, samples, back, ro);
    CHECK(with.visible < without.visible);
  }
  SECTION("bad input") {
    cadfit::CloudD bare;
    bare.points = samples.points;
    CHECK_THROWS_AS(cadfit::refine_visible(cloud.cloud, tree, bare, o.T_camera_model),
                    cadfit::Error);
    cadfit::VisibleRefineOptions ro;
    ro.model_keep = 0;
    CHECK_THROWS_AS(cadfit::refine_visible(cloud.cloud, tree, samples, o.T_camera_model, ro),
                    cadfit::Error);
    ro = {};
    ro.scale = {2.0, 1.0};
    CHECK_THROWS_AS(cadfit::refine_visible(cloud.cloud, tree, samples, o.T_camera_model, ro),
                    cadfit::Error);
    // A pose that puts the model behind the camera: nothing faces it... or faces it from behind;
    // either way no crash and a finite pose.
    cadfit::Similarity3d behind = o.T_camera_model;
    behind.translation.z() = -1;
    const auto r = cadfit::refine_visible(cloud.cloud, tree, samples, behind);
    CHECK(r.T_camera_model.matrix().allFinite());
  }
}

TEST_CASE("depth_consistency: the true pose beats upside-down, shifted and rescaled poses",
          "[pipeline_rgbd]") {
  const Scene& sc = scene();
  const auto& f = sc.frame;
  for (const auto& o : f.objects) {
    const auto& mesh = sc.models[o.model_index].mesh;
    const double truth =
        cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics, mesh, o.T_camera_model)
            .score;
    CHECK(truth > 0.6);
    cadfit::Similarity3d flipped = o.T_camera_model;
    const double h = height(mesh);
    // Upside down about the object's middle.
    flipped = o.T_camera_model *
              cadfit::Similarity3d{
                  Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).toRotationMatrix(),
                  Eigen::Vector3d(0, 0, h), 1.0};
    cadfit::Similarity3d shifted = o.T_camera_model;
    shifted.translation += Eigen::Vector3d(0.03, 0, 0);
    cadfit::Similarity3d larger = o.T_camera_model;
    larger.scale *= 1.25;
    CHECK(cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics, mesh, flipped).score <
          truth);
    CHECK(cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics, mesh, shifted).score <
          truth - 0.1);
    CHECK(cadfit::depth_consistency(f.depth_mm, o.detection, f.intrinsics, mesh, larger).score <
          truth - 0.05);
  }
}

// revolution_axis: the line that the normal lines of a surface of revolution meet. Truth 1: a
// tapered cup's front half (side and flat base, exact normals) at a known pose, plus a few
// off-axis outliers (a handle's worth), gives the axis within 1 degree. Truth 2: the object
// clouds of the table-top frame (estimated normals, noise, mixed pixels) give the true models'
// up axes within 6 degrees, and the axis starts contain a rotation that puts the model's z axis
// on it.
TEST_CASE("revolution_axis: the axis of a cup or bottle from a partial view's normals",
          "[pipeline_rgbd]") {
  const auto angle_deg = [](const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
    return std::acos(std::clamp(std::abs(a.normalized().dot(b.normalized())), 0.0, 1.0)) * 180 /
           std::numbers::pi;
  };
  {
    const Eigen::Matrix3d R = (Eigen::AngleAxisd(0.7, Eigen::Vector3d(1, 2, 3).normalized()) *
                               Eigen::AngleAxisd(-0.4, Eigen::Vector3d::UnitX()))
                                  .toRotationMatrix();
    const Eigen::Vector3d t(0.05, -0.02, 0.8), axis = R.col(2);
    std::vector<Eigen::Vector3d> p, n;
    const double r0 = 0.035, taper = 0.15, h = 0.09;  // radius r0 + taper z
    for (int i = 0; i < 30; ++i)
      for (int j = 0; j < 20; ++j) {
        const double th = std::numbers::pi * (i + 0.5) / 30, z = h * (j + 0.5) / 20;
        const double r = r0 + taper * z;
        const Eigen::Vector3d radial(std::cos(th), std::sin(th), 0);
        p.push_back(R * (r * radial + Eigen::Vector3d(0, 0, z)) + t);
        n.push_back(R * (radial - taper * Eigen::Vector3d::UnitZ()).normalized());
      }
    for (int i = 0; i < 100; ++i) {  // the base: normals along the axis
      const double th = 0.0628 * i, r = r0 * std::sqrt((i % 10 + 0.5) / 10);
      p.push_back(R * Eigen::Vector3d(r * std::cos(th), r * std::sin(th), 0) + t);
      n.push_back(-axis);
    }
    for (int i = 0; i < 40; ++i) {  // outliers: normal lines that miss the axis
      p.push_back(R * Eigen::Vector3d(0.06 + 0.001 * i, 0.02, 0.04) + t);
      n.push_back(R * Eigen::Vector3d(0, 1, 0.2 * (i % 3)).normalized());
    }
    Eigen::Matrix3Xd P(3, static_cast<Eigen::Index>(p.size())), N(3, P.cols());
    for (std::size_t i = 0; i < p.size(); ++i) {
      P.col(static_cast<Eigen::Index>(i)) = p[i];
      N.col(static_cast<Eigen::Index>(i)) = n[i];
    }
    const auto a = cadfit::detail::revolution_axis(P, N);
    REQUIRE(a);
    CHECK(angle_deg(*a, axis) < 1.0);
    CHECK_FALSE(cadfit::detail::revolution_axis(P.leftCols(5), N.leftCols(5)));
  }
  const Scene& sc = scene();
  const auto& f = sc.frame;
  for (const auto& o : f.objects) {
    const auto c = scene_cloud(sc, o.detection, 600);
    REQUIRE(c.status == cadfit::Status::ok);
    cadfit::FitOptions fo;
    fo.axis_turns = 4;
    cadfit::detail::DetectionScan d = cadfit::detail::detection_scan(c.cloud, fo);
    REQUIRE(d.axis_rotations.size() == 8);
    const Eigen::Vector3d up = o.T_camera_model.rotation.col(2);
    double best = 180;
    for (const auto& R : d.axis_rotations)
      best = std::min(best, angle_deg(R.transpose().col(2), up));
    INFO(sc.models[o.model_index].name);
    CHECK(best < 6.0);
  }
}

TEST_CASE("downsample_to_count lands within 30% of the target", "[pipeline_rgbd]") {
  const auto mesh = cadfit::make_bottle(cadfit::BottleShape{});
  const auto dense = cadfit::sample_mesh_random(mesh, 20000, 3);
  for (const std::size_t target : {200u, 1000u, 3000u}) {
    double v = 0;
    const auto d = cadfit::downsample_to_count(dense, target, &v);
    CHECK(v > 0);
    CHECK(double(d.size()) > 0.7 * double(target));
    CHECK(double(d.size()) < 1.3 * double(target));
  }
  double v = -1;
  CHECK(cadfit::downsample_to_count(dense, 50000, &v).size() == dense.size());
  CHECK(v == 0);
}

TEST_CASE("bad input: clear errors, and failures that let other detections run",
          "[pipeline_rgbd]") {
  const Scene& sc = scene();
  const auto& f = sc.frame;
  const auto& mask = f.objects[0].detection;
  cadfit::ObjectCloudOptions copt;
  copt.depth.depth_scale = 0.001;
  SECTION("depth and mask of different sizes") {
    const cadfit::Mask small(320, 240, true);
    CHECK_THROWS_AS(cadfit::object_cloud(f.depth_mm, small, f.intrinsics, copt), cadfit::Error);
    try {
      (void)cadfit::object_cloud(f.depth_mm, small, f.intrinsics, copt);
    } catch (const cadfit::Error& e) {
      CHECK(e.status() == cadfit::Status::invalid_argument);
      CHECK(std::string(e.what()).find("320x240") != std::string::npos);
    }
  }
  SECTION("intrinsics with fx <= 0") {
    cadfit::PinholeIntrinsics K = f.intrinsics;
    K.fx = 0;
    CHECK_THROWS_AS(cadfit::object_cloud(f.depth_mm, mask, K, copt), cadfit::Error);
    K.fx = -525;
    CHECK_THROWS_AS(cadfit::object_cloud(f.depth_mm, mask, K, copt), cadfit::Error);
  }
  SECTION("a detection with no valid depth: a status, not an exception") {
    cadfit::Image<std::uint16_t> holes = f.depth_mm;
    for (int v = 0; v < holes.height; ++v)
      for (int u = 0; u < holes.width; ++u)
        if (mask.at(u, v)) holes(u, v) = 0;
    const auto c = cadfit::object_cloud(holes, mask, f.intrinsics, copt);
    CHECK(c.status == cadfit::Status::empty_input);
    CHECK(c.cloud.empty());
    CHECK(c.message.find("no valid depth") != std::string::npos);
    // The other detections of the same frame still give clouds.
    const auto other = cadfit::object_cloud(holes, f.objects[1].detection, f.intrinsics, copt);
    CHECK(other.status == cadfit::Status::ok);
  }
  SECTION("an empty mask") {
    const cadfit::Mask empty(f.depth_mm.width, f.depth_mm.height);
    CHECK(cadfit::object_cloud(f.depth_mm, empty, f.intrinsics, copt).status ==
          cadfit::Status::empty_input);
  }
  SECTION("a tiny mask: too few points") {
    cadfit::Mask tiny(f.depth_mm.width, f.depth_mm.height);
    const auto box = cadfit::mask_bounding_box(mask);
    REQUIRE(box);
    const int u = static_cast<int>((box->x1 + box->x2) / 2),
              v = static_cast<int>((box->y1 + box->y2) / 2);
    for (int dv = 0; dv < 3; ++dv)
      for (int du = 0; du < 3; ++du) tiny.set(u + du, v + dv);
    CHECK(cadfit::object_cloud(f.depth_mm, tiny, f.intrinsics, copt).status ==
          cadfit::Status::too_few_points);
  }
  SECTION("an empty class library") {
    const auto c = cadfit::object_cloud(f.depth_mm, mask, f.intrinsics, copt);
    REQUIRE(c.status == cadfit::Status::ok);
    const cadfit::ModelLibrary empty;
    CHECK_THROWS_AS(cadfit::fit_detection(c.cloud, empty, make_sicp()), cadfit::Error);
  }
}

TEST_CASE("draw_text and draw_models' labels: the glyph bits, above the silhouette",
          "[pipeline_rgbd]") {
  // "1" at scale 2 on black: ink exactly where the glyph's rows have '#', as 2x2 blocks.
  cadfit::Image<std::uint8_t> im(20, 20, 3, 0);
  const cadfit::Rgb red{255, 0, 0};
  cadfit::draw_text(im, 2, 3, "1", red, 2);
  const char* one[7] = {"..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."};
  std::size_t ink = 0, expected = 0;
  for (int r = 0; r < 7; ++r)
    for (int c = 0; c < 5; ++c) {
      const bool on = one[r][c] == '#';
      expected += on ? 4 : 0;
      for (int d = 0; d < 4; ++d) CHECK((im(2 + 2 * c + d % 2, 3 + 2 * r + d / 2, 0) == 255) == on);
    }
  for (int y = 0; y < 20; ++y)
    for (int x = 0; x < 20; ++x) ink += im(x, y, 0) == 255;
  CHECK(ink == expected);
  CHECK(cadfit::text_width("ab", 1) == 11);
  CHECK_THROWS_AS(cadfit::draw_text(im, 0, 0, "x", red, 0), cadfit::Error);
  // A labelled model: its label's colour appears in the rows above its silhouette, not below.
  const Scene& sc = scene();
  const auto& f = sc.frame;
  const auto& o = f.objects.front();
  cadfit::Image<std::uint8_t> pic(f.intrinsics.width, f.intrinsics.height, 3, 0);
  const cadfit::Rgb green{0, 255, 0};
  std::vector<cadfit::PlacedModel> placed{
      {&sc.models.at(o.model_index).mesh, o.T_camera_model, green, "MUG 0.9"}};
  cadfit::Image<std::uint8_t> plain = pic;
  std::vector<cadfit::PlacedModel> unlabelled = placed;
  unlabelled.front().label.clear();
  const auto covered = cadfit::draw_models(pic, f.intrinsics, placed);
  cadfit::draw_models(plain, f.intrinsics, unlabelled);
  REQUIRE(covered.front() > 0);
  int top = pic.height, bottom = -1;  // the silhouette's rows
  for (int y = 0; y < pic.height; ++y)
    for (int x = 0; x < pic.width; ++x)
      if (plain(x, y, 1) > 0) top = std::min(top, y), bottom = std::max(bottom, y);
  std::size_t changed = 0, inside = 0;
  for (int y = 0; y < pic.height; ++y)
    for (int x = 0; x < pic.width; ++x)
      if (pic(x, y, 0) != plain(x, y, 0) || pic(x, y, 1) != plain(x, y, 1)) {
        ++changed;
        if (y >= top && y <= bottom) ++inside;
      }
  CHECK(changed > 0);
  CHECK(inside == 0);  // the label sits above (or below) the model, never over it
}
