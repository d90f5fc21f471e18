#pragma once
/// \file
/// CAD models as users have them, brought into the canonical furniture frame that the planes
/// pipeline expects (`scene/hypotheses.hpp`): z up, metres, chairs facing −y (backrest at +y),
/// x along the long side, origin at the centre of the defining surface (table top, seat) or on
/// the floor below the model's centre.
///
/// A `ModelConvention` says how a file is stored: which of its axes is up, which way its front
/// faces, its unit (or the real height to scale it to) and where the origin should go.
/// `prepare_model` applies it. Conventions of the common libraries (check your copy):
/// | library | up | front | unit | manifest lines |
/// |---|---|---|---|---|
/// | Sweet Home 3D (catalogue OBJ) | +y | +z | cm (1) | `up = y`, `front = z`, `unit = cm` |
/// | ModelNet10/40 (OFF) | +z | (2) | none (4) | `up = z`, `front = -y`, `height = H` |
/// | ShapeNetCore v1 (OBJ) | +y | -z (3) | none (4) | `up = y`, `front = -z`, `height = H` |
/// | canonical (cadfit sim, `--write-inputs`) | +z | -y | m | none (the defaults) |
///
/// (1) most models; some are in arbitrary units, scaled by the catalogue to its size: give
/// `height`. (2) per class; aligned ModelNet40 mostly −y. (3) v2 copies are reported with +z:
/// check one model. (4) not to scale (ShapeNet: normalised to a unit bounding-box diagonal):
/// give the real height H in metres.
///
/// A manifest (`cadfit-models.txt`, read by `load_furniture_models`) holds `key = value` lines;
/// `#` starts a comment. Lines before any section apply to every model of the folder the
/// manifest is in (and its sub-folders, unless a deeper manifest overrides a key); a section
/// `[relative/path.obj]` overrides keys for one file (path relative to the manifest's folder).
/// \code
/// up = y            # x, y, z, -x, -y, -z: the file's axis that points up
/// front = z         # the file's axis the front of the object faces (chairs: away from the back)
/// unit = cm         # m, cm, mm, in, ft, or a number of metres per file unit
/// height = 0.76     # scale uniformly so that the model is this tall (m); overrides unit
/// origin = surface  # keep | surface | floor: where the canonical origin goes
/// class = chair     # the furniture class (default: the first folder below the library root)
/// [dining-chair/dining-chair.obj]
/// height = 1.0
/// \endcode

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// A signed coordinate axis of a model file (+x, −x, +y, −y, +z, −z).
struct SignedAxis {
  int axis = 2;           ///< 0, 1 or 2
  bool negative = false;  ///< the axis points the other way (−x, −y, −z)
  /// The unit vector.
  [[nodiscard]] Eigen::Vector3d vector() const {
    Eigen::Vector3d v = Eigen::Vector3d::Unit(axis);
    return negative ? Eigen::Vector3d(-v) : v;
  }
  /// The same axis and sign.
  friend bool operator==(const SignedAxis&, const SignedAxis&) = default;
};

/// Parses "x", "+x", "-x", ... (case-insensitive). Throws `Error(invalid_argument)` naming `what`.
[[nodiscard]] inline SignedAxis parse_signed_axis(std::string_view s,
                                                  std::string_view what = "axis") {
  SignedAxis a;
  std::string_view t = s;
  if (!t.empty() && (t.front() == '+' || t.front() == '-')) {
    a.negative = t.front() == '-';
    t.remove_prefix(1);
  }
  if (t.size() == 1 && (t[0] == 'x' || t[0] == 'X'))
    a.axis = 0;
  else if (t.size() == 1 && (t[0] == 'y' || t[0] == 'Y'))
    a.axis = 1;
  else if (t.size() == 1 && (t[0] == 'z' || t[0] == 'Z'))
    a.axis = 2;
  else
    throw Error(Status::invalid_argument, std::string(what) + ": '" + std::string(s) +
                                              "' is not an axis (x, y, z, -x, -y, -z)");
  return a;
}

/// Where `prepare_model` puts the model's origin.
enum class ModelOrigin {
  keep,     ///< leave it where the file has it (after rotation and scaling)
  surface,  ///< centre of the largest horizontal surface, at its height (table top, seat;
            ///< `find_support_surface`): the origin of `origin plane` rules
  floor     ///< centre of the bounding box's footprint on its lowest point (`origin ground`)
};

