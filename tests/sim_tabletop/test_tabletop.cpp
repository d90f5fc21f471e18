// Procedural models (closed, outward, volumes against the frustum formula) and the table-top
// frame generator (ground truth consistent with the rendered and the noisy depth).
#include <algorithm>
#include <cmath>
#include <map>
#include <numbers>
#include <utility>
#include <vector>

#include <cadfit/camera/backproject.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "support/catch.hpp"

namespace {

// Signed volume by the divergence theorem: positive for a closed, outward-facing mesh.
double signed_volume(const cadfit::TriangleMesh<double>& m) {
  double v = 0;
  for (std::size_t f = 0; f < m.triangle_count(); ++f)
    v += m.corner(f, 0).dot(m.corner(f, 1).cross(m.corner(f, 2))) / 6;
  return v;
}

// Every directed edge appears once and its reverse once: closed and consistently oriented.
bool closed_and_oriented(const cadfit::TriangleMesh<double>& m) {
  std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
  for (Eigen::Index f = 0; f < m.triangles.cols(); ++f)
    for (int k = 0; k < 3; ++k) ++edges[{m.triangles(k, f), m.triangles((k + 1) % 3, f)}];
  for (const auto& [e, n] : edges)
    if (n != 1 || edges.count({e.second, e.first}) != 1) return false;
  return true;
}

// Volume of the solid of revolution of a closed profile polygon traced with the solid on the
// left (frustum per edge), times the N-gon area factor N sin(2 pi / N) / (2 pi).
double lathe_volume(const std::vector<Eigen::Vector2d>& p, int n) {
  double v = 0;
  for (std::size_t i = 0; i + 1 < p.size(); ++i) {
    const double r1 = p[i].x(), r2 = p[i + 1].x(), dz = p[i + 1].y() - p[i].y();
    v += std::numbers::pi * dz * (r1 * r1 + r1 * r2 + r2 * r2) / 3;
  }
  return v * n * std::sin(2 * std::numbers::pi / n) / (2 * std::numbers::pi);
}

double point_segment(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b) {
  const Eigen::Vector3d ab = b - a;
  const double t = std::clamp((p - a).dot(ab) / std::max(ab.squaredNorm(), 1e-300), 0.0, 1.0);
  return (p - (a + t * ab)).norm();
}

// Exact distance from p to triangle abc.
double point_triangle(const Eigen::Vector3d& p, const Eigen::Vector3d& a, const Eigen::Vector3d& b,
                      const Eigen::Vector3d& c) {
  const Eigen::Vector3d n = (b - a).cross(c - a);
  const double nn = n.squaredNorm();
  if (nn > 0) {
    const Eigen::Vector3d q = p - n * (p - a).dot(n) / nn;
    const double w0 = (b - q).cross(c - q).dot(n), w1 = (c - q).cross(a - q).dot(n),
                 w2 = (a - q).cross(b - q).dot(n);
    if (w0 >= 0 && w1 >= 0 && w2 >= 0) return (p - q).norm();
  }
  return std::min({point_segment(p, a, b), point_segment(p, b, c), point_segment(p, c, a)});
}

double mesh_distance(const cadfit::TriangleMesh<double>& m, const Eigen::Vector3d& p) {
  double d = 1e300;
  for (std::size_t f = 0; f < m.triangle_count(); ++f)
    d = std::min(d, point_triangle(p, m.corner(f, 0), m.corner(f, 1), m.corner(f, 2)));
  return d;
}

}  // namespace

