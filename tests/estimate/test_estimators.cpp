#include <cadfit/cloud/eigen.hpp>
#include <cadfit/estimate/normals.hpp>
#include <cadfit/estimate/pca.hpp>
#include <cadfit/estimate/point_to_plane.hpp>
#include <cadfit/estimate/umeyama.hpp>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/status.hpp"
#include "support/transform.hpp"

namespace {
using cadfit_test::apply;
}  // namespace

TEST_CASE("Kabsch and Umeyama recover random known transforms to 1e-9", "[estimate]") {
  std::mt19937_64 rng(42);
  for (int trial = 0; trial < 100; ++trial) {
    const Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 50, Eigen::Vector3d(2, 1, 0.5));
    cadfit::Similarity3d T{cadfit_test::uniform_rotation(rng),
                           10.0 * cadfit_test::random_cloud(rng, 1).col(0),
                           cadfit_test::uniform(rng, 0.1, 10.0)};
    const Eigen::Matrix3Xd y = apply(T, x);
    const auto est = cadfit::umeyama(x, y);
    CHECK((est.rotation - T.rotation).norm() < 1e-9);
    CHECK((est.translation - T.translation).norm() < 1e-8);
    CHECK(std::abs(est.scale - T.scale) < 1e-9 * T.scale);
    T.scale = 1.0;
    const auto rigid = cadfit::kabsch(x, apply(T, x));
    CHECK((rigid.rotation - T.rotation).norm() < 1e-9);
    CHECK((rigid.translation - T.translation).norm() < 1e-8);
    CHECK(rigid.scale == 1.0);
    CHECK(rigid.rotation.determinant() == Approx(1.0).margin(1e-12));
  }
}

TEST_CASE("far from the origin (UTM-like coordinates) keeps precision", "[estimate]") {
  std::mt19937_64 rng(1);
  Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 200, Eigen::Vector3d(50, 50, 5));
  x.colwise() += Eigen::Vector3d(500000.0, 7000000.0, 300.0);
  const cadfit::Similarity3d T{cadfit_test::random_rotation(rng, 0.1), Eigen::Vector3d(3, -2, 1),
                               1.0};
  const auto est = cadfit::kabsch(x, apply(T, x));
  CHECK((est.rotation - T.rotation).norm() < 1e-9);
  CHECK((apply(est, x) - apply(T, x)).colwise().norm().maxCoeff() < 1e-6);
}

TEST_CASE("weighted estimation ignores zero-weight outliers; noisy data within tolerance",
          "[estimate]") {
  std::mt19937_64 rng(9);
  const Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 300);
  const cadfit::Similarity3d T{cadfit_test::random_rotation(rng, 0.7), Eigen::Vector3d(1, 2, 3),
                               2.5};
  Eigen::Matrix3Xd y = apply(T, x);
  Eigen::VectorXd w = Eigen::VectorXd::Ones(300);
  for (int i = 0; i < 30; ++i) {
    y.col(i) += Eigen::Vector3d(5, -5, 5);
    w(i) = 0.0;
  }
  const auto est = cadfit::umeyama(x, y, w);
  CHECK((est.rotation - T.rotation).norm() < 1e-9);
  CHECK(est.scale == Approx(2.5).epsilon(1e-10));
  // Gaussian noise sigma 0.01 on 300 points: rotation error is O(sigma / sqrt(N) / extent).
  Eigen::Matrix3Xd noisy = apply(T, x);
  for (Eigen::Index i = 0; i < noisy.cols(); ++i)
    noisy.col(i) += 0.01 * Eigen::Vector3d(cadfit_test::gaussian(rng), cadfit_test::gaussian(rng),
                                           cadfit_test::gaussian(rng));
  const auto n = cadfit::umeyama(x, noisy);
  CHECK(cadfit::rotation_distance(n.rotation, T.rotation) < 0.005);
  CHECK(std::abs(n.scale - 2.5) < 0.01);
  CHECK((n.translation - T.translation).norm() < 0.01);
}

TEST_CASE("scale bounds are honoured exactly", "[estimate]") {
  std::mt19937_64 rng(4);
  const Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 100);
  const cadfit::Similarity3d T{cadfit_test::random_rotation(rng, 0.4),
                               Eigen::Vector3d(0.1, 0.2, 0.3), 3.0};
  const Eigen::Matrix3Xd y = apply(T, x);
  const auto clamped = cadfit::umeyama(x, y, cadfit::ScaleBounds{0.5, 2.0});
  CHECK(clamped.scale == 2.0);
  CHECK((clamped.rotation - T.rotation).norm() < 1e-9);  // R does not depend on s
  // For fixed R the clamped s is the constrained optimum: no s' in [0.5, 2] does better.
  auto cost = [&](double s) {
    cadfit::Similarity3d U = clamped;
    U.scale = s;
    const Eigen::Vector3d my = y.rowwise().mean(), mx = x.rowwise().mean();
    U.translation = my - s * U.rotation * mx;
    return (apply(U, x) - y).squaredNorm();
  };
  for (double s = 0.5; s <= 2.0; s += 0.05) CHECK(cost(2.0) <= cost(s) + 1e-12);
  const auto low = cadfit::umeyama(x, y, cadfit::ScaleBounds{3.5, 4.0});
  CHECK(low.scale == 3.5);
  CHECK_THROWS_AS(cadfit::umeyama(x, y, cadfit::ScaleBounds{2.0, 1.0}), cadfit::Error);
}

