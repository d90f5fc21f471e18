// ICP against other projects' tests on real data (../shared/data/ORACLES.md, sections A, H, J).
#include <cadfit/estimate/normals.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/io/io.hpp>

#include <fstream>
#include <random>
#include <sstream>

#include "support/bun_conf.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"

namespace {

using cadfit::Similarity3d;

/// PCL's getFitnessScore: mean over source points of the squared NN distance to the target.
double pcl_fitness(const Eigen::Matrix3Xd& source, const Similarity3d& T,
                   const Eigen::Matrix3Xd& target) {
  const cadfit::KdTree<double> tree(target);
  double sum = 0.0;
  for (Eigen::Index i = 0; i < source.cols(); ++i)
    sum += tree.nearest(T * Eigen::Vector3d(source.col(i))).squared_distance;
  return sum / static_cast<double>(source.cols());
}

/// bun.conf pose of one scan as scan → world (tests/support/bun_conf.hpp); fails the test when
/// the file has none.
Similarity3d bun_conf_pose(const std::filesystem::path& conf, const std::string& file) {
  const auto pose = cadfit_test::bun_conf_pose(conf, file);
  if (!pose) FAIL("no pose for " << file);
  return *pose;
}

}  // namespace

TEST_CASE("PCL A1: point-to-point ICP bun0 -> bun4 reaches PCL's matrix", "[icp][oracle]") {
  CADFIT_REQUIRE_DATA(bun0_path, "pcl/bun0.pcd");
  CADFIT_REQUIRE_DATA(bun4_path, "pcl/bun4.pcd");
  const auto bun0 = cadfit::read_cloud<double>(bun0_path);
  const auto bun4 = cadfit::read_cloud<double>(bun4_path);
  REQUIRE(bun0.size() == 397);
  cadfit::PointToPointIcp icp;
  icp.options.max_iterations = 50;
  icp.options.max_correspondence_distance = 0.05;
  const auto r = icp.align(bun0.points, bun4.points);
  Eigen::Matrix4d expected;
  expected << 0.8806, 0.036481, -0.4724, 0.03453, -0.02354, 0.9992, 0.03326, -0.001519, 0.4732,
      -0.01817, 0.8808, 0.04116, 0, 0, 0, 1;
  const Eigen::Matrix4d got = r.transform.matrix();
  INFO("got\n" << got << "\niterations " << r.iterations);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 4; ++j)
      CHECK(std::abs(got(i, j) - expected(i, j)) <= ((i == 0 && j == 1) ? 1e-2 : 1e-3));
  CHECK(got.row(3) == Eigen::RowVector4d(0, 0, 0, 1));
  CHECK(r.fitness == 1.0);  // every point of bun0 within 0.05 m: PCL keeps all 397
  CHECK(pcl_fitness(bun0.points, r.transform, bun4.points) < 5e-5);  // the CHECK value is 4.0e-5
}

TEST_CASE("PCL A2: ICP on bun0 translated by 0.2 m in z", "[icp][oracle]") {
  CADFIT_REQUIRE_DATA(bun0_path, "pcl/bun0.pcd");
  const auto bun0 = cadfit::read_cloud<double>(bun0_path);
  const Eigen::Matrix3Xd target = bun0.points.colwise() + Eigen::Vector3d(0, 0, 0.2);
  cadfit::PointToPointIcp icp;
  icp.options.max_iterations = 50;
  const auto r = icp.align(bun0.points, target);
  CHECK(r.converged);
  CHECK(pcl_fitness(bun0.points, r.transform, target) < 1e-6);
  const Eigen::Matrix4d m = r.transform.matrix();
  for (int k = 0; k < 3; ++k) CHECK(std::abs(m(k, k) - 1.0) < 2e-3);
  CHECK((r.transform.translation - Eigen::Vector3d(0, 0, 0.2)).cwiseAbs().maxCoeff() < 2e-3);
}

TEMPLATE_TEST_CASE("PCL A4: point-to-plane ICP bun0 -> bun4 with k = 10 normals", "[icp][oracle]",
                   float, double) {
  CADFIT_REQUIRE_DATA(bun0_path, "pcl/bun0.pcd");
  CADFIT_REQUIRE_DATA(bun4_path, "pcl/bun4.pcd");
  const auto bun0 = cadfit::read_cloud<TestType>(bun0_path);
  const auto bun4 = cadfit::read_cloud<TestType>(bun4_path);
  cadfit::PointToPlaneIcp icp;  // bun4 has no normals: estimated with k = 10
  icp.options.max_iterations = 50;
  icp.options.max_correspondence_distance = 0.05;
  const auto r = icp.align(bun0.points, bun4.points);
  CHECK(r.status != cadfit::Status::numerical_failure);
  CHECK(pcl_fitness(bun0.points.template cast<double>(), r.transform,
                    bun4.points.template cast<double>()) < 1e-3);
}

