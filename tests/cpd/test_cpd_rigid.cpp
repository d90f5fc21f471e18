// Rigid CPD (with and without scale): E2/E3 oracles (gadomski/cpd), known random similarities
// on asymmetric synthetic shapes (noiseless, noisy, outliers, partial overlap), float clouds,
// back-end agreement, bad input.
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cpd/cpd.hpp"
#include "cpd_test_util.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/status.hpp"

namespace {

using cadfit::Similarity3d;

struct Case {
  Similarity3d truth;
  Eigen::Matrix3Xd source, target;
};

Case make_case(unsigned seed, int count, double noise) {
  std::mt19937 rng(seed);
  Case k;
  k.source = cpd_test::asymmetric_surface(count, seed);
  std::uniform_real_distribution<double> ut(-0.8, 0.8), us(0.6, 1.8);
  k.truth.rotation = cpd_test::random_rotation(rng, 70.0 * std::numbers::pi / 180.0);
  k.truth.translation = Eigen::Vector3d(ut(rng), ut(rng), ut(rng));
  k.truth.scale = us(rng);
  k.target = cpd_test::apply(k.truth, k.source);
  if (noise > 0) {
    std::normal_distribution<double> g(0.0, noise);
    for (Eigen::Index i = 0; i < k.target.size(); ++i) k.target.data()[i] += g(rng);
  }
  // Reverse the order: CPD must not rely on index alignment.
  k.target = k.target.rowwise().reverse().eval();
  return k;
}

double rot_err_deg(const Similarity3d& a, const Similarity3d& b) {
  return cadfit::rotation_distance(a.rotation, b.rotation) * 180.0 / std::numbers::pi;
}

}  // namespace

static_assert(cadfit::Registration<cadfit::Cpd<cadfit::RigidTransform, cadfit::ExactGauss>>);
static_assert(cadfit::Registration<cadfit::Cpd<cadfit::RigidTransform, cadfit::TruncatedGauss>>);
static_assert(cadfit::CpdTransform<cadfit::RigidTransform>);
static_assert(!cadfit::CpdTransform<cadfit::ExactGauss>);  // a back end is not a motion model
static_assert(!cadfit::CpdGauss<cadfit::RigidTransform>);  // and a motion model is not a back end
static_assert(!cadfit::CpdTransform<int>);
static_assert(cadfit::RigidCpd::estimates_scale);

TEST_CASE("E2: one rigid M-step from the fish E-step gives gadomski's sigma^2",
          "[cpd][rigid][oracle]") {
  CADFIT_REQUIRE_DATA(fx, "cpd/fish.csv");
  CADFIT_REQUIRE_DATA(fy, "cpd/fish_distorted.csv");
  const Eigen::Matrix3Xd X = cpd_test::read_csv(fx.string());
  const Eigen::Matrix3Xd Y = cpd_test::read_csv(fy.string());
  const double c = 0.1 * 91 * std::pow(2 * std::numbers::pi, 1.0) / (0.9 * 91);  // D = 2, σ² = 1
  cadfit::GaussTerms t;
  cadfit::ExactGauss{}.compute(X, Y, 1.0, c, t);
  const double inf = std::numeric_limits<double>::infinity();
  const auto with_scale = cadfit::detail::rigid_m_step(X, Y, t, true, 0.0, inf, 2);
  const auto without = cadfit::detail::rigid_m_step(X, Y, t, false, 0.0, inf, 2);
  CHECK(with_scale.sigma2 == Approx(0.4165).margin(1e-2));
  CHECK(without.sigma2 == Approx(0.5238).margin(1e-2));
  CHECK(without.s == 1.0);
  // Planar data: the rotation stays about z.
  CHECK(std::abs(with_scale.R(2, 2) - 1.0) < 1e-12);
}

