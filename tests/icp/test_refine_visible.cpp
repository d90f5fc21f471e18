// refine_visible against a reference written from its definition (every round: the visible
// samples, brute-force nearest pairs both ways, the trimmed sets, one bounded Umeyama step), on a
// partial view of an ellipsoid; and against the truth the view was made from.
#include <cadfit/icp/refine_visible.hpp>
#include <cadfit/mesh/sample.hpp>
#include <cadfit/search/cell_index.hpp>

#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <utility>
#include <vector>

#include "support/catch.hpp"
#include "support/meshes.hpp"
#include "support/random.hpp"

namespace {

/// An ellipsoid of semi-axes 40, 25, 60 (model units, say millimetres).
cadfit::TriangleMeshD refine_ellipsoid() {
  return cadfit_test::make_uv_mesh<double>(24, 32, [](double th, double ph) {
    return Eigen::Vector3d(40 * std::sin(th) * std::cos(ph), 25 * std::sin(th) * std::sin(ph),
                           60 * std::cos(th));
  });
}

/// Brute-force nearest column of `pts` to `q`: index and squared distance (summed x, y, z).
std::pair<Eigen::Index, double> refine_brute_nearest(const Eigen::Matrix3Xd& pts,
                                                     const Eigen::Vector3d& q) {
  Eigen::Index best = 0;
  double best_d = std::numeric_limits<double>::infinity();
  for (Eigen::Index j = 0; j < pts.cols(); ++j) {
    double d = 0.0;
    for (int k = 0; k < 3; ++k) d += (q(k) - pts(k, j)) * (q(k) - pts(k, j));
    if (d < best_d) best = j, best_d = d;
  }
  return {best, best_d};
}

/// The refinement as its comment defines it, by brute force (no kd-tree, no warm start).
cadfit::VisibleRefinement refine_reference(const Eigen::Matrix3Xd& q, const cadfit::CloudD& s,
                                           const cadfit::Similarity3d& T0,
                                           const cadfit::VisibleRefineOptions& o) {
  cadfit::VisibleRefinement out;
  cadfit::Similarity3d T = T0;
  const double extent = (q.rowwise().maxCoeff() - q.rowwise().minCoeff()).norm();
  const Eigen::Vector3d centre = q.rowwise().mean();
  for (int it = 0; it < o.max_iterations; ++it) {
    std::vector<Eigen::Vector3d> vis_list;
    for (Eigen::Index j = 0; j < s.points.cols(); ++j) {
      const Eigen::Vector3d p = T.scale * T.rotation * s.points.col(j) + T.translation;
      if (-(T.rotation * s.normals.col(j)).dot(p) > o.min_facing * p.norm()) vis_list.push_back(p);
    }
    out.visible = vis_list.size();
    if (vis_list.size() < 3) break;
    Eigen::Matrix3Xd vis(3, static_cast<Eigen::Index>(vis_list.size()));
    for (std::size_t c = 0; c < vis_list.size(); ++c)
      vis.col(static_cast<Eigen::Index>(c)) = vis_list[c];
    // (distance, source column, target column) for each direction.
    std::vector<std::pair<double, std::pair<Eigen::Index, Eigen::Index>>> a, b;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      const auto nb = refine_brute_nearest(vis, q.col(i));
      a.push_back({nb.second, {nb.first, i}});
    }
    for (Eigen::Index c = 0; c < vis.cols(); ++c) {
      const auto nb = refine_brute_nearest(q, vis.col(c));
      b.push_back({nb.second, {c, nb.first}});
    }
    const auto kept = [](auto& pairs, double fraction) {
      std::sort(pairs.begin(), pairs.end());
      const auto k = std::max<std::size_t>(
          1, static_cast<std::size_t>(std::ceil(fraction * static_cast<double>(pairs.size()))));
      pairs.resize(std::min(k, pairs.size()));
    };
    kept(a, o.scan_keep);
    kept(b, o.model_keep);
    cadfit::CorrespondenceSums sums(centre, centre);
    double sq = 0.0;
    for (const auto& p : a)
      sums.add(vis.col(p.second.first), q.col(p.second.second)), sq += p.first;
    for (const auto& p : b)
      sums.add(vis.col(p.second.first), q.col(p.second.second)), sq += p.first;
    out.rmse = std::sqrt(sq / static_cast<double>(a.size() + b.size()));
    const cadfit::Similarity3d delta =
        cadfit::umeyama(sums, cadfit::ScaleBounds{o.scale.lo / T.scale, o.scale.hi / T.scale});
    T = delta * T;
    out.iterations = it + 1;
    const double move =
        (delta.scale * delta.rotation - Eigen::Matrix3d::Identity()).norm() * extent +
        (delta * centre - centre).norm();
    if (move <= o.epsilon * extent) {
      out.converged = true;
      break;
    }
  }
  out.T_camera_model = T;
  return out;
}

