// Cube coverage ("Matching CAD Object Models in Semantic Mapping") against brute force, partial
// scans and the d vs d/2 property.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <map>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/metrics/cube_coverage.hpp"
#include "cadfit/metrics/inlier_rate.hpp"
#include "mesh/fixtures.hpp"
#include "support/catch.hpp"

namespace {

cadfit::Similarity3d pose(double angle, const Eigen::Vector3d& axis, const Eigen::Vector3d& t,
                          double s) {
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  T.translation = t;
  T.scale = s;
  return T;
}

/// The cloud's points mapped by T, with a little noise.
Eigen::Matrix3Xd posed(const Eigen::Matrix3Xd& p, const cadfit::Similarity3d& T, double noise,
                       std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, noise);
  Eigen::Matrix3Xd out(3, p.cols());
  for (Eigen::Index i = 0; i < p.cols(); ++i)
    out.col(i) = T * Eigen::Vector3d(p.col(i)) + Eigen::Vector3d(g(rng), g(rng), g(rng));
  return out;
}

/// Brute force: bins the model points (model frame, edge c/s, from the bounding-box minimum),
/// counts per cube the scan points within δ (scan frame) of one of its points.
cadfit::CoverageResult brute_coverage(const Eigen::Matrix3Xd& scan, const Eigen::Matrix3Xd& model,
                                      const cadfit::Similarity3d& T,
                                      const cadfit::CoverageOptions& o) {
  const Eigen::Vector3d lo = model.rowwise().minCoeff();
  std::map<std::array<long long, 3>, std::vector<Eigen::Vector3d>> cubes;
  for (Eigen::Index i = 0; i < model.cols(); ++i) {
    const Eigen::Vector3d q = (model.col(i) - lo) / (o.cube_edge / T.scale);
    cubes[{static_cast<long long>(std::floor(q.x())), static_cast<long long>(std::floor(q.y())),
           static_cast<long long>(std::floor(q.z()))}]
        .push_back(T * Eigen::Vector3d(model.col(i)));
  }
  cadfit::CoverageResult r;
  r.total = cubes.size();
  for (const auto& [key, pts] : cubes) {
    std::size_t support = 0;
    for (Eigen::Index j = 0; j < scan.cols(); ++j)
      if (std::any_of(pts.begin(), pts.end(), [&](const Eigen::Vector3d& y) {
            return (Eigen::Vector3d(scan.col(j)) - y).norm() < o.support_distance;
          }))
        ++support;
    if (support >= o.min_support) ++r.present;
  }
  r.coverage = static_cast<double>(r.present) / static_cast<double>(r.total);
  return r;
}

}  // namespace

TEST_CASE("cube_coverage matches brute force on a partial, noisy, scaled scan",
          "[metrics][coverage]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  const cadfit::CloudD model = cadfit::sample_mesh_random(box, 1500, 1);
  const cadfit::CloudD surface = cadfit::sample_mesh_random(box, 3000, 2);
  const cadfit::Similarity3d T = pose(0.7, {1, 2, 3}, {0.5, -1, 2}, 1.7);
  // Keep the scan points on one side of a slanted plane (a partial view).
  Eigen::Matrix3Xd partial(3, 0);
  std::vector<Eigen::Vector3d> keep;
  for (std::size_t i = 0; i < surface.size(); ++i)
    if (surface.point(i).x() + surface.point(i).z() > 0.6) keep.push_back(surface.point(i));
  partial.resize(3, static_cast<Eigen::Index>(keep.size()));
  for (std::size_t i = 0; i < keep.size(); ++i) partial.col(static_cast<Eigen::Index>(i)) = keep[i];
  const Eigen::Matrix3Xd scan = posed(partial, T, 0.005, 3);
  const cadfit::KdTree<double> tree(model.points);
  for (const std::size_t k : {1u, 3u, 8u}) {
    cadfit::CoverageOptions o;
    o.cube_edge = 0.15;
    o.support_distance = 0.04;
    o.min_support = k;
    o.accept_threshold = 0.5;
    const cadfit::CoverageResult got = cadfit::cube_coverage(scan, tree, T, o);
    const cadfit::CoverageResult want = brute_coverage(scan, model.points, T, o);
    CHECK(got.total == want.total);
    CHECK(got.present == want.present);
    CHECK(got.coverage == Approx(want.coverage));
    CHECK(got.accepted == (got.coverage >= 0.5));
    CHECK(got.coverage > 0.2);
    CHECK(got.coverage < 0.9);
  }
}