TEST_CASE("E3: rigid runs on the fish (2-D embedded at z = 0)", "[cpd][rigid][oracle]") {
  CADFIT_REQUIRE_DATA(fx, "cpd/fish.csv");
  const Eigen::Matrix3Xd fish = cpd_test::read_csv(fx.string());
  SECTION("rotation by 20 degrees") {
    const double a = 20.0 * std::numbers::pi / 180.0;
    Eigen::Matrix2d rot;
    rot << std::cos(a), -std::sin(a), std::sin(a), std::cos(a);
    const Eigen::Matrix3Xd moving = 10.0 * fish;
    Eigen::Matrix3Xd fixed = moving;
    // Row form x = y·Rot, i.e. x = Rotᵀ·y in column form.
    fixed.topRows<2>() = rot.transpose() * moving.topRows<2>();
    cadfit::Cpd<cadfit::RigidTransform, cadfit::ExactGauss> cpd;
    cpd.transform.estimate_scale = false;
    const auto r = cpd.solve_detailed(moving, cpd.prepare(fixed));
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(r.result.converged);
    CHECK(r.result.transform.rotation.topLeftCorner<2, 2>().isApprox(rot.transpose(), 1e-4));
    CHECK(r.moved.cols() == 91);
    // [s·R | t] applied to the moving points reproduces the moved points.
    const Eigen::Matrix3Xd again = cpd_test::apply(r.result.transform, moving);
    CHECK(again.isApprox(r.moved, 1e-4));
    CHECK(again.isApprox(fixed, 1e-4));
  }
  SECTION("scale 10") {
    cadfit::Cpd<cadfit::RigidTransform, cadfit::ExactGauss> cpd;
    const auto r = cpd.solve(fish, cpd.prepare(Eigen::Matrix3Xd(10.0 * fish)));
    CHECK(r.status == cadfit::Status::ok);
    CHECK(r.transform.scale == Approx(10.0).margin(0.1));
  }
}

TEST_CASE("Rigid CPD with scale recovers random similarities on noiseless clouds", "[cpd][rigid]") {
  for (const unsigned seed : {11u, 12u, 13u, 14u}) {
    const Case k = make_case(seed, 500, 0.0);
    cadfit::RigidCpd cpd;
    const auto r = cpd.solve(k.source, cpd.prepare(k.target));
    INFO("seed " << seed << " truth angle " << k.truth.rotation_angle() * 180 / std::numbers::pi);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(r.converged);
    CHECK(rot_err_deg(r.transform, k.truth) < 1e-5 * 180 / std::numbers::pi);
    CHECK((r.transform.translation - k.truth.translation).norm() < 1e-5);
    CHECK(r.transform.scale == Approx(k.truth.scale).margin(1e-5));
    CHECK(r.rmse < 1e-4);
  }
}

TEST_CASE("Rigid CPD works on float clouds and through T_initial", "[cpd][rigid]") {
  const Case k = make_case(21, 400, 0.0);
  const cadfit::CloudF source(k.source.cast<float>());
  const Eigen::Matrix3Xf target = k.target.cast<float>();
  cadfit::RigidCpd cpd;
  const auto prepared = cpd.prepare(target);
  const auto r = cpd.solve(source, prepared);
  CHECK(r.status == cadfit::Status::ok);
  CHECK(rot_err_deg(r.transform, k.truth) < 1e-3);
  CHECK((r.transform.translation - k.truth.translation).norm() < 1e-5);
  CHECK(r.transform.scale == Approx(k.truth.scale).margin(1e-5));
  // Starting from a perturbed truth, the composed result is the same transform.
  Similarity3d start = k.truth;
  start.rotation =
      Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitX()).toRotationMatrix() * start.rotation;
  start.scale *= 1.1;
  const auto r2 = cpd.solve(source, prepared, start);
  CHECK(rot_err_deg(r2.transform, k.truth) < 1e-3);
  CHECK((r2.transform.translation - k.truth.translation).norm() < 1e-5);
  CHECK(r2.transform.scale == Approx(k.truth.scale).margin(1e-5));
}

TEST_CASE("Rigid CPD without scale and with scale bounds", "[cpd][rigid]") {
  Case k = make_case(31, 400, 0.0);
  k.truth.scale = 1.0;
  k.target = cpd_test::apply(k.truth, k.source);
  cadfit::RigidCpd cpd;
  cpd.transform.estimate_scale = false;
  auto r = cpd.solve(k.source, cpd.prepare(k.target));
  CHECK(r.transform.scale == 1.0);
  CHECK(rot_err_deg(r.transform, k.truth) < 1e-4);
  CHECK((r.transform.translation - k.truth.translation).norm() < 1e-5);
  // Truth scale 1.5 but bounded to [0.5, 1.2]: the bound is hit exactly.
  k.truth.scale = 1.5;
  k.target = cpd_test::apply(k.truth, k.source);
  cpd.transform.estimate_scale = true;
  cpd.transform.scale_min = 0.5;
  cpd.transform.scale_max = 1.2;
  r = cpd.solve(k.source, cpd.prepare(k.target));
  CHECK(r.transform.scale == Approx(1.2).epsilon(1e-12));
  // The bound applies to the total scale, T_initial's included.
  r = cpd.solve(k.source, cpd.prepare(k.target),
                Similarity3d{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 2.0});
  CHECK(r.transform.scale <= 1.2 * (1 + 1e-12));
}