/// How a model file is stored (see the file comment for the common libraries).
struct ModelConvention {
  SignedAxis up{2, false};         ///< the file's axis that points up (canonical +z)
  SignedAxis front{1, true};       ///< the file's axis the object's front faces (canonical −y)
  double metres_per_unit = 1.0;    ///< unit of the file's coordinates
  std::optional<double> height_m;  ///< when set: scale uniformly to this height (overrides unit)
  ModelOrigin origin = ModelOrigin::keep;  ///< where the canonical origin goes
  /// Every field equal.
  friend bool operator==(const ModelConvention&, const ModelConvention&) = default;
};

/// The canonical-frame surface `find_support_surface` picked.
struct SupportSurface {
  double height = 0.0;                                ///< along z (canonical frame)
  double area = 0.0;                                  ///< upward-facing area in its height band
  Eigen::Vector2d centre = Eigen::Vector2d::Zero();   ///< x, y centre of its bounding rectangle
  Eigen::Vector2d extents = Eigen::Vector2d::Zero();  ///< x, y sides of its bounding rectangle
};

/// What `prepare_model` did: x_canonical = T · x_file (a similarity: rotation, uniform scale,
/// translation).
struct PreparedModel {
  TriangleMeshD mesh;                     ///< in the canonical frame
  Similarity3d T_canonical_file;          ///< the applied transform
  std::optional<SupportSurface> surface;  ///< for ModelOrigin::surface: the surface used
};

/// The rotation taking file axes to canonical ones: `up` → +z, `front` → −y, x = y × z. Throws
/// `Error(invalid_argument)` when `up` and `front` are the same axis.
[[nodiscard]] inline Eigen::Matrix3d convention_rotation(const SignedAxis& up,
                                                         const SignedAxis& front) {
  if (up.axis == front.axis)
    throw Error(Status::invalid_argument, "model convention: up and front are the same axis");
  // Rows of R are the canonical axes expressed in file coordinates.
  const Eigen::Vector3d z = up.vector(), y = -front.vector(), x = y.cross(z);
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return R;
}

