// Tests of the simulated office (cadfit/sim/office.hpp): procedural meshes, the BVH ray caster
// against analytic distances and brute force, and the simulated laser scanner.
#include <cadfit/sim/office.hpp>

#include <cmath>
#include <cstdint>
#include <limits>
#include <map>
#include <random>

#include "support/catch.hpp"

using cadfit::TriangleMeshD;
using Eigen::Vector3d;
namespace sim = cadfit::sim;

namespace {

/// Signed volume by the divergence theorem: positive for a closed mesh with outward normals.
double signed_volume(const TriangleMeshD& m) {
  double v = 0;
  for (std::size_t f = 0; f < m.triangle_count(); ++f)
    v += m.corner(f, 0).dot(m.corner(f, 1).cross(m.corner(f, 2))) / 6.0;
  return v;
}

/// Independent ray–triangle test: intersect the supporting plane, then test the barycentric
/// coordinates by areas (not Möller–Trumbore).
double brute_force_distance(const TriangleMeshD& m, const Vector3d& o, const Vector3d& d) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t f = 0; f < m.triangle_count(); ++f) {
    const Vector3d a = m.corner(f, 0), b = m.corner(f, 1), c = m.corner(f, 2);
    const Vector3d n = (b - a).cross(c - a);
    const double denom = n.dot(d);
    if (std::abs(denom) < 1e-15) continue;
    const double t = n.dot(a - o) / denom;
    if (!(t > 1e-9)) continue;
    const Vector3d p = o + t * d;
    const double area = n.norm();
    const double s =
        (b - p).cross(c - p).norm() + (c - p).cross(a - p).norm() + (a - p).cross(b - p).norm();
    if (s <= area * (1 + 1e-9)) best = std::min(best, t);
  }
  return best;
}

}  // namespace

TEST_CASE("make_box is closed with outward normals and the right volume", "[sim]") {
  const Vector3d lo(-0.3, 1.0, 2.0), hi(0.5, 1.25, 2.7);
  const TriangleMeshD box = sim::make_box(lo, hi);
  REQUIRE(box.triangle_count() == 12);
  CHECK(signed_volume(box) == Approx(0.8 * 0.25 * 0.7).epsilon(1e-12));
  CHECK(box.surface_area() == Approx(2 * (0.8 * 0.25 + 0.8 * 0.7 + 0.25 * 0.7)).epsilon(1e-12));
  const Vector3d centre = (lo + hi) / 2;
  for (std::size_t f = 0; f < 12; ++f) {
    const Vector3d fc = (box.corner(f, 0) + box.corner(f, 1) + box.corner(f, 2)) / 3.0;
    CHECK(box.face_normal(f).dot(fc - centre) > 0.0);
  }
}

TEST_CASE("furniture meshes lie in their documented canonical frames", "[sim]") {
  const sim::TableSize ds = sim::desk_size();
  const TriangleMeshD desk = sim::make_table(ds);
  desk.validate();
  auto bb = desk.bounding_box();
  CHECK(bb.min().x() == Approx(-ds.length / 2));
  CHECK(bb.max().x() == Approx(ds.length / 2));
  CHECK(bb.min().y() == Approx(-ds.width / 2));
  CHECK(bb.max().z() == Approx(0.0).margin(1e-12));
  CHECK(bb.min().z() == Approx(-ds.height));
  // Top and four legs, all closed and outward: volume = top + 4 legs.
  const double legs = 4 * ds.leg_width * ds.leg_width * (ds.height - ds.top_thickness);
  CHECK(signed_volume(desk) ==
        Approx(ds.length * ds.width * ds.top_thickness + legs).epsilon(1e-9));

  const sim::TableSize cs = sim::conference_table_size();
  CHECK(cs.height == Approx(0.74));
  CHECK(cs.length * cs.width > 2.5 * ds.length * ds.width);

  const sim::ChairSize ch;
  const TriangleMeshD chair = sim::make_chair(ch);
  bb = chair.bounding_box();
  CHECK(bb.min().z() == Approx(-ch.seat_height));
  CHECK(bb.max().z() == Approx(ch.back_height));
  // The backrest stands at +y: every vertex above the seat has y near +seat_depth/2.
  for (Eigen::Index i = 0; i < chair.vertices.cols(); ++i)
    if (chair.vertices(2, i) > 1e-9)
      CHECK(chair.vertices(1, i) >= ch.seat_depth / 2 - ch.back_thickness - 1e-12);

  const sim::ShelfSize ss;
  const TriangleMeshD shelf = sim::make_shelf(ss);
  bb = shelf.bounding_box();
  CHECK(bb.min().z() == Approx(0.0).margin(1e-12));
  CHECK(bb.max().z() == Approx(ss.height));
  CHECK(bb.max().y() == Approx(ss.depth / 2));
  const auto tops = sim::shelf_board_tops(ss);
  REQUIRE(tops.size() == static_cast<std::size_t>(ss.boards));
  CHECK(tops.back() == Approx(ss.height));
  CHECK(tops.front() == Approx(ss.base_height + ss.board_thickness));

  CHECK_THROWS_AS(sim::make_table({1.0, 0.5, 0.7, 0.03, 0.3, 0.0}), cadfit::Error);
  sim::ShelfSize bad;
  bad.boards = 1;
  CHECK_THROWS_AS(sim::make_shelf(bad), cadfit::Error);
}

