#pragma once
/// \file
/// Procedural demo data: lathe-made cups, mugs and bottles in millimetres (so that a fit must
/// estimate scale), families of varied proportions from a seed, and a table-top RGB-D frame
/// generator with sensor-like depth (noise growing with z², dropout holes, mixed pixels at depth
/// edges, occlusion), a shaded colour image, detector-like masks and ground-truth poses.
///
/// Frames: model frame has z up and the object's base at z = 0 (a lathe revolves about z). The
/// world frame has the table top at z = 0, z up. Poses are `T_camera_model` (model → camera,
/// scale included: about 0.001 for millimetre models seen in metres).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// Revolves a 2-D profile about the z axis into a triangle mesh. `profile` holds `(r, z)` pairs
/// (r ≥ 0) traced so that the solid lies to the left when walking along it in the (r, z)
/// half-plane (r to the right, z up) — e.g. up the outside, then down the inside for a cup; a point
/// with r = 0 is a pole (one vertex). `segments` ≥ 3 vertices per ring. `close_start` / `close_end`
/// add a flat cap (a fan to the axis) at the first / last profile point when it is off the axis.
/// Faces are counter-clockwise seen from outside. Throws `Error(invalid_argument)` for fewer than 2
/// profile points, a negative or non-finite entry, or segments < 3. O(profile · segments).
[[nodiscard]] inline TriangleMesh<double> lathe(const std::vector<Eigen::Vector2d>& profile,
                                                int segments, bool close_start = false,
                                                bool close_end = false) {
  if (profile.size() < 2)
    throw Error(Status::invalid_argument, "lathe: profile needs at least 2 points");
  if (segments < 3) throw Error(Status::invalid_argument, "lathe: segments must be >= 3");
  for (const auto& p : profile)
    if (!p.allFinite() || p.x() < 0)
      throw Error(Status::invalid_argument, "lathe: profile radius must be finite and >= 0");
  std::vector<Eigen::Vector3d> verts;
  std::vector<Eigen::Matrix<std::uint32_t, 3, 1>> tris;
  std::vector<int> ring_start(profile.size());
  const auto pole = [](const Eigen::Vector2d& p) { return p.x() < 1e-12; };
  for (std::size_t i = 0; i < profile.size(); ++i) {
    ring_start[i] = static_cast<int>(verts.size());
    if (pole(profile[i])) {
      verts.emplace_back(0, 0, profile[i].y());
      continue;
    }
    for (int j = 0; j < segments; ++j) {
      const double a = 2 * std::numbers::pi * j / segments;
      verts.emplace_back(profile[i].x() * std::cos(a), profile[i].x() * std::sin(a),
                         profile[i].y());
    }
  }
  const auto at = [&](std::size_t i, int j) {
    return static_cast<std::uint32_t>(ring_start[i] + (pole(profile[i]) ? 0 : (j % segments)));
  };
  for (std::size_t i = 0; i + 1 < profile.size(); ++i) {
    for (int j = 0; j < segments; ++j) {
      // With the solid on the left of the walk from i to i+1, (a, b, d) and (a, d, c) face
      // outwards: (angle direction) x (profile direction) points away from the solid.
      const std::uint32_t a = at(i, j), b = at(i, j + 1), c = at(i + 1, j), d = at(i + 1, j + 1);
      if (a != b && a != d && b != d) tris.push_back({a, b, d});
      if (a != d && a != c && d != c) tris.push_back({a, d, c});
    }
  }
  const auto cap = [&](std::size_t i, bool facing_down) {
    if (pole(profile[i])) return;
    const auto centre = static_cast<std::uint32_t>(verts.size());
    verts.emplace_back(0, 0, profile[i].y());
    for (int j = 0; j < segments; ++j) {
      if (facing_down)
        tris.push_back({centre, at(i, j + 1), at(i, j)});
      else
        tris.push_back({centre, at(i, j), at(i, j + 1)});
    }
  };
  // A profile that starts by going up has the solid above its start (the cap faces down) and,
  // ending by going up, the solid below its end (the cap faces up).
  if (close_start) cap(0, profile[1].y() >= profile[0].y());
  if (close_end)
    cap(profile.size() - 1, profile[profile.size() - 1].y() < profile[profile.size() - 2].y());
  TriangleMesh<double> m;
  m.vertices.resize(3, static_cast<Eigen::Index>(verts.size()));
  for (std::size_t i = 0; i < verts.size(); ++i)
    m.vertices.col(static_cast<Eigen::Index>(i)) = verts[i];
  m.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t f = 0; f < tris.size(); ++f)
    m.triangles.col(static_cast<Eigen::Index>(f)) = tris[f];
  return m;
}