TEST_CASE("libpointmatcher H4: scale-ICP finds the 1.04 scale of car_cloud400_scaled",
          "[icp][oracle][scale][heavy]") {
  CADFIT_REQUIRE_DATA(reading_path, "libpointmatcher/car_cloud400.csv");
  CADFIT_REQUIRE_DATA(reference_path, "libpointmatcher/car_cloud400_scaled.csv");
  const auto reading = cadfit::read_cloud<double>(reading_path);
  const auto reference = cadfit::read_cloud<double>(reference_path);
  REQUIRE(reading.size() == 24989);
  REQUIRE(reference.size() == 24989);
  cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed, cadfit::OpenMP>
      sicp;
  sicp.estimator.bounds = {0.5, 2.0};
  sicp.rejector.overlap = 0.75;
  sicp.options.max_iterations = 150;
  const auto r = sicp.align(reading.points, reference.points);
  INFO("scale " << r.transform.scale << " iterations " << r.iterations);
  CHECK(std::abs(r.transform.scale - 1.04) < 1e-3);
  // The exact ground truth (ORACLES.md H4 CHECK): 1.04·Rz(0.2)·p + (2, 2, 2).
  CHECK(cadfit::rotation_distance(
            r.transform.rotation,
            Eigen::AngleAxisd(0.2, Eigen::Vector3d::UnitZ()).toRotationMatrix()) < 1e-3);
  CHECK((r.transform.translation - Eigen::Vector3d(2, 2, 2)).norm() < 0.05);
}

TEST_CASE("Stanford J: bun045 -> bun000 converges to the bun.conf ground truth", "[icp][oracle]") {
  CADFIT_REQUIRE_DATA(conf, "stanford_bunny/scans/bun.conf");
  CADFIT_REQUIRE_DATA(p000, "stanford_bunny/scans/bun000.ply");
  CADFIT_REQUIRE_DATA(p045, "stanford_bunny/scans/bun045.ply");
  const auto bun000 = cadfit::read_cloud<double>(p000);
  const auto bun045 = cadfit::read_cloud<double>(p045);
  // bun000 has the identity pose, so T_000_045 = pose(bun000)⁻¹ · pose(bun045).
  const Similarity3d truth =
      bun_conf_pose(conf, "bun000.ply").inverse() * bun_conf_pose(conf, "bun045.ply");
  Eigen::Matrix4d oracle;
  oracle << 0.826351, -0.010600, 0.563056, -0.052021, 0.004137, 0.999910, 0.012754, -0.000384,
      -0.563141, -0.008210, 0.826320, -0.010922, 0, 0, 0, 1;
  REQUIRE((truth.matrix() - oracle).cwiseAbs().maxCoeff() < 1e-5);
  // Start 6 degrees and 1 cm off the truth; trimmed ICP (the scans overlap partly).
  const Similarity3d start =
      Similarity3d::rigid(
          Eigen::AngleAxisd(0.1, Eigen::Vector3d(0.3, 1, 0.2).normalized()).toRotationMatrix(),
          Eigen::Vector3d(0.01, 0, 0)) *
      truth;
  cadfit::Icp<cadfit::PointToPlane, cadfit::KdTreeMatcher, cadfit::Trimmed, cadfit::OpenMP> icp;
  icp.rejector.overlap = 0.7;
  icp.options.max_correspondence_distance = 0.01;
  icp.options.max_iterations = 60;
  const auto r = icp.align(bun045.points, bun000.points, start);
  const double angle_deg =
      cadfit::rotation_distance(r.transform.rotation, truth.rotation) * 180.0 / 3.14159265358979;
  INFO("rotation error " << angle_deg << " deg, translation error "
                         << (r.transform.translation - truth.translation).norm());
  CHECK(angle_deg < 0.5);
  CHECK((r.transform.translation - truth.translation).norm() < 2e-3);
}

namespace {

struct BunnyPair {
  Eigen::Matrix3Xd bun000, bun045;
  Similarity3d truth;  // T_000_045
};

const BunnyPair* bunny_pair() {
  static const BunnyPair pair = [] {
    const auto dir = cadfit_test::data_path("stanford_bunny/scans");
    BunnyPair p;
    p.bun000 = cadfit::read_cloud<double>(dir / "bun000.ply").points;
    p.bun045 = cadfit::read_cloud<double>(dir / "bun045.ply").points;
    p.truth = bun_conf_pose(dir / "bun.conf", "bun000.ply").inverse() *
              bun_conf_pose(dir / "bun.conf", "bun045.ply");
    return p;
  }();
  return &pair;
}

/// Starts 10 degrees (random axis) and 1 cm (random direction) off the truth, seeded.
std::vector<Similarity3d> bunny_starts(const Similarity3d& truth, int count) {
  std::mt19937_64 rng(42);
  std::normal_distribution<double> g;
  std::vector<Similarity3d> starts;
  for (int k = 0; k < count; ++k) {
    const Eigen::Vector3d axis = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    const Eigen::Vector3d dir = Eigen::Vector3d(g(rng), g(rng), g(rng)).normalized();
    starts.push_back(
        Similarity3d::rigid(
            Eigen::AngleAxisd(10.0 * 3.14159265358979 / 180.0, axis).toRotationMatrix(),
            0.01 * dir) *
        truth);
  }
  return starts;
}

double degrees_between(const Eigen::Matrix3d& a, const Eigen::Matrix3d& b) {
  return cadfit::rotation_distance(a, b) * 180.0 / 3.14159265358979;
}

}  // namespace

