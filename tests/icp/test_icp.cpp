#include <cadfit/cloud/cloud.hpp>
#include <cadfit/cloud/eigen.hpp>
#include <cadfit/icp/icp.hpp>

#include <Eigen/LU>
#include <Eigen/QR>

#include <algorithm>
#include <limits>
#include <vector>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/status.hpp"
#include "support/transform.hpp"

namespace {

using cadfit::Similarity3d;

using cadfit_test::apply;

/// The first guess a multi-start driver would give: centroids aligned, scale from the spread.
Similarity3d centroid_guess(const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& tgt,
                            bool with_scale) {
  const Eigen::Vector3d cs = src.rowwise().mean(), ct = tgt.rowwise().mean();
  double s = 1.0;
  if (with_scale)
    s = std::sqrt((tgt.colwise() - ct).squaredNorm() / tgt.cols() /
                  ((src.colwise() - cs).squaredNorm() / src.cols()));
  return {Eigen::Matrix3d::Identity(), ct - s * cs, s};
}

double translation_error(const Similarity3d& a, const Similarity3d& b) {
  return (a.translation - b.translation).norm();
}

template <class Icp>
Similarity3d solve_case(const Icp& icp, const Eigen::Matrix3Xd& src, const Eigen::Matrix3Xd& tgt,
                        const Similarity3d& init) {
  const auto r = icp.align(src, tgt, init);
  INFO("status " << cadfit::to_string(r.status) << " iterations " << r.iterations << " rmse "
                 << r.rmse);
  CHECK(r.status == cadfit::Status::ok);
  CHECK(r.converged);
  return r.transform;
}

}  // namespace

TEST_CASE("noiseless: rotations up to 30 degrees are recovered to 1e-6", "[icp]") {
  std::mt19937_64 rng(2024);
  for (int trial = 0; trial < 8; ++trial) {
    const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 3000);
    const Similarity3d truth{
        cadfit_test::random_rotation(
            rng, cadfit_test::uniform(rng, 0.0, 30.0) * 3.14159265358979 / 180.0),
        0.3 * cadfit_test::random_cloud(rng, 1).col(0), 1.0};
    const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
    cadfit::PointToPointIcp p2p;
    p2p.options.max_iterations = 200;
    const auto a = solve_case(p2p, src, tgt, Similarity3d{});
    CHECK(cadfit::rotation_distance(a.rotation, truth.rotation) < 1e-6);
    CHECK(translation_error(a, truth) < 1e-6);

    cadfit::Icp<cadfit::PointToPlane> p2l;
    p2l.options.max_iterations = 100;
    const auto b = solve_case(p2l, src, tgt, Similarity3d{});
    CHECK(cadfit::rotation_distance(b.rotation, truth.rotation) < 1e-6);
    CHECK(translation_error(b, truth) < 1e-6);
  }
}

TEST_CASE("noiseless scale-ICP: scales from 0.2 to 5 are recovered to 1e-6", "[icp][scale]") {
  std::mt19937_64 rng(77);
  for (double scale : {0.2, 0.5, 1.7, 5.0}) {
    const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 3000);
    const Similarity3d truth{cadfit_test::random_rotation(rng, 20.0 * 3.14159265358979 / 180.0),
                             Eigen::Vector3d(0.2, -0.1, 0.3), scale};
    const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
    cadfit::ScaleIcp sicp;
    sicp.estimator.bounds = {0.1, 10.0};
    sicp.options.max_iterations = 300;
    const auto a = solve_case(sicp, src, tgt, centroid_guess(src, tgt, true));
    INFO("scale " << scale);
    CHECK(cadfit::rotation_distance(a.rotation, truth.rotation) < 1e-6);
    CHECK(std::abs(a.scale - scale) < 1e-6 * scale);
    CHECK(translation_error(a, truth) < 1e-6);
  }
}

