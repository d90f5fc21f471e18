// Scale windows relative to the size-ratio guess (init/scale_window.hpp): a scan in metres fits
// a model in millimetres (and the other way round) with no scale flags, on the real YCB mug.
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>
#include <cadfit/init/scale_window.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/mesh/sample.hpp>

#include <numbers>
#include <optional>

#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

namespace {
using cadfit::Similarity3d;
constexpr double deg = std::numbers::pi / 180.0;

using cadfit_test::apply;

/// A partial noisy view of `samples` (points whose normals face `view`), in the samples' frame.
Eigen::Matrix3Xd partial_view(const cadfit::CloudD& samples, const Eigen::Vector3d& view,
                              double noise, std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, noise);
  std::vector<Eigen::Vector3d> kept;
  for (Eigen::Index i = 0; i < samples.points.cols(); ++i)
    if (samples.normals.col(i).dot(view) > 0.25)
      kept.push_back(samples.points.col(i) + Eigen::Vector3d(g(rng), g(rng), g(rng)));
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(kept.size()));
  for (std::size_t i = 0; i < kept.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = kept[i];
  return out;
}
}  // namespace

TEST_CASE("scale window: the rule's parts", "[init][scale]") {
  const auto w = cadfit::relative_scale_window(1000.0, 4.0);
  CHECK(w.lo == Approx(250.0));
  CHECK(w.hi == Approx(4000.0));
  CHECK_THROWS_AS(cadfit::relative_scale_window(0.0, 4.0), cadfit::Error);
  CHECK_THROWS_AS(cadfit::relative_scale_window(1.0, 0.5), cadfit::Error);
  // The solver's own bounds are kept; disjoint bounds leave the solver's.
  const auto both = cadfit::intersect_scale_bounds({1.0, 8.0}, cadfit::ScaleBounds{2.0, 10.0});
  CHECK(both.lo == 2.0);
  CHECK(both.hi == 8.0);
  const auto own = cadfit::intersect_scale_bounds({100.0, 800.0}, cadfit::ScaleBounds{0.1, 10.0});
  CHECK(own.lo == 0.1);
  CHECK(own.hi == 10.0);
  CHECK(cadfit::at_scale_bound(10.0, {0.1, 10.0}));
  CHECK_FALSE(cadfit::at_scale_bound(5.0, {0.1, 10.0}));
  // A cloud whose points coincide has no size to compare.
  Eigen::Matrix3Xd same(3, 4);
  same.setConstant(0.5);
  CHECK_THROWS_AS(cadfit::size_ratio_guess(same, Eigen::Matrix3Xd::Random(3, 10)), cadfit::Error);
}

TEST_CASE(
    "scale window: the YCB mug scanned in m fits its mesh in mm, and in mm its mesh in m, "
    "with no flags",
    "[init][scale][data][heavy]") {
  CADFIT_REQUIRE_DATA(path, "meshes/ycb/robosandbox_google16k/025_mug_visual.obj");
  const auto mesh_m = cadfit::read_mesh<double>(path);  // metres, z up, axis at x = y = 0
  const cadfit::CloudD model_m = cadfit::sample_mesh_random(mesh_m, 4000, 7);
  // The handle is the part farthest from the axis: view from its side so the pose is defined
  // (the rest of a mug is a body of revolution).
  Eigen::Index far = 0;
  model_m.points.topRows<2>().colwise().squaredNorm().maxCoeff(&far);
  const Eigen::Vector3d handle(model_m.points(0, far), model_m.points(1, far), 0.0);
  std::mt19937_64 rng(2026);
  std::uniform_real_distribution<double> u(-0.5, 0.5);
  // 48 near-uniform starts: the cube group's 24 leave a mug (a body of revolution but for its
  // handle) in a wrong basin for some views, whatever the units (measured: same answers with
  // the right absolute bounds); that is the global search's limit, not the scale window's.
  const auto rotations = cadfit::near_uniform_rotations(48);
  for (int trial = 0; trial < 2; ++trial) {  // 2 views (3 took 12 s CPU of the 20 s budget)
    std::optional<Similarity3d> first;       // the fit in the first units, to compare the second to
    // The scan: a partial view (the handle side, from a little above), 0.5 mm noise, turned at
    // random.
    const Eigen::Vector3d view =
        (handle.normalized() + Eigen::Vector3d(0.0, u(rng), 0.4 + 0.4 * u(rng))).normalized();
    const Similarity3d T_scan_mug{cadfit_test::uniform_rotation(rng),
                                  Eigen::Vector3d(0.2, -0.1, 0.8), 1.0};
    const Eigen::Matrix3Xd scan_m = apply(
        T_scan_mug,
        partial_view(cadfit::sample_mesh_random(mesh_m, 3000, 11 + trial), view, 0.0005, rng));
    cadfit::ScaleIcp sicp;  // no bounds set: the relative window is what bounds the scale
    sicp.options.max_iterations = 80;
    for (const bool scan_in_m : {true, false}) {
      INFO("trial " << trial
                    << (scan_in_m ? ": scan (m) -> mesh (mm)" : ": scan (mm) -> mesh (m)"));
      // Truth (scan -> model): the inverse of T_scan_mug, times the unit change.
      const double unit = scan_in_m ? 1000.0 : 1e-3;
      const Eigen::Matrix3Xd scan = scan_in_m ? scan_m : Eigen::Matrix3Xd(1000.0 * scan_m);
      const Eigen::Matrix3Xd model =
          scan_in_m ? Eigen::Matrix3Xd(1000.0 * model_m.points) : model_m.points;
      cadfit::MultiStartOptions ms;
      ms.threads = 1;
      ms.rotations = rotations;
      ms.score_epsilon = 2.0 * cadfit::scan_spacing(scan);
      const auto fits = cadfit::multi_start_align(sicp, scan, model, ms);
      const Similarity3d& T = fits.best().result.transform;
      const Eigen::Matrix3d R_truth = T_scan_mug.rotation.transpose();
      INFO("scale " << T.scale << " (truth " << unit << "), window [" << fits.scale_bounds.lo
                    << ", " << fits.scale_bounds.hi << "], score " << fits.best().score
                    << ", rotation error " << cadfit::rotation_distance(T.rotation, R_truth) / deg
                    << " deg");
      CHECK(fits.best().result.status != cadfit::Status::numerical_failure);
      CHECK(std::abs(T.scale / unit - 1.0) < 0.02);
      CHECK(cadfit::rotation_distance(T.rotation, R_truth) < 4.0 * deg);
      CHECK_FALSE(cadfit::at_scale_bound(T.scale, fits.scale_bounds));
      // The units are out of the problem: the same fit up to the unit factor.
      if (first) {
        CHECK(T.scale * 1e6 == Approx(first->scale).epsilon(1e-6));
        CHECK(cadfit::rotation_distance(T.rotation, first->rotation) < 1e-5);
      } else {
        first = T;
      }
    }
  }
}
