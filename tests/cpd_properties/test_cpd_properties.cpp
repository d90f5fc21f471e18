// Property tests of CPD over every model of its policy concepts: each Gauss-transform back end
// (ExactGauss, TruncatedGauss, GridGauss, AutoGauss) with each motion model (rigid with scale,
// affine, non-rigid) recovers a known similarity; every cloud adaptor gives the same bits; and
// the Serial and OpenMP policies give the same bits for every back end and motion model.
#include <cmath>
#include <numbers>
#include <random>
#include <type_traits>

#include <Eigen/Core>

#include "cadfit/cpd/cpd.hpp"
#include "cadfit/cpd/exact_gauss.hpp"
#include "cadfit/cpd/grid_gauss.hpp"
#include "cadfit/cpd/truncated_gauss.hpp"
#include "cpd/cpd_test_util.hpp"
#include "support/adaptors.hpp"
#include "support/catch.hpp"

namespace {

using cadfit::Similarity3d;

/// One model of each CPD policy role: a motion model and a Gauss back end.
template <class T, class G>
struct Combo {
  using Transform = T;
  using Gauss = G;
};

/// The solver of a combination on policy `P`, configured for these tests. AutoGauss's tiny-problem
/// shortcut (exact below 1e5 pairs) is off, so its grid and truncated branches run at these
/// sizes; non-rigid CPD gets a wide, stiff kernel (β = λ = 3, the defaults) that a similarity
/// is smooth under.
template <class K, class P = cadfit::OpenMP>
auto make_cpd() {
  cadfit::Cpd<typename K::Transform, typename K::Gauss, P> cpd;
  if constexpr (std::is_same_v<typename K::Gauss, cadfit::AutoGauss>) cpd.gauss.exact_max_pairs = 0;
  return cpd;
}

/// Whether the back end's E-steps are exact to rounding at the end of a solve: GridGauss alone
/// stops on its approximate E-steps (its kernel error, about 4e-3 relative at κ = 1.5).
template <class G>
constexpr bool ends_accurate = !std::is_same_v<G, cadfit::GridGauss>;

/// Points per set: 300 (past 1e5 pairs for the rigid and affine solves' grid and truncation),
/// 120 for non-rigid CPD, whose M-step is an M×M dense solve per iteration.
template <class T>
constexpr int points_for = std::is_same_v<T, cadfit::NonrigidTransform> ? 120 : 300;

struct Problem {
  Similarity3d truth;  ///< T_target_source
  Eigen::Matrix3Xd source, target;
};

/// A noiseless problem: the target is the source under a known similarity (rotation 40°, scale
/// 1.3), its columns reversed (CPD must not rely on index order).
Problem make_problem(int count, unsigned seed) {
  std::mt19937 rng(seed);
  Problem p;
  p.source = cpd_test::asymmetric_surface(count, seed);
  p.truth.rotation = cpd_test::random_rotation(rng, 40.0 * std::numbers::pi / 180.0);
  p.truth.translation = Eigen::Vector3d(0.3, -0.25, 0.15);
  p.truth.scale = 1.3;
  p.target = cpd_test::apply(p.truth, p.source).rowwise().reverse();
  return p;
}

double rotation_error_deg(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return cadfit::rotation_distance(a, b) * 180.0 / std::numbers::pi;
}

/// The points of the source's image under the truth, in source order (the target reversed back).
Eigen::Matrix3Xd expected_moved(const Problem& p) {
  return cpd_test::apply(p.truth, p.source);
}

}  // namespace

// Every motion model with every back end (aliases: TEMPLATE_TEST_CASE splits its type list on
// commas).
using RigidExact = Combo<cadfit::RigidTransform, cadfit::ExactGauss>;
using RigidTruncated = Combo<cadfit::RigidTransform, cadfit::TruncatedGauss>;
using RigidGrid = Combo<cadfit::RigidTransform, cadfit::GridGauss>;
using RigidAuto = Combo<cadfit::RigidTransform, cadfit::AutoGauss>;
using AffineExact = Combo<cadfit::AffineTransform, cadfit::ExactGauss>;
using AffineTruncated = Combo<cadfit::AffineTransform, cadfit::TruncatedGauss>;
using AffineGrid = Combo<cadfit::AffineTransform, cadfit::GridGauss>;
using AffineAuto = Combo<cadfit::AffineTransform, cadfit::AutoGauss>;
using NonrigidExact = Combo<cadfit::NonrigidTransform, cadfit::ExactGauss>;
using NonrigidTruncated = Combo<cadfit::NonrigidTransform, cadfit::TruncatedGauss>;
using NonrigidGrid = Combo<cadfit::NonrigidTransform, cadfit::GridGauss>;
using NonrigidAuto = Combo<cadfit::NonrigidTransform, cadfit::AutoGauss>;

#define CPD_COMBOS                                                                            \
  RigidExact, RigidTruncated, RigidGrid, RigidAuto, AffineExact, AffineTruncated, AffineGrid, \
      AffineAuto, NonrigidExact, NonrigidTruncated, NonrigidGrid, NonrigidAuto