TEST_CASE("a CAD model in other units (scale 0.1): plain ICP fails, scale-ICP succeeds",
          "[icp][scale]") {
  std::mt19937_64 rng(5);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 4000);  // the scan, metres
  const Similarity3d truth{cadfit_test::random_rotation(rng, 0.2),
                           Eigen::Vector3d(0.05, 0.0, -0.05), 0.1};
  const Eigen::Matrix3Xd model = apply(truth.inverse(), tgt);  // model in "decimetres": 10x larger
  const Similarity3d guess = centroid_guess(model, tgt, false);
  cadfit::PointToPointIcp plain;
  plain.options.max_iterations = 100;
  const auto a = plain.align(model, tgt, guess);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.01, 1.0};
  sicp.options.max_iterations = 300;
  const auto b = sicp.align(model, tgt, guess);
  // Plain ICP keeps the wrong size: its residual stays at the size of the object.
  CHECK(a.rmse > 0.2);
  CHECK(b.rmse < 1e-6);
  CHECK(std::abs(b.transform.scale - 0.1) < 1e-6);
  CHECK(cadfit::rotation_distance(b.transform.rotation, truth.rotation) < 1e-5);
}

TEST_CASE("scale bounds are honoured exactly when the true scale lies outside them",
          "[icp][scale]") {
  std::mt19937_64 rng(6);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 2000);
  for (double truth_scale : {0.3, 2.2}) {
    const Similarity3d truth{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), truth_scale};
    const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
    cadfit::ScaleIcp sicp;
    sicp.estimator.bounds = {0.5, 2.0};
    sicp.options.max_iterations = 100;
    const auto r = sicp.align(src, tgt, centroid_guess(src, tgt, true));
    INFO("true scale " << truth_scale << " estimated " << r.transform.scale);
    CHECK(r.transform.scale == (truth_scale < 0.5 ? 0.5 : 2.0));
  }
}

TEST_CASE("Anderson-accelerated scale-ICP keeps every iterate inside the scale bounds",
          "[icp][scale][anderson]") {
  // The true scale lies outside the bounds. From the spread's guess the plain steps sit on a
  // bound at once; from scale 1 they climb toward it, and a mix of them extrapolates past it
  // (unprojected: iterates up to 2.25 for the 2.2 case and 65 iterations instead of 43), so the
  // accelerated iterates are projected back (log-scale clamped). Truth: the bounds themselves
  // (every iterate's scale in [lo, hi]) and the bound the solve ends on.
  std::mt19937_64 rng(6);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 2000);
  for (double truth_scale : {0.3, 2.2}) {
    for (bool spread_guess : {true, false}) {
      const Similarity3d truth{cadfit_test::random_rotation(rng, 0.3),
                               Eigen::Vector3d(0.05, -0.02, 0.01), truth_scale};
      const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
      cadfit::ScaleIcp sicp;
      sicp.estimator.bounds = {0.5, 2.0};
      sicp.options.max_iterations = 100;
      sicp.options.anderson.enabled = true;
      double lowest = std::numeric_limits<double>::infinity(), highest = 0.0;
      int seen = 0;
      sicp.options.observer = [&](const cadfit::IterationInfo& info) {
        lowest = std::min(lowest, info.transform.scale);
        highest = std::max(highest, info.transform.scale);
        ++seen;
      };
      const auto r = sicp.align(src, tgt, centroid_guess(src, tgt, spread_guess));
      INFO("true scale " << truth_scale << " spread guess " << spread_guess << " estimated "
                         << r.transform.scale << " iterates " << seen << " in [" << lowest << ", "
                         << highest << "]");
      CHECK(seen >= 2);
      CHECK(lowest >= 0.5);
      CHECK(highest <= 2.0);
      CHECK(r.transform.scale == (truth_scale < 0.5 ? 0.5 : 2.0));
    }
  }
}