/// Appends mesh `b` to mesh `a` (vertex indices of `b` shifted).
inline void append_mesh(TriangleMesh<double>& a, const TriangleMesh<double>& b) {
  const auto offset = static_cast<std::uint32_t>(a.vertices.cols());
  const Eigen::Index v0 = a.vertices.cols(), f0 = a.triangles.cols();
  a.vertices.conservativeResize(3, v0 + b.vertices.cols());
  a.vertices.rightCols(b.vertices.cols()) = b.vertices;
  a.triangles.conservativeResize(3, f0 + b.triangles.cols());
  a.triangles.rightCols(b.triangles.cols()) = b.triangles.array() + offset;
}

/// Shape of a cup or mug (millimetres). The wall is a truncated cone from `bottom_radius` to
/// `top_radius`, `wall` thick, open at the top; a mug adds a handle: a torus segment of tube
/// radius `handle_tube` whose centre line is an arc of radius `handle_radius` in the +x half of
/// the xz plane, its ends buried in the wall.
struct CupShape {
  double height = 95;
  double bottom_radius = 36;
  double top_radius = 41;
  double wall = 3.5;
  bool handle = true;
  double handle_radius = 28;
  double handle_tube = 5;
  int segments = 48;
};

/// Shape of a bottle (millimetres): a cylinder body, a cosine shoulder to a neck cylinder,
/// closed at the top (a capped bottle).
struct BottleShape {
  double height = 240;
  double body_radius = 38;
  double body_height = 150;
  double shoulder_height = 45;
  double neck_radius = 14;
  int segments = 48;
};

/// A closed cup or mug mesh from `shape` (base at z = 0, axis z). Throws for proportions that
/// do not make a cup (non-positive sizes, wall thicker than the radius or the height).
[[nodiscard]] inline TriangleMesh<double> make_cup(const CupShape& s) {
  if (!(s.height > 0 && s.bottom_radius > 0 && s.top_radius > 0 && s.wall > 0 &&
        s.wall < s.bottom_radius && s.wall < s.top_radius && s.wall < s.height))
    throw Error(Status::invalid_argument, "make_cup: inconsistent cup proportions");
  const double t = s.wall;
  // Solid on the left: out along the base, up the outside, over the rim, down the inside.
  std::vector<Eigen::Vector2d> profile = {
      {0, 0},
      {s.bottom_radius, 0},
      {s.top_radius, s.height},
      {s.top_radius - t, s.height},
      {s.bottom_radius - t + (s.top_radius - s.bottom_radius) * t / s.height, t},
      {0, t}};
  TriangleMesh<double> m = lathe(profile, s.segments);
  if (s.handle) {
    if (!(s.handle_radius > 2 * s.handle_tube && s.handle_tube > 0 &&
          2 * s.handle_radius < s.height))
      throw Error(Status::invalid_argument, "make_cup: inconsistent handle proportions");
    const double zc = 0.55 * s.height;
    const double r_wall = s.bottom_radius + (s.top_radius - s.bottom_radius) * zc / s.height;
    const double cxh = r_wall - 0.3 * s.handle_radius;
    const double phi0 = std::acos(0.2);
    const int na = s.segments / 2, nt = 16;
    TriangleMesh<double> h;
    h.vertices.resize(3, (na + 1) * nt);
    for (int i = 0; i <= na; ++i) {
      const double phi = -phi0 + 2 * phi0 * i / na;
      const Eigen::Vector3d n(std::cos(phi), 0, std::sin(phi));
      const Eigen::Vector3d c = Eigen::Vector3d(cxh, 0, zc) + s.handle_radius * n;
      for (int j = 0; j < nt; ++j) {
        const double psi = 2 * std::numbers::pi * j / nt;
        h.vertices.col(i * nt + j) =
            c + s.handle_tube * (std::cos(psi) * n + std::sin(psi) * Eigen::Vector3d::UnitY());
      }
    }
    h.triangles.resize(3, na * nt * 2);
    Eigen::Index f = 0;
    for (int i = 0; i < na; ++i)
      for (int j = 0; j < nt; ++j) {
        const auto a = static_cast<std::uint32_t>(i * nt + j),
                   b = static_cast<std::uint32_t>((i + 1) * nt + j),
                   d = static_cast<std::uint32_t>(i * nt + (j + 1) % nt),
                   e = static_cast<std::uint32_t>((i + 1) * nt + (j + 1) % nt);
        h.triangles.col(f++) = Eigen::Matrix<std::uint32_t, 3, 1>(a, d, e);
        h.triangles.col(f++) = Eigen::Matrix<std::uint32_t, 3, 1>(a, e, b);
      }
    append_mesh(m, h);
  }
  return m;
}

