// Other projects' CPD tests as oracles (ORACLES.md): F1 pycpd rigid and F2 pycpd affine (2-D
// and 3-D fish), G probreg rigid CPD on the horse. F1/F2 run with the default automatic back
// end (the exact branch on the 91-point fish) and with the exact back end; G (503 points after
// the voxel filter) with the automatic back end, whose branches are then chosen by cost.
#include <cmath>
#include <numbers>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cpd/cpd.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/truncated_gauss.hpp"
#include "cadfit/filter/voxel_grid.hpp"
#include "cadfit/io/io.hpp"
#include "cpd_test_util.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"

namespace {

/// pycpd's test data: rows X = Y·R + t, i.e. columns x = Rᵀ·y + t (row-form R given).
Eigen::Matrix3Xd rows_times(const Eigen::Matrix3Xd& Y, const Eigen::Matrix3d& R_row,
                            const Eigen::Vector3d& t) {
  Eigen::Matrix3Xd X = R_row.transpose() * Y;
  X.colwise() += t;
  return X;
}

/// The rotation of Euler angles (a, b, c) in transforms3d's static "sxyz" convention:
/// R = Rz(c)·Ry(b)·Rx(a).
Eigen::Matrix3d euler_sxyz(double a, double b, double c) {
  return (Eigen::AngleAxisd(c, Eigen::Vector3d::UnitZ()) *
          Eigen::AngleAxisd(b, Eigen::Vector3d::UnitY()) *
          Eigen::AngleAxisd(a, Eigen::Vector3d::UnitX()))
      .toRotationMatrix();
}

/// The inverse of `euler_sxyz` for |b| < π/2.
Eigen::Vector3d sxyz_angles(const Eigen::Matrix3d& R) {
  return {std::atan2(R(2, 1), R(2, 2)), std::asin(std::clamp(-R(2, 0), -1.0, 1.0)),
          std::atan2(R(1, 0), R(0, 0))};
}

/// pycpd's settings: w = 0, at most 100 iterations (σ² from the data).
template <class Solver>
void pycpd_settings(Solver& cpd, int dimension) {
  cpd.options.w = 0.0;
  cpd.options.max_iterations = 100;
  cpd.options.dimension = dimension;
}

template <class Gauss>
void check_f1(const Eigen::Matrix3Xd& Y, const Eigen::Matrix3d& R_row, const Eigen::Vector3d& t,
              int dimension) {
  const Eigen::Matrix3Xd X = rows_times(Y, R_row, t);
  cadfit::Cpd<cadfit::RigidTransform, Gauss> cpd;
  pycpd_settings(cpd, dimension);
  const auto r = cpd.solve_detailed(Y, cpd.prepare(X));
  REQUIRE(r.result.status == cadfit::Status::ok);
  // pycpd: s = 1 to 7 decimals, R and t, TY = X to 6 decimals (|Δ| < 1.5e-6).
  CHECK(std::abs(r.result.transform.scale - 1.0) < 1.5e-7);
  CHECK((r.result.transform.rotation - R_row.transpose()).cwiseAbs().maxCoeff() < 1.5e-6);
  CHECK((r.result.transform.translation - t).cwiseAbs().maxCoeff() < 1.5e-6);
  CHECK((r.moved - X).cwiseAbs().maxCoeff() < 1.5e-6);
}

template <class Gauss>
void check_f2(const Eigen::Matrix3Xd& Y, const Eigen::Matrix3d& B_row, const Eigen::Vector3d& t,
              int dimension) {
  const Eigen::Matrix3Xd X = rows_times(Y, B_row, t);
  cadfit::Cpd<cadfit::AffineTransform, Gauss> cpd;
  pycpd_settings(cpd, dimension);
  const auto r = cpd.solve_detailed(Y, cpd.prepare(X));
  REQUIRE(r.result.status == cadfit::Status::ok);
  const int d = dimension;
  CHECK(
      (r.linear.topLeftCorner(d, d) - B_row.transpose().topLeftCorner(d, d)).cwiseAbs().maxCoeff() <
      1.5e-6);
  CHECK((r.translation.head(d) - t.head(d)).cwiseAbs().maxCoeff() < 1.5e-6);
  CHECK((r.moved - X).cwiseAbs().maxCoeff() < 1.5e-6);
}

}  // namespace

