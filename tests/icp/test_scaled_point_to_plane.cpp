// ScaledPointToPlane (icp/policies.hpp) and scaled_point_to_plane_step
// (estimate/point_to_plane.hpp): the step against the least-squares solution of the stacked
// linearised residuals (QR, independent of the normal equations), the bounded solve against the
// same with the scale held, known similarities recovered by ICP, and bad input refused.
#include <cadfit/cloud/cloud.hpp>
#include <cadfit/cloud/eigen.hpp>
#include <cadfit/icp/icp.hpp>

#include <Eigen/Geometry>
#include <Eigen/QR>

#include <cmath>
#include <limits>
#include <memory>
#include <numbers>
#include <vector>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/status.hpp"
#include "support/transform.hpp"

namespace {

using cadfit::Similarity3d;

/// Pairs p → q with unit normals n for the step tests.
struct PlanePairs {
  Eigen::Matrix3Xd p, q, n;
};

PlanePairs random_plane_pairs(std::mt19937_64& rng, int count, double noise) {
  PlanePairs c{Eigen::Matrix3Xd(3, count), Eigen::Matrix3Xd(3, count), Eigen::Matrix3Xd(3, count)};
  const Similarity3d T{cadfit_test::random_rotation(rng, 0.1), Eigen::Vector3d(0.02, -0.01, 0.03),
                       1.04};
  for (int i = 0; i < count; ++i) {
    const Eigen::Vector3d x = cadfit_test::random_cloud(rng, 1).col(0);
    c.q.col(i) = x;
    c.n.col(i) = cadfit_test::random_unit(rng);
    c.p.col(i) = T * x + noise * cadfit_test::random_cloud(rng, 1).col(0);
  }
  return c;
}

/// The linearised least-squares unknowns (ω, δ, σ) by QR of the stacked residuals: one plane
/// row per pair and, with `lambda` > 0, three point rows weighted √λ. Columns `fixed` (σ held at
/// `sigma`) are moved to the right-hand side.
Eigen::Matrix<double, 7, 1> stacked_solution(const PlanePairs& c, const Eigen::Vector3d& pivot,
                                             double lambda, bool hold_scale, double sigma) {
  const int n = static_cast<int>(c.p.cols());
  const int rows = lambda > 0.0 ? 4 * n : n;
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(rows, 7);
  Eigen::VectorXd r(rows);
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector3d a = c.p.col(i) - pivot, d = c.p.col(i) - c.q.col(i), nn = c.n.col(i);
    J.block<1, 3>(i, 0) = a.cross(nn).transpose();
    J.block<1, 3>(i, 3) = nn.transpose();
    J(i, 6) = a.dot(nn);
    r(i) = d.dot(nn);
    if (lambda > 0.0) {
      const double root = std::sqrt(lambda);
      for (int k = 0; k < 3; ++k) {
        const int row = n + 3 * i + k;
        Eigen::Vector3d e = Eigen::Vector3d::Zero();
        e(k) = 1.0;
        // d/dω of (ω × a)_k = e_k · (ω × a) = ω · (a × e_k)
        J.block<1, 3>(row, 0) = root * a.cross(e).transpose();
        J.block<1, 3>(row, 3) = root * e.transpose();
        J(row, 6) = root * a(k);
        r(row) = root * d(k);
      }
    }
  }
  Eigen::Matrix<double, 7, 1> x;
  if (hold_scale) {
    const Eigen::VectorXd rhs = -r - sigma * J.col(6);
    x.head<6>() = J.leftCols<6>().colPivHouseholderQr().solve(rhs);
    x(6) = sigma;
  } else {
    x = J.colPivHouseholderQr().solve(-r);
  }
  return x;
}

/// The unknowns (ω, δ, σ) a step's increment x ↦ s R (x − c) + c + δ encodes.
Eigen::Matrix<double, 7, 1> unknowns_of(const Similarity3d& step, const Eigen::Vector3d& pivot) {
  Eigen::Matrix<double, 7, 1> x;
  const Eigen::AngleAxisd aa(step.rotation);
  x.head<3>() = aa.angle() * aa.axis();
  x.segment<3>(3) = step.translation - pivot + step.scale * (step.rotation * pivot);
  x(6) = std::log(step.scale);
  return x;
}

cadfit::ScaledPointToPlaneSums sums_of(const PlanePairs& c, const Eigen::Vector3d& pivot,
                                       double lambda) {
  cadfit::ScaledPointToPlaneSums s(pivot, lambda);
  for (Eigen::Index i = 0; i < c.p.cols(); ++i) s.add(c.p.col(i), c.q.col(i), c.n.col(i));
  return s;
}

}  // namespace