TEST_CASE("bad input to the estimators is a clear error", "[estimate]") {
  const Eigen::Matrix3Xd two = Eigen::Matrix3Xd::Random(3, 2);
  using cadfit_test::status_of;
  CHECK(status_of([&] { (void)cadfit::kabsch(two, two); }) == cadfit::Status::too_few_points);
  Eigen::Matrix3Xd line(3, 10);
  for (int i = 0; i < 10; ++i) line.col(i) = Eigen::Vector3d(i, 2.0 * i, -1.0 * i);
  CHECK(status_of([&] { (void)cadfit::kabsch(line, line); }) == cadfit::Status::degenerate_input);
  const Eigen::Matrix3Xd same = Eigen::Matrix3Xd::Ones(3, 10);
  CHECK(status_of([&] { (void)cadfit::umeyama(same, same); }) == cadfit::Status::degenerate_input);
  Eigen::Matrix3Xd nan = Eigen::Matrix3Xd::Random(3, 10);
  const Eigen::Matrix3Xd ten = Eigen::Matrix3Xd::Random(3, 10),
                         nine = Eigen::Matrix3Xd::Random(3, 9);
  nan(0, 5) = std::numeric_limits<double>::quiet_NaN();
  CHECK(status_of([&] { (void)cadfit::kabsch(nan, ten); }) == cadfit::Status::non_finite_input);
  CHECK(status_of([&] { (void)cadfit::kabsch(ten, nine); }) == cadfit::Status::invalid_argument);
}

TEST_CASE("the estimators are unit-free: a cloud in nanometres or light years fits the same",
          "[estimate]") {
  // The rank test once compared the cross-covariance with the larger of the two spreads, so a
  // source 1e12 times the target's size was called "coincident". Truth: y = T(x), with the source
  // given in other units (x · k), so the estimate must be the same rotation with scale T.scale / k.
  std::mt19937_64 rng(7);
  const Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 60, Eigen::Vector3d(2, 1, 0.5));
  const cadfit::Similarity3d T{cadfit_test::uniform_rotation(rng), Eigen::Vector3d(1, -2, 3), 1.5};
  const Eigen::Matrix3Xd y = apply(T, x);
  Eigen::Matrix3Xd line(3, 10);
  for (int i = 0; i < 10; ++i) line.col(i) = Eigen::Vector3d(i, 2.0 * i, -1.0 * i);
  for (const double k : {1e-12, 1e-9, 1e-3, 1e3, 1e9, 1e12}) {
    INFO("source units x " << k);
    const Eigen::Matrix3Xd xk = k * x;
    const auto est = cadfit::umeyama(xk, y);
    CHECK((est.rotation - T.rotation).norm() < 1e-9);
    CHECK(est.scale == Approx(T.scale / k).epsilon(1e-9));
    CHECK((est.translation - T.translation).norm() < 1e-8 * T.translation.norm());
    // ... and the target in other units too (both sides scaled): the rigid fit is unchanged.
    const auto rigid =
        cadfit::kabsch(xk, Eigen::Matrix3Xd(k * apply({T.rotation, T.translation, 1.0}, x)));
    CHECK((rigid.rotation - T.rotation).norm() < 1e-9);
    // Degenerate sets stay degenerate in every unit: collinear, and coincident on either side.
    using cadfit_test::status_of;
    CHECK(status_of([&] { (void)cadfit::kabsch(Eigen::Matrix3Xd(k * line), line); }) ==
          cadfit::Status::degenerate_input);
    const Eigen::Matrix3Xd same = Eigen::Matrix3Xd::Constant(3, 60, k);
    CHECK(status_of([&] { (void)cadfit::umeyama(same, y); }) == cadfit::Status::degenerate_input);
    CHECK(status_of([&] {
            (void)cadfit::umeyama(xk, Eigen::Matrix3Xd(Eigen::Matrix3Xd::Ones(3, 60)));
          }) == cadfit::Status::degenerate_input);
  }
}