TEST_CASE("cube_coverage: a top-half scan covers the top-half cubes", "[metrics][coverage]") {
  const auto box = cadfit_test::make_box(0.8, 0.6, 0.4);
  const cadfit::CloudD model = cadfit::sample_mesh_grid(box, 0.01);
  const cadfit::CloudD surface = cadfit::sample_mesh_random(box, 40000, 7);
  std::vector<Eigen::Vector3d> top;
  for (std::size_t i = 0; i < surface.size(); ++i)
    if (surface.point(i).z() > 0.2) top.push_back(surface.point(i));
  const cadfit::Similarity3d T = pose(-1.1, {0, 1, 1}, {3, 0, 1}, 1.0);
  std::vector<Eigen::Vector3d> scan;
  for (const auto& p : top) scan.push_back(T * p);
  cadfit::CoverageOptions o;
  o.cube_edge = 0.1;
  o.support_distance = 0.02;
  o.min_support = 2;
  const cadfit::KdTree<double> tree(model.points);
  const cadfit::CoverageResult r = cadfit::cube_coverage(scan, tree, T, o);
  // Expected: cubes with model points above the cut (plus, at most, the band within δ below).
  const Eigen::Vector3d lo = model.points.rowwise().minCoeff();
  std::map<std::array<long long, 3>, double> max_z;
  for (std::size_t i = 0; i < model.size(); ++i) {
    const Eigen::Vector3d q = (model.point(i) - lo) / o.cube_edge;
    auto& z = max_z
                  .try_emplace({(long long)std::floor(q.x()), (long long)std::floor(q.y()),
                                (long long)std::floor(q.z())},
                               -1e9)
                  .first->second;
    z = std::max(z, model.point(i).z());
  }
  std::size_t above = 0, band = 0;
  for (const auto& [key, z] : max_z) {
    if (z > 0.2 + o.support_distance) ++above;
    if (z > 0.2 - o.support_distance) ++band;
  }
  CHECK(r.total == max_z.size());
  const double lower = static_cast<double>(above) / static_cast<double>(r.total);
  const double upper = static_cast<double>(band) / static_cast<double>(r.total);
  INFO("coverage " << r.coverage << " expected in [" << lower << ", " << upper << "]");
  CHECK(r.coverage >= lower - 0.01);
  CHECK(r.coverage <= upper + 0.01);
  CHECK(r.coverage > 0.4);
  CHECK(r.coverage < 0.8);

  // The whole surface scanned: every cube is present; no scan: none.
  std::vector<Eigen::Vector3d> all;
  for (std::size_t i = 0; i < surface.size(); ++i) all.push_back(T * surface.point(i));
  CHECK(cadfit::cube_coverage(all, tree, T, o).coverage == 1.0);
  CHECK(cadfit::cube_coverage(all, tree, T, o).accepted);
  const cadfit::CoverageResult none =
      cadfit::cube_coverage(std::vector<Eigen::Vector3d>{}, tree, T, o);
  CHECK(none.present == 0);
  CHECK_FALSE(none.accepted);

  // Moving scan and pose together changes nothing.
  const cadfit::Similarity3d G = pose(2.0, {3, -1, 0.5}, {-4, 2, 7}, 1.0);
  std::vector<Eigen::Vector3d> moved;
  for (const auto& p : scan) moved.push_back(G * p);
  const cadfit::CoverageResult rm = cadfit::cube_coverage(moved, tree, G * T, o);
  CHECK(rm.present == r.present);
  CHECK(rm.total == r.total);
}