TEST_CASE("noise and 60% partial overlap: trimmed and robust converge, plain ICP does worse",
          "[icp][robust]") {
  std::mt19937_64 rng(31);
  // The scan (target) sees only 60% of the object: the part with the largest x + 0.3y, with
  // Gaussian noise (sigma 0.005). The model (source) is the whole surface, sampled independently.
  const Eigen::Matrix3Xd full = cadfit_test::asymmetric_surface(rng, 8000);
  std::vector<std::pair<double, Eigen::Index>> order;
  for (Eigen::Index i = 0; i < full.cols(); ++i)
    order.emplace_back(full(0, i) + 0.3 * full(1, i), i);
  std::sort(order.begin(), order.end());
  const auto keep = static_cast<Eigen::Index>(0.6 * static_cast<double>(full.cols()));
  Eigen::Matrix3Xd tgt(3, keep);
  for (Eigen::Index k = 0; k < keep; ++k) {
    tgt.col(k) = full.col(order[static_cast<std::size_t>(full.cols() - 1 - k)].second) +
                 0.005 * Eigen::Vector3d(cadfit_test::gaussian(rng), cadfit_test::gaussian(rng),
                                         cadfit_test::gaussian(rng));
  }
  const Similarity3d truth{cadfit_test::random_rotation(rng, 0.2),
                           Eigen::Vector3d(0.05, 0.05, -0.05), 1.0};
  const Eigen::Matrix3Xd src = apply(truth.inverse(), cadfit_test::asymmetric_surface(rng, 5000));
  auto error = [&](const Similarity3d& T) {
    return cadfit::rotation_distance(T.rotation, truth.rotation) * 180.0 / 3.14159265358979;
  };
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::NoRejection> plain;
  plain.options.max_iterations = 100;
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed> trimmed;
  trimmed.rejector.overlap = 0.55;
  trimmed.options.max_iterations = 100;
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::Robust<cadfit::Tukey>> tukey;
  tukey.rejector.kernel.scale = 0.05;
  tukey.options.max_iterations = 100;
  cadfit::Icp<cadfit::PointToPlane, cadfit::KdTreeMatcher, cadfit::Robust<cadfit::Huber>> huber;
  huber.rejector.kernel.scale = 0.01;
  huber.options.max_iterations = 100;
  huber.options.max_correspondence_distance = 0.05;
  const double e_plain = error(plain.align(src, tgt).transform);
  const double e_trim = error(trimmed.align(src, tgt).transform);
  const double e_tukey = error(tukey.align(src, tgt).transform);
  const double e_huber = error(huber.align(src, tgt).transform);
  INFO("rotation errors (deg): plain " << e_plain << " trimmed " << e_trim << " tukey " << e_tukey
                                       << " huber " << e_huber);
  CHECK(e_trim < 1.0);
  CHECK(e_tukey < 1.0);
  CHECK(e_huber < 1.0);
  CHECK(e_plain > 2.0 * std::max({e_trim, e_tukey, e_huber}));
  CHECK(e_plain > 2.0);
}

TEMPLATE_TEST_CASE("float and double clouds, user struct clouds", "[icp]", float, double) {
  std::mt19937_64 rng(12);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 2000);
  const Similarity3d truth{cadfit_test::random_rotation(rng, 0.3), Eigen::Vector3d(0.1, 0.0, 0.05),
                           1.0};
  const Eigen::Matrix<TestType, 3, Eigen::Dynamic> src =
      apply(truth.inverse(), tgt).cast<TestType>();
  std::vector<Eigen::Matrix<TestType, 3, 1>> tgt_vec;
  for (Eigen::Index i = 0; i < tgt.cols(); ++i) tgt_vec.push_back(tgt.col(i).cast<TestType>());
  cadfit::PointToPointIcp icp;
  icp.options.max_iterations = 200;
  const auto r = icp.align(src, tgt_vec);
  const double tol = std::is_same_v<TestType, float> ? 1e-5 : 1e-9;
  CHECK(cadfit::rotation_distance(r.transform.rotation, truth.rotation) < tol);
}