/// A closed bottle mesh from `shape` (base at z = 0, axis z). Throws for inconsistent
/// proportions.
[[nodiscard]] inline TriangleMesh<double> make_bottle(const BottleShape& s) {
  if (!(s.height > 0 && s.body_radius > s.neck_radius && s.neck_radius > 0 && s.body_height > 0 &&
        s.shoulder_height > 0 && s.body_height + s.shoulder_height < s.height))
    throw Error(Status::invalid_argument, "make_bottle: inconsistent bottle proportions");
  std::vector<Eigen::Vector2d> profile = {
      {0, 0}, {s.body_radius, 0}, {s.body_radius, s.body_height}};
  const int steps = 8;
  for (int k = 1; k <= steps; ++k) {
    const double t = double(k) / steps;
    const double r = s.neck_radius +
                     (s.body_radius - s.neck_radius) * 0.5 * (1 + std::cos(std::numbers::pi * t));
    profile.emplace_back(r, s.body_height + t * s.shoulder_height);
  }
  profile.emplace_back(s.neck_radius, s.height);
  profile.emplace_back(0, s.height);
  return lathe(profile, s.segments);
}

namespace detail {
/// `prefix` followed by `i` with at least two digits ("mug_03").
inline std::string numbered_name(const char* prefix, int i) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%s%02d", prefix, i);
  return buf;
}
}  // namespace detail

/// A named model of a generated library.
struct NamedMesh {
  std::string name;           ///< e.g. "mug_03", "bottle_11"
  std::string category;       ///< "cup" or "bottle"
  TriangleMesh<double> mesh;  ///< millimetres
};

/// `count` cups and mugs of varied proportions (about half with handles), deterministic in
/// `seed`: heights 60–120 mm, radii 28–48 mm, tapers and wall thicknesses varied.
[[nodiscard]] inline std::vector<NamedMesh> make_cup_family(std::uint64_t seed, int count = 15) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<NamedMesh> out;
  for (int i = 0; i < count; ++i) {
    CupShape s;
    s.height = 60 + 60 * u(rng);
    s.bottom_radius = 28 + 16 * u(rng);
    s.top_radius = s.bottom_radius * (0.95 + 0.35 * u(rng));
    s.wall = 2.5 + 2 * u(rng);
    s.handle = (i % 2) == 0;
    s.handle_radius = std::min(0.3 * s.height, 22 + 10 * u(rng));
    s.handle_tube = 3.5 + 2 * u(rng);
    out.push_back({detail::numbered_name(s.handle ? "mug_" : "cup_", i), "cup", make_cup(s)});
  }
  return out;
}