/// The support surface of a canonical (z-up) mesh, as seen from above: the footprint is cut
/// into `cell` × `cell` columns, every triangle is sampled densely enough to reach each column
/// it covers, and each column keeps its highest sample and whether that sample's triangle is
/// horizontal (normal within `tolerance_deg` of ±z; catalogue models often have inconsistent
/// winding, so the sign is not trusted). The columns topped by a horizontal triangle are
/// binned by that height in `bin` slabs; the surface is the slab pair (k, k+1) covering the
/// most columns (so a surface on a bin boundary is not split). Its height is the mean top
/// height of those columns, its rectangle the axis-aligned bounding box of the horizontal
/// triangles within 2 bins of that height. Seen from above, a
/// table's top and a chair's seat are the largest horizontal surfaces of their models, while
/// plinths, shelves and stretchers below them are hidden. Returns nothing when no column is
/// topped by a horizontal triangle. Throws `Error(invalid_argument)` for a non-positive bin or
/// cell, or a footprint of more than 1.6e7 cells. O(F + samples).
[[nodiscard]] inline std::optional<SupportSurface> find_support_surface(
    const TriangleMeshD& mesh, double bin = 0.01, double cell = 0.02, double tolerance_deg = 15.0) {
  if (!(bin > 0.0) || !(cell > 0.0))
    throw Error(Status::invalid_argument, "find_support_surface: bin and cell must be positive");
  const auto F = static_cast<std::size_t>(mesh.triangles.cols());
  if (F == 0 || mesh.vertices.cols() == 0) return std::nullopt;
  const double cos_tol = std::cos(tolerance_deg * std::numbers::pi / 180.0);
  const Eigen::Vector3d lo = mesh.vertices.rowwise().minCoeff(),
                        hi = mesh.vertices.rowwise().maxCoeff();
  const double nxd = std::floor((hi.x() - lo.x()) / cell) + 1,
               nyd = std::floor((hi.y() - lo.y()) / cell) + 1;
  if (!(nxd * nyd <= 1.6e7))
    throw Error(Status::invalid_argument,
                "find_support_surface: the footprint spans more than 1.6e7 cells (wrong unit?)");
  const auto nx = static_cast<std::ptrdiff_t>(nxd), ny = static_cast<std::ptrdiff_t>(nyd);
  std::vector<double> top(static_cast<std::size_t>(nx * ny),
                          -std::numeric_limits<double>::infinity());
  std::vector<std::uint8_t> flat(top.size(), 0);
  for (std::size_t f = 0; f < F; ++f) {
    const Eigen::Vector3d a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
    const Eigen::Vector3d cr = (b - a).cross(c - a);
    const double n = cr.norm();
    if (!(n > 0.0)) continue;
    const bool horizontal = std::abs(cr.z()) / n >= cos_tol;
    const double edge =
        std::max({(b - a).head<2>().norm(), (c - a).head<2>().norm(), (c - b).head<2>().norm()});
    const int steps = std::max(1, static_cast<int>(std::ceil(2.0 * edge / cell)));
    for (int i = 0; i <= steps; ++i)
      for (int j = 0; i + j <= steps; ++j) {
        const double u = static_cast<double>(i) / steps, v = static_cast<double>(j) / steps;
        const Eigen::Vector3d p = a + u * (b - a) + v * (c - a);
        const auto ix = std::clamp<std::ptrdiff_t>(
            static_cast<std::ptrdiff_t>((p.x() - lo.x()) / cell), 0, nx - 1);
        const auto iy = std::clamp<std::ptrdiff_t>(
            static_cast<std::ptrdiff_t>((p.y() - lo.y()) / cell), 0, ny - 1);
        const auto k = static_cast<std::size_t>(ix * ny + iy);
        if (p.z() > top[k]) {
          top[k] = p.z();
          flat[k] = horizontal ? 1 : 0;
        }
      }
  }
  std::map<long, double> count;
  for (std::size_t k = 0; k < top.size(); ++k)
    if (flat[k]) count[static_cast<long>(std::floor((top[k] - lo.z()) / bin))] += 1.0;
  if (count.empty()) return std::nullopt;
  auto pair_count = [&](long k) {
    const auto x = count.find(k), y = count.find(k + 1);
    return (x != count.end() ? x->second : 0.0) + (y != count.end() ? y->second : 0.0);
  };
  long best = 0;
  double best_count = -1.0;
  for (const auto& kv : count)
    if (pair_count(kv.first) > best_count) {
      best_count = pair_count(kv.first);
      best = kv.first;
    }
  SupportSurface s;
  double sz = 0.0, m = 0.0;
  for (std::size_t k = 0; k < top.size(); ++k) {
    if (!flat[k]) continue;
    const long bk = static_cast<long>(std::floor((top[k] - lo.z()) / bin));
    if (bk != best && bk != best + 1) continue;
    sz += top[k];
    m += 1.0;
  }
  s.height = sz / m;
  s.area = m * cell * cell;
  // The rectangle: every horizontal triangle at that height, also where something above hides
  // it (a backrest over the back of a seat), so that the origin is the surface's own centre.
  Eigen::Vector2d rlo = Eigen::Vector2d::Constant(std::numeric_limits<double>::infinity()),
                  rhi = -rlo;
  for (std::size_t f = 0; f < F; ++f) {
    const Eigen::Vector3d a = mesh.corner(f, 0), b = mesh.corner(f, 1), c = mesh.corner(f, 2);
    const Eigen::Vector3d cr = (b - a).cross(c - a);
    const double n = cr.norm();
    if (!(n > 0.0) || std::abs(cr.z()) / n < cos_tol) continue;
    if (std::abs((a.z() + b.z() + c.z()) / 3.0 - s.height) > 2.0 * bin) continue;
    for (const Eigen::Vector3d* p : {&a, &b, &c}) {
      rlo = rlo.cwiseMin(p->head<2>());
      rhi = rhi.cwiseMax(p->head<2>());
    }
  }
  s.centre = 0.5 * (rlo + rhi);
  s.extents = rhi - rlo;
  return s;
}