TEST_CASE("results are bit-identical whatever the thread count", "[icp][parallel]") {
  std::mt19937_64 rng(99);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 20000);
  Eigen::Matrix3Xd src = apply(
      Similarity3d{cadfit_test::random_rotation(rng, 0.3), Eigen::Vector3d(0.1, 0.2, 0), 1.0}, tgt);
  for (Eigen::Index i = 0; i < src.cols(); ++i)
    src.col(i) += 0.01 * Eigen::Vector3d(cadfit_test::gaussian(rng), 0, 0);
  auto run = [&](int threads, auto icp) {
    icp.parallel.thread_count = threads;
    icp.options.max_iterations = 15;
    return icp.align(src, tgt);
  };
  using P2P =
      cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed, cadfit::OpenMP>;
  using P2L =
      cadfit::Icp<cadfit::PointToPlane, cadfit::KdTreeMatcher, cadfit::MaxDistance, cadfit::OpenMP>;
  using SIcp = cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::MaxDistance,
                           cadfit::OpenMP>;
  const auto check = [&](auto icp) {
    const auto one = run(1, icp), two = run(2, icp), three = run(3, icp);
    CHECK(one.transform.matrix() == two.transform.matrix());
    CHECK(one.transform.matrix() == three.transform.matrix());
    CHECK(one.rmse == two.rmse);
    CHECK(one.iterations == two.iterations);
  };
  check(P2P{});
  check(P2L{});
  check(SIcp{});
}

TEST_CASE("matchers agree: kd-tree, warm start, brute force; reciprocal converges",
          "[icp][matcher]") {
  std::mt19937_64 rng(3);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 1500);
  const Eigen::Matrix3Xd src = apply(
      Similarity3d{cadfit_test::random_rotation(rng, 0.25), Eigen::Vector3d(0.05, 0, 0), 1.0}, tgt);
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher> kd;
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher> cold;
  cold.matcher.warm_start = false;
  cadfit::Icp<cadfit::PointToPoint, cadfit::BruteForceMatcher> brute;
  kd.options.max_iterations = cold.options.max_iterations = brute.options.max_iterations = 10;
  const auto a = kd.align(src, tgt), b = cold.align(src, tgt), c = brute.align(src, tgt);
  CHECK(a.transform.matrix() == b.transform.matrix());
  CHECK((a.transform.matrix() - c.transform.matrix()).norm() < 1e-12);
  cadfit::Icp<cadfit::PointToPoint, cadfit::ReciprocalMatcher> mutual;
  mutual.options.max_iterations = 200;
  const auto d = mutual.align(src, tgt);
  CHECK(d.converged);
  CHECK(d.rmse < 1e-6);
}

TEST_CASE("observer sees every iteration", "[icp]") {
  std::mt19937_64 rng(8);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 1000);
  const Eigen::Matrix3Xd src = apply(
      Similarity3d{cadfit_test::random_rotation(rng, 0.2), Eigen::Vector3d::Zero(), 1.0}, tgt);
  std::vector<cadfit::IterationInfo> seen;
  cadfit::PointToPointIcp icp;
  icp.options.observer = [&](const cadfit::IterationInfo& info) { seen.push_back(info); };
  const auto r = icp.align(src, tgt);
  REQUIRE(static_cast<int>(seen.size()) == r.iterations);
  for (std::size_t i = 0; i < seen.size(); ++i) CHECK(seen[i].iteration == static_cast<int>(i) + 1);
  CHECK(seen.back().rmse <= seen.front().rmse);
  CHECK(seen.back().correspondences == 1000);
}