TEST_CASE(
    "cube_coverage barely changes between a model sampled at d and d/2; the mean distance does",
    "[metrics][coverage]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  const double d = 0.02;
  const cadfit::CloudD coarse = cadfit::sample_mesh_grid(box, d);
  const cadfit::CloudD fine = cadfit::sample_mesh_grid(box, d / 2);
  const cadfit::CloudD surface = cadfit::sample_mesh_random(box, 30000, 11);
  const cadfit::Similarity3d T = pose(0.4, {1, -1, 2}, {1, 2, 3}, 2.0);
  std::vector<Eigen::Vector3d> scan;  // a partial view: the points facing +x+y
  for (std::size_t i = 0; i < surface.size(); ++i)
    if (surface.normal(i).dot(Eigen::Vector3d(1, 1, 0.3)) > 0) scan.push_back(T * surface.point(i));
  const cadfit::KdTree<double> tree_coarse(coarse.points), tree_fine(fine.points);
  cadfit::CoverageOptions o;
  o.cube_edge = 0.2;          // scan frame: 0.1 in the model frame
  o.support_distance = 0.06;  // > s·d, so every scan point near the surface supports its cubes
  o.min_support = 3;
  const cadfit::CoverageResult a = cadfit::cube_coverage(scan, tree_coarse, T, o);
  const cadfit::CoverageResult b = cadfit::cube_coverage(scan, tree_fine, T, o);
  INFO("coverage at d " << a.coverage << " (" << a.present << "/" << a.total << "), at d/2 "
                        << b.coverage << " (" << b.present << "/" << b.total << ")");
  CHECK(std::abs(a.coverage - b.coverage) <= 0.02);
  CHECK(a.coverage > 0.3);
  CHECK(a.coverage < 0.95);
  const double mean_a = cadfit::mean_nn_distance(scan, tree_coarse, T);
  const double mean_b = cadfit::mean_nn_distance(scan, tree_fine, T);
  INFO("mean distance at d " << mean_a << ", at d/2 " << mean_b);
  CHECK(mean_a > 1.6 * mean_b);
}

TEST_CASE("cube_coverage rejects bad options", "[metrics][coverage]") {
  const Eigen::Matrix3Xd model = Eigen::Matrix3Xd::Random(3, 20);
  const cadfit::KdTree<double> tree(model);
  const cadfit::Similarity3d I;
  cadfit::CoverageOptions o;
  o.cube_edge = 0;
  CHECK_THROWS_AS(cadfit::cube_coverage(model, tree, I, o), cadfit::Error);
  o = {};
  o.support_distance = -1;
  CHECK_THROWS_AS(cadfit::cube_coverage(model, tree, I, o), cadfit::Error);
  o = {};
  o.min_support = 0;
  CHECK_THROWS_AS(cadfit::cube_coverage(model, tree, I, o), cadfit::Error);
  o = {};
  o.accept_threshold = 1.5;
  CHECK_THROWS_AS(cadfit::cube_coverage(model, tree, I, o), cadfit::Error);
  Eigen::Matrix3Xd nan = model;
  nan(0, 3) = std::nan("");
  CHECK_THROWS_AS(cadfit::cube_coverage(nan, tree, I, {}), cadfit::Error);
}

#include "cadfit/core/parallel.hpp"