TEST_CASE("Stanford J: point-to-plane, 10 deg / 1 cm off, gate 5 mm: every start ok, 0.2 deg",
          "[icp][oracle][convergence][heavy]") {
  CADFIT_REQUIRE_DATA(conf, "stanford_bunny/scans/bun.conf");
  const BunnyPair& bunny = *bunny_pair();
  cadfit::PointToPlaneIcp icp;  // default iteration budget and stopping test
  icp.options.max_correspondence_distance = 0.005;
  const auto target = icp.prepare(bunny.bun000);
  std::vector<Similarity3d> answers;
  for (const auto& start : bunny_starts(bunny.truth, 8)) {
    const auto r = icp.solve(bunny.bun045, target, start);
    const double deg = degrees_between(r.transform.rotation, bunny.truth.rotation);
    INFO("status " << cadfit::to_string(r.status) << " iterations " << r.iterations << " error "
                   << deg << " deg " << r.message);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(r.message.empty());
    CHECK(deg < 0.2);
    answers.push_back(r.transform);
  }
  // Every start ends on the same answer, to 1e-4 degrees (measured: 1.8e-5, the amplitude of
  // the alternation between two correspondence sets that the old absolute test could not stop).
  for (const auto& a : answers) CHECK(degrees_between(a.rotation, answers[0].rotation) < 1e-4);
}

TEST_CASE("Stanford J: Anderson acceleration, point-to-point and point-to-plane, 10 deg / 1 cm off",
          "[icp][oracle][anderson][heavy]") {
  CADFIT_REQUIRE_DATA(conf, "stanford_bunny/scans/bun.conf");
  const BunnyPair& bunny = *bunny_pair();
  // The first 3 of the starts above (each plain point-to-point solve to convergence takes about
  // 80 iterations; the 4th start, which first slides 3 degrees further away, still moves at 50
  // accelerated iterations: 0.32 degrees, not_converged; measured, see bench_icp).
  const auto starts = bunny_starts(bunny.truth, 3);
  cadfit::PointToPointIcp p2p;  // default budget (50) and stopping test
  p2p.options.max_correspondence_distance = 0.005;
  auto p2p_fast = p2p;
  p2p_fast.options.anderson.enabled = true;
  auto p2p_long = p2p;  // plain ICP needs more than its default budget here
  p2p_long.options.max_iterations = 300;
  const auto target = p2p.prepare(bunny.bun000);
  for (const auto& start : starts) {
    const auto plain = p2p_long.solve(bunny.bun045, target, start);
    const auto fast = p2p_fast.solve(bunny.bun045, target, start);
    const double deg_plain = degrees_between(plain.transform.rotation, bunny.truth.rotation);
    const double deg_fast = degrees_between(fast.transform.rotation, bunny.truth.rotation);
    INFO("plain: " << plain.iterations << " iterations, " << deg_plain << " deg; anderson: "
                   << fast.iterations << " iterations, " << deg_fast << " deg " << fast.message);
    CHECK(plain.status == cadfit::Status::ok);
    CHECK(plain.iterations > 50);  // what made plain point-to-point report not_converged
    CHECK(fast.status == cadfit::Status::ok);
    CHECK(fast.iterations <= p2p.options.max_iterations);
    CHECK(fast.iterations < plain.iterations);
    CHECK(deg_fast < 0.6);
    CHECK(degrees_between(fast.transform.rotation, plain.transform.rotation) < 0.01);
  }
  // Point-to-plane converges in about 10 plain iterations; acceleration keeps the accuracy (it
  // costs 1 to 5 more iterations here: some accelerated iterates are rejected by the safeguard,
  // which is why it is off by default).
  cadfit::PointToPlaneIcp p2l;
  p2l.options.max_correspondence_distance = 0.005;
  p2l.options.anderson.enabled = true;
  const auto plane_target = p2l.prepare(bunny.bun000);
  for (const auto& start : starts) {
    const auto r = p2l.solve(bunny.bun045, plane_target, start);
    INFO(r.iterations << " iterations " << r.message);
    CHECK(r.status == cadfit::Status::ok);
    CHECK(degrees_between(r.transform.rotation, bunny.truth.rotation) < 0.2);
  }
}