TEST_CASE("Rigid CPD with Gaussian noise", "[cpd][rigid]") {
  for (const unsigned seed : {41u, 42u}) {
    // Same sampling, noise σ = 0.01 on the target (patch size about 2).
    const Case k = make_case(seed, 800, 0.01);
    cadfit::RigidCpd cpd;
    const auto r = cpd.solve(k.source, cpd.prepare(k.target));
    INFO("seed " << seed);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(rot_err_deg(r.transform, k.truth) < 0.3);
    CHECK((r.transform.translation - k.truth.translation).norm() < 0.01);
    CHECK(r.transform.scale == Approx(k.truth.scale).epsilon(0.005));
  }
  for (const unsigned seed : {43u, 44u}) {
    // Independent samplings of source and target (spacing about 0.05) plus noise: CPD's
    // mixture fit is biased by about σ/extent at the patch border (measured ≈ 2% in scale).
    Case k = make_case(seed, 800, 0.0);
    k.source = cpd_test::asymmetric_surface(700, seed + 100);
    k.target = cpd_test::apply(k.truth, cpd_test::asymmetric_surface(800, seed + 200));
    std::mt19937 rng(seed);
    std::normal_distribution<double> g(0.0, 0.01);
    for (Eigen::Index i = 0; i < k.target.size(); ++i) k.target.data()[i] += g(rng);
    cadfit::RigidCpd cpd;
    const auto r = cpd.solve(k.source, cpd.prepare(k.target));
    INFO("seed " << seed);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(rot_err_deg(r.transform, k.truth) < 1.5);
    CHECK((r.transform.translation - k.truth.translation).norm() < 0.05);
    CHECK(r.transform.scale == Approx(k.truth.scale).epsilon(0.04));
  }
}

TEST_CASE("Rigid CPD with 30% uniform outliers in the target (w = 0.3)", "[cpd][rigid]") {
  Case k = make_case(51, 700, 0.005);
  std::mt19937 rng(5);
  const Eigen::Vector3d lo = k.target.rowwise().minCoeff(), hi = k.target.rowwise().maxCoeff();
  const int outliers = 300;  // 300 of 1000 target points
  Eigen::Matrix3Xd target(3, k.target.cols() + outliers);
  target.leftCols(k.target.cols()) = k.target;
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (int i = 0; i < outliers; ++i)
    for (int d = 0; d < 3; ++d) target(d, k.target.cols() + i) = lo(d) + (hi(d) - lo(d)) * u(rng);
  cadfit::RigidCpd cpd;
  cpd.options.w = 0.3;
  const auto r = cpd.solve(k.source, cpd.prepare(target));
  CHECK(r.status == cadfit::Status::ok);
  CHECK(rot_err_deg(r.transform, k.truth) < 1.0);
  CHECK((r.transform.translation - k.truth.translation).norm() < 0.02);
  CHECK(r.transform.scale == Approx(k.truth.scale).epsilon(0.01));
  CHECK(r.fitness == Approx(0.7).margin(0.1));
}

namespace {
Eigen::Matrix3Xd keep_below(const Eigen::Matrix3Xd& p, double cut) {  // points with x + y < cut
  std::vector<Eigen::Index> keep;
  for (Eigen::Index i = 0; i < p.cols(); ++i)
    if (p(0, i) + p(1, i) < cut) keep.push_back(i);
  Eigen::Matrix3Xd part(3, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t i = 0; i < keep.size(); ++i)
    part.col(static_cast<Eigen::Index>(i)) = p.col(keep[i]);
  return part;
}
}  // namespace