TEST_CASE("lathe makes closed outward meshes with the volume of the revolved profile", "[sim]") {
  const std::vector<Eigen::Vector2d> cylinder = {{0, 0}, {10, 0}, {10, 30}, {0, 30}};
  const auto m = cadfit::lathe(cylinder, 40);
  CHECK(closed_and_oriented(m));
  const double factor = 40 * std::sin(2 * std::numbers::pi / 40) / (2 * std::numbers::pi);
  CHECK(signed_volume(m) == Approx(std::numbers::pi * 100 * 30 * factor).epsilon(1e-12));
  CHECK(signed_volume(m) == Approx(lathe_volume(cylinder, 40)).epsilon(1e-12));
  // The same solid from an off-axis profile with caps.
  const auto capped = cadfit::lathe({{10, 0}, {10, 30}}, 40, true, true);
  CHECK(closed_and_oriented(capped));
  CHECK(signed_volume(capped) == Approx(signed_volume(m)).epsilon(1e-12));
  CHECK_THROWS_AS(cadfit::lathe({{1, 0}}, 10), cadfit::Error);
  CHECK_THROWS_AS(cadfit::lathe({{1, 0}, {-1, 2}}, 10), cadfit::Error);
  CHECK_THROWS_AS(cadfit::lathe(cylinder, 2), cadfit::Error);
}

TEST_CASE("cups, mugs and bottles are closed solids of the right size", "[sim]") {
  cadfit::CupShape s;
  s.handle = false;
  const auto cup = cadfit::make_cup(s);
  CHECK(closed_and_oriented(cup));
  const double t = s.wall;
  const std::vector<Eigen::Vector2d> profile = {
      {0, 0},
      {s.bottom_radius, 0},
      {s.top_radius, s.height},
      {s.top_radius - t, s.height},
      {s.bottom_radius - t + (s.top_radius - s.bottom_radius) * t / s.height, t},
      {0, t}};
  CHECK(signed_volume(cup) == Approx(lathe_volume(profile, s.segments)).epsilon(1e-9));
  const auto box = cup.bounding_box();
  CHECK(box.max().z() == Approx(s.height));
  CHECK(box.min().z() == Approx(0).margin(1e-12));
  CHECK(box.max().x() == Approx(s.top_radius));

  s.handle = true;
  const auto mug = cadfit::make_cup(s);
  CHECK(mug.bounding_box().max().x() >
        s.top_radius + s.handle_tube);  // the handle sticks out in +x
  CHECK(std::abs(mug.bounding_box().max().y()) < s.top_radius + 1e-9);
  CHECK(signed_volume(mug) > signed_volume(cup));  // the handle tube is outward-facing too

  const auto bottle = cadfit::make_bottle({});
  CHECK(closed_and_oriented(bottle));
  CHECK(signed_volume(bottle) > 0);
  CHECK(bottle.bounding_box().max().z() == Approx(240));
  CHECK_THROWS_AS(cadfit::make_bottle({100, 10, 80, 30, 12, 32}), cadfit::Error);
}

TEST_CASE("model families: 15 varied cups/mugs and 15 bottles, deterministic in the seed",
          "[sim]") {
  const auto cups = cadfit::make_cup_family(42);
  const auto bottles = cadfit::make_bottle_family(42);
  REQUIRE(cups.size() == 15);
  REQUIRE(bottles.size() == 15);
  std::vector<double> heights;
  for (const auto& c : cups) {
    const auto b = c.mesh.bounding_box();
    CHECK(c.category == "cup");
    CHECK(b.max().z() >= 60);
    CHECK(b.max().z() <= 120);
    CHECK(signed_volume(c.mesh) > 0);
    heights.push_back(b.max().z());
  }
  for (const auto& c : bottles) {
    CHECK(closed_and_oriented(c.mesh));
    CHECK(c.mesh.bounding_box().max().z() >= 160);
    heights.push_back(c.mesh.bounding_box().max().z());
  }
  std::sort(heights.begin(), heights.end());
  CHECK(std::adjacent_find(heights.begin(), heights.end()) == heights.end());  // all different
  CHECK(cups[3].name == "cup_03");
  CHECK(cups[4].name == "mug_04");
  CHECK(cadfit::make_cup_family(42)[7].mesh.vertices == cups[7].mesh.vertices);
  CHECK(cadfit::make_cup_family(43)[7].mesh.vertices != cups[7].mesh.vertices);
}