TEST_CASE("metrics are bit-identical for any thread count", "[metrics][threads]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  const cadfit::CloudD model = cadfit::sample_mesh_grid(box, 0.02);
  const cadfit::CloudD surface = cadfit::sample_mesh_random(box, 5000, 4);
  const cadfit::Similarity3d T = pose(0.3, {0, 0, 1}, {1, 1, 1}, 1.3);
  const Eigen::Matrix3Xd scan = posed(surface.points, T, 0.01, 5);
  const cadfit::KdTree<double> tree(model.points), scan_tree(scan);
  const int threads = cadfit::max_threads();
  cadfit::set_threads(1);
  const auto a = cadfit::inlier_score(scan, tree, T, 0.01);
  const auto sa = cadfit::symmetric_inlier_score(scan_tree, tree, T, 0.01);
  const auto da = cadfit::nn_distance_stats(scan, tree, T);
  const auto ca = cadfit::cube_coverage(scan, tree, T, {0.1, 0.02, 3, 0.5});
  cadfit::set_threads(std::max(2, threads));
  const auto b = cadfit::inlier_score(scan, tree, T, 0.01);
  const auto sb = cadfit::symmetric_inlier_score(scan_tree, tree, T, 0.01);
  const auto db = cadfit::nn_distance_stats(scan, tree, T);
  const auto cb = cadfit::cube_coverage(scan, tree, T, {0.1, 0.02, 3, 0.5});
  cadfit::set_threads(threads);
  CHECK(a.inliers == b.inliers);
  CHECK(a.inlier_rmse == b.inlier_rmse);
  CHECK(sa.inlier_rate == sb.inlier_rate);
  CHECK(sa.inlier_rmse == sb.inlier_rmse);
  CHECK(da.mean == db.mean);
  CHECK(da.rmse == db.rmse);
  CHECK(ca.present == cb.present);
  CHECK(a.inliers > 0);
  CHECK(a.inliers < a.total);
}

TEST_CASE("metrics give the same bits under the Serial and OpenMP policies", "[metrics][threads]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  const cadfit::CloudD model = cadfit::sample_mesh_grid(box, 0.02);
  const cadfit::CloudD surface = cadfit::sample_mesh_random(box, 5000, 9);
  const cadfit::Similarity3d T = pose(0.4, {1, 0, 1}, {-1, 2, 0.5}, 0.8);
  Eigen::Matrix3Xd scan = posed(surface.points, T, 0.01, 10);
  const cadfit::KdTree<double> tree(model.points), scan_tree(scan);
  const cadfit::Serial serial;
  const cadfit::OpenMP three{3};
  const cadfit::CoverageOptions o{0.1, 0.02, 3, 0.5};
  const auto a = cadfit::inlier_score(scan, tree, T, 0.01, serial);
  const auto b = cadfit::inlier_score(scan, tree, T, 0.01, three);
  const auto sa = cadfit::symmetric_inlier_score(scan_tree, tree, T, 0.01, serial);
  const auto sb = cadfit::symmetric_inlier_score(scan_tree, tree, T, 0.01, three);
  const auto da = cadfit::nn_distance_stats(scan, tree, T, serial);
  const auto db = cadfit::nn_distance_stats(scan, tree, T, three);
  const auto ca = cadfit::cube_coverage(scan, tree, T, o, serial);
  const auto cb = cadfit::cube_coverage(scan, tree, T, o, three);
  CHECK(a.inliers == b.inliers);
  CHECK(a.inlier_rmse == b.inlier_rmse);
  CHECK(sa.inliers == sb.inliers);
  CHECK(sa.inlier_rate == sb.inlier_rate);
  CHECK(sa.inlier_rmse == sb.inlier_rmse);
  CHECK(da.mean == db.mean);
  CHECK(da.rmse == db.rmse);
  CHECK(da.max == db.max);
  CHECK(ca.present == cb.present);
  CHECK(ca.total == cb.total);
  CHECK(cadfit::nn_rmse(scan, tree, T, three) == da.rmse);
  CHECK(cadfit::inlier_rate(scan, tree, T, 0.01, three) == a.inlier_rate);
  // The threaded coverage is also the brute-force one (5000 scan points: 20 blocks of 256).
  const cadfit::CoverageResult brute = brute_coverage(scan, model.points, T, o);
  CHECK(cb.present == brute.present);
  CHECK(cb.total == brute.total);
  CHECK(a.inliers > 0);
  CHECK(a.inliers < a.total);
  CHECK(cb.present > 0);
  // A non-finite point in a late block is reported under either policy.
  scan(1, 4321) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::cube_coverage(scan, tree, T, o, three), cadfit::Error);
  CHECK_THROWS_AS(cadfit::cube_coverage(scan, tree, T, o, serial), cadfit::Error);
  CHECK_THROWS_AS(cadfit::inlier_score(scan, tree, T, 0.01, three), cadfit::Error);
  CHECK_THROWS_AS(cadfit::nn_distance_stats(scan, tree, T, serial), cadfit::Error);
}
