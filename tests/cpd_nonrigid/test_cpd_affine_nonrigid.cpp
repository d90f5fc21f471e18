// Affine and non-rigid CPD: E4/E5 oracles (gadomski/cpd), F3 (pycpd, low rank), a known 3-D
// affine map, and a smoothly deformed copy.
#include <cmath>
#include <random>

#include <Eigen/Core>

#include "cadfit/cpd/cpd.hpp"
#include "cpd/cpd_test_util.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"

static_assert(cadfit::Registration<cadfit::AffineCpd>);
static_assert(cadfit::Registration<cadfit::NonrigidCpd>);

TEST_CASE("E4: affine CPD recovers the fish and face affine maps", "[cpd][affine][oracle]") {
  CADFIT_REQUIRE_DATA(fish_path, "cpd/fish.csv");
  CADFIT_REQUIRE_DATA(face_path, "cpd/face.csv");
  SECTION("fish (2-D at z = 0)") {
    const Eigen::Matrix3Xd fish = cpd_test::read_csv(fish_path.string());
    Eigen::Matrix2d B;
    B << 1.2688, 0.9169, 1.1294, 1.4311;
    Eigen::Matrix3Xd fixed = fish;  // rows: fish·B + t, i.e. columns Bᵀ·y + t
    fixed.topRows<2>() = B.transpose() * fish.topRows<2>();
    fixed.row(0).array() += 1.0;
    fixed.row(1).array() += 2.0;
    cadfit::Cpd<cadfit::AffineTransform, cadfit::ExactGauss> cpd;
    cpd.options.dimension =
        2;  // planar data: the 2-D mixture (with D = 3 it stops in another optimum)
    const auto r = cpd.solve_detailed(fish, cpd.prepare(fixed));
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(r.moved.isApprox(fixed, 1e-4));
    CHECK(r.linear.topLeftCorner<2, 2>().isApprox(B.transpose(), 1e-4));
    CHECK(r.translation.head<2>().isApprox(Eigen::Vector2d(1, 2), 1e-4));
    CHECK(r.linear(2, 2) == Approx(1.0));  // the flat direction is left alone
  }
  SECTION("face (3-D)") {
    const Eigen::Matrix3Xd face = cpd_test::read_csv(face_path.string());
    Eigen::Matrix3d B;
    B << 0.8240, -0.6682, 0.0845, 0.3796, 0.4136, -0.8015, 0.7927, 0.8303, 0.5005;
    Eigen::Matrix3Xd fixed = B.transpose() * face;
    fixed.colwise() += Eigen::Vector3d(1, 2, 3);
    cadfit::Cpd<cadfit::AffineTransform, cadfit::ExactGauss> cpd;
    const auto r = cpd.solve_detailed(face, cpd.prepare(fixed));
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(r.moved.isApprox(fixed, 1e-4));
    CHECK(r.linear.isApprox(B.transpose(), 1e-4));
    CHECK(r.translation.isApprox(Eigen::Vector3d(1, 2, 3), 1e-4));
  }
}

TEST_CASE("Affine CPD recovers a known 3-D affine map on an asymmetric surface", "[cpd][affine]") {
  const Eigen::Matrix3Xd src = cpd_test::asymmetric_surface(600, 5);
  Eigen::Matrix3d B;
  B << 1.1, 0.2, -0.1, -0.15, 0.9, 0.25, 0.1, -0.2, 1.3;
  const Eigen::Vector3d t(0.3, -0.2, 0.5);
  Eigen::Matrix3Xd tgt = B * src;
  tgt.colwise() += t;
  cadfit::AffineCpd cpd;
  const auto r = cpd.solve_detailed(src, cpd.prepare(tgt));
  CHECK(r.result.status == cadfit::Status::ok);
  CHECK((r.linear - B).cwiseAbs().maxCoeff() < 1e-5);
  CHECK((r.translation - t).norm() < 1e-5);
  CHECK((r.moved - tgt).cwiseAbs().maxCoeff() < 1e-5);
  // The shared Result carries the least-squares similarity of the affine motion.
  const Eigen::Matrix3Xd by_similarity = cpd_test::apply(r.result.transform, src);
  CHECK((by_similarity - tgt).norm() / std::sqrt(600.0) < 0.2);
}