TEST_CASE("closed-form estimation, PCL oracle B2", "[estimate][oracle]") {
  // ORACLES.md B2: quaternion (0.9, 0.1, -0.25, 0.15) normalised, t = (0.5, -2, 1); SVD within
  // 1e-6.
  std::mt19937_64 rng(2);
  const Eigen::Matrix3Xd x = cadfit_test::random_cloud(rng, 361, Eigen::Vector3d(0.08, 0.08, 0.06));
  const Eigen::Quaterniond q = Eigen::Quaterniond(0.9, 0.1, -0.25, 0.15).normalized();
  const cadfit::Similarity3d T =
      cadfit::Similarity3d::rigid(q.toRotationMatrix(), Eigen::Vector3d(0.5, -2, 1));
  Eigen::Matrix3d expected;
  expected << 0.812155, -0.353591, -0.464088, 0.243094, 0.928177, -0.281768, 0.530387, 0.116022,
      0.839779;
  CHECK((T.rotation - expected).cwiseAbs().maxCoeff() < 1e-6);
  const auto est = cadfit::kabsch(x.cast<float>().eval(), apply(T, x).cast<float>().eval());
  const Eigen::Quaterniond qe(est.rotation);
  CHECK(std::abs(std::abs(qe.dot(q)) - 1.0) < 1e-6);
  CHECK((est.translation - T.translation).cwiseAbs().maxCoeff() < 2e-6);
}

TEST_CASE("point-to-plane step: PCL oracle B3 and the degenerate plane (H3)",
          "[estimate][oracle]") {
  // B3: z = 0.1x^2 + 0.2xy - 0.3y + 1 on a 21x21 grid, normals from the test's formula.
  std::vector<Eigen::Vector3d> p, n;
  for (int i = 0; i <= 20; ++i)
    for (int j = 0; j <= 20; ++j) {
      const double x = -5 + 0.5 * i, y = -5 + 0.5 * j;
      p.emplace_back(x, y, 0.1 * x * x + 0.2 * x * y - 0.3 * y + 1);
      n.push_back(Eigen::Vector3d(-0.2 * x - 0.2, 0.6 * y - 0.2, 1).normalized());
    }
  Eigen::Matrix4d M;
  M << 0.9938, 0.0988, 0.0517, 0.1, -0.0997, 0.9949, 0.0149, -0.2, -0.0500, -0.0200, 0.9986, 0.3, 0,
      0, 0, 1;
  const Eigen::Matrix3d A = M.topLeftCorner<3, 3>();
  const Eigen::Vector3d t = M.topRightCorner<3, 1>();
  cadfit::PointToPlaneSums sums(Eigen::Vector3d::Zero());
  for (std::size_t i = 0; i < p.size(); ++i) sums.add(p[i], A * p[i] + t, (A * n[i]).normalized());
  const auto step = cadfit::point_to_plane_step(sums);
  CHECK((step.matrix() - M).cwiseAbs().maxCoeff() < 1e-2);

  // H3: a planar grid and the same grid 1 above: the step is a pure +z translation.
  cadfit::PointToPlaneSums plane(Eigen::Vector3d::Zero());
  for (int i = 0; i < 10; ++i)
    for (int j = 0; j < 10; ++j) {
      const Eigen::Vector3d g(0.1 * i - 0.45, 0.1 * j - 0.45, 0.0);
      plane.add(g, g + Eigen::Vector3d::UnitZ(), Eigen::Vector3d::UnitZ());
    }
  const auto dz = cadfit::point_to_plane_step(plane);
  CHECK((dz.rotation - Eigen::Matrix3d::Identity()).norm() < 1e-12);
  CHECK((dz.translation - Eigen::Vector3d(0, 0, 1)).norm() < 1e-12);
}

TEST_CASE("PCA frame and normals", "[estimate]") {
  std::mt19937_64 rng(8);
  // A flat box 4 x 2 x 0.1, rotated: axes recovered up to sign, right-handed.
  const Eigen::Matrix3d R = cadfit_test::uniform_rotation(rng);
  const Eigen::Matrix3Xd local = cadfit_test::random_cloud(rng, 5000, Eigen::Vector3d(2, 1, 0.05));
  const Eigen::Matrix3Xd pts = (R * local).colwise() + Eigen::Vector3d(1, 2, 3);
  const auto f = cadfit::pca_frame(pts);
  CHECK((f.centroid - Eigen::Vector3d(1, 2, 3)).norm() < 0.05);
  for (int k = 0; k < 3; ++k) CHECK(std::abs(f.axes.col(k).dot(R.col(k))) > 0.995);
  CHECK(f.axes.determinant() == Approx(1.0));
  CHECK(f.variances(0) == Approx(4.0 / 3.0).epsilon(0.05));  // uniform on [-2, 2]: var = 4/3
  CHECK(f.variances(0) >= f.variances(1));
  CHECK(f.variances(1) >= f.variances(2));
  // Normals of a noiseless plane are its normal; oriented towards a viewpoint.
  Eigen::Matrix3Xd plane = cadfit_test::random_cloud(rng, 2000);
  plane.row(2).setZero();
  const Eigen::Matrix3Xd rotated = R * plane;
  cadfit::NormalOptions opt;
  opt.viewpoint = R * Eigen::Vector3d(0, 0, 10);
  const auto normals = cadfit::estimate_normals(rotated, opt);
  for (Eigen::Index i = 0; i < normals.cols(); ++i)
    CHECK(normals.col(i).dot(R.col(2)) > 1.0 - 1e-9);
  CHECK_THROWS_AS(cadfit::estimate_normals(rotated, cadfit::NormalOptions{2, {}}), cadfit::Error);
}