TEST_CASE("F1: pycpd rigid on the fish, 2-D and 3-D", "[cpd][rigid][oracle]") {
  CADFIT_REQUIRE_DATA(tp, "pycpd/fish_target.txt");
  const Eigen::Matrix3Xd fish = cpd_test::read_csv(tp.string());  // z = 0
  REQUIRE(fish.cols() > 50);
  const double th = std::numbers::pi / 6.0;
  Eigen::Matrix3d R_row;  // [[cos, −sin], [sin, cos]] in the row form, z untouched
  R_row << std::cos(th), -std::sin(th), 0, std::sin(th), std::cos(th), 0, 0, 0, 1;
  SECTION("2-D (D = 2)") {
    check_f1<cadfit::AutoGauss>(fish, R_row, Eigen::Vector3d(0.5, 1.0, 0.0), 2);
    check_f1<cadfit::ExactGauss>(fish, R_row, Eigen::Vector3d(0.5, 1.0, 0.0), 2);
  }
  SECTION("3-D (fish padded with z = 0, D = 3)") {
    check_f1<cadfit::AutoGauss>(fish, R_row, Eigen::Vector3d(0.5, 1.0, -2.0), 3);
    check_f1<cadfit::ExactGauss>(fish, R_row, Eigen::Vector3d(0.5, 1.0, -2.0), 3);
  }
}

TEST_CASE("F2: pycpd affine on the fish, 2-D and two-layer 3-D", "[cpd][affine][oracle]") {
  CADFIT_REQUIRE_DATA(tp, "pycpd/fish_target.txt");
  const Eigen::Matrix3Xd fish = cpd_test::read_csv(tp.string());
  REQUIRE(fish.cols() > 50);
  Eigen::Matrix3d B_row;
  B_row << 1, 0.5, 0, 0, 1, 0, 0, 0, 1;
  SECTION("2-D (D = 2)") {
    check_f2<cadfit::AutoGauss>(fish, B_row, Eigen::Vector3d(0.5, 1.0, 0.0), 2);
    check_f2<cadfit::ExactGauss>(fish, B_row, Eigen::Vector3d(0.5, 1.0, 0.0), 2);
  }
  SECTION("3-D: copies at z = 0 and z = 1") {
    Eigen::Matrix3Xd two(3, 2 * fish.cols());
    two << fish, fish;
    two.row(2).tail(fish.cols()).setOnes();
    check_f2<cadfit::AutoGauss>(two, B_row, Eigen::Vector3d(0.5, 1.0, -2.0), 3);
    check_f2<cadfit::ExactGauss>(two, B_row, Eigen::Vector3d(0.5, 1.0, -2.0), 3);
  }
}

TEST_CASE("G: probreg rigid CPD on the horse (voxel 0.01, random Euler rotation)",
          "[cpd][rigid][oracle]") {
  CADFIT_REQUIRE_DATA(hp, "probreg/horse.ply");
  const auto horse = cadfit::voxel_downsample(cadfit::read_cloud<double>(hp.string()), 0.01);
  const Eigen::Index n = horse.points.cols();
  REQUIRE(n > 100);
  std::mt19937 rng(2024);
  std::uniform_real_distribution<double> angle(0.0, std::numbers::pi / 4.0);
  for (int trial = 0; trial < 2; ++trial) {
    const Eigen::Vector3d truth(angle(rng), angle(rng), angle(rng));
    const Eigen::Matrix3Xd target =
        euler_sxyz(truth(0), truth(1), truth(2)) * horse.points;  // no translation
    // probreg's registration_cpd defaults: w = 0, scale updated.
    cadfit::RigidCpd cpd;
    cpd.options.w = 0.0;
    const auto r = cpd.solve(horse.points, cpd.prepare(target));
    const Eigen::Vector3d found = sxyz_angles(r.transform.rotation);
    INFO("points " << n << ", trial " << trial << ", iterations " << r.iterations << ", angles "
                   << truth.transpose() << " found " << found.transpose());
    REQUIRE(r.status == cadfit::Status::ok);
    for (int k = 0; k < 3; ++k)
      CHECK(std::abs(found(k) - truth(k)) <= 1e-2 + 1e-2 * std::abs(truth(k)));
    CHECK(r.transform.translation.cwiseAbs().maxCoeff() <= 1e-4);
  }
}
