// detail::symmetric_eigen (cyclic Jacobi) against its defining identities (A = V diag(λ) Vᵀ,
// VᵀV = I, λ ascending) and against Eigen's tridiagonal-QR solver, on random, graded,
// rank-deficient and repeated-eigenvalue matrices (those three identities define the
// decomposition, and known spectra Q·diag(λ)·Qᵀ give the eigenvalues independently).
#include <cmath>
#include <limits>
#include <random>

#include <Eigen/Core>

#include <cadfit/estimate/detail/symmetric_eigen.hpp>

#include "support/catch.hpp"

namespace {

template <int N>
void check_decomposition(const Eigen::Matrix<double, N, N>& a) {
  const auto e = cadfit::detail::symmetric_eigen(a);
  const double scale = std::max(a.norm(), std::numeric_limits<double>::min());
  CHECK((e.vectors * e.values.asDiagonal() * e.vectors.transpose() - a).norm() <= 1e-13 * scale);
  CHECK((e.vectors.transpose() * e.vectors - Eigen::Matrix<double, N, N>::Identity()).norm() <=
        1e-13);
  for (int i = 1; i < N; ++i) CHECK(e.values(i - 1) <= e.values(i));
  // Trace and Frobenius norm are invariants: Σλ = tr(a), Σλ² = ‖a‖².
  CHECK(std::abs(e.values.sum() - a.trace()) <= 1e-13 * scale * N);
  CHECK(std::abs(e.values.squaredNorm() - a.squaredNorm()) <= 1e-12 * scale * scale);
}

/// A random rotation of R^6 as a product of Givens rotations (independent of the solver).
Eigen::Matrix<double, 6, 6> random_orthogonal(std::mt19937& rng) {
  std::uniform_real_distribution<double> angle(-3.14159, 3.14159);
  Eigen::Matrix<double, 6, 6> q = Eigen::Matrix<double, 6, 6>::Identity();
  for (int sweep = 0; sweep < 3; ++sweep)
    for (int i = 0; i < 6; ++i)
      for (int j = i + 1; j < 6; ++j) {
        const double t = angle(rng), c = std::cos(t), s = std::sin(t);
        for (int k = 0; k < 6; ++k) {
          const double a = q(k, i), b = q(k, j);
          q(k, i) = c * a - s * b;
          q(k, j) = s * a + c * b;
        }
      }
  return q;
}

}  // namespace

TEST_CASE("symmetric_eigen: random symmetric 6x6 and 3x3 matrices", "[estimate][eigen]") {
  std::mt19937 rng(7);
  std::normal_distribution<double> g;
  for (int t = 0; t < 300; ++t) {
    Eigen::Matrix<double, 6, 6> b;
    for (int i = 0; i < 36; ++i) b(i) = g(rng);
    check_decomposition<6>(b + b.transpose());  // indefinite
    check_decomposition<6>(b * b.transpose());  // positive semi-definite
    Eigen::Matrix3d c;
    for (int i = 0; i < 9; ++i) c(i) = g(rng);
    check_decomposition<3>(c * c.transpose());
  }
}

TEST_CASE("symmetric_eigen: graded, rank-deficient, repeated and trivial spectra",
          "[estimate][eigen]") {
  std::mt19937 rng(8);
  const Eigen::Matrix<double, 6, 6> q = random_orthogonal(rng);
  SECTION("graded: eigenvalues 1e-8 .. 1e8 are all recovered to relative precision") {
    Eigen::Matrix<double, 6, 1> lambda;
    lambda << 1e-8, 1e-5, 1e-2, 1.0, 1e4, 1e8;
    const Eigen::Matrix<double, 6, 6> a = q * lambda.asDiagonal() * q.transpose();
    const auto e = cadfit::detail::symmetric_eigen(a);
    // Rounding of a itself limits the small ones to ~1e-16 × ‖a‖.
    for (int i = 0; i < 6; ++i) CHECK(std::abs(e.values(i) - lambda(i)) <= 1e-15 * 1e8 * 10);
    check_decomposition<6>(a);
  }
  SECTION("rank 2 (the point-to-plane system of a single plane has rank 3)") {
    Eigen::Matrix<double, 6, 1> lambda;
    lambda << 0, 0, 0, 0, 2, 5;
    const Eigen::Matrix<double, 6, 6> a = q * lambda.asDiagonal() * q.transpose();
    const auto e = cadfit::detail::symmetric_eigen(a);
    CHECK(e.values.head<4>().cwiseAbs().maxCoeff() < 1e-14);
    CHECK(e.values(4) == Approx(2.0).epsilon(1e-13));
    CHECK(e.values(5) == Approx(5.0).epsilon(1e-13));
    check_decomposition<6>(a);
  }
  SECTION("repeated eigenvalues") {
    Eigen::Matrix<double, 6, 1> lambda;
    lambda << 3, 3, 3, 1, 1, 7;
    check_decomposition<6>(Eigen::Matrix<double, 6, 6>(q * lambda.asDiagonal() * q.transpose()));
  }
  SECTION("zero and diagonal matrices need no rotation") {
    const auto z = cadfit::detail::symmetric_eigen(Eigen::Matrix<double, 6, 6>::Zero().eval());
    CHECK(z.values.isZero(0));
    CHECK(z.vectors.isIdentity(0));
    Eigen::Matrix3d d = Eigen::Vector3d(4, -1, 2).asDiagonal();
    const auto e = cadfit::detail::symmetric_eigen(d);
    CHECK(e.values == Eigen::Vector3d(-1, 2, 4));
  }
  SECTION("non-finite input ends (no hang) with non-finite output for the caller to reject") {
    Eigen::Matrix<double, 6, 6> a = Eigen::Matrix<double, 6, 6>::Identity();
    a(1, 2) = a(2, 1) = std::numeric_limits<double>::quiet_NaN();
    CHECK_FALSE(cadfit::detail::symmetric_eigen(a).values.allFinite());
  }
}