TEST_CASE("bad input: clear errors and statuses, never a crash or a hang", "[icp][errors]") {
  std::mt19937_64 rng(1);
  const Eigen::Matrix3Xd cloud = cadfit_test::random_cloud(rng, 100);
  const Eigen::Matrix3Xd empty(3, 0);
  cadfit::PointToPointIcp icp;
  using cadfit_test::status_of;
  CHECK(status_of([&] { (void)icp.align(empty, cloud); }) == cadfit::Status::empty_input);
  CHECK(status_of([&] { (void)icp.align(cloud, empty); }) == cadfit::Status::empty_input);
  Eigen::Matrix3Xd nan = cloud;
  nan(1, 7) = std::numeric_limits<double>::quiet_NaN();
  CHECK(status_of([&] { (void)icp.align(nan, cloud); }) == cadfit::Status::non_finite_input);
  CHECK(status_of([&] { (void)icp.align(cloud, nan); }) == cadfit::Status::non_finite_input);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {2.0, 1.0};
  CHECK(status_of([&] { (void)sicp.align(cloud, cloud); }) == cadfit::Status::invalid_argument);
  cadfit::PointToPointIcp zero_it;
  zero_it.options.max_iterations = 0;
  CHECK(status_of([&] { (void)zero_it.align(cloud, cloud); }) == cadfit::Status::invalid_argument);
  // Every point farther than max distance: a status, and the initial guess back.
  cadfit::PointToPointIcp gated;
  gated.options.max_correspondence_distance = 0.1;
  const Eigen::Matrix3Xd far = cloud.array() + 100.0;
  const auto r = gated.align(far, cloud);
  CHECK(r.status == cadfit::Status::no_correspondences);
  CHECK(r.transform.matrix() == Eigen::Matrix4d::Identity());
  CHECK_FALSE(r.converged);
  CHECK(r.message.find("at least 3") != std::string::npos);
  // Collinear data: the estimator's own status and message come back (this was reported as
  // numerical_failure with no message before Result carried one).
  Eigen::Matrix3Xd line(3, 50);
  for (int i = 0; i < 50; ++i) line.col(i) = Eigen::Vector3d(0.01 * i, 0, 0);
  const auto d = icp.align(line, line);
  INFO(d.message);
  CHECK(d.status == cadfit::Status::degenerate_input);
  CHECK(d.message.find("kabsch") != std::string::npos);
  CHECK(d.message.find("collinear") != std::string::npos);
  CHECK(d.transform.matrix() == Eigen::Matrix4d::Identity());
}

TEST_CASE("Result::message: empty when ok, names the budget when not converged", "[icp]") {
  std::mt19937_64 rng(4);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 1000);
  const Eigen::Matrix3Xd src = apply(
      Similarity3d{cadfit_test::random_rotation(rng, 0.3), Eigen::Vector3d::Zero(), 1.0}, tgt);
  cadfit::PointToPointIcp icp;
  icp.options.max_iterations = 200;
  const auto ok = icp.align(src, tgt);
  CHECK(ok.status == cadfit::Status::ok);
  CHECK(ok.message.empty());
  icp.options.max_iterations = 2;
  const auto short_run = icp.align(src, tgt);
  CHECK(short_run.status == cadfit::Status::not_converged);
  CHECK(short_run.message.find("2 iterations") != std::string::npos);
}

// A policy that does not fit its role fails at the call site, naming the role.
template <class E>
concept IcpAccepts = requires {
  typename cadfit::Icp<E>;
};
template <class M>
concept IcpAcceptsMatcher = requires {
  typename cadfit::Icp<cadfit::PointToPoint, M>;
};
struct NotAnEstimator {};
static_assert(!cadfit::IcpEstimator<NotAnEstimator>);
static_assert(!cadfit::IcpMatcher<cadfit::PointToPoint>);
static_assert(!cadfit::IcpRejector<cadfit::KdTreeMatcher>);
static_assert(!cadfit::ParallelPolicy<int>);
static_assert(!IcpAccepts<NotAnEstimator>);
static_assert(!IcpAcceptsMatcher<int>);
static_assert(IcpAccepts<cadfit::ScaledPointToPoint>);
static_assert(cadfit::Registration<cadfit::Icp<cadfit::PointToPlane, cadfit::ReciprocalMatcher,
                                               cadfit::Trimmed, cadfit::OpenMP>>);