/// A partial view: the camera-facing samples of a denser sampling at `truth`, 0.5 mm noise.
Eigen::Matrix3Xd refine_view(const cadfit::TriangleMeshD& mesh, const cadfit::Similarity3d& truth,
                             std::mt19937_64& rng) {
  const cadfit::CloudD dense = cadfit::sample_mesh_grid(mesh, 2.0);
  std::vector<Eigen::Vector3d> pts;
  for (Eigen::Index j = 0; j < dense.points.cols(); ++j) {
    const Eigen::Vector3d p = truth * Eigen::Vector3d(dense.points.col(j));
    if (-(truth.rotation * dense.normals.col(j)).dot(p) > 0.2 * p.norm())
      pts.push_back(p + 0.0005 * Eigen::Vector3d(cadfit_test::gaussian(rng),
                                                 cadfit_test::gaussian(rng),
                                                 cadfit_test::gaussian(rng)));
  }
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = pts[i];
  return out;
}

}  // namespace

// [heavy]: the brute-force reference is O(N·M) a round (4.9 s in Release, 81 s of CPU under
// Clang's ASan+UBSan); the sanitizer build keeps the size check below and pipeline_rgbd's fits.
TEST_CASE("refine_visible equals its brute-force definition and moves toward the truth",
          "[icp][refine_visible][heavy]") {
  std::mt19937_64 rng(5);
  const cadfit::TriangleMeshD mesh = refine_ellipsoid();
  const cadfit::CloudD samples = cadfit::sample_mesh_grid(mesh, 6.0);
  REQUIRE(samples.has_normals());
  cadfit::Similarity3d truth;
  truth.rotation = cadfit_test::uniform_rotation(rng);
  truth.translation = Eigen::Vector3d(0.03, -0.02, 0.6);
  truth.scale = 0.001;  // millimetres seen in metres
  const Eigen::Matrix3Xd scan = refine_view(mesh, truth, rng);
  REQUIRE(scan.cols() > 200);
  const cadfit::KdTree<double> scan_tree(scan);
  const cadfit::KdTree<double> samples_tree(samples.points);
  for (int trial = 0; trial < 3; ++trial) {
    cadfit::Similarity3d start = truth;
    start.rotation = cadfit_test::random_rotation(rng, 0.12) * truth.rotation;
    start.translation += 0.006 * cadfit_test::random_unit(rng);
    start.scale *= 1.0 + 0.08 * (trial - 1);
    cadfit::VisibleRefineOptions o;
    o.scale = {0.5 * truth.scale, 2.0 * truth.scale};
    o.max_iterations = 60;
    o.model_keep = trial == 2 ? 0.7 : 1.0;
    INFO("trial " << trial);
    const auto ref = refine_reference(scan, samples, start, o);
    const auto got = cadfit::refine_visible(scan, scan_tree, samples, samples_tree, start, o);
    const auto own = cadfit::refine_visible(scan, scan_tree, samples, start, o);  // builds its tree
    CHECK(got.iterations == ref.iterations);
    CHECK(got.visible == ref.visible);
    CHECK(got.converged == ref.converged);
    CHECK(std::abs(got.rmse - ref.rmse) <= 1e-12);
    CHECK((got.T_camera_model.rotation - ref.T_camera_model.rotation).norm() <= 1e-10);
    CHECK((got.T_camera_model.translation - ref.T_camera_model.translation).norm() <= 1e-12);
    CHECK(std::abs(got.T_camera_model.scale / ref.T_camera_model.scale - 1) <= 1e-10);
    CHECK(own.T_camera_model.rotation == got.T_camera_model.rotation);
    CHECK(own.T_camera_model.translation == got.T_camera_model.translation);
    CHECK(own.T_camera_model.scale == got.T_camera_model.scale);
    // Closer to the truth than the start: the centre of the model and its scale.
    const Eigen::Vector3d c_true = truth * Eigen::Vector3d::Zero();
    CHECK((got.T_camera_model * Eigen::Vector3d::Zero() - c_true).norm() <
          (start * Eigen::Vector3d::Zero() - c_true).norm());
    CHECK(std::abs(got.T_camera_model.scale / truth.scale - 1) <= 0.03);
  }
}