/// `count` bottles of varied proportions, deterministic in `seed`: heights 160–320 mm, body
/// radii 25–45 mm, necks 10–16 mm.
[[nodiscard]] inline std::vector<NamedMesh> make_bottle_family(std::uint64_t seed, int count = 15) {
  std::mt19937_64 rng(seed ^ 0x9e3779b97f4a7c15ull);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<NamedMesh> out;
  for (int i = 0; i < count; ++i) {
    BottleShape s;
    s.height = 160 + 160 * u(rng);
    s.body_radius = 25 + 20 * u(rng);
    s.neck_radius = 10 + 6 * u(rng);
    s.body_height = s.height * (0.45 + 0.2 * u(rng));
    s.shoulder_height = s.height * (0.12 + 0.1 * u(rng));
    out.push_back({detail::numbered_name("bottle_", i), "bottle", make_bottle(s)});
  }
  return out;
}

/// Settings of `make_tabletop_frame`.
struct TabletopOptions {
  PinholeIntrinsics intrinsics{525, 525, 319.5, 239.5, 640, 480, {}};  ///< PrimeSense-like
  int object_count = 4;               ///< objects placed on the table (fewer if they do not fit)
  double camera_height_m = 0.55;      ///< camera above the table top
  double camera_distance_m = 0.75;    ///< horizontal distance to the looked-at table point
  double model_unit_m = 0.001;        ///< metres per model unit (millimetre models)
  double scale_jitter = 0.1;          ///< object scale = model_unit_m · U(1 − j, 1 + j)
  double placement_radius_m = 0.22;   ///< objects are placed within this radius of the table point
  double noise_coefficient = 1.5e-3;  ///< depth noise σ = c · z² (metres, z in metres)
  double dropout = 0.02;              ///< probability that a pixel has no depth (a hole)
  double mixed_pixel_rate = 0.5;      ///< probability that a depth-edge pixel mixes fg and bg
  double edge_jump_m = 0.03;          ///< depth jump between neighbours that counts as an edge
  int mask_dilation_px = 3;           ///< detector masks: visible region dilated by this much
};

/// Ground truth of one placed object.
struct TabletopObject {
  std::size_t model_index = 0;  ///< index into the library given to `make_tabletop_frame`
  std::int32_t label = 0;       ///< its id in `TabletopFrame::labels` (1, 2, ...)
  Similarity3d T_camera_model;  ///< model → camera, scale included
  Similarity3d T_world_model;   ///< model → world (table top z = 0)
  Mask visible;                 ///< exact visible pixels (from the label buffer)
  Mask detection;               ///< what a detector would give: `visible` dilated (some background)
  std::size_t visible_pixels = 0;  ///< `visible.count()`
};

/// A generated RGB-D frame.
struct TabletopFrame {
  PinholeIntrinsics intrinsics;   ///< of every image below
  Image<std::uint16_t> depth_mm;  ///< sensor-like depth, millimetres (0 = no depth)
  Image<float> depth_clean_m;     ///< the noise-free rendered depth, metres (0 = background)
  Image<std::uint8_t> color;      ///< shaded RGB (3 channels)
  Image<std::int32_t>
      labels;  ///< visible instance per pixel: 0 background, `table_label`, objects 1..n
  std::int32_t table_label = 0;         ///< label of the table surface
  Similarity3d T_camera_world;          ///< world → camera
  std::vector<TabletopObject> objects;  ///< ground truth per placed object
};

