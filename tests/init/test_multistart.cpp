#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>

#include <optional>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

namespace {
using cadfit::Similarity3d;
using cadfit_test::apply;
bool recovered(const Similarity3d& est, const Similarity3d& truth) {
  // Success = the right basin: within 10 degrees (the sparse, independently sampled scan leaves
  // a shallow valley around the optimum) and 2% in scale.
  return cadfit::rotation_distance(est.rotation, truth.rotation) <
             10.0 * 3.14159265358979 / 180.0 &&
         std::abs(est.scale / truth.scale - 1.0) < 0.02;
}
}  // namespace

TEST_CASE(
    "random SO(3) orientations: single-start scale-ICP fails often, the 24-pose driver succeeds",
    "[init][heavy]") {
  // 20 random cases (the first 20 of the 50 this test once ran; the full sweep's rates are a
  // benchmark's business, not a unit test's: it took 22 s). [heavy]: a success rate over 500
  // solves, 70 s under the sanitizers (the longest case there); the driver's code runs under them
  // in the thread-count and halving cases below.
  std::mt19937_64 rng(20240);
  const int cases = 20;
  int single_ok = 0, multi_ok = 0;
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  sicp.options.max_iterations = 80;
  for (int c = 0; c < cases; ++c) {
    const Eigen::Matrix3Xd model = cadfit_test::asymmetric_surface(rng, 1500);  // the "CAD model"
    const Similarity3d truth{cadfit_test::uniform_rotation(rng),
                             cadfit_test::random_cloud(rng, 1).col(0),
                             cadfit_test::uniform(rng, 0.3, 3.0)};
    // The scan: an independent sampling of the model surface, posed by truth⁻¹ (scan → model =
    // truth).
    const Eigen::Matrix3Xd scan = apply(truth.inverse(), cadfit_test::asymmetric_surface(rng, 400));
    const auto prepared = sicp.prepare(model);
    cadfit::MultiStartOptions single;
    single.rotations = {Eigen::Matrix3d::Identity()};
    single.score_epsilon = 0.06 / truth.scale;  // about the model's point spacing
    cadfit::MultiStartOptions cube;
    cube.score_epsilon = single.score_epsilon;
    // Scored with the prepared target's own index (the overload without a second one).
    const auto one = cadfit::multi_start(sicp, scan, prepared, single);
    const auto all = cadfit::multi_start(sicp, scan, prepared, cube);
    REQUIRE(all.starts.size() == 24);
    for (std::size_t k = 1; k < all.starts.size(); ++k)
      CHECK(all.starts[k - 1].score >= all.starts[k].score);
    single_ok += recovered(one.best().result.transform, truth);
    multi_ok += recovered(all.best().result.transform, truth);
  }
  INFO("single-start " << single_ok << "/" << cases << ", 24 starts " << multi_ok << "/" << cases);
  CHECK(single_ok <= cases / 2);
  CHECK(multi_ok >= cases * 9 / 10);
}

TEST_CASE("multi-start is identical for any thread count; early exit is opt-in", "[init]") {
  std::mt19937_64 rng(4);
  const Eigen::Matrix3Xd model = cadfit_test::asymmetric_surface(rng, 600);
  const Similarity3d truth{cadfit_test::uniform_rotation(rng), Eigen::Vector3d(0.5, 0, 0), 1.0};
  const Eigen::Matrix3Xd scan = apply(truth.inverse(), cadfit_test::asymmetric_surface(rng, 300));
  cadfit::PointToPointIcp icp;
  cadfit::MultiStartOptions o1, o2;
  o1.threads = 1;
  o2.threads = 2;
  o1.score_epsilon = o2.score_epsilon = 0.1;
  const auto a = cadfit::multi_start_align(icp, scan, model, o1);
  const auto b = cadfit::multi_start_align(icp, scan, model, o2);
  REQUIRE(a.starts.size() == b.starts.size());
  for (std::size_t k = 0; k < a.starts.size(); ++k) {
    CHECK(a.starts[k].rotation_index == b.starts[k].rotation_index);
    CHECK(a.starts[k].score == b.starts[k].score);
    CHECK(a.starts[k].result.transform.matrix() == b.starts[k].result.transform.matrix());
  }
  cadfit::MultiStartOptions early = o1;
  early.stop_at_score = 0.5;
  const auto e = cadfit::multi_start_align(icp, scan, model, early);
  CHECK(e.starts.size() <= a.starts.size());
  CHECK(e.best().score >= 0.5);
  cadfit::MultiStartOptions bad = o1;
  bad.rotations.clear();
  CHECK_THROWS_AS(cadfit::multi_start_align(icp, scan, model, bad), cadfit::Error);
  bad = o1;
  bad.score_epsilon = 0.0;
  CHECK_THROWS_AS(cadfit::multi_start_align(icp, scan, model, bad), cadfit::Error);
}

TEST_CASE("24-start scale-ICP is unit-free: the same fit for a scan 1e9 or 1e-9 times the model's",
          "[init][scale]") {
  // Truth: scan -> model = truth, with the scan then given in other units (scan · k), so the fit
  // must be truth's rotation with scale truth.scale / k. A fixed clamp of the first scale guess
  // ([1e-6, 1e6], the old default) and a rank test that compared spreads of different units
  // left such scans at the clamp or threw "coincident".
  std::mt19937_64 rng(9);
  const Eigen::Matrix3Xd model = cadfit_test::asymmetric_surface(rng, 800);
  const Similarity3d truth{cadfit_test::uniform_rotation(rng), Eigen::Vector3d(0.3, 0, -0.2), 1.3};
  const Eigen::Matrix3Xd scan = apply(truth.inverse(), cadfit_test::asymmetric_surface(rng, 300));
  cadfit::ScaleIcp sicp;
  sicp.options.max_iterations = 80;
  std::optional<Similarity3d> reference;
  for (const double k : {1.0, 1e9, 1e-9}) {
    INFO("scan units x " << k);
    cadfit::MultiStartOptions ms;
    ms.threads = 1;
    ms.score_epsilon = k * 0.06 / truth.scale;  // about the model's spacing, in scan units
    const auto fits = cadfit::multi_start_align(sicp, Eigen::Matrix3Xd(k * scan), model, ms);
    const Similarity3d& T = fits.best().result.transform;
    INFO("scale " << T.scale * k << " (truth " << truth.scale << "), score " << fits.best().score);
    CHECK(recovered(Similarity3d{T.rotation, T.translation, T.scale * k}, truth));
    if (reference) {
      CHECK(cadfit::rotation_distance(T.rotation, reference->rotation) < 1e-6);
      CHECK(T.scale * k == Approx(reference->scale).epsilon(1e-6));
    } else {
      reference = T;
    }
  }
}