TEMPLATE_TEST_CASE("every CPD back end and motion model recovers a known similarity",
                   "[cpd][properties]", CPD_COMBOS) {
  using K = TestType;
  using T = typename K::Transform;
  constexpr bool accurate = ends_accurate<typename K::Gauss>;
  const Problem p = make_problem(points_for<T>, 61);
  const auto cpd = make_cpd<K>();
  const cadfit::CpdResult r = cpd.solve_detailed(p.source, cpd.prepare(p.target));
  INFO("iterations " << r.result.iterations << ", sigma2 " << r.sigma2);
  REQUIRE(r.result.status != cadfit::Status::numerical_failure);
  const Eigen::Matrix3Xd moved = expected_moved(p);
  const double moved_error = (r.moved - moved).colwise().norm().maxCoeff();
  const double rot_error = rotation_error_deg(r.result.transform.rotation, p.truth.rotation);
  const double t_error = (r.result.transform.translation - p.truth.translation).norm();
  const double s_error = std::abs(r.result.transform.scale - p.truth.scale);
  INFO("moved " << moved_error << ", rotation " << rot_error << " deg, translation " << t_error
                << ", scale " << s_error);
  if constexpr (std::is_same_v<T, cadfit::NonrigidTransform>) {
    // A deformation field only approximates a rotation and scaling; what it must do is bring
    // every point near its true image (the set spans about 2.4 × 1.8 × 1 before scaling).
    CHECK((r.moved - moved).colwise().norm().mean() < 0.02);
    CHECK(rot_error < 2.0);
    CHECK(s_error < 0.05);
  } else {
    // Rigid and affine contain the truth: recovered to the solve's own convergence (exact,
    // truncated, auto), or to the grid kernel's error.
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(moved_error < (accurate ? 1e-4 : 2e-2));
    CHECK(rot_error < (accurate ? 1e-3 : 0.5));
    CHECK(t_error < (accurate ? 1e-4 : 1e-2));
    CHECK(s_error < (accurate ? 1e-5 : 1e-2));
    const Eigen::Matrix3d linear = p.truth.scale * p.truth.rotation;
    CHECK((r.linear - linear).cwiseAbs().maxCoeff() < (accurate ? 1e-4 : 1e-2));
    CHECK((r.translation - p.truth.translation).norm() < (accurate ? 1e-4 : 1e-2));
  }
}

TEMPLATE_TEST_CASE("Serial and OpenMP give the same bits for every CPD back end and motion model",
                   "[cpd][properties][parallel]", CPD_COMBOS) {
  using K = TestType;
  const Problem p = make_problem(points_for<typename K::Transform>, 63);
  // 25 iterations: past the wide-σ start (where GridGauss and AutoGauss's grid branch run) into
  // the narrow-σ iterations (truncation, or the grid's exact fallback).
  const auto solve = [&](auto cpd) {
    cpd.options.max_iterations = 25;
    return cpd.solve_detailed(p.source, cpd.prepare(p.target));
  };
  const cadfit::CpdResult serial = solve(make_cpd<K, cadfit::Serial>());
  auto one = make_cpd<K, cadfit::OpenMP>();
  one.parallel.thread_count = 1;
  auto many = make_cpd<K, cadfit::OpenMP>();  // every thread OpenMP has
  auto two = make_cpd<K, cadfit::OpenMP>();
  two.parallel.thread_count = 2;
  REQUIRE(serial.result.iterations > 5);
  if constexpr (std::is_same_v<typename K::Gauss, cadfit::GridGauss>) {
    // The lattice really ran (it did not fall back on the exact sum at every iteration): its
    // approximate E-steps leave other bits than the exact back end's.
    const auto exact =
        solve(make_cpd<Combo<typename K::Transform, cadfit::ExactGauss>, cadfit::Serial>());
    CHECK_FALSE((exact.moved.array() == serial.moved.array()).all());
  }
  for (const cadfit::CpdResult& r : {solve(one), solve(two), solve(many)}) {
    CHECK(r.result.transform.matrix() == serial.result.transform.matrix());
    CHECK(r.result.iterations == serial.result.iterations);
    CHECK(r.sigma2 == serial.sigma2);
    CHECK((r.moved.array() == serial.moved.array()).all());
    CHECK(r.linear == serial.linear);
    CHECK(r.translation == serial.translation);
    CHECK(r.coefficients == serial.coefficients);
  }
}

TEMPLATE_TEST_CASE("CPD gives the same bits from every cloud adaptor", "[cpd][properties][cloud]",
                   CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  const Problem p = make_problem(250, 65);
  const C source = cadfit_test::make_cloud<C>(p.source);
  const C target = cadfit_test::make_cloud<C>(p.target);
  // The reference: the same scalar values in a 3×N matrix.
  const Eigen::Matrix<S, 3, Eigen::Dynamic> source_columns = p.source.cast<S>();
  const Eigen::Matrix<S, 3, Eigen::Dynamic> target_columns = p.target.cast<S>();
  const auto check = [&](auto cpd) {
    const auto r = cpd.solve_detailed(source, cpd.prepare(target));
    const auto ref = cpd.solve_detailed(source_columns, cpd.prepare(target_columns));
    CHECK(r.result.transform.matrix() == ref.result.transform.matrix());
    CHECK(r.result.iterations == ref.result.iterations);
    CHECK(r.sigma2 == ref.sigma2);
    // And the fit is right: float storage rounds the points by 6e-8 relative.
    CHECK(r.result.status == cadfit::Status::ok);
    CHECK(rotation_error_deg(r.result.transform.rotation, p.truth.rotation) < 1e-3);
    CHECK(std::abs(r.result.transform.scale - p.truth.scale) < 1e-5);
  };
  check(make_cpd<RigidExact>());
  check(make_cpd<RigidAuto>());
  // A T_initial is applied to the adaptor's points the same way.
  const auto cpd = make_cpd<AffineTruncated>();
  Similarity3d start;
  start.scale = 1.2;
  const auto a = cpd.solve_detailed(source, cpd.prepare(target), start);
  const auto b = cpd.solve_detailed(source_columns, cpd.prepare(target_columns), start);
  CHECK((a.moved.array() == b.moved.array()).all());
  CHECK(a.linear == b.linear);
}