TEST_CASE("Rigid CPD with the source covering only part of the target", "[cpd][rigid]") {
  // Rigid (no scale), source = about 73% of the target patch, w = 0.3: exact recovery.
  for (const unsigned seed : {61u, 62u}) {
    Case k = make_case(seed, 1200, 0.0);
    k.truth.scale = 1.0;
    k.target = cpd_test::apply(k.truth, k.source);
    const Eigen::Matrix3Xd part = keep_below(k.source, 0.9);
    cadfit::RigidCpd cpd;
    cpd.transform.estimate_scale = false;
    cpd.options.w = 0.3;
    const auto r = cpd.solve(part, cpd.prepare(k.target));
    INFO("seed " << seed << ", coverage " << double(part.cols()) / 1200);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(rot_err_deg(r.transform, k.truth) < 1e-3);
    CHECK((r.transform.translation - k.truth.translation).norm() < 1e-4);
  }
  // With scale: a missing corner (about 92% coverage) is still exact. (Smaller coverage lets the
  // scale grow to cover the rest of the target: a known limit of scale-CPD on partial data.)
  for (const unsigned seed : {61u, 62u}) {
    const Case k = make_case(seed, 1200, 0.0);
    const Eigen::Matrix3Xd part = keep_below(k.source, 1.6);
    cadfit::RigidCpd cpd;
    cpd.options.w = 0.3;
    const auto r = cpd.solve(part, cpd.prepare(k.target));
    INFO("seed " << seed << ", coverage " << double(part.cols()) / 1200);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(rot_err_deg(r.transform, k.truth) < 1e-3);
    CHECK((r.transform.translation - k.truth.translation).norm() < 1e-4);
    CHECK(r.transform.scale == Approx(k.truth.scale).epsilon(1e-5));
  }
}

TEST_CASE("Rigid CPD: exact and truncated back ends give the same solve", "[cpd][rigid][gauss]") {
  const Case k = make_case(71, 1500, 0.003);
  cadfit::Cpd<cadfit::RigidTransform, cadfit::ExactGauss> exact;
  cadfit::Cpd<cadfit::RigidTransform, cadfit::AutoGauss> fast;
  fast.gauss.exact_max_pairs = 0;  // switch on σ alone
  const auto re = exact.solve(k.source, exact.prepare(k.target));
  const auto rf = fast.solve(k.source, fast.prepare(k.target));
  CHECK(re.status == cadfit::Status::ok);
  CHECK(rf.status == cadfit::Status::ok);
  CHECK(rot_err_deg(re.transform, rf.transform) < 1e-3);
  CHECK((re.transform.translation - rf.transform.translation).norm() < 1e-4);
  CHECK(re.transform.scale == Approx(rf.transform.scale).epsilon(1e-5));
  CHECK(rot_err_deg(rf.transform, k.truth) < 0.2);
}

TEST_CASE("CPD observer sees every iteration with sigma^2", "[cpd][rigid]") {
  const Case k = make_case(81, 300, 0.0);
  cadfit::RigidCpd cpd;
  std::vector<double> sig;
  cpd.options.observer = [&](const cadfit::IterationInfo& info) {
    CHECK(info.iteration == static_cast<int>(sig.size()) + 1);
    CHECK(info.correspondences == 300);
    sig.push_back(info.sigma2);
  };
  const auto r = cpd.solve(k.source, cpd.prepare(k.target));
  CHECK(static_cast<int>(sig.size()) == r.iterations);
  REQUIRE(sig.size() > 2);
  CHECK(sig.back() < sig.front());
}