TEST_CASE("refine_visible refuses a samples tree of another size", "[icp][refine_visible]") {
  const cadfit::TriangleMeshD mesh = refine_ellipsoid();
  const cadfit::CloudD samples = cadfit::sample_mesh_grid(mesh, 6.0);
  cadfit::Similarity3d pose;
  pose.translation = Eigen::Vector3d(0, 0, 0.6);
  pose.scale = 0.001;
  std::mt19937_64 rng(2);
  const Eigen::Matrix3Xd scan = refine_view(mesh, pose, rng);
  const cadfit::KdTree<double> scan_tree(scan);
  const cadfit::KdTree<double> short_tree(Eigen::Matrix3Xd(samples.points.leftCols(10)));
  CHECK_THROWS_AS(cadfit::refine_visible(scan, scan_tree, samples, short_tree, pose),
                  cadfit::Error);
  const cadfit::KdTree<double> other_scan(Eigen::Matrix3Xd(scan.leftCols(20)));
  CHECK_THROWS_AS(cadfit::refine_visible(scan, other_scan, samples, pose), cadfit::Error);
}

TEST_CASE(
    "refine_visible through cell indexes of the samples and the scan: the kd-tree's refinement",
    "[icp][refine_visible]") {
  std::mt19937_64 rng(8);
  const cadfit::TriangleMeshD mesh = refine_ellipsoid();
  const cadfit::CloudD samples = cadfit::sample_mesh_grid(mesh, 6.0);
  cadfit::Similarity3d truth;
  truth.rotation = cadfit_test::uniform_rotation(rng);
  truth.translation = Eigen::Vector3d(-0.02, 0.01, 0.55);
  truth.scale = 0.001;
  const Eigen::Matrix3Xd scan = refine_view(mesh, truth, rng);
  const cadfit::KdTree<double> scan_tree(scan);
  const cadfit::CellIndex<double> scan_cells(scan);
  auto samples_tree = std::make_shared<const cadfit::KdTree<double>>(samples.points);
  const cadfit::CellIndex<double> cells(samples_tree);
  for (int trial = 0; trial < 2; ++trial) {
    cadfit::Similarity3d start = truth;
    start.rotation = cadfit_test::random_rotation(rng, 0.1) * truth.rotation;
    start.translation += 0.005 * cadfit_test::random_unit(rng);
    start.scale *= trial ? 1.06 : 0.95;
    cadfit::VisibleRefineOptions o;
    o.scale = {0.5 * truth.scale, 2.0 * truth.scale};
    o.max_iterations = 25;
    o.model_keep = trial ? 0.7 : 1.0;
    const auto kd = cadfit::refine_visible(scan, scan_tree, samples, *samples_tree, start, o);
    // the samples through their cell index; then the scan through its own as well
    for (const bool both : {false, true}) {
      const auto got = both ? cadfit::refine_visible(scan, scan_cells, samples, cells, start, o)
                            : cadfit::refine_visible(scan, scan_tree, samples, cells, start, o);
      CHECK(got.iterations == kd.iterations);
      CHECK(got.visible == kd.visible);
      CHECK(got.rmse == kd.rmse);
      CHECK(got.T_camera_model.rotation == kd.T_camera_model.rotation);
      CHECK(got.T_camera_model.translation == kd.T_camera_model.translation);
      CHECK(got.T_camera_model.scale == kd.T_camera_model.scale);
    }
  }
}