TEST_CASE("E5: non-rigid CPD on the fish and face", "[cpd][nonrigid][oracle]") {
  CADFIT_REQUIRE_DATA(fx, "cpd/fish.csv");
  CADFIT_REQUIRE_DATA(fy, "cpd/fish_distorted.csv");
  CADFIT_REQUIRE_DATA(ax, "cpd/face.csv");
  CADFIT_REQUIRE_DATA(ay, "cpd/face_distorted.csv");
  SECTION("fish, defaults") {
    const Eigen::Matrix3Xd fish = cpd_test::read_csv(fx.string());
    const Eigen::Matrix3Xd distorted = cpd_test::read_csv(fy.string());
    cadfit::Cpd<cadfit::NonrigidTransform, cadfit::ExactGauss> cpd;
    const auto r = cpd.solve_detailed(distorted, cpd.prepare(fish));
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(r.moved.isApprox(fish, 0.1));
    CHECK(r.coefficients.rows() == 91);
  }
  SECTION("face, no normalisation, sigma^2 = 1") {
    const Eigen::Matrix3Xd face = cpd_test::read_csv(ax.string());
    const Eigen::Matrix3Xd distorted = cpd_test::read_csv(ay.string());
    cadfit::Cpd<cadfit::NonrigidTransform, cadfit::ExactGauss> cpd;
    cpd.options.normalize = false;
    cpd.options.sigma2_initial = 1.0;
    const auto r = cpd.solve_detailed(distorted, cpd.prepare(face));
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(Eigen::Vector3d(r.moved.col(0)).isApprox(face.col(0), 0.01));
    CHECK(Eigen::Vector3d(r.moved.col(391)).isApprox(face.col(391), 0.5));
  }
}

TEST_CASE("F3: non-rigid CPD on pycpd's fish, full and low-rank kernel",
          "[cpd][nonrigid][oracle]") {
  CADFIT_REQUIRE_DATA(tp, "pycpd/fish_target.txt");
  CADFIT_REQUIRE_DATA(sp, "pycpd/fish_source.txt");
  const Eigen::Matrix3Xd X = cpd_test::read_csv(tp.string());
  const Eigen::Matrix3Xd Y = cpd_test::read_csv(sp.string());
  REQUIRE(X.cols() > 10);
  for (const int rank : {0, 30}) {
    // pycpd's defaults: w = 0, β = 2, λ = 2, 100 iterations, tolerance 1e-3, no normalisation.
    cadfit::Cpd<cadfit::NonrigidTransform, cadfit::ExactGauss> cpd;
    cpd.options.w = 0.0;
    cpd.options.normalize = false;
    cpd.options.max_iterations = 100;
    cpd.options.tolerance = 1e-3;
    cpd.options.dimension = 2;
    cpd.transform.beta = 2.0;
    cpd.transform.lambda = 2.0;
    cpd.transform.rank = rank;
    const auto r = cpd.solve_detailed(Y, cpd.prepare(X));
    INFO("rank " << rank);
    CHECK(r.result.status != cadfit::Status::numerical_failure);
    CHECK((r.moved - X).cwiseAbs().maxCoeff() < (rank == 0 ? 0.15 : 1.5));
  }
}

TEST_CASE("Non-rigid CPD matches a smoothly deformed copy far better than rigid",
          "[cpd][nonrigid]") {
  const Eigen::Matrix3Xd src = cpd_test::asymmetric_surface(500, 9);
  Eigen::Matrix3Xd tgt = src;
  for (Eigen::Index i = 0; i < src.cols(); ++i) {
    const double x = src(0, i), y = src(1, i);
    tgt(0, i) += 0.12 * std::sin(2.0 * y);
    tgt(1, i) += 0.10 * std::cos(1.5 * x);
    tgt(2, i) += 0.15 * x * y;
  }
  cadfit::Cpd<cadfit::NonrigidTransform, cadfit::AutoGauss> nonrigid;
  nonrigid.transform.beta = 1.0;
  nonrigid.transform.lambda = 1.0;
  cadfit::RigidCpd rigid;
  const auto rn = nonrigid.solve_detailed(src, nonrigid.prepare(tgt));
  const auto rr = rigid.solve_detailed(src, rigid.prepare(tgt));
  // Residual against the known corresponding target point.
  const double mean_n = (rn.moved - tgt).colwise().norm().mean();
  const double mean_r = (rr.moved - tgt).colwise().norm().mean();
  INFO("non-rigid " << mean_n << ", rigid " << mean_r);
  CHECK(rn.result.status == cadfit::Status::ok);
  CHECK(mean_n < 0.1 * mean_r);
  CHECK(mean_n < 0.01);
  // The low-rank kernel approximates the full one.
  nonrigid.transform.rank = 60;
  const auto rl = nonrigid.solve_detailed(src, nonrigid.prepare(tgt));
  CHECK((rl.moved - tgt).colwise().norm().mean() < 0.2 * mean_r);
}