/// Generates a table-top RGB-D frame from `library` (meshes in model units, base at z = 0):
/// a 1.2 × 0.8 m table, `object_count` objects upright at random yaw, random non-overlapping
/// positions and scales, seen by a camera above and in front of the table. Depth: the exact
/// z-buffer render, plus Gaussian noise σ = c·z², mixed pixels (a random blend of the two sides)
/// at depth edges, random dropout holes, quantised to millimetres. Colour: Lambert shading of a
/// per-object base colour. Deterministic in `seed`. Throws for an empty library or invalid
/// options. O(pixels + triangles).
[[nodiscard]] inline TabletopFrame make_tabletop_frame(
    const std::vector<TriangleMesh<double>>& library, std::uint64_t seed,
    const TabletopOptions& opt = {}) {
  if (library.empty()) throw Error(Status::empty_input, "make_tabletop_frame: empty model library");
  opt.intrinsics.validate("make_tabletop_frame: intrinsics");
  if (opt.object_count < 0 || !(opt.model_unit_m > 0) || !(opt.camera_height_m > 0) ||
      opt.dropout < 0 || opt.dropout > 1 || opt.noise_coefficient < 0 || opt.mask_dilation_px < 0 ||
      opt.scale_jitter < 0 || opt.scale_jitter >= 1)
    throw Error(Status::invalid_argument, "make_tabletop_frame: invalid options");
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u01(0, 1);
  const PinholeIntrinsics& K = opt.intrinsics;
  TabletopFrame frame;
  frame.intrinsics = K;

  // Camera above and in front of the table point (0, 0, 0), looking at it; x right, y down.
  const Eigen::Vector3d eye(0, -opt.camera_distance_m, opt.camera_height_m);
  const Eigen::Vector3d forward = (-eye).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  Similarity3d T_world_camera;
  T_world_camera.rotation.col(0) = right;
  T_world_camera.rotation.col(1) = down;
  T_world_camera.rotation.col(2) = forward;
  T_world_camera.translation = eye;
  frame.T_camera_world = T_world_camera.inverse();

  // Place objects: rejection sampling of non-overlapping footprints.
  struct Placed {
    std::size_t model;
    Similarity3d T_world_model;
    Eigen::Vector2d xy;
    double radius;
  };
  std::vector<Placed> placed;
  for (int attempt = 0; attempt < 200 && static_cast<int>(placed.size()) < opt.object_count;
       ++attempt) {
    const std::size_t model =
        static_cast<std::size_t>(u01(rng) * double(library.size())) % library.size();
    const double scale =
        opt.model_unit_m * (1 - opt.scale_jitter + 2 * opt.scale_jitter * u01(rng));
    const auto box = library[model].bounding_box();
    const double footprint =
        scale * std::max({box.max().x(), -box.min().x(), box.max().y(), -box.min().y()});
    const double ang = 2 * std::numbers::pi * u01(rng),
                 rad = opt.placement_radius_m * std::sqrt(u01(rng));
    const Eigen::Vector2d xy(rad * std::cos(ang), 0.6 * rad * std::sin(ang));
    bool overlaps = false;
    for (const auto& p : placed)
      overlaps = overlaps || (p.xy - xy).norm() < p.radius + footprint + 0.01;
    if (overlaps) continue;
    const double yaw = 2 * std::numbers::pi * u01(rng);
    Similarity3d T;
    T.rotation = Eigen::AngleAxisd(yaw, Eigen::Vector3d::UnitZ()).toRotationMatrix();
    T.translation = Eigen::Vector3d(xy.x(), xy.y(), 0);
    T.scale = scale;
    placed.push_back({model, T, xy, footprint});
  }

  // Render the table and the objects.
  DepthRenderer renderer(K, 0.05);
  TriangleMesh<double> table;
  table.vertices.resize(3, 4);
  table.vertices << -0.6, 0.6, 0.6, -0.6, -0.4, -0.4, 0.4, 0.4, 0, 0, 0, 0;
  table.triangles.resize(3, 2);
  table.triangles << 0, 0, 1, 2, 2, 3;
  frame.table_label = static_cast<std::int32_t>(placed.size()) + 1;
  renderer.draw(table, frame.T_camera_world, frame.table_label);
  for (std::size_t i = 0; i < placed.size(); ++i) {
    TabletopObject obj;
    obj.model_index = placed[i].model;
    obj.label = static_cast<std::int32_t>(i) + 1;
    obj.T_world_model = placed[i].T_world_model;
    obj.T_camera_model = frame.T_camera_world * placed[i].T_world_model;
    renderer.draw(library[obj.model_index], obj.T_camera_model, obj.label);
    frame.objects.push_back(std::move(obj));
  }
  frame.depth_clean_m = renderer.depth();
  frame.labels = renderer.labels();

  // Colour: Lambert with a light near the camera; a base colour per object.
  const int w = K.width, h = K.height;
  frame.color = Image<std::uint8_t>(w, h, 3, 0);
  std::vector<Eigen::Vector3d> base(placed.size() + 2,
                                    Eigen::Vector3d(0.55, 0.42, 0.3));  // table: wood
  for (std::size_t i = 1; i <= placed.size(); ++i)
    base[i] = Eigen::Vector3d(0.2 + 0.7 * u01(rng), 0.2 + 0.7 * u01(rng), 0.2 + 0.7 * u01(rng));
  const Eigen::Vector3d light =
      Eigen::Vector3d(0.3, -0.6, -1).normalized();  // towards the light, camera frame
  for (int v = 0; v < h; ++v)
    for (int x = 0; x < w; ++x) {
      const std::int32_t l = frame.labels(x, v);
      const std::int32_t f = renderer.triangles()(x, v);
      if (l == 0 || f < 0) continue;
      Eigen::Vector3d n;
      if (l == frame.table_label)
        n = frame.T_camera_world.rotation * table.face_normal(static_cast<std::size_t>(f));
      else {
        const TabletopObject& o = frame.objects[static_cast<std::size_t>(l - 1)];
        n = o.T_camera_model.rotation *
            library[o.model_index].face_normal(static_cast<std::size_t>(f));
      }
      const double shade = 0.25 + 0.75 * std::abs(n.dot(light));
      const Eigen::Vector3d& c = base[l == frame.table_label ? 0 : static_cast<std::size_t>(l)];
      for (int ch = 0; ch < 3; ++ch)
        frame.color(x, v, ch) =
            static_cast<std::uint8_t>(std::clamp(255.0 * shade * c[ch], 0.0, 255.0));
    }

  // Sensor depth: mixed pixels at edges, Gaussian noise growing with z², dropout, millimetres.
  std::normal_distribution<double> gauss(0, 1);
  frame.depth_mm = Image<std::uint16_t>(w, h, 1, 0);
  const Image<float>& z = frame.depth_clean_m;
  for (int v = 0; v < h; ++v)
    for (int x = 0; x < w; ++x) {
      double d = z(x, v);
      const double noise = gauss(rng), drop = u01(rng), mix = u01(rng), lambda = u01(rng);
      if (d <= 0) continue;
      // The farthest 4-neighbour across a jump, if any: a mixed pixel blends the two sides.
      double other = 0;
      const int nx[4] = {x - 1, x + 1, x, x}, ny[4] = {v, v, v - 1, v + 1};
      for (int k = 0; k < 4; ++k) {
        if (!z.contains(nx[k], ny[k])) continue;
        const double dn = z(nx[k], ny[k]);
        if (dn > d + opt.edge_jump_m && dn > other) other = dn;
      }
      if (other > 0 && mix < opt.mixed_pixel_rate) d = lambda * d + (1 - lambda) * other;
      if (drop < opt.dropout) continue;
      d += opt.noise_coefficient * d * d * noise;
      frame.depth_mm(x, v) =
          static_cast<std::uint16_t>(std::clamp(std::lround(d * 1000.0), 0l, 65535l));
    }

  for (auto& obj : frame.objects) {
    obj.visible = mask_from_label(frame.labels, obj.label);
    obj.visible_pixels = obj.visible.count();
    obj.detection = dilate_mask(obj.visible, opt.mask_dilation_px);
  }
  return frame;
}

}  // namespace cadfit
