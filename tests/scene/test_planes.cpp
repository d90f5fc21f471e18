// Plane extraction (cadfit/scene/planes.hpp) against the simulated office's ground truth and
// against synthetic planes with closed-form answers.
#include <cadfit/scene/planes.hpp>

#include <cmath>
#include <numbers>
#include <random>
#include <vector>

#include "office_fixture.hpp"
#include "support/catch.hpp"

using Eigen::Vector3d;
using scene_test::axis_angle_deg;
using scene_test::majority_object;

namespace {

/// The largest plane whose inliers mostly (≥ 95%) belong to object `id`, or -1.
long plane_of_object(const cadfit::PlaneSegmentation& seg, const std::vector<std::uint32_t>& ids,
                     std::size_t id, cadfit::PlaneOrientation o) {
  for (std::size_t i = 0; i < seg.planes.size(); ++i) {  // planes are sorted by size
    const auto [obj, share] = majority_object(seg.planes[i], ids);
    if (obj == id && share >= 0.95 && seg.planes[i].orientation == o) return static_cast<long>(i);
  }
  return -1;
}

/// Points on a w × h rectangle (spacing `step`) centred at c with in-plane axes a, b, plus
/// Gaussian noise σ along the normal.
Eigen::Matrix3Xd rectangle_points(const Vector3d& c, const Vector3d& a, const Vector3d& b, double w,
                                  double h, double step, double sigma, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> noise(0.0, sigma);
  const Vector3d n = a.cross(b).normalized();
  std::vector<Vector3d> pts;
  for (double x = -w / 2 + step / 2; x < w / 2; x += step)
    for (double y = -h / 2 + step / 2; y < h / 2; y += step)
      pts.push_back(c + x * a + y * b + noise(rng) * n);
  Eigen::Matrix3Xd m(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = pts[i];
  return m;
}

}  // namespace

// Tolerances (issue #8): normals within 2°, heights within 2 cm, areas within 15% of the truth.
TEST_CASE("office: floor, walls and every table top are found with the right geometry",
          "[scene][planes]") {
  const auto& f = scene_test::office();
  const auto& seg = f.seg;
  const auto& ids = f.scan.object_ids;
  const Vector3d up = Vector3d::UnitZ();

  // Floor = ground.
  const long floor = plane_of_object(seg, ids, 0, cadfit::PlaneOrientation::horizontal);
  REQUIRE(floor >= 0);
  REQUIRE(seg.ground.has_value());
  CHECK(*seg.ground == static_cast<std::size_t>(floor));
  const cadfit::Plane& fp = seg.planes[static_cast<std::size_t>(floor)];
  CHECK(axis_angle_deg(fp.normal, up) < 2.0);
  CHECK(fp.normal.z() > 0);
  CHECK(std::abs(fp.offset) < 0.02);
  CHECK(fp.height == Approx(0.0).margin(1e-9));
  CHECK(fp.area == Approx(8.0 * 6.0).epsilon(0.15));

  // Walls: y = 0, x = 8, y = 6, x = 0 (objects 1..4); normals face the room.
  const Vector3d inward[4] = {Vector3d::UnitY(), -Vector3d::UnitX(), -Vector3d::UnitY(),
                              Vector3d::UnitX()};
  const Vector3d on_wall[4] = {{4, 0, 1}, {8, 3, 1}, {4, 6, 1}, {0, 3, 1}};
  const double length[4] = {8, 6, 8, 6};
  for (std::size_t w = 0; w < 4; ++w) {
    INFO("wall " << w);
    const long i = plane_of_object(seg, ids, w + 1, cadfit::PlaneOrientation::vertical);
    REQUIRE(i >= 0);
    const cadfit::Plane& p = seg.planes[static_cast<std::size_t>(i)];
    CHECK(std::acos(std::min(1.0, p.normal.dot(inward[w]))) * 180 / std::numbers::pi < 2.0);
    CHECK(std::abs(p.distance(on_wall[w])) < 0.02);
    CHECK(p.area == Approx(length[w] * 2.7).epsilon(0.15));
    CHECK(p.height_max == Approx(2.7).margin(0.03));
  }

  // Table tops: desks (0.72 m, 1.4 × 0.7) and the conference table (0.74 m, 2.4 × 1.2).
  for (const auto& cls : {std::string("desk"), std::string("conference_table")}) {
    for (const auto obj : f.scene.objects_of(cls)) {
      INFO(cls << " object " << obj);
      const long i = plane_of_object(seg, ids, obj, cadfit::PlaneOrientation::horizontal);
      REQUIRE(i >= 0);
      const cadfit::Plane& p = seg.planes[static_cast<std::size_t>(i)];
      const cadfit::sim::TableSize size =
          cls == "desk" ? cadfit::sim::desk_size() : cadfit::sim::conference_table_size();
      CHECK(axis_angle_deg(p.normal, up) < 2.0);
      CHECK(p.height == Approx(size.height).margin(0.02));
      CHECK(p.area == Approx(size.length * size.width).epsilon(0.15));
      const double long_side = std::max(p.rectangle.extents(0), p.rectangle.extents(1));
      CHECK(long_side == Approx(size.length).margin(0.1));
      // Centre within 10 cm of the true top centre (parts of the top may be occluded).
      CHECK((p.rectangle.centre - f.scene.objects[obj].pose.translation).norm() < 0.1);
      CHECK(majority_object(p, ids).second > 0.99);
    }
  }

  // Chair seats at 0.45 m.
  for (const auto obj : f.scene.objects_of("chair")) {
    INFO("chair " << obj);
    const long i = plane_of_object(seg, ids, obj, cadfit::PlaneOrientation::horizontal);
    REQUIRE(i >= 0);
    CHECK(seg.planes[static_cast<std::size_t>(i)].height == Approx(0.45).margin(0.02));
  }

  // Labels agree with the inlier lists.
  REQUIRE(seg.labels.size() == f.scan.cloud.size());
  for (std::size_t i = 0; i < seg.planes.size(); ++i)
    for (const auto j : seg.planes[i].inliers)
      REQUIRE(seg.labels[j] == static_cast<std::int32_t>(i));
}

TEST_CASE("describe_plane: closed-form area, rectangle and orientation of a sampled rectangle",
          "[scene][planes]") {
  // A 2 × 1 m rectangle tilted by various angles about the x axis, yawed by 30°.
  const double yaw = 30.0 * std::numbers::pi / 180.0;
  for (const double tilt_deg : {0.0, 5.0, 30.0, 60.0, 85.0, 90.0}) {
    INFO("tilt " << tilt_deg);
    const double tilt = tilt_deg * std::numbers::pi / 180.0;
    const Eigen::Matrix3d R =
        (Eigen::AngleAxisd(yaw, Vector3d::UnitZ()) * Eigen::AngleAxisd(tilt, Vector3d::UnitX()))
            .toRotationMatrix();
    const Vector3d c(1.0, -2.0, 0.5);
    const Eigen::Matrix3Xd pts = rectangle_points(c, R.col(0), R.col(1), 2.0, 1.0, 0.01, 0.0, 1);
    std::vector<std::uint32_t> idx(static_cast<std::size_t>(pts.cols()));
    for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = static_cast<std::uint32_t>(i);
    const cadfit::Plane p = cadfit::describe_plane(pts, std::span<const std::uint32_t>(idx),
                                                   Vector3d::UnitZ(), 0.05, 2, 10.0, c + R.col(2));
    CHECK(axis_angle_deg(p.normal, R.col(2)) < 1e-6);
    CHECK(std::abs(p.distance(c)) < 1e-9);
    CHECK(p.rms < 1e-6);
    CHECK(p.area == Approx(2.0).epsilon(0.03));  // a staircase outline on a yawed grid
    CHECK(axis_angle_deg(p.rectangle.major_axis, R.col(0)) < 0.5);
    CHECK(p.rectangle.extents(0) == Approx(1.99).margin(0.005));
    CHECK(p.rectangle.extents(1) == Approx(0.99).margin(0.005));
    CHECK((p.rectangle.centre - c).norm() < 1e-9);
    const auto expected = tilt_deg <= 10.0   ? cadfit::PlaneOrientation::horizontal
                          : tilt_deg >= 80.0 ? cadfit::PlaneOrientation::vertical
                                             : cadfit::PlaneOrientation::other;
    CHECK(p.orientation == expected);
    if (expected != cadfit::PlaneOrientation::vertical) CHECK(p.normal.z() > 0);
  }
}

TEST_CASE("region growing separates coplanar disconnected and parallel stacked patches",
          "[scene][planes]") {
  // Two coplanar 1 × 1 squares 0.5 m apart at z = 0.7, a third below at z = 0.3 overlapping the
  // first, and a 4 × 4 floor at z = 0.
  const Vector3d ex = Vector3d::UnitX(), ey = Vector3d::UnitY();
  std::vector<Eigen::Matrix3Xd> parts = {
      rectangle_points({0, 0, 0}, ex, ey, 4.0, 4.0, 0.02, 0.003, 1),
      rectangle_points({-0.75, 0, 0.7}, ex, ey, 1.0, 1.0, 0.02, 0.003, 2),
      rectangle_points({0.75, 0, 0.7}, ex, ey, 1.0, 1.0, 0.02, 0.003, 3),
      rectangle_points({-0.75, 0, 0.3}, ex, ey, 1.0, 0.8, 0.02, 0.003, 4)};
  Eigen::Index total = 0;
  for (const auto& p : parts) total += p.cols();
  Eigen::Matrix3Xd cloud(3, total);
  Eigen::Index at = 0;
  std::vector<int> truth;
  for (std::size_t k = 0; k < parts.size(); ++k) {
    cloud.middleCols(at, parts[k].cols()) = parts[k];
    at += parts[k].cols();
    truth.insert(truth.end(), static_cast<std::size_t>(parts[k].cols()), static_cast<int>(k));
  }
  const cadfit::PlaneSegmentation seg = cadfit::extract_planes(cloud);
  REQUIRE(seg.planes.size() == 4);
  REQUIRE(seg.ground == std::optional<std::size_t>(0));
  // Each plane holds exactly one part, nearly all of it.
  std::vector<int> seen(4, 0);
  for (const auto& p : seg.planes) {
    const int part = truth[p.inliers.front()];
    for (const auto i : p.inliers) REQUIRE(truth[i] == part);
    CHECK(static_cast<double>(p.inliers.size()) >
          0.97 * static_cast<double>(parts[static_cast<std::size_t>(part)].cols()));
    ++seen[static_cast<std::size_t>(part)];
    const double expected_height = part == 0 ? 0.0 : part == 3 ? 0.3 : 0.7;
    CHECK(p.height == Approx(expected_height).margin(0.005));
    CHECK(p.height_min <= p.height + 1e-12);
    CHECK(p.height_max >= p.height - 1e-12);
    CHECK(p.orientation == cadfit::PlaneOrientation::horizontal);
  }
  CHECK(seen == std::vector<int>{1, 1, 1, 1});
  CHECK(seg.planes[0].area == Approx(16.0).epsilon(0.03));

  // Deterministic: the same input gives the same output, in float as in double.
  const cadfit::PlaneSegmentation again = cadfit::extract_planes(cloud);
  CHECK(again.labels == seg.labels);
  const Eigen::Matrix3Xf cloud_f = cloud.cast<float>();
  const cadfit::PlaneSegmentation seg_f = cadfit::extract_planes(cloud_f);
  CHECK(seg_f.planes.size() == 4);
}

TEST_CASE("the up option: a cloud with y up gives the same planes and heights", "[scene][planes]") {
  const auto& f = scene_test::office();
  // Rotate the office so that its up (z) becomes +y: (x, y, z) -> (x, z, -y).
  Eigen::Matrix3d R;
  R << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  const Eigen::Matrix3Xd rotated = R * f.scan.cloud.points;
  cadfit::PlaneExtractionOptions opt;
  opt.up = cadfit::Axis::y;
  const cadfit::PlaneSegmentation seg = cadfit::extract_planes(rotated, opt);
  REQUIRE(seg.ground.has_value());
  CHECK(seg.up == Vector3d::UnitY());
  CHECK(axis_angle_deg(seg.planes[*seg.ground].normal, Vector3d::UnitY()) < 2.0);
  // The same large planes at the same heights as the z-up extraction (a rotation changes the
  // coordinates' rounding only, so an occasional tie among seeds may break differently).
  for (std::size_t i = 0; i < 20; ++i) {
    const cadfit::Plane& ref = f.seg.planes[i];
    bool found = false;
    for (const auto& p : seg.planes) {
      if (p.orientation != ref.orientation) continue;
      const double n = static_cast<double>(ref.inliers.size());
      if (std::abs(static_cast<double>(p.inliers.size()) - n) <= 0.02 * n &&
          std::abs(p.height - ref.height) < 0.01 && std::abs(p.area - ref.area) <= 0.02 * ref.area)
        found = true;
    }
    INFO("plane " << i << " height " << ref.height << " n " << ref.inliers.size() << " area "
                  << ref.area);
    for (const auto& p : seg.planes)
      if (std::abs(p.height - ref.height) < 0.02)
        UNSCOPED_INFO("candidate n " << p.inliers.size() << " area " << p.area);
    CHECK(found);
  }
}

TEST_CASE("extract_planes rejects bad input", "[scene][planes]") {
  CHECK_THROWS_AS(cadfit::extract_planes(Eigen::Matrix3Xd(3, 0)), cadfit::Error);
  Eigen::Matrix3Xd pts = Eigen::Matrix3Xd::Random(3, 50);
  cadfit::PlaneExtractionOptions opt;
  opt.normal_neighbors = 2;
  CHECK_THROWS_AS(cadfit::extract_planes(pts, opt), cadfit::Error);
  opt = {};
  opt.max_plane_distance = 0;
  CHECK_THROWS_AS(cadfit::extract_planes(pts, opt), cadfit::Error);
  pts(1, 7) = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::extract_planes(pts), cadfit::Error);
  const std::vector<std::uint32_t> two = {0, 1};
  CHECK_THROWS_AS(
      cadfit::describe_plane(pts, std::span<const std::uint32_t>(two), Vector3d::UnitZ()),
      cadfit::Error);
}