TEST_CASE("CPD rejects bad input and never hangs", "[cpd][rigid][errors]") {
  const Eigen::Matrix3Xd good = cpd_test::asymmetric_surface(50, 1);
  cadfit::RigidCpd cpd;
  const auto prepared = cpd.prepare(good);
  using cadfit_test::status_of;
  CHECK(status_of([&] { (void)cpd.prepare(Eigen::Matrix3Xd(3, 0)); }) ==
        cadfit::Status::empty_input);
  CHECK(status_of([&] { (void)cpd.solve(Eigen::Matrix3Xd(3, 0), prepared); }) ==
        cadfit::Status::empty_input);
  CHECK(status_of([&] { (void)cpd.solve(Eigen::Matrix3Xd(good.leftCols(2)), prepared); }) ==
        cadfit::Status::too_few_points);
  CHECK(status_of([&] { (void)cpd.prepare(Eigen::Matrix3Xd(good.leftCols(2))); }) ==
        cadfit::Status::too_few_points);
  cadfit::AffineCpd affine;
  CHECK(status_of([&] {
          (void)affine.solve(Eigen::Matrix3Xd(good.leftCols(3)), affine.prepare(good));
        }) == cadfit::Status::too_few_points);
  Eigen::Matrix3Xd nan = good;
  nan(1, 7) = std::numeric_limits<double>::quiet_NaN();
  CHECK(status_of([&] { (void)cpd.solve(nan, prepared); }) == cadfit::Status::non_finite_input);
  CHECK(status_of([&] { (void)cpd.prepare(nan); }) == cadfit::Status::non_finite_input);
  for (const double w : {-0.1, 1.0, 1.5}) {
    cadfit::RigidCpd bad = cpd;
    bad.options.w = w;
    CHECK(status_of([&] { (void)bad.solve(good, prepared); }) == cadfit::Status::invalid_argument);
  }
  cadfit::RigidCpd bad = cpd;
  bad.options.max_iterations = 0;
  CHECK(status_of([&] { (void)bad.solve(good, prepared); }) == cadfit::Status::invalid_argument);
  // Coincident points: σ² would start at 0.
  const Eigen::Matrix3Xd same = Eigen::Matrix3Xd::Ones(3, 10);
  CHECK(status_of([&] { (void)cpd.prepare(same); }) == cadfit::Status::degenerate_input);
  cadfit::RigidCpd raw = cpd;
  raw.options.normalize = false;
  CHECK(status_of([&] { (void)raw.solve(same, raw.prepare(same)); }) ==
        cadfit::Status::degenerate_input);
  // σ² collapsing to 0 (identical sets, w = 0): ends as converged on the guard, finite.
  cadfit::RigidCpd collapse = cpd;
  collapse.options.w = 0.0;
  collapse.options.tolerance = 0.0;
  const auto r = collapse.solve(good, prepared);
  CHECK(r.status == cadfit::Status::ok);
  CHECK(r.converged);
  CHECK(r.iterations < collapse.options.max_iterations);
  CHECK(r.transform.matrix().allFinite());
  CHECK((r.transform.translation).norm() < 1e-6);
  // An iteration budget that runs out is reported.
  cadfit::RigidCpd short_budget = cpd;
  short_budget.options.max_iterations = 2;
  short_budget.options.tolerance = 0.0;
  const Case k = make_case(91, 200, 0.01);
  const auto r2 = short_budget.solve(k.source, short_budget.prepare(k.target));
  CHECK(r2.status == cadfit::Status::not_converged);
  CHECK(r2.iterations == 2);
}

TEST_CASE("Cpd's Parallel policy: Serial, OpenMP{1} and OpenMP{2} give the same bits",
          "[cpd][rigid][parallel]") {
  // 3000 x 2500 points: past AutoGauss's tiny-problem bound, so the grid (wide sigma) and the
  // truncated or exact back ends (small sigma) all run during the solve, each on the policy's
  // threads.
  const Eigen::Matrix3Xd target = cpd_test::asymmetric_surface(3000, 31);
  std::mt19937 rng(32);
  const Similarity3d truth{cpd_test::random_rotation(rng, 0.4), Eigen::Vector3d(0.05, -0.1, 0.02),
                           1.1};
  const Eigen::Matrix3Xd source =
      cpd_test::apply(truth.inverse(), cpd_test::asymmetric_surface(2500, 33));
  const auto solve = [&](auto cpd) {
    cpd.options.max_iterations = 40;
    return cpd.solve_detailed(source, cpd.prepare(target));
  };
  using Omp = cadfit::Cpd<cadfit::RigidTransform, cadfit::AutoGauss, cadfit::OpenMP>;
  Omp one, two;
  one.parallel.thread_count = 1;
  two.parallel.thread_count = 2;
  const auto a = solve(cadfit::Cpd<cadfit::RigidTransform, cadfit::AutoGauss, cadfit::Serial>{});
  const auto b = solve(one);
  const auto c = solve(two);
  CHECK(a.result.iterations > 1);
  CHECK(a.result.transform.matrix() == b.result.transform.matrix());
  CHECK(a.result.transform.matrix() == c.result.transform.matrix());
  CHECK(a.sigma2 == c.sigma2);
  CHECK(a.result.iterations == c.result.iterations);
  CHECK((a.moved.array() == c.moved.array()).all());
}