TEST_CASE("scaled point-to-plane step: the least-squares solution of the linearised residuals",
          "[icp][scale][plane]") {
  std::mt19937_64 rng(1701);
  for (const double lambda : {0.0, 0.05, 1.0}) {
    const PlanePairs c = random_plane_pairs(rng, 40, 0.01);
    const Eigen::Vector3d pivot = c.q.rowwise().mean();
    const Similarity3d step = cadfit::scaled_point_to_plane_step(sums_of(c, pivot, lambda), 1.0);
    const Eigen::Matrix<double, 7, 1> got = unknowns_of(step, pivot);
    const Eigen::Matrix<double, 7, 1> want = stacked_solution(c, pivot, lambda, false, 0.0);
    INFO("lambda " << lambda << " got " << got.transpose() << " want " << want.transpose());
    CHECK((got - want).norm() < 1e-9 * (1.0 + want.norm()));
  }
}

TEST_CASE("scaled point-to-plane step: a pure translation is recovered in one step",
          "[icp][scale][plane]") {
  // The plane residual is linear in δ: with ω = σ = 0 the linearisation is exact.
  std::mt19937_64 rng(1702);
  PlanePairs c = random_plane_pairs(rng, 30, 0.0);
  const Eigen::Vector3d shift(0.03, -0.02, 0.05);
  c.p = c.q.colwise() - shift;  // p + shift = q
  const Eigen::Vector3d pivot = c.q.rowwise().mean();
  const Similarity3d step = cadfit::scaled_point_to_plane_step(sums_of(c, pivot, 0.0), 1.0);
  CHECK((step.translation - shift).norm() < 1e-12);
  CHECK(cadfit::rotation_distance(step.rotation, Eigen::Matrix3d::Identity()) < 1e-12);
  CHECK(std::abs(step.scale - 1.0) < 1e-12);
}

TEST_CASE(
    "scaled point-to-plane step: a scale outside the bounds is held on the bound and the "
    "rest re-solved",
    "[icp][scale][plane]") {
  std::mt19937_64 rng(1703);
  for (const double lambda : {0.0, 0.3}) {
    const PlanePairs c = random_plane_pairs(rng, 50, 0.005);
    const Eigen::Vector3d pivot = c.q.rowwise().mean();
    const auto sums = sums_of(c, pivot, lambda);
    const double current = 2.0;
    const Similarity3d free = cadfit::scaled_point_to_plane_step(sums, current);
    const double free_total = free.scale * current;
    // A window that excludes the free solution, on each side of it.
    for (const bool above : {true, false}) {
      const cadfit::ScaleBounds bounds = above ? cadfit::ScaleBounds{0.5, 0.99 * free_total}
                                               : cadfit::ScaleBounds{1.01 * free_total, 9.0};
      const Similarity3d step = cadfit::scaled_point_to_plane_step(sums, current, bounds);
      const double bound = above ? bounds.hi : bounds.lo;
      INFO("lambda " << lambda << " free " << free_total << " bound " << bound);
      CHECK(std::abs(step.scale * current - bound) < 1e-12 * bound);
      const Eigen::Matrix<double, 7, 1> want =
          stacked_solution(c, pivot, lambda, true, std::log(bound / current));
      CHECK((unknowns_of(step, pivot) - want).norm() < 1e-9 * (1.0 + want.norm()));
    }
    // Bounds that contain the free solution leave it as it is.
    const Similarity3d inside = cadfit::scaled_point_to_plane_step(
        sums, current, cadfit::ScaleBounds{0.5 * free_total, 2.0 * free_total});
    CHECK(std::abs(inside.scale - free.scale) < 1e-15);
  }
}

TEST_CASE("scaled point-to-plane ICP recovers a known similarity from several starts",
          "[icp][scale][plane]") {
  std::mt19937_64 rng(1704);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 3000);
  for (const double scale : {0.5, 1.3, 4.0}) {
    const Similarity3d truth{cadfit_test::random_rotation(rng, 15.0 * std::numbers::pi / 180.0),
                             Eigen::Vector3d(0.1, -0.05, 0.2), scale};
    const Eigen::Matrix3Xd src = cadfit_test::apply(truth.inverse(), tgt);
    for (const double lambda : {0.0, 0.01}) {
      cadfit::ScalePlaneIcp icp;
      icp.estimator.point_weight = lambda;
      icp.estimator.bounds = {0.1, 10.0};
      icp.options.max_iterations = 100;
      const auto target = icp.prepare(tgt);
      // Starts: the truth's scale off by 10% either way, the pose off by a few degrees.
      for (const double off : {0.9, 1.1}) {
        Similarity3d start = truth;
        start.scale *= off;
        start.rotation =
            cadfit_test::random_rotation(rng, 5.0 * std::numbers::pi / 180.0) * truth.rotation;
        const auto r = icp.solve(src, target, start);
        INFO("scale " << scale << " lambda " << lambda << " start x" << off << " status "
                      << cadfit::to_string(r.status) << " iterations " << r.iterations);
        CHECK(r.status == cadfit::Status::ok);
        CHECK(std::abs(r.transform.scale - scale) < 1e-6 * scale);
        CHECK(cadfit::rotation_distance(r.transform.rotation, truth.rotation) < 1e-6);
        CHECK((r.transform.translation - truth.translation).norm() < 1e-6);
      }
    }
  }
}