TEST_CASE("ray caster matches analytic distances to a plane and a box", "[sim][ray]") {
  // A large horizontal quad at z = 0 (two triangles) and a box above it.
  TriangleMeshD mesh = sim::make_box({-50, -50, -1}, {50, 50, 0});
  const sim::RayCaster floor(mesh);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int k = 0; k < 200; ++k) {
    const Vector3d o(u(rng) * 3, u(rng) * 3, 1.0 + 2.0 * (u(rng) + 1));
    Vector3d d(u(rng), u(rng), -1.0 - (u(rng) + 1));
    d.normalize();
    const auto hit = floor.intersect(o, d);
    REQUIRE(hit.triangle != std::numeric_limits<std::uint32_t>::max());
    CHECK(hit.distance == Approx(o.z() / -d.z()).epsilon(1e-12));
  }
  // Upward rays miss; a max distance shorter than the hit misses.
  CHECK(floor.intersect({0, 0, 1}, {0, 0, 1}).triangle ==
        std::numeric_limits<std::uint32_t>::max());
  CHECK(floor.intersect({0, 0, 1}, {0, 0, -1}, 0.5).triangle ==
        std::numeric_limits<std::uint32_t>::max());
  CHECK(floor.intersect({0, 0, 1}, {0, 0, -1}, 1.5).distance == Approx(1.0));

  const sim::RayCaster box(sim::make_box({1, -0.5, -0.25}, {2, 0.5, 0.25}));
  // Along +x from the origin: the face x = 1 at distance 1; from inside: the far face.
  CHECK(box.intersect({0, 0, 0}, {1, 0, 0}).distance == Approx(1.0));
  CHECK(box.intersect({1.5, 0, 0}, {1, 0, 0}).distance == Approx(0.5));
  // Oblique: towards (1, 0.3, 0.1) the ray enters the x = 1 face at |(1, 0.3, 0.1)|.
  const Vector3d target(1, 0.3, 0.1);
  CHECK(box.intersect({0, 0, 0}, target.normalized()).distance ==
        Approx(target.norm()).epsilon(1e-12));
  // A ray passing beside the box misses.
  CHECK(box.intersect({0, 0.6, 0}, {1, 0, 0}).triangle ==
        std::numeric_limits<std::uint32_t>::max());
}

TEST_CASE("BVH nearest hit equals brute force on the office mesh", "[sim][ray]") {
  sim::OfficeOptions office;
  office.room.ceiling = true;  // a closed room: every ray from inside hits something
  const sim::OfficeScene scene = sim::make_office(office);
  const sim::RayCaster caster(scene.mesh);
  REQUIRE(caster.triangle_count() == scene.mesh.triangle_count());
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0, 1);
  int hits = 0;
  for (int k = 0; k < 1500; ++k) {
    const Vector3d o(0.3 + 7.4 * u(rng), 0.3 + 5.4 * u(rng), 0.1 + 2.4 * u(rng));
    Vector3d d(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
    d.normalize();
    const auto hit = caster.intersect(o, d);
    const double expected = brute_force_distance(scene.mesh, o, d);
    if (std::isinf(expected)) {
      CHECK(hit.triangle == std::numeric_limits<std::uint32_t>::max());
    } else {
      ++hits;
      REQUIRE(hit.triangle != std::numeric_limits<std::uint32_t>::max());
      CHECK(hit.distance == Approx(expected).epsilon(1e-9));
    }
  }
  CHECK(hits == 1500);
}

TEST_CASE("office ground truth holds every class at its documented height", "[sim]") {
  const sim::OfficeScene scene = sim::make_office();
  std::map<std::string, int> count;
  for (const auto& o : scene.objects) ++count[o.class_name];
  CHECK(count["floor"] == 1);
  CHECK(count["wall"] == 4);
  CHECK(count["desk"] == 3);
  CHECK(count["conference_table"] == 1);
  CHECK(count["chair"] == 5);
  CHECK(count["shelf"] == 1);
  CHECK(count.count("ceiling") == 0);
  for (const auto i : scene.objects_of("desk"))
    CHECK(scene.objects[i].pose.translation.z() == Approx(0.72));
  for (const auto i : scene.objects_of("chair"))
    CHECK(scene.objects[i].pose.translation.z() == Approx(0.45));
  CHECK(scene.objects[scene.objects_of("conference_table")[0]].pose.translation.z() ==
        Approx(0.74));
  REQUIRE(scene.triangle_object.size() == scene.mesh.triangle_count());
  // Every object is inside the room.
  for (std::size_t i = 5; i < scene.objects.size(); ++i) {
    const auto bb = scene.objects[i].mesh.transformed(scene.objects[i].pose).bounding_box();
    CHECK(bb.min().x() > 0.2);
    CHECK(bb.min().y() > 0.2);
    CHECK(bb.max().x() < 7.8);
    CHECK(bb.max().y() < 5.8);
  }
  sim::Room room;
  room.ceiling = true;
  CHECK(sim::make_scene(room, {}).objects_of("ceiling").size() == 1);
}