TEST_CASE("Convergence: settled = small step and flat error, stop after patience in a row",
          "[icp][convergence]") {
  cadfit::Convergence c;  // 1e-6 everywhere, patience 3
  cadfit::Convergence::State state;
  cadfit::IcpStep small{1e-7, 1e-7, 0.0, 1.0, 0.1};
  cadfit::IcpStep big = small;
  big.rotation = 1e-5;
  CHECK_FALSE(c.update(state, small));  // no previous error: not settled
  CHECK(state.settled == 0);
  CHECK_FALSE(c.update(state, small));  // settled 1
  CHECK_FALSE(c.update(state, small));  // settled 2
  CHECK(c.update(state, small));        // settled 3: converged
  CHECK_FALSE(c.update(state, big));    // a large step resets the count
  CHECK(state.settled == 0);
  // The error test: a relative change above the tolerance and above the floor
  // (translation_tolerance × extent = 1e-7) is not flat.
  cadfit::IcpStep jump = small;
  jump.error = 1.0 + 1e-3;
  CHECK_FALSE(c.flat_error(jump, 1.0));
  jump.error = 1.0 + 5e-7;
  CHECK(c.flat_error(jump, 1.0));
  // Exact data: the error goes to 0 but its change is below the absolute floor.
  cadfit::IcpStep exact{1e-8, 1e-8, 0.0, 1e-9, 0.1};
  CHECK(c.flat_error(exact, 2e-9));
  // Zero tolerances switch the test off; bad settings are rejected by name.
  cadfit::Convergence off{0.0, 0.0, 0.0, 0.0, 1};
  cadfit::Convergence::State s2;
  (void)off.update(s2, small);
  CHECK_FALSE(off.update(s2, small));
  cadfit::PointToPointIcp icp;
  icp.options.convergence.patience = 0;
  std::mt19937_64 rng(2);
  const Eigen::Matrix3Xd cloud = cadfit_test::random_cloud(rng, 50);
  try {
    (void)icp.align(cloud, cloud);
    FAIL("no error for patience 0");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::invalid_argument);
    CHECK(std::string(e.what()).find("patience") != std::string::npos);
  }
}

TEST_CASE("Anderson mixing solves a linear fixed-point problem that plain iteration crawls on",
          "[icp][anderson]") {
  // G(x) = A x + b with a contraction A (spectral radius 0.95): plain iteration gains a factor
  // 0.95 per step; Anderson with m = 7 = dim is exact after dim + 1 mixes (Walker & Ni 2011),
  // up to round-off. Truth: x* = (I − A)⁻¹ b.
  using V = cadfit::detail::AndersonMixer::Vector;
  std::mt19937_64 rng(17);
  Eigen::Matrix<double, 7, 7> Q = Eigen::Matrix<double, 7, 7>::Zero();
  for (int i = 0; i < 7; ++i)
    for (int j = 0; j < 7; ++j) Q(i, j) = cadfit_test::gaussian(rng);
  const Eigen::HouseholderQR<Eigen::Matrix<double, 7, 7>> qr(Q);
  const Eigen::Matrix<double, 7, 7> U = qr.householderQ();
  V eig;
  eig << 0.95, 0.9, 0.8, 0.5, -0.3, 0.1, 0.7;
  const Eigen::Matrix<double, 7, 7> A = U * eig.asDiagonal() * U.transpose();
  V b;
  for (int i = 0; i < 7; ++i) b(i) = cadfit_test::gaussian(rng);
  const V truth = (Eigen::Matrix<double, 7, 7>::Identity() - A).lu().solve(b);
  cadfit::detail::AndersonMixer mixer;
  mixer.reset(7);
  V x = V::Zero(), plain = V::Zero();
  for (int k = 0; k < 12; ++k) {
    x = mixer.mix(x, A * x + b);
    plain = A * plain + b;
  }
  CHECK((x - truth).norm() < 1e-9 * truth.norm());
  CHECK((plain - truth).norm() > 0.1 * truth.norm());
  cadfit::PointToPointIcp icp;
  icp.options.anderson.history = 0;
  std::mt19937_64 rng2(3);
  const Eigen::Matrix3Xd cloud = cadfit_test::random_cloud(rng2, 50);
  CHECK_THROWS_AS(icp.align(cloud, cloud), cadfit::Error);
}