TEST_CASE("scaled point-to-plane ICP keeps the scale on the bound when the truth is outside",
          "[icp][scale][plane]") {
  std::mt19937_64 rng(1705);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 2000);
  for (const double truth_scale : {0.3, 2.2}) {
    const Similarity3d truth{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), truth_scale};
    const Eigen::Matrix3Xd src = cadfit_test::apply(truth.inverse(), tgt);
    cadfit::ScalePlaneIcp icp;
    icp.estimator.bounds = {0.5, 2.0};
    icp.options.max_iterations = 50;
    const auto r = icp.align(src, tgt, Similarity3d{});
    INFO("true scale " << truth_scale << " estimated " << r.transform.scale);
    CHECK(r.transform.scale == (truth_scale < 0.5 ? 0.5 : 2.0));
  }
}

TEST_CASE("scaled point-to-plane: known normals are taken, bad input is refused",
          "[icp][scale][plane]") {
  std::mt19937_64 rng(1706);
  const PlanePairs c = random_plane_pairs(rng, 10, 0.0);
  const Eigen::Vector3d pivot = c.q.rowwise().mean();
  using cadfit::Status;
  using cadfit_test::status_of;
  // Fewer than 3 pairs.
  cadfit::ScaledPointToPlaneSums two(pivot);
  two.add(c.p.col(0), c.q.col(0), c.n.col(0));
  two.add(c.p.col(1), c.q.col(1), c.n.col(1));
  CHECK(status_of([&] { (void)cadfit::scaled_point_to_plane_step(two, 1.0); }) ==
        Status::too_few_points);
  // Zero normals and no point term: nothing is constrained.
  cadfit::ScaledPointToPlaneSums flat(pivot);
  for (int i = 0; i < 5; ++i) flat.add(c.p.col(i), c.q.col(i), Eigen::Vector3d::Zero());
  CHECK(status_of([&] { (void)cadfit::scaled_point_to_plane_step(flat, 1.0); }) ==
        Status::degenerate_input);
  // With the point term the same pairs are determined.
  cadfit::ScaledPointToPlaneSums pinned(pivot, 1.0);
  for (int i = 0; i < 5; ++i) pinned.add(c.p.col(i), c.q.col(i), Eigen::Vector3d::Zero());
  CHECK(status_of([&] { (void)cadfit::scaled_point_to_plane_step(pinned, 1.0); }) == Status::ok);
  const auto sums = sums_of(c, pivot, 0.0);
  CHECK(status_of([&] { (void)cadfit::scaled_point_to_plane_step(sums, 0.0); }) ==
        Status::invalid_argument);
  CHECK(status_of([&] {
          (void)cadfit::scaled_point_to_plane_step(sums, 1.0, cadfit::ScaleBounds{2.0, 1.0});
        }) == Status::invalid_argument);
  cadfit::ScaledPointToPlaneSums bad = sums;
  bad.jtr(0) = std::numeric_limits<double>::quiet_NaN();
  CHECK(status_of([&] { (void)cadfit::scaled_point_to_plane_step(bad, 1.0); }) ==
        Status::non_finite_input);

  // ICP: a negative point weight is refused at the start of a solve.
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 500);
  cadfit::ScalePlaneIcp icp;
  const auto target = icp.prepare(tgt);
  icp.estimator.point_weight = -0.5;
  CHECK(status_of([&] { (void)icp.solve(tgt, target, Similarity3d{}); }) ==
        Status::invalid_argument);
  // Known normals: taken as given (no estimate), checked for count and finiteness.
  icp.estimator.point_weight = 0.0;
  const auto tree = std::make_shared<const cadfit::KdTree<double>>(tgt);
  Eigen::Matrix3Xd normals = Eigen::Matrix3Xd::Zero(3, tgt.cols());
  normals.row(2).setOnes();
  const auto given = icp.prepare(tree, normals);
  CHECK(given.normals == normals);
  CHECK(status_of([&] { (void)icp.prepare(tree, Eigen::Matrix3Xd::Zero(3, 4)); }) ==
        Status::invalid_argument);
  normals(0, 7) = std::numeric_limits<double>::infinity();
  CHECK(status_of([&] { (void)icp.prepare(tree, normals); }) == Status::non_finite_input);
}

static_assert(cadfit::IcpEstimator<cadfit::ScaledPointToPlane>);
static_assert(cadfit::Icp<cadfit::ScaledPointToPlane>::estimates_scale);
