#pragma once
/// \file
/// A simulated office for testing the plane → hypothesis → fit pipeline of `cadfit/scene/`
/// (after Günther et al., "Model-based furniture recognition for building semantic object maps",
/// and "Matching CAD Object Models in Semantic Mapping"): procedural furniture meshes in their
/// canonical frames, an office room with furniture at known poses (the ground truth), and a
/// simulated terrestrial 3-D laser scanner (spherical ray pattern, nearest hit, range noise).
///
/// Canonical model frames (metres, z up, x along the object's long side):
/// * desk and conference table (`make_table`): origin at the centre of the table top's upper
///   surface; the mesh spans z ∈ [−height, 0].
/// * chair (`make_chair`): origin at the centre of the seat's upper surface; the backrest stands
///   at +y, so the chair faces −y; the mesh spans z ∈ [−seat_height, back_height].
/// * shelf (`make_shelf`): origin on the floor below the centre of the footprint; x along the
///   width, the back panel at +y (open side facing −y); the mesh spans z ∈ [0, height].
/// A `SceneObject::pose` maps these model coordinates into the room (T_scene_model).

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/sim/detail/triangle_bvh.hpp"

namespace cadfit::sim {

namespace detail {

/// Appends the axis-aligned box [lo, hi] (8 vertices, 12 triangles, outward counter-clockwise).
inline void append_box(TriangleMesh<double>& mesh, const Eigen::Vector3d& lo,
                       const Eigen::Vector3d& hi) {
  const auto base = static_cast<std::uint32_t>(mesh.vertices.cols());
  mesh.vertices.conservativeResize(3, mesh.vertices.cols() + 8);
  for (std::uint32_t i = 0; i < 8; ++i)
    mesh.vertices.col(base + i) = Eigen::Vector3d(
        (i & 1u) ? hi.x() : lo.x(), (i & 2u) ? hi.y() : lo.y(), (i & 4u) ? hi.z() : lo.z());
  // Quads counter-clockwise seen from outside: −z, +z, −y, +y, −x, +x.
  static constexpr std::uint32_t quads[6][4] = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                                {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  const Eigen::Index f0 = mesh.triangles.cols();
  mesh.triangles.conservativeResize(3, f0 + 12);
  for (int q = 0; q < 6; ++q) {
    mesh.triangles.col(f0 + 2 * q) << base + quads[q][0], base + quads[q][1], base + quads[q][2];
    mesh.triangles.col(f0 + 2 * q + 1) << base + quads[q][0], base + quads[q][2],
        base + quads[q][3];
  }
}

/// Appends `part` mapped by `T` to `mesh`.
inline void append_mesh(TriangleMesh<double>& mesh, const TriangleMesh<double>& part,
                        const Similarity3d& T) {
  const Eigen::Index v0 = mesh.vertices.cols(), f0 = mesh.triangles.cols();
  mesh.vertices.conservativeResize(3, v0 + part.vertices.cols());
  for (Eigen::Index i = 0; i < part.vertices.cols(); ++i)
    mesh.vertices.col(v0 + i) = T * Eigen::Vector3d(part.vertices.col(i));
  mesh.triangles.conservativeResize(3, f0 + part.triangles.cols());
  mesh.triangles.rightCols(part.triangles.cols()) =
      part.triangles.array() + static_cast<std::uint32_t>(v0);
}

/// SplitMix64: a counter-based generator, so each ray's noise depends only on (seed, ray).
inline std::uint64_t splitmix64(std::uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

/// A standard normal variate from a 64-bit key (Box–Muller on two 53-bit uniforms).
inline double gaussian_from_key(std::uint64_t key) {
  const std::uint64_t a = splitmix64(key), b = splitmix64(a ^ 0xD1B54A32D192ED03ull);
  const double u1 = (static_cast<double>(a >> 11) + 1.0) * 0x1.0p-53;  // (0, 1]
  const double u2 = static_cast<double>(b >> 11) * 0x1.0p-53;          // [0, 1)
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

}  // namespace detail

/// The axis-aligned box [lo, hi] as a closed mesh (12 triangles, outward normals).
[[nodiscard]] inline TriangleMesh<double> make_box(const Eigen::Vector3d& lo,
                                                   const Eigen::Vector3d& hi) {
  TriangleMesh<double> m;
  m.vertices.resize(3, 0);
  m.triangles.resize(3, 0);
  detail::append_box(m, lo, hi);
  return m;
}

/// Dimensions of a four-legged table (metres).
struct TableSize {
  double length = 1.4;          ///< along x
  double width = 0.7;           ///< along y
  double height = 0.72;         ///< floor to the top's upper surface
  double top_thickness = 0.03;  ///< thickness of the top
  double leg_width = 0.05;      ///< square legs
  double leg_inset = 0.05;      ///< from the top's edge to the leg's outer face
};

/// An office desk: 1.4 × 0.7 m top at 0.72 m.
[[nodiscard]] inline TableSize desk_size() {
  return {};
}
/// A conference table: 2.4 × 1.2 m top at 0.74 m.
[[nodiscard]] inline TableSize conference_table_size() {
  return {2.4, 1.2, 0.74, 0.04, 0.08, 0.12};
}

/// A table (top and four legs) in the canonical table frame (see the file comment). Throws
/// `Error(invalid_argument)` for non-positive dimensions or legs that do not fit under the top.
[[nodiscard]] inline TriangleMesh<double> make_table(const TableSize& s = {}) {
  if (!(s.length > 0 && s.width > 0 && s.height > s.top_thickness && s.top_thickness > 0 &&
        s.leg_width > 0 && s.leg_inset >= 0 &&
        2 * (s.leg_inset + s.leg_width) <= std::min(s.length, s.width)))
    throw Error(Status::invalid_argument,
                "make_table: dimensions must be positive and the legs fit under the top");
  TriangleMesh<double> m =
      make_box({-s.length / 2, -s.width / 2, -s.top_thickness}, {s.length / 2, s.width / 2, 0.0});
  for (int sx = -1; sx <= 1; sx += 2)
    for (int sy = -1; sy <= 1; sy += 2) {
      const double x_out = sx * (s.length / 2 - s.leg_inset),
                   y_out = sy * (s.width / 2 - s.leg_inset);
      const double x_in = x_out - sx * s.leg_width, y_in = y_out - sy * s.leg_width;
      detail::append_box(m, {std::min(x_in, x_out), std::min(y_in, y_out), -s.height},
                         {std::max(x_in, x_out), std::max(y_in, y_out), -s.top_thickness});
    }
  return m;
}

/// Dimensions of a chair (metres).
struct ChairSize {
  double seat_width = 0.46;      ///< along x
  double seat_depth = 0.46;      ///< along y
  double seat_height = 0.45;     ///< floor to the seat's upper surface
  double seat_thickness = 0.04;  ///< thickness of the seat
  double back_height = 0.5;      ///< backrest top above the seat's upper surface
  double back_thickness = 0.03;  ///< thickness of the backrest plate
  double leg_width = 0.03;       ///< square legs
};

/// A chair (seat, backrest at +y, four legs) in the canonical chair frame (file comment).
/// Throws `Error(invalid_argument)` for non-positive or inconsistent dimensions.
[[nodiscard]] inline TriangleMesh<double> make_chair(const ChairSize& s = {}) {
  if (!(s.seat_width > 0 && s.seat_depth > s.back_thickness && s.seat_height > s.seat_thickness &&
        s.seat_thickness > 0 && s.back_height > 0 && s.back_thickness > 0 && s.leg_width > 0 &&
        2 * s.leg_width < std::min(s.seat_width, s.seat_depth)))
    throw Error(Status::invalid_argument, "make_chair: dimensions must be positive and consistent");
  const double hw = s.seat_width / 2, hd = s.seat_depth / 2;
  TriangleMesh<double> m = make_box({-hw, -hd, -s.seat_thickness}, {hw, hd, 0.0});
  detail::append_box(m, {-hw, hd - s.back_thickness, 0.0}, {hw, hd, s.back_height});
  for (int sx = -1; sx <= 1; sx += 2)
    for (int sy = -1; sy <= 1; sy += 2) {
      const double x0 = sx * hw, y0 = sy * hd, x1 = x0 - sx * s.leg_width,
                   y1 = y0 - sy * s.leg_width;
      detail::append_box(m, {std::min(x0, x1), std::min(y0, y1), -s.seat_height},
                         {std::max(x0, x1), std::max(y0, y1), -s.seat_thickness});
    }
  return m;
}

/// Dimensions of a book shelf (metres).
struct ShelfSize {
  double width = 0.9;   ///< along x, outer
  double depth = 0.4;   ///< along y, outer
  double height = 1.8;  ///< along z, outer
  int boards =
      5;  ///< horizontal boards, the lowest at `base_height`, the highest flush with the top
  double base_height = 0.05;      ///< lower surface of the lowest board
  double board_thickness = 0.02;  ///< boards
  double panel_thickness = 0.02;  ///< the two side panels
  double back_thickness = 0.01;   ///< the back panel
};

/// A shelf (two side panels, a back panel at +y, stacked boards) in the canonical shelf frame
/// (file comment). Throws `Error(invalid_argument)` for fewer than 2 boards or inconsistent sizes.
[[nodiscard]] inline TriangleMesh<double> make_shelf(const ShelfSize& s = {}) {
  if (!(s.boards >= 2 && s.width > 2 * s.panel_thickness && s.depth > s.back_thickness &&
        s.panel_thickness > 0 && s.back_thickness > 0 && s.board_thickness > 0 &&
        s.base_height >= 0 && s.height > s.base_height + s.boards * s.board_thickness))
    throw Error(Status::invalid_argument,
                "make_shelf: at least 2 boards and consistent dimensions are needed");
  const double hw = s.width / 2, hd = s.depth / 2;
  TriangleMesh<double> m = make_box({-hw, -hd, 0.0}, {-hw + s.panel_thickness, hd, s.height});
  detail::append_box(m, {hw - s.panel_thickness, -hd, 0.0}, {hw, hd, s.height});
  detail::append_box(m, {-hw + s.panel_thickness, hd - s.back_thickness, 0.0},
                     {hw - s.panel_thickness, hd, s.height});
  const double step = (s.height - s.board_thickness - s.base_height) / (s.boards - 1);
  for (int k = 0; k < s.boards; ++k) {
    const double z0 = s.base_height + k * step;
    detail::append_box(m, {-hw + s.panel_thickness, -hd, z0},
                       {hw - s.panel_thickness, hd - s.back_thickness, z0 + s.board_thickness});
  }
  return m;
}

/// The z heights of the upper surfaces of a shelf's boards, lowest first (model frame).
[[nodiscard]] inline std::vector<double> shelf_board_tops(const ShelfSize& s = {}) {
  std::vector<double> tops;
  const double step = (s.height - s.board_thickness - s.base_height) / (s.boards - 1);
  for (int k = 0; k < s.boards; ++k) tops.push_back(s.base_height + k * step + s.board_thickness);
  return tops;
}

/// A rigid pose: rotation by `yaw` (radians) about +z, then translation.
[[nodiscard]] inline Similarity3d pose_xyz_yaw(double x, double y, double z, double yaw) {
  return Similarity3d::rigid(Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix(),
                             {x, y, z});
}

/// One object of a simulated scene: its class, its mesh in its canonical model frame and its
/// ground-truth pose T_scene_model. Floor, walls and ceiling are objects too, with the identity
/// pose and their mesh in scene coordinates.
struct SceneObject {
  std::string class_name;  ///< "floor", "wall", "ceiling", "desk", "conference_table", "chair",
                           ///< "shelf", ...
  Similarity3d pose;       ///< T_scene_model
  TriangleMesh<double> mesh;
};

/// The room: a floor at z = 0 over [0, length] × [0, width], four walls, optionally a ceiling.
struct Room {
  double length = 8.0;     ///< along x (m)
  double width = 6.0;      ///< along y (m)
  double height = 2.7;     ///< wall height (m)
  bool ceiling = false;    ///< add a ceiling at z = height
  double thickness = 0.1;  ///< of floor, walls and ceiling (they lie outside the room's volume)
};

/// A simulated scene: its objects (the ground truth) and all of them in one mesh, with the
/// object index of every triangle.
struct OfficeScene {
  std::vector<SceneObject> objects;
  TriangleMesh<double> mesh;                   ///< every object, in scene coordinates
  std::vector<std::uint32_t> triangle_object;  ///< per triangle of `mesh`: index into `objects`

  /// Indices of the objects of a class, in order.
  [[nodiscard]] std::vector<std::size_t> objects_of(const std::string& class_name) const {
    std::vector<std::size_t> out;
    for (std::size_t i = 0; i < objects.size(); ++i)
      if (objects[i].class_name == class_name) out.push_back(i);
    return out;
  }
};

/// Builds a scene from a room (objects 0: floor, 1–4: walls at y = 0, x = length, y = width,
/// x = 0; then the ceiling when asked) and furniture (appended in order). Throws
/// `Error(invalid_argument)` for non-positive room dimensions.
[[nodiscard]] inline OfficeScene make_scene(const Room& room, std::vector<SceneObject> furniture) {
  if (!(room.length > 0 && room.width > 0 && room.height > 0 && room.thickness > 0))
    throw Error(Status::invalid_argument, "make_scene: room dimensions must be positive");
  const double L = room.length, W = room.width, H = room.height, t = room.thickness;
  OfficeScene scene;
  auto add = [&](std::string cls, Similarity3d pose, TriangleMesh<double> mesh) {
    scene.objects.push_back({std::move(cls), pose, std::move(mesh)});
  };
  const Similarity3d I = Similarity3d::identity();
  add("floor", I, make_box({-t, -t, -t}, {L + t, W + t, 0.0}));
  add("wall", I, make_box({0.0, -t, 0.0}, {L, 0.0, H}));
  add("wall", I, make_box({L, 0.0, 0.0}, {L + t, W, H}));
  add("wall", I, make_box({0.0, W, 0.0}, {L, W + t, H}));
  add("wall", I, make_box({-t, 0.0, 0.0}, {0.0, W, H}));
  if (room.ceiling) add("ceiling", I, make_box({-t, -t, H}, {L + t, W + t, H + t}));
  for (auto& f : furniture) scene.objects.push_back(std::move(f));
  scene.mesh.vertices.resize(3, 0);
  scene.mesh.triangles.resize(3, 0);
  for (std::size_t i = 0; i < scene.objects.size(); ++i) {
    detail::append_mesh(scene.mesh, scene.objects[i].mesh, scene.objects[i].pose);
    scene.triangle_object.resize(scene.mesh.triangle_count(), static_cast<std::uint32_t>(i));
  }
  return scene;
}

/// Options of `make_office`.
struct OfficeOptions {
  Room room{};  ///< 8 × 6 × 2.7 m by default
  TableSize desk = desk_size();
  TableSize conference_table = conference_table_size();
  ChairSize chair{};
  ShelfSize shelf{};
};

/// The default office: three desks (the third turned by 90°), one conference table, five chairs
/// (one at each desk facing it, two at the conference table) and a shelf along the west wall,
/// all at fixed known poses inside the default 8 × 6 m room, at least 0.3 m from the walls and
/// apart from each other. Object order: floor, 4 walls, [ceiling], desks, conference table,
/// chairs, shelf.
[[nodiscard]] inline OfficeScene make_office(const OfficeOptions& o = {}) {
  const double pi = std::numbers::pi;
  const TriangleMesh<double> desk = make_table(o.desk), conf = make_table(o.conference_table);
  const TriangleMesh<double> chair = make_chair(o.chair), shelf = make_shelf(o.shelf);
  const double dz = o.desk.height, cz = o.conference_table.height, sz = o.chair.seat_height;
  std::vector<SceneObject> f;
  f.push_back({"desk", pose_xyz_yaw(1.6, 1.0, dz, 0.0), desk});
  f.push_back({"desk", pose_xyz_yaw(4.3, 1.0, dz, 0.0), desk});
  f.push_back({"desk", pose_xyz_yaw(7.0, 2.4, dz, pi / 2), desk});
  f.push_back({"conference_table", pose_xyz_yaw(4.4, 4.3, cz, 0.0), conf});
  f.push_back({"chair", pose_xyz_yaw(1.6, 1.85, sz, 0.0), chair});
  f.push_back({"chair", pose_xyz_yaw(4.3, 1.85, sz, 0.0), chair});
  f.push_back({"chair", pose_xyz_yaw(6.15, 2.4, sz, pi / 2), chair});
  f.push_back({"chair", pose_xyz_yaw(3.6, 3.2, sz, pi), chair});
  f.push_back({"chair", pose_xyz_yaw(5.2, 5.4, sz, 0.0), chair});
  f.push_back({"shelf", pose_xyz_yaw(0.55, 3.6, 0.0, pi / 2), shelf});
  return make_scene(o.room, std::move(f));
}

/// Nearest-hit ray casting against a triangle mesh (a BVH; Möller–Trumbore). See
/// `detail::TriangleBvh`: construction O(F log² F); `intersect(origin, direction, max)` is const,
/// thread-safe and returns the nearest hit (`triangle == UINT32_MAX` when none).
using RayCaster = detail::TriangleBvh;
/// The result of `RayCaster::intersect`.
using RayHit = detail::RayHit;

/// Options of the simulated terrestrial laser scanner.
struct ScannerOptions {
  /// Scan positions (scene frame). Default: three stations 1.2 m above the floor of the
  /// default office.
  std::vector<Eigen::Vector3d> stations{{2.6, 2.7, 1.2}, {6.2, 4.6, 1.2}, {1.6, 5.0, 1.2}};
  double azimuth_step_deg = 0.5;     ///< angular resolution about z
  double elevation_step_deg = 0.5;   ///< angular resolution in elevation
  double min_elevation_deg = -75.0;  ///< lowest ray (below the horizon is negative)
  double max_elevation_deg = 75.0;   ///< highest ray
  double min_range_m = 0.2;          ///< hits nearer than this are dropped
  double max_range_m = 30.0;         ///< hits farther than this are dropped
  double range_noise_m = 0.005;      ///< σ of the Gaussian noise added along the ray
  std::uint64_t seed = 1;            ///< noise seed; equal seeds give identical scans
  bool normals = true;  ///< fill `Cloud::normals` with the true face normals (towards the station)
};

/// A simulated scan: the points of all stations (station order, then elevation, then azimuth),
/// and per point the index of the object it hit and of the station that saw it.
struct Scan {
  Cloud<double> cloud;
  std::vector<std::uint32_t> object_ids;   ///< index into `OfficeScene::objects`
  std::vector<std::uint32_t> station_ids;  ///< index into `ScannerOptions::stations`
};

/// Scans `scene` from each station with a spherical ray pattern: azimuth φ = k·Δφ over
/// [0°, 360°), elevation θ from the minimum to the maximum in steps Δθ; direction
/// (cos θ cos φ, cos θ sin φ, sin θ). Each ray keeps only its nearest hit (no points behind
/// occluders); the range gets Gaussian noise σ = `range_noise_m` from a counter-based generator,
/// so the scan is identical for any thread count. Throws `Error(invalid_argument)` for
/// non-positive steps, an empty elevation interval, no station or a negative noise.
/// Cost: O(rays · log F), rays run in parallel under OpenMP.
[[nodiscard]] inline Scan scan_scene(const OfficeScene& scene, const ScannerOptions& o = {}) {
  if (!(o.azimuth_step_deg > 0 && o.elevation_step_deg > 0 &&
        o.max_elevation_deg >= o.min_elevation_deg && o.min_elevation_deg >= -90 &&
        o.max_elevation_deg <= 90 && o.range_noise_m >= 0 && o.max_range_m > o.min_range_m))
    throw Error(Status::invalid_argument,
                "scan_scene: angular steps must be positive, the elevation interval "
                "within [-90, 90] and the noise non-negative");
  if (o.stations.empty()) throw Error(Status::invalid_argument, "scan_scene: no station");
  if (scene.triangle_object.size() != scene.mesh.triangle_count())
    throw Error(Status::invalid_argument, "scan_scene: triangle_object does not match the mesh");
  const RayCaster caster(scene.mesh);
  const double deg = std::numbers::pi / 180.0;
  const auto n_az = static_cast<std::int64_t>(std::floor(360.0 / o.azimuth_step_deg + 1e-9));
  const auto n_el =
      static_cast<std::int64_t>(
          std::floor((o.max_elevation_deg - o.min_elevation_deg) / o.elevation_step_deg + 1e-9)) +
      1;
  const std::int64_t per_station = n_az * n_el;
  const auto n_rays = per_station * static_cast<std::int64_t>(o.stations.size());
  std::vector<double> range(static_cast<std::size_t>(n_rays), -1.0);
  std::vector<std::uint32_t> tri(static_cast<std::size_t>(n_rays), 0);
#if defined(_OPENMP)
#pragma omp parallel for schedule(dynamic, 1024)
#endif
  for (std::int64_t r = 0; r < n_rays; ++r) {
    const std::int64_t s = r / per_station, k = r % per_station;
    const double el =
        (o.min_elevation_deg + static_cast<double>(k / n_az) * o.elevation_step_deg) * deg;
    const double az = static_cast<double>(k % n_az) * o.azimuth_step_deg * deg;
    const Eigen::Vector3d dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                              std::sin(el));
    const RayHit hit =
        caster.intersect(o.stations[static_cast<std::size_t>(s)], dir, o.max_range_m);
    if (hit.triangle == std::numeric_limits<std::uint32_t>::max()) continue;
    const double noisy =
        hit.distance + o.range_noise_m * detail::gaussian_from_key(o.seed * 0x9E3779B97F4A7C15ull ^
                                                                   static_cast<std::uint64_t>(r));
    if (noisy < o.min_range_m || noisy > o.max_range_m) continue;
    range[static_cast<std::size_t>(r)] = noisy;
    tri[static_cast<std::size_t>(r)] = hit.triangle;
  }
  std::size_t count = 0;
  for (const double d : range) count += d >= 0.0 ? 1 : 0;
  Scan scan;
  scan.cloud.points.resize(3, static_cast<Eigen::Index>(count));
  if (o.normals) scan.cloud.normals.resize(3, static_cast<Eigen::Index>(count));
  scan.object_ids.reserve(count);
  scan.station_ids.reserve(count);
  Eigen::Index j = 0;
  for (std::int64_t r = 0; r < n_rays; ++r) {
    const double d = range[static_cast<std::size_t>(r)];
    if (d < 0.0) continue;
    const std::int64_t s = r / per_station, k = r % per_station;
    const double el =
        (o.min_elevation_deg + static_cast<double>(k / n_az) * o.elevation_step_deg) * deg;
    const double az = static_cast<double>(k % n_az) * o.azimuth_step_deg * deg;
    const Eigen::Vector3d dir(std::cos(el) * std::cos(az), std::cos(el) * std::sin(az),
                              std::sin(el));
    const Eigen::Vector3d& origin = o.stations[static_cast<std::size_t>(s)];
    scan.cloud.points.col(j) = origin + d * dir;
    const std::uint32_t t = tri[static_cast<std::size_t>(r)];
    if (o.normals) {
      Eigen::Vector3d n = scene.mesh.face_normal(t);
      if (n.dot(dir) > 0.0) n = -n;
      scan.cloud.normals.col(j) = n;
    }
    scan.object_ids.push_back(scene.triangle_object[t]);
    scan.station_ids.push_back(static_cast<std::uint32_t>(s));
    ++j;
  }
  return scan;
}

}  // namespace cadfit::sim