/// Brings `mesh` (stored as `convention` says) into the canonical frame: rotation
/// (`convention_rotation`), uniform scale (`height_m` / height after rotation, else
/// `metres_per_unit`), then the origin (`ModelOrigin`). Throws `Error(invalid_argument)` for a
/// non-positive or non-finite unit or height, equal up and front axes, an empty or flat mesh
/// when a height is asked, or `surface` on a model without an upward-facing triangle (naming
/// `name`). O(V + F).
[[nodiscard]] inline PreparedModel prepare_model(const TriangleMeshD& mesh,
                                                 const ModelConvention& convention,
                                                 const std::string& name = "model") {
  if (!(convention.metres_per_unit > 0.0) || !std::isfinite(convention.metres_per_unit))
    throw Error(Status::invalid_argument, name + ": the unit must be positive and finite");
  if (convention.height_m &&
      (!(*convention.height_m > 0.0) || !std::isfinite(*convention.height_m)))
    throw Error(Status::invalid_argument, name + ": height must be positive and finite");
  const Eigen::Matrix3d R = convention_rotation(convention.up, convention.front);
  PreparedModel out;
  out.mesh = mesh;
  out.mesh.vertices = R * mesh.vertices;
  double scale = convention.metres_per_unit;
  if (convention.height_m) {
    if (mesh.vertices.cols() == 0)
      throw Error(Status::invalid_argument, name + ": no vertices to scale to a height");
    const double h = out.mesh.vertices.row(2).maxCoeff() - out.mesh.vertices.row(2).minCoeff();
    if (!(h > 0.0)) throw Error(Status::invalid_argument, name + ": the model is flat along up");
    scale = *convention.height_m / h;
  }
  out.mesh.vertices *= scale;
  Eigen::Vector3d origin = Eigen::Vector3d::Zero();
  if (convention.origin == ModelOrigin::surface) {
    out.surface = find_support_surface(out.mesh);
    if (!out.surface)
      throw Error(Status::invalid_argument,
                  name + ": origin = surface, but no triangle is horizontal (wrong up axis?)");
    origin = {out.surface->centre.x(), out.surface->centre.y(), out.surface->height};
  } else if (convention.origin == ModelOrigin::floor && out.mesh.vertices.cols() > 0) {
    const Eigen::Vector3d lo = out.mesh.vertices.rowwise().minCoeff(),
                          hi = out.mesh.vertices.rowwise().maxCoeff();
    origin = {0.5 * (lo.x() + hi.x()), 0.5 * (lo.y() + hi.y()), lo.z()};
  }
  out.mesh.vertices.colwise() -= origin;
  out.T_canonical_file = Similarity3d{R, -origin, scale};
  return out;
}

// ---------------------------------------------------------------------------------------------
// Manifest

namespace detail::prepare {
/// A positive finite number of metres. Throws `Error(invalid_argument)` naming `what`.
inline double parse_length(std::string_view s, std::string_view what) {
  double x = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), x);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !(x > 0.0) || !std::isfinite(x))
    throw Error(Status::invalid_argument, std::string(what) + ": '" + std::string(s) +
                                              "' is not a positive length in metres");
  return x;
}
}  // namespace detail::prepare

/// Metres per unit for "m", "cm", "mm", "in", "ft" or a positive number. Throws
/// `Error(invalid_argument)` naming `what`.
[[nodiscard]] inline double parse_unit(std::string_view s, std::string_view what = "unit") {
  if (s == "m") return 1.0;
  if (s == "cm") return 0.01;
  if (s == "mm") return 0.001;
  if (s == "in") return 0.0254;
  if (s == "ft") return 0.3048;
  double x = 0.0;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), x);
  if (r.ec != std::errc() || r.ptr != s.data() + s.size() || !(x > 0.0) || !std::isfinite(x))
    throw Error(Status::invalid_argument,
                std::string(what) + ": '" + std::string(s) +
                    "' is not a unit (m, cm, mm, in, ft or metres per unit)");
  return x;
}

/// "keep", "surface" or "floor". Throws `Error(invalid_argument)` naming `what`.
[[nodiscard]] inline ModelOrigin parse_model_origin(std::string_view s,
                                                    std::string_view what = "origin") {
  if (s == "keep") return ModelOrigin::keep;
  if (s == "surface") return ModelOrigin::surface;
  if (s == "floor") return ModelOrigin::floor;
  throw Error(Status::invalid_argument,
              std::string(what) + ": '" + std::string(s) + "' is not keep, surface or floor");
}