TEST_CASE("table-top frame: ground truth agrees with the rendered and the noisy depth", "[sim]") {
  std::vector<cadfit::TriangleMesh<double>> library;
  for (auto& m : cadfit::make_cup_family(1, 4)) library.push_back(std::move(m.mesh));
  for (auto& m : cadfit::make_bottle_family(1, 4)) library.push_back(std::move(m.mesh));
  cadfit::TabletopOptions opt;
  opt.object_count = 4;
  const cadfit::TabletopFrame frame = cadfit::make_tabletop_frame(library, 7, opt);
  const auto& K = frame.intrinsics;
  REQUIRE(frame.objects.size() >= 3);
  CHECK(frame.depth_mm.width == K.width);
  CHECK(frame.color.channels == 3);
  // Deterministic in the seed.
  CHECK(cadfit::make_tabletop_frame(library, 7, opt).depth_mm.data == frame.depth_mm.data);

  std::size_t checked = 0;
  for (const auto& obj : frame.objects) {
    CHECK(obj.T_camera_model.scale == Approx(0.001).epsilon(0.11));
    // The detection mask contains the visible region and some background.
    for (std::size_t i = 0; i < obj.visible.data.size(); ++i)
      if (obj.visible.data[i]) REQUIRE(obj.detection.data[i]);
    if (obj.visible_pixels < 300) continue;
    CHECK(obj.detection.count() > obj.visible_pixels);
    ++checked;
    const cadfit::TriangleMesh<double>& mesh = library[obj.model_index];
    const cadfit::Similarity3d T_model_camera = obj.T_camera_model.inverse();
    // Clean depth: back-projected visible pixels lie on the model surface (float rounding).
    const auto clean = cadfit::backproject(frame.depth_clean_m, K, obj.visible);
    REQUIRE(clean.cloud.size() == obj.visible_pixels);
    for (std::size_t i = 0; i < clean.cloud.size();
         i += std::max<std::size_t>(1, clean.cloud.size() / 60))
      REQUIRE(mesh_distance(mesh, T_model_camera * clean.cloud.point(i)) <
              0.02);  // model units (mm)
    // Sensor depth under the eroded detection mask: noise about 1.5e-3 z^2 m.
    const cadfit::Mask inner = cadfit::erode_mask(obj.detection, opt.mask_dilation_px + 2);
    const auto noisy = cadfit::backproject(frame.depth_mm, K, inner);
    REQUIRE(noisy.cloud.size() > 50);
    std::vector<double> d;
    for (std::size_t i = 0; i < noisy.cloud.size();
         i += std::max<std::size_t>(1, noisy.cloud.size() / 80))
      d.push_back(mesh_distance(mesh, T_model_camera * noisy.cloud.point(i)));
    std::sort(d.begin(), d.end());
    const double z = noisy.cloud.points.row(2).mean();
    const double sigma_mm = 1.5e-3 * z * z / obj.T_camera_model.scale;  // metres -> model units
    INFO("median distance " << d[d.size() / 2] << " model units, sigma " << sigma_mm);
    CHECK(d[d.size() / 2] < 2 * sigma_mm + 1.0);
    CHECK(d[d.size() / 2] > 0.05 * sigma_mm);  // the noise is really there
  }
  CHECK(checked >= 2);

  // Table pixels back-project onto the world plane z = 0; some pixels are holes.
  const auto table = cadfit::backproject(frame.depth_clean_m, K,
                                         cadfit::mask_from_label(frame.labels, frame.table_label));
  REQUIRE(table.cloud.size() > 10000);
  const cadfit::Similarity3d T_world_camera = frame.T_camera_world.inverse();
  for (std::size_t i = 0; i < table.cloud.size(); i += 97)
    REQUIRE(std::abs((T_world_camera * table.cloud.point(i)).z()) < 1e-5);
  const auto holes = std::count(frame.depth_mm.data.begin(), frame.depth_mm.data.end(), 0);
  const auto background = std::count(frame.labels.data.begin(), frame.labels.data.end(), 0);
  CHECK(holes > background);
  CHECK_THROWS_AS(cadfit::make_tabletop_frame({}, 1), cadfit::Error);
}
