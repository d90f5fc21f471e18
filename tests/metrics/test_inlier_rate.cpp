// Inlier rate / symmetric inlier rate / distance statistics against brute force and closed forms.
#include <algorithm>
#include <cmath>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/metrics/inlier_rate.hpp"
#include "support/catch.hpp"

namespace {

cadfit::Similarity3d random_pose(std::mt19937_64& rng, double scale) {
  std::normal_distribution<double> g;
  cadfit::Similarity3d T;
  T.rotation = Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
  T.translation = Eigen::Vector3d(g(rng), g(rng), g(rng));
  T.scale = scale;
  return T;
}

/// Plane grid z = 0, nx × ny points at spacing h (model frame).
Eigen::Matrix3Xd plane_grid(int nx, int ny, double h) {
  Eigen::Matrix3Xd p(3, nx * ny);
  for (int i = 0; i < nx; ++i)
    for (int j = 0; j < ny; ++j) p.col(i * ny + j) = Eigen::Vector3d(i * h, j * h, 0);
  return p;
}

}  // namespace

TEMPLATE_TEST_CASE("inlier_score matches brute force on random data with scale", "[metrics]", float,
                   double) {
  using S = TestType;
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1);
  Eigen::Matrix<S, 3, Eigen::Dynamic> model(3, 500);
  for (int i = 0; i < 500; ++i) model.col(i) = Eigen::Vector3d(u(rng), u(rng), u(rng)).cast<S>();
  const cadfit::Similarity3d T = random_pose(rng, 2.5);
  // Scan: half near the posed model, half random, in the scan frame.
  Eigen::Matrix<S, 3, Eigen::Dynamic> scan(3, 400);
  for (int i = 0; i < 400; ++i) {
    const Eigen::Vector3d base =
        i % 2 ? (T * model.col(i).template cast<double>()).eval()
              : (T.translation + 2.5 * Eigen::Vector3d(u(rng), u(rng), u(rng))).eval();
    scan.col(i) = (base + 0.05 * Eigen::Vector3d(u(rng), u(rng), u(rng))).cast<S>();
  }
  const cadfit::KdTree<S> tree(model);
  for (const double eps : {0.02, 0.06, 0.2}) {
    std::size_t inliers = 0;
    double sum_sq = 0, sum = 0, sum_all_sq = 0, max = 0;
    for (int i = 0; i < 400; ++i) {
      double best = 1e18;
      for (int j = 0; j < 500; ++j)
        best = std::min(
            best, (scan.col(i).template cast<double>() - T * model.col(j).template cast<double>())
                      .norm());
      if (best <= eps) {
        ++inliers;
        sum_sq += best * best;
      }
      sum += best;
      sum_all_sq += best * best;
      max = std::max(max, best);
    }
    const cadfit::InlierScore r = cadfit::inlier_score(scan, tree, T, eps);
    const double tol = std::is_same_v<S, float> ? 1e-4 : 1e-9;
    CHECK(r.total == 400);
    CHECK(r.inliers == inliers);
    CHECK(r.inlier_rate == Approx(static_cast<double>(inliers) / 400.0));
    CHECK(r.inlier_rmse == Approx(inliers ? std::sqrt(sum_sq / inliers) : 0.0).epsilon(tol));
    CHECK(cadfit::inlier_rate(scan, tree, T, eps) == r.inlier_rate);
    const cadfit::DistanceStats st = cadfit::nn_distance_stats(scan, tree, T);
    CHECK(st.count == 400);
    CHECK(st.mean == Approx(sum / 400).epsilon(tol));
    CHECK(st.rmse == Approx(std::sqrt(sum_all_sq / 400)).epsilon(tol));
    CHECK(st.max == Approx(max).epsilon(tol));
    CHECK(cadfit::mean_nn_distance(scan, tree, T) == st.mean);
    CHECK(cadfit::nn_rmse(scan, tree, T) == st.rmse);
  }
}