/// Keys a manifest set: unset keys are inherited (outer manifest, then the caller's default).
struct ConventionOverrides {
  std::optional<SignedAxis> up, front;              ///< `up = ...`, `front = ...`
  std::optional<double> metres_per_unit, height_m;  ///< `unit = ...`, `height = ...`
  std::optional<ModelOrigin> origin;                ///< `origin = keep|surface|floor`
  /// `class = <name>`: the furniture class of the model(s) (not part of the convention; read by
  /// `load_furniture_models`, which otherwise takes the first folder name under the root).
  std::optional<std::string> class_name;
  /// `base` with the set keys replaced. A set `unit` clears an inherited `height` and vice
  /// versa only when both are set here (height wins, as in `prepare_model`).
  [[nodiscard]] ModelConvention apply(ModelConvention base) const {
    if (up) base.up = *up;
    if (front) base.front = *front;
    if (metres_per_unit) {
      base.metres_per_unit = *metres_per_unit;
      base.height_m.reset();
    }
    if (height_m) base.height_m = *height_m;
    if (origin) base.origin = *origin;
    return base;
  }
};

/// A parsed manifest: folder-wide keys and per-file sections (paths as written, '/'-separated,
/// relative to the manifest's folder).
struct ModelManifest {
  ConventionOverrides folder;                        ///< keys before the first `[file]` section
  std::map<std::string, ConventionOverrides> files;  ///< per `[file]` section, by path
};

/// Parses a manifest (format in the file comment). `source` names it in errors. Throws
/// `Error(parse_error)` "<source>:<line>: ..." for a line that is no `key = value` or
/// `[path]`, an unknown key, a bad value or a duplicate section. O(length).
[[nodiscard]] inline ModelManifest parse_model_manifest(std::string_view text,
                                                        std::string_view source = "manifest") {
  ModelManifest m;
  ConventionOverrides* current = &m.folder;
  std::size_t line_no = 0, pos = 0;
  auto trim = [](std::string_view s) {
    while (!s.empty() && (s.front() == ' ' || s.front() == '\t' || s.front() == '\r'))
      s.remove_prefix(1);
    while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
      s.remove_suffix(1);
    return s;
  };
  while (pos <= text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    std::string_view line = text.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    const std::string where = std::string(source) + ":" + std::to_string(line_no) + ": ";
    if (const auto h = line.find('#'); h != std::string_view::npos) line = line.substr(0, h);
    line = trim(line);
    if (line.empty()) continue;
    if (line.front() == '[') {
      if (line.back() != ']' || line.size() < 3)
        throw Error(Status::parse_error, where + "a section is [relative/path]");
      const std::string path(trim(line.substr(1, line.size() - 2)));
      if (m.files.count(path))
        throw Error(Status::parse_error, where + "duplicate section [" + path + "]");
      current = &m.files[path];
      continue;
    }
    const auto eq = line.find('=');
    if (eq == std::string_view::npos)
      throw Error(Status::parse_error, where + "expected 'key = value'");
    const std::string_view key = trim(line.substr(0, eq)), value = trim(line.substr(eq + 1));
    try {
      if (key == "up")
        current->up = parse_signed_axis(value, "up");
      else if (key == "front")
        current->front = parse_signed_axis(value, "front");
      else if (key == "unit")
        current->metres_per_unit = parse_unit(value, "unit");
      else if (key == "height")
        current->height_m = detail::prepare::parse_length(value, "height");
      else if (key == "origin")
        current->origin = parse_model_origin(value, "origin");
      else if (key == "class") {
        if (value.empty()) throw Error(Status::invalid_argument, "class: empty name");
        current->class_name = std::string(value);
      } else
        throw Error(Status::parse_error,
                    "unknown key '" + std::string(key) + "' (up, front, unit, height, origin)");
    } catch (const Error& e) {
      throw Error(Status::parse_error, where + e.what());
    }
    if (eol == text.size()) break;
  }
  return m;
}

/// Reads and parses a manifest file. Throws `Error(io_error)` when it cannot be read and what
/// `parse_model_manifest` throws.
[[nodiscard]] inline ModelManifest load_model_manifest(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(Status::io_error, "cannot open model manifest " + path.string());
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_model_manifest(ss.str(), path.string());
}

}  // namespace cadfit