TEST_CASE("scanner: nearest hits only, Gaussian range noise, deterministic", "[sim][scan]") {
  // A box in front of a wall, seen from the origin.
  std::vector<sim::SceneObject> objs;
  objs.push_back(
      {"box", cadfit::Similarity3d::identity(), sim::make_box({2, -0.5, -0.5}, {3, 0.5, 0.5})});
  objs.push_back(
      {"wall", cadfit::Similarity3d::identity(), sim::make_box({5, -20, -20}, {5.1, 20, 20})});
  sim::OfficeScene scene;
  scene.objects = objs;
  scene.mesh.vertices.resize(3, 0);
  scene.mesh.triangles.resize(3, 0);
  for (std::size_t i = 0; i < objs.size(); ++i) {
    sim::detail::append_mesh(scene.mesh, objs[i].mesh, objs[i].pose);
    scene.triangle_object.resize(scene.mesh.triangle_count(), static_cast<std::uint32_t>(i));
  }
  sim::ScannerOptions opt;
  opt.stations = {Vector3d::Zero()};
  opt.azimuth_step_deg = 1.0;
  opt.elevation_step_deg = 1.0;
  opt.min_elevation_deg = -60;
  opt.max_elevation_deg = 60;
  opt.range_noise_m = 0.0;
  const sim::Scan exact = sim::scan_scene(scene, opt);
  REQUIRE(exact.cloud.size() > 100);
  REQUIRE(exact.cloud.has_normals());
  std::size_t box_points = 0;
  for (std::size_t i = 0; i < exact.cloud.size(); ++i) {
    const Vector3d p = exact.cloud.point(i);
    // Normals face the station.
    CHECK(exact.cloud.normal(i).dot(-p) > 0.0);
    if (exact.object_ids[i] == 0) {
      ++box_points;
      CHECK(p.x() == Approx(2.0).margin(1e-9));  // the box's front face only: nothing behind it
    } else {
      CHECK(p.x() == Approx(5.0).margin(1e-9));
      // Not in the box's shadow: the segment to the wall point passes beside the box, i.e. its
      // crossing of x = 2 lies outside the front face.
      const Vector3d at2 = p * (2.0 / p.x());
      CHECK((std::abs(at2.y()) > 0.5 - 1e-9 || std::abs(at2.z()) > 0.5 - 1e-9));
    }
  }
  CHECK(box_points > 50);

  opt.range_noise_m = 0.005;
  opt.seed = 3;
  const sim::Scan noisy = sim::scan_scene(scene, opt);
  REQUIRE(noisy.cloud.size() == exact.cloud.size());
  double sum = 0, sum2 = 0;
  for (std::size_t i = 0; i < noisy.cloud.size(); ++i) {
    REQUIRE(noisy.object_ids[i] == exact.object_ids[i]);
    const double e = noisy.cloud.point(i).norm() - exact.cloud.point(i).norm();
    sum += e;
    sum2 += e * e;
    // The noise is along the ray: directions agree.
    CHECK(noisy.cloud.point(i).normalized().dot(exact.cloud.point(i).normalized()) ==
          Approx(1.0).epsilon(1e-12));
  }
  const double n = static_cast<double>(noisy.cloud.size());
  const double mean = sum / n, sd = std::sqrt(sum2 / n - mean * mean);
  CHECK(std::abs(mean) < 4 * 0.005 / std::sqrt(n));
  CHECK(sd == Approx(0.005).epsilon(0.1));

  const sim::Scan again = sim::scan_scene(scene, opt);
  CHECK(again.cloud.points == noisy.cloud.points);
  opt.seed = 4;
  CHECK(sim::scan_scene(scene, opt).cloud.points != noisy.cloud.points);

  opt.azimuth_step_deg = 0;
  CHECK_THROWS_AS(sim::scan_scene(scene, opt), cadfit::Error);
}

TEST_CASE("default office scan sees every object", "[sim][scan]") {
  const sim::OfficeScene scene = sim::make_office();
  sim::ScannerOptions opt;
  opt.azimuth_step_deg = 1.0;
  opt.elevation_step_deg = 1.0;
  const sim::Scan scan = sim::scan_scene(scene, opt);
  REQUIRE(scan.object_ids.size() == scan.cloud.size());
  REQUIRE(scan.station_ids.size() == scan.cloud.size());
  std::vector<int> per_object(scene.objects.size(), 0);
  for (const auto id : scan.object_ids) ++per_object[id];
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    INFO("object " << i << " " << scene.objects[i].class_name);
    CHECK(per_object[i] > 30);
  }
  // Every point lies in the room (up to the noise).
  for (std::size_t i = 0; i < scan.cloud.size(); ++i) {
    const Vector3d p = scan.cloud.point(i);
    CHECK((p.x() > -0.05 && p.x() < 8.05 && p.y() > -0.05 && p.y() < 6.05 && p.z() > -0.05 &&
           p.z() < 2.75));
  }
}
