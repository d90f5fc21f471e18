// Rotation sets: the cube group's 24 and the super-Fibonacci near-uniform sets of SO(3).
#include <algorithm>
#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/init/rotations.hpp"
#include "support/catch.hpp"

namespace {

double angle_between(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  const double c = ((a.transpose() * b).trace() - 1.0) / 2.0;
  return std::acos(std::clamp(c, -1.0, 1.0));
}

std::vector<Eigen::Quaterniond> to_quaternions(const std::vector<Eigen::Matrix3d>& set) {
  std::vector<Eigen::Quaterniond> q;
  for (const auto& R : set) q.emplace_back(R);
  return q;
}

/// Largest angle from a probe rotation to its nearest member of the set (brute force).
double measured_covering(const std::vector<Eigen::Quaterniond>& set,
                         const std::vector<Eigen::Quaterniond>& probes) {
  double worst = 0.0;
  for (const auto& p : probes) {
    double best = 0.0;  // max |<q, p>|
    for (const auto& q : set) best = std::max(best, std::abs(q.coeffs().dot(p.coeffs())));
    worst = std::max(worst, 2.0 * std::acos(std::min(1.0, best)));
  }
  return worst;
}

std::vector<Eigen::Quaterniond> random_rotations(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g;
  std::vector<Eigen::Quaterniond> out;
  for (std::size_t i = 0; i < n; ++i)
    out.push_back(Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized());
  return out;
}

}  // namespace

TEST_CASE("cube_rotations: the 24 proper rotations of the cube, a group", "[init][rotations]") {
  const auto set = cadfit::cube_rotations();
  REQUIRE(set.size() == 24);
  CHECK(set.front() == Eigen::Matrix3d::Identity());
  for (std::size_t i = 0; i < set.size(); ++i) {
    CHECK(set[i].determinant() == Approx(1.0));
    CHECK((set[i].transpose() * set[i] - Eigen::Matrix3d::Identity()).norm() < 1e-15);
    for (std::size_t j = i + 1; j < set.size(); ++j) CHECK((set[i] - set[j]).norm() > 1.0);
  }
  const auto contains = [&](const Eigen::Matrix3d& R) {
    return std::any_of(set.begin(), set.end(),
                       [&](const Eigen::Matrix3d& S) { return (S - R).norm() < 1e-12; });
  };
  for (const auto& a : set) {
    CHECK(contains(a.transpose()));
    for (const auto& b : set) CHECK(contains(a * b));
  }
  // The group's conjugacy classes by angle: 6 quarter turns (±π/2 about the 3 axes), 3 + 6
  // half turns (about the axes and the 6 edge diagonals), 8 third turns (the 4 body diagonals).
  int quarter = 0, half = 0, third = 0;
  for (const auto& R : set) {
    const double a = angle_between(Eigen::Matrix3d::Identity(), R);
    if (std::abs(a - std::numbers::pi / 2) < 1e-9) ++quarter;
    if (std::abs(a - std::numbers::pi) < 1e-9) ++half;
    if (std::abs(a - 2 * std::numbers::pi / 3) < 1e-9) ++third;
  }
  CHECK(quarter == 6);
  CHECK(half == 9);
  CHECK(third == 8);
}

TEST_CASE("near_uniform_rotations: distinct rotations that cover SO(3) ever more finely",
          "[init][rotations]") {
  const auto probes = random_rotations(20000, 17);
  double previous = 10.0;
  for (const std::size_t n : {64u, 512u, 4096u}) {
    const auto set = cadfit::near_uniform_rotations(n);
    REQUIRE(set.size() == n);
    for (const auto& R : set) {
      CHECK(R.determinant() == Approx(1.0));
      CHECK((R.transpose() * R - Eigen::Matrix3d::Identity()).norm() < 1e-12);
    }
    const auto q = to_quaternions(set);
    // Distinct and well separated: the smallest pairwise angle.
    double min_sep = 10.0;
    for (std::size_t i = 0; i < q.size(); ++i)
      for (std::size_t j = i + 1; j < q.size(); ++j)
        min_sep = std::min(
            min_sep, 2.0 * std::acos(std::min(1.0, std::abs(q[i].coeffs().dot(q[j].coeffs())))));
    const double volume_radius = std::cbrt(6.0 * std::numbers::pi / static_cast<double>(n));
    const double cover = measured_covering(q, probes);
    INFO("n = " << n << ": covering " << cover * 180 / std::numbers::pi << " deg, min separation "
                << min_sep * 180 / std::numbers::pi << " deg, volume radius "
                << volume_radius * 180 / std::numbers::pi << " deg");
    CHECK(min_sep > 0.9 * volume_radius);  // measured 0.98, 1.10, 0.98
    CHECK(cover < 1.6 * volume_radius);    // measured 1.51, 1.46, 1.40
    CHECK(cover < previous);
    previous = cover;
  }
  // A random set of the same size covers worse than the spiral (the spiral is the point).
  const auto spiral = to_quaternions(cadfit::near_uniform_rotations(512));
  CHECK(measured_covering(spiral, probes) < measured_covering(random_rotations(512, 99), probes));
  CHECK_THROWS_AS(cadfit::near_uniform_rotations(0), cadfit::Error);
  CHECK(cadfit::near_uniform_rotations(1).size() == 1);
}