// A depth camera at the origin looking along +z sees a plane tilted 60° from the image plane,
// 4 m away, sampled every 5 mm; its depth is quantised in steps q(z) = 2.85e-3·z² (the Kinect's
// disparity step: 4.6 cm here). With the fixed 2 cm threshold the plane falls apart into slabs,
// each looking like a plane facing the camera; with the range noise model and merging most of it
// is one plane with the true normal (measured: 11 planes → 4, the largest with 62% of the points,
// normal within 0.3°).
TEST_CASE("depth-quantisation slabs merge into one plane under the noise model",
          "[scene][planes][noise]") {
  const Vector3d n = Vector3d(0.0, -std::cos(30.0 * std::numbers::pi / 180.0),
                              -std::sin(30.0 * std::numbers::pi / 180.0))
                         .normalized();
  const Vector3d c(0.0, 0.8, 4.0);
  const Vector3d a = Vector3d::UnitX(), b = n.cross(a).normalized();
  std::vector<Vector3d> pts;
  for (double u = -0.6; u <= 0.6; u += 0.005)
    for (double v = -0.5; v <= 0.5; v += 0.005) {
      const Vector3d p = c + u * a + v * b;
      const double q = 2.85e-3 * p.z() * p.z();
      const double z = q * std::round(p.z() / q);
      pts.push_back(p * (z / p.z()));  // moved along its ray to the quantised depth
    }
  Eigen::Matrix3Xd P(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) P.col(static_cast<Eigen::Index>(i)) = pts[i];
  cadfit::PlaneExtractionOptions fixed;
  fixed.merge_coplanar = false;
  const auto slabs = cadfit::extract_planes(P, fixed);
  CHECK(slabs.planes.size() >= 8);
  cadfit::PlaneExtractionOptions noisy;
  noisy.range_noise_per_m2 = 0.0015;
  noisy.sensor = Vector3d::Zero();
  const auto merged = cadfit::extract_planes(P, noisy);
  REQUIRE(!merged.planes.empty());
  CHECK(2 * merged.planes.size() <= slabs.planes.size());
  CHECK(merged.planes[0].inliers.size() > 0.5 * static_cast<double>(pts.size()));
  CHECK(axis_angle_deg(merged.planes[0].normal, n) < 1.0);
  // Bad noise options are named.
  noisy.range_noise_per_m2 = -1.0;
  CHECK_THROWS_AS(cadfit::extract_planes(P, noisy), cadfit::Error);
}