TEST_CASE("inlier_score measures distances in the scan frame (scale)", "[metrics]") {
  const double h = 0.1, s = 3.0, offset = 0.05;  // offset in the scan frame
  const Eigen::Matrix3Xd model = plane_grid(20, 20, h);
  const cadfit::KdTree<double> tree(model);
  std::mt19937_64 rng(9);
  cadfit::Similarity3d T = random_pose(rng, s);
  // Scan = the posed grid points pushed off the plane by `offset` along its scan-frame normal.
  const Eigen::Vector3d normal = T.rotation.col(2);
  Eigen::Matrix3Xd scan(3, model.cols());
  for (Eigen::Index i = 0; i < model.cols(); ++i)
    scan.col(i) = T * Eigen::Vector3d(model.col(i)) + offset * normal;
  // In the model frame the offset is offset/s = 0.0167; a scale-blind test would count every
  // point at eps = 0.03. In the scan frame all points are 0.05 away.
  const cadfit::InlierScore none = cadfit::inlier_score(scan, tree, T, 0.03);
  CHECK(none.inliers == 0);
  CHECK(none.inlier_rmse == 0.0);
  const cadfit::InlierScore all = cadfit::inlier_score(scan, tree, T, 0.06);
  CHECK(all.inliers == all.total);
  CHECK(all.inlier_rate == 1.0);
  CHECK(all.inlier_rmse == Approx(offset).epsilon(1e-9));
  CHECK(cadfit::mean_nn_distance(scan, tree, T) == Approx(offset).epsilon(1e-9));
}

TEST_CASE("symmetric_inlier_score averages both directions", "[metrics]") {
  const double h = 0.1, s = 0.5;
  const Eigen::Matrix3Xd model = plane_grid(20, 20, h);
  std::mt19937_64 rng(2);
  const cadfit::Similarity3d T = random_pose(rng, s);
  // The scan sees exactly the posed model points with x < 10h: half the model.
  std::vector<Eigen::Vector3d> scan;
  for (Eigen::Index i = 0; i < model.cols(); ++i)
    if (model(0, i) < 10 * h - 1e-9) scan.push_back(T * Eigen::Vector3d(model.col(i)));
  REQUIRE(scan.size() == 200);
  const cadfit::KdTree<double> model_tree(model), scan_tree(scan);
  const double eps = 0.5 * h * s;  // the unseen model points are ≥ h·s from the scan
  const cadfit::InlierScore r = cadfit::symmetric_inlier_score(scan_tree, model_tree, T, eps);
  CHECK(r.inlier_rate == Approx(0.5 * (1.0 + 0.5)));
  CHECK(r.inliers == 200 + 200);
  CHECK(r.total == 200 + 400);
  CHECK(r.inlier_rmse < 1e-12);
  // The one-directional rate is 1: the scan lies on the model.
  CHECK(cadfit::inlier_rate(scan, model_tree, T, eps) == 1.0);
}

TEST_CASE("inlier metrics reject bad input", "[metrics]") {
  const Eigen::Matrix3Xd model = plane_grid(3, 3, 1.0);
  const cadfit::KdTree<double> tree(model);
  const Eigen::Matrix3Xd empty(3, 0);
  const cadfit::Similarity3d I;
  CHECK_THROWS_AS(cadfit::inlier_score(empty, tree, I, 0.1), cadfit::Error);
  CHECK_THROWS_AS(cadfit::inlier_score(model, tree, I, 0.0), cadfit::Error);
  cadfit::Similarity3d bad;
  bad.scale = 0.0;
  CHECK_THROWS_AS(cadfit::inlier_score(model, tree, bad, 0.1), cadfit::Error);
  Eigen::Matrix3Xd nan = model;
  nan(1, 4) = std::nan("");
  CHECK_THROWS_AS(cadfit::nn_distance_stats(nan, tree, I), cadfit::Error);
}