TEST_CASE("Anderson's least squares: the minimum residual, as Eigen's pivoted QR gives",
          "[icp][anderson]") {
  // Oracle: Eigen's ColPivHouseholderQR (the solver the mixer used before). Full column rank
  // (k <= 7): the same unique γ. Rank deficient (a repeated column, or k = 8 > 7 rows): γ may
  // differ, but the residual is the least-squares minimum, as the oracle's.
  using F = Eigen::Matrix<double, 7, cadfit::Anderson::max_history>;
  using V = Eigen::Matrix<double, 7, 1>;
  std::mt19937_64 rng(41);
  const auto residual = [](const F& A, int k, const V& f, const Eigen::VectorXd& g) {
    return (f - A.leftCols(k) * g.head(k)).norm();
  };
  for (int k = 1; k <= cadfit::Anderson::max_history; ++k) {
    for (int trial = 0; trial < 20; ++trial) {
      F A = F::Zero();
      V f;
      for (int i = 0; i < 7; ++i) {
        f(i) = cadfit_test::gaussian(rng);
        for (int j = 0; j < k; ++j) A(i, j) = cadfit_test::gaussian(rng) * (j + 1);
      }
      const bool repeat = trial % 4 == 3 && k >= 3;
      if (repeat) A.col(k - 1) = 2.0 * A.col(0);
      const Eigen::MatrixXd Ak = A.leftCols(k);
      const Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(Ak);
      const Eigen::VectorXd want = qr.solve(Eigen::VectorXd(f));
      const Eigen::Matrix<double, cadfit::Anderson::max_history, 1> got =
          cadfit::detail::pivoted_least_squares(A, k, f);
      INFO("k " << k << " trial " << trial);
      CHECK(got.tail(cadfit::Anderson::max_history - k).isZero(0.0));
      CHECK(residual(A, k, f, got) == Approx(residual(A, k, f, want)).margin(1e-12));
      if (k <= 7 && !repeat) CHECK((got.head(k) - want).norm() < 1e-10 * (1.0 + want.norm()));
    }
  }
  // Closed form: one column, γ = aᵀf / aᵀa; a zero column gives γ = 0, not NaN.
  F A = F::Zero();
  V f = V::Zero();
  A(0, 0) = 2.0;
  A(1, 0) = 1.0;
  f << 3.0, 4.0, 0, 0, 0, 0, 0;
  CHECK(cadfit::detail::pivoted_least_squares(A, 1, f)(0) == Approx(10.0 / 5.0));
  CHECK(cadfit::detail::pivoted_least_squares(F(F::Zero()), 3, f).isZero(0.0));
  A(2, 0) = std::numeric_limits<double>::quiet_NaN();
  CHECK_FALSE(cadfit::detail::pivoted_least_squares(A, 1, f).allFinite());
}

TEST_CASE("Anderson-accelerated ICP: noiseless recovery, bit-identical for any thread count",
          "[icp][anderson]") {
  std::mt19937_64 rng(2024);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 3000);
  const Similarity3d truth{cadfit_test::random_rotation(rng, 25.0 * 3.14159265358979 / 180.0),
                           Eigen::Vector3d(0.1, -0.2, 0.05), 1.0};
  const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::MaxDistance, cadfit::OpenMP>
      plain;
  plain.options.max_iterations = 200;
  auto fast = plain;
  fast.options.anderson.enabled = true;
  const auto a = plain.align(src, tgt), b = fast.align(src, tgt);
  INFO("iterations plain " << a.iterations << " anderson " << b.iterations);
  CHECK(b.status == cadfit::Status::ok);
  CHECK(cadfit::rotation_distance(b.transform.rotation, truth.rotation) < 1e-6);
  CHECK(translation_error(b.transform, truth) < 1e-6);
  CHECK(b.iterations <= a.iterations);
  fast.parallel.thread_count = 1;
  const auto one = fast.align(src, tgt);
  fast.parallel.thread_count = 3;
  const auto three = fast.align(src, tgt);
  CHECK(one.transform.matrix() == three.transform.matrix());
  CHECK(one.iterations == three.iterations);
}
