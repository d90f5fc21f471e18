#pragma once
/// \file
/// PLY (Stanford polygon file) reader and writer: ascii, binary_little_endian and
/// binary_big_endian; vertex x y z (any scalar type) with optional nx ny nz; faces from the
/// `vertex_indices` / `vertex_index` list of the `face` element (any count and index type),
/// fan-triangulated. Every other element and property (colours, confidence, range grids...)
/// is skipped.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/detail/fields.hpp"
#include "cadfit/io/options.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

namespace detail::io {

struct PlyProperty {
  std::string name;
  ScalarType type = ScalarType::f32;  // value type (list: item type)
  bool is_list = false;
  ScalarType count_type = ScalarType::u8;
};

struct PlyElement {
  std::string name;
  std::uint64_t count = 0;
  std::vector<PlyProperty> properties;
  std::size_t line = 0;
};

inline bool ply_type(std::string_view s, ScalarType& t) {
  if (s == "char" || s == "int8")
    t = ScalarType::i8;
  else if (s == "uchar" || s == "uint8")
    t = ScalarType::u8;
  else if (s == "short" || s == "int16")
    t = ScalarType::i16;
  else if (s == "ushort" || s == "uint16")
    t = ScalarType::u16;
  else if (s == "int" || s == "int32")
    t = ScalarType::i32;
  else if (s == "uint" || s == "uint32")
    t = ScalarType::u32;
  else if (s == "float" || s == "float32")
    t = ScalarType::f32;
  else if (s == "double" || s == "float64")
    t = ScalarType::f64;
  else
    return false;
  return true;
}

enum class PlyFormat { ascii, binary_le, binary_be };

// Slots of the vertex element: 0..2 = x y z, 3..5 = nx ny nz, -1 = skipped.
inline int ply_vertex_slot(std::string_view n) {
  return point_field_slot(n);
}

}  // namespace detail::io

/// Parses a PLY file held in memory. `name` is used in error messages only.
/// Returns the vertices (with normals when the vertex element has nx ny nz), the faces of the
/// `face` element fan-triangulated, and `polygon_count` = the face count. Throws
/// `Error(parse_error)` naming the file and the line (ascii) or byte offset (binary) of the
/// problem for a malformed or truncated file, a face index outside the vertices, or counts the
/// file's size cannot hold. O(file size); no allocation per element. Thread-safe (no shared state).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_ply(std::string_view bytes, std::string_view name = "<ply>") {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  // --- header ---
  {
    const std::string_view magic = cur.take_line();
    if (magic != "ply")
      fail_line(name, 1, "expected 'ply' as the first line, found " + quote(magic));
  }
  PlyFormat format = PlyFormat::ascii;
  bool have_format = false;
  std::vector<PlyElement> elements;
  bool ended = false;
  while (!cur.at_end()) {
    const std::size_t line_no = cur.line;
    TextCursor lc(cur.take_line(), name);
    lc.line = line_no;
    const std::string_view key = lc.token();
    if (key.empty() || key == "comment" || key == "obj_info") continue;
    if (key == "end_header") {
      ended = true;
      break;
    }
    if (key == "format") {
      const std::string_view f = lc.token();
      if (f == "ascii")
        format = PlyFormat::ascii;
      else if (f == "binary_little_endian")
        format = PlyFormat::binary_le;
      else if (f == "binary_big_endian")
        format = PlyFormat::binary_be;
      else
        lc.fail("unknown PLY format " + quote(f) +
                " (expected ascii, binary_little_endian or binary_big_endian)");
      have_format = true;
    } else if (key == "element") {
      PlyElement e;
      e.name = std::string(lc.token());
      e.line = line_no;
      if (e.name.empty()) lc.fail("expected an element name");
      e.count = lc.number<std::uint64_t>("an element count", false);
      elements.push_back(std::move(e));
    } else if (key == "property") {
      if (elements.empty()) lc.fail("property before any element");
      PlyProperty pr;
      std::string_view t = lc.token();
      if (t == "list") {
        pr.is_list = true;
        const std::string_view ct = lc.token();
        if (!ply_type(ct, pr.count_type)) lc.fail("unknown list count type " + quote(ct));
        t = lc.token();
      }
      if (!ply_type(t, pr.type)) lc.fail("unknown property type " + quote(t));
      pr.name = std::string(lc.token());
      if (pr.name.empty()) lc.fail("expected a property name");
      elements.back().properties.push_back(std::move(pr));
    } else {
      lc.fail("unknown PLY header keyword " + quote(key));
    }
  }
  if (!ended) fail_line(name, cur.line, "the header has no 'end_header' line");
  if (!have_format) fail(name, "the header has no 'format' line");

  // --- element roles ---
  int vertex_element = -1, face_element = -1, face_list = -1;
  int slot_prop[6] = {-1, -1, -1, -1, -1, -1};
  for (std::size_t ei = 0; ei < elements.size(); ++ei) {
    const PlyElement& e = elements[ei];
    if (e.name == "vertex" && vertex_element < 0) {
      vertex_element = static_cast<int>(ei);
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
        const int s = ply_vertex_slot(e.properties[pi].name);
        if (s < 0 || slot_prop[s] >= 0) continue;
        if (e.properties[pi].is_list)
          fail_line(name, e.line, "vertex property " + quote(e.properties[pi].name) + " is a list");
        slot_prop[s] = static_cast<int>(pi);
      }
      if (slot_prop[0] < 0 || slot_prop[1] < 0 || slot_prop[2] < 0)
        fail_line(name, e.line, "the vertex element lacks one of the properties x, y, z");
    } else if (e.name == "face" && face_element < 0) {
      face_element = static_cast<int>(ei);
      for (std::size_t pi = 0; pi < e.properties.size(); ++pi)
        if (e.properties[pi].is_list && (e.properties[pi].name == "vertex_indices" ||
                                         e.properties[pi].name == "vertex_index")) {
          face_list = static_cast<int>(pi);
          break;
        }
    }
  }
  if (vertex_element < 0) fail(name, "the header declares no 'vertex' element");
  const bool has_normals = slot_prop[3] >= 0 && slot_prop[4] >= 0 && slot_prop[5] >= 0;
  const std::uint64_t vertex_count = elements[static_cast<std::size_t>(vertex_element)].count;
  if (vertex_count > std::numeric_limits<std::uint32_t>::max())
    fail_line(name, elements[static_cast<std::size_t>(vertex_element)].line,
              "vertex count " + std::to_string(vertex_count) + " exceeds 2^32 - 1");

  FileContents<S> out;
  std::vector<std::uint32_t> flat;
  std::vector<std::uint32_t> corners;
  const std::size_t body_offset = cur.offset();
  const std::size_t body_size = bytes.size() - body_offset;

  // Count sanity against the bytes left: an element with k scalar properties needs at least
  // 2k - 1 bytes in ascii ("0 0 0") and its fixed sizes in binary.
  for (const PlyElement& e : elements) {
    if (e.properties.empty() || e.count == 0) continue;
    std::uint64_t min_bytes = 0;
    for (const PlyProperty& pr : e.properties)
      min_bytes += format == PlyFormat::ascii
                       ? 2
                       : (pr.is_list ? type_size(pr.count_type) : type_size(pr.type));
    if (e.count > (static_cast<std::uint64_t>(body_size) + 1) / min_bytes)
      fail_line(name, e.line,
                "element '" + e.name + "' declares " + std::to_string(e.count) +
                    " entries but the file has only " + std::to_string(body_size) +
                    " bytes of data");
  }

  const auto V = static_cast<Eigen::Index>(vertex_count);
  out.cloud.points.resize(3, V);
  if (has_normals) out.cloud.normals.resize(3, V);
  S* pts = out.cloud.points.data();
  S* nrm = has_normals ? out.cloud.normals.data() : nullptr;

  if (format == PlyFormat::ascii) {
    for (std::size_t ei = 0; ei < elements.size(); ++ei) {
      const PlyElement& e = elements[ei];
      if (e.properties.empty()) continue;
      const bool is_vertex = static_cast<int>(ei) == vertex_element;
      const bool is_face = static_cast<int>(ei) == face_element && face_list >= 0;
      if (is_face)
        flat.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(e.count, body_size / 4)) * 3);
      const std::size_t np = e.properties.size();
      std::vector<int> slot_of(np, -1);
      if (is_vertex)
        for (int s = 0; s < 6; ++s)
          if (slot_prop[s] >= 0 && (s < 3 || has_normals))
            slot_of[static_cast<std::size_t>(slot_prop[s])] = s;
      for (std::uint64_t i = 0; i < e.count; ++i) {
        for (std::size_t pi = 0; pi < np; ++pi) {
          const PlyProperty& pr = e.properties[pi];
          if (pr.is_list) {
            const auto n = cur.number<std::int64_t>("a list count", true);
            if (n < 0 || static_cast<std::uint64_t>(n) > cur.remaining())
              cur.fail("list count " + std::to_string(n) + " of element '" + e.name +
                       "' is negative or exceeds the file");
            const bool take = is_face && static_cast<int>(pi) == face_list;
            if (take) corners.clear();
            for (std::int64_t k = 0; k < n; ++k) {
              if (take) {
                const auto idx = cur.number<std::int64_t>("a vertex index", true);
                if (idx < 0 || static_cast<std::uint64_t>(idx) >= vertex_count)
                  cur.fail("face " + std::to_string(i) + " refers to vertex " +
                           std::to_string(idx) + " of " + std::to_string(vertex_count));
                corners.push_back(static_cast<std::uint32_t>(idx));
              } else {
                (void)cur.number<double>("a list item", true);
              }
            }
            if (take) {
              fan_triangulate(corners, flat);
              ++out.polygon_count;
            }
          } else {
            const int s = slot_of[pi];
            if (s >= 0) {
              const S v = cur.number<S>("a vertex coordinate", true);
              if (s < 3)
                pts[3 * i + static_cast<std::uint64_t>(s)] = v;
              else
                nrm[3 * i + static_cast<std::uint64_t>(s - 3)] = v;
            } else {
              (void)cur.number<double>("a property value", true);
            }
          }
        }
      }
    }
  } else {
    const bool swap = (format == PlyFormat::binary_le) != host_is_little_endian();
    const char* base = bytes.data();
    const char* p = base + body_offset;
    const char* end = base + bytes.size();
    auto need = [&](std::size_t n, const std::string& what) {
      if (static_cast<std::size_t>(end - p) < n)
        fail_offset(name, static_cast<std::size_t>(p - base), "file truncated: expected " + what);
    };
    for (std::size_t ei = 0; ei < elements.size(); ++ei) {
      const PlyElement& e = elements[ei];
      if (e.properties.empty()) continue;
      const bool is_vertex = static_cast<int>(ei) == vertex_element;
      const bool is_face = static_cast<int>(ei) == face_element && face_list >= 0;
      bool fixed = true;
      std::size_t stride = 0;
      for (const PlyProperty& pr : e.properties) {
        if (pr.is_list)
          fixed = false;
        else
          stride += type_size(pr.type);
      }
      if (fixed) {
        if (static_cast<std::uint64_t>(end - p) / stride < e.count)
          fail_offset(name, static_cast<std::size_t>(p - base),
                      "file truncated: element '" + e.name + "' needs " + std::to_string(e.count) +
                          " x " + std::to_string(stride) + " bytes, " + std::to_string(end - p) +
                          " remain");
        if (is_vertex) {
          std::size_t off[6] = {0, 0, 0, 0, 0, 0};
          ScalarType typ[6] = {};
          std::size_t acc = 0;
          for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
            for (int s = 0; s < 6; ++s)
              if (slot_prop[s] == static_cast<int>(pi)) {
                off[s] = acc;
                typ[s] = e.properties[pi].type;
              }
            acc += type_size(e.properties[pi].type);
          }
          const bool all_float =
              typ[0] == ScalarType::f32 && typ[1] == ScalarType::f32 && typ[2] == ScalarType::f32;
          for (std::uint64_t i = 0; i < e.count; ++i, p += stride) {
            if (all_float) {
              for (int s = 0; s < 3; ++s)
                pts[3 * i + static_cast<std::uint64_t>(s)] =
                    static_cast<S>(load<float>(p + off[s], swap));
            } else {
              for (int s = 0; s < 3; ++s)
                pts[3 * i + static_cast<std::uint64_t>(s)] =
                    static_cast<S>(load_as_double(p + off[s], typ[s], swap));
            }
            if (has_normals) {
              for (int s = 3; s < 6; ++s)
                nrm[3 * i + static_cast<std::uint64_t>(s - 3)] =
                    typ[s] == ScalarType::f32
                        ? static_cast<S>(load<float>(p + off[s], swap))
                        : static_cast<S>(load_as_double(p + off[s], typ[s], swap));
            }
          }
        } else {
          p += static_cast<std::size_t>(e.count) * stride;
        }
        continue;
      }
      if (is_face)
        flat.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(
                         e.count, static_cast<std::uint64_t>(end - p) / 4)) *
                     3);
      for (std::uint64_t i = 0; i < e.count; ++i) {
        for (std::size_t pi = 0; pi < e.properties.size(); ++pi) {
          const PlyProperty& pr = e.properties[pi];
          if (!pr.is_list) {
            need(type_size(pr.type),
                 "property '" + pr.name + "' of element '" + e.name + "' " + std::to_string(i));
            if (is_vertex) {
              for (int s = 0; s < (has_normals ? 6 : 3); ++s)
                if (slot_prop[s] == static_cast<int>(pi)) {
                  const auto v = static_cast<S>(load_as_double(p, pr.type, swap));
                  if (s < 3)
                    pts[3 * i + static_cast<std::uint64_t>(s)] = v;
                  else
                    nrm[3 * i + static_cast<std::uint64_t>(s - 3)] = v;
                }
            }
            p += type_size(pr.type);
            continue;
          }
          const std::size_t cs = type_size(pr.count_type);
          need(cs, "the list count of element '" + e.name + "' " + std::to_string(i));
          const std::int64_t n = load_as_int(p, pr.count_type, swap);
          if (n < 0)
            fail_offset(name, static_cast<std::size_t>(p - base),
                        "negative list count " + std::to_string(n));
          p += cs;
          const std::size_t is = type_size(pr.type);
          if (static_cast<std::uint64_t>(n) > static_cast<std::uint64_t>(end - p) / is)
            fail_offset(name, static_cast<std::size_t>(p - base),
                        "file truncated: list of " + std::to_string(n) + " items of element '" +
                            e.name + "' " + std::to_string(i));
          if (is_face && static_cast<int>(pi) == face_list) {
            corners.clear();
            for (std::int64_t k = 0; k < n; ++k, p += is) {
              const std::int64_t idx = load_as_int(p, pr.type, swap);
              if (idx < 0 || static_cast<std::uint64_t>(idx) >= vertex_count)
                fail_offset(name, static_cast<std::size_t>(p - base),
                            "face " + std::to_string(i) + " refers to vertex " +
                                std::to_string(idx) + " of " + std::to_string(vertex_count));
              corners.push_back(static_cast<std::uint32_t>(idx));
            }
            fan_triangulate(corners, flat);
            ++out.polygon_count;
          } else {
            p += static_cast<std::size_t>(n) * is;
          }
        }
      }
    }
  }
  out.triangles = to_triangles(flat);
  out.width = static_cast<std::size_t>(vertex_count);
  out.height = 1;
  return out;
}

namespace detail::io {

template <class S>
std::string format_ply(const Eigen::Matrix<S, 3, Eigen::Dynamic>& points,
                       const Eigen::Matrix<S, 3, Eigen::Dynamic>* normals,
                       const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>* triangles,
                       Encoding encoding) {
  const char* type = sizeof(S) == 4 ? "float" : "double";
  const Eigen::Index n = points.cols();
  const bool with_normals = normals != nullptr && normals->cols() == n && n > 0;
  std::string out = "ply\nformat ";
  bool binary = true, swap = false;
  if (encoding == Encoding::ascii) {
    out += "ascii";
    binary = false;
  } else if (encoding == Encoding::binary) {
    out += "binary_little_endian";
    swap = !host_is_little_endian();
  } else if (encoding == Encoding::binary_big_endian) {
    out += "binary_big_endian";
    swap = host_is_little_endian();
  } else {
    throw Error(Status::unsupported, "write PLY: encoding binary_compressed is not a PLY encoding");
  }
  out += " 1.0\ncomment written by cadfit\nelement vertex " + std::to_string(n) + "\n";
  for (const char* a : {"x", "y", "z"}) out += std::string("property ") + type + " " + a + "\n";
  if (with_normals)
    for (const char* a : {"nx", "ny", "nz"})
      out += std::string("property ") + type + " " + a + "\n";
  const Eigen::Index f = triangles ? triangles->cols() : 0;
  if (triangles)
    out += "element face " + std::to_string(f) + "\nproperty list uchar uint vertex_indices\n";
  out += "end_header\n";
  out.reserve(out.size() +
              static_cast<std::size_t>(n) * (with_normals ? 6 : 3) * (binary ? sizeof(S) : 26) +
              static_cast<std::size_t>(f) * (binary ? 13 : 36));
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int k = 0; k < (with_normals ? 6 : 3); ++k) {
      const S v = k < 3 ? points(k, i) : (*normals)(k - 3, i);
      if (binary) {
        store<S>(out, v, swap);
      } else {
        if (k) out += ' ';
        append_number(out, v);
      }
    }
    if (!binary) out += '\n';
  }
  for (Eigen::Index j = 0; j < f; ++j) {
    if (binary) {
      out += static_cast<char>(3);
      for (int k = 0; k < 3; ++k) store<std::uint32_t>(out, (*triangles)(k, j), swap);
    } else {
      out += '3';
      for (int k = 0; k < 3; ++k) {
        out += ' ';
        append_number(out, (*triangles)(k, j));
      }
      out += '\n';
    }
  }
  return out;
}

}  // namespace detail::io

/// The bytes of a PLY file holding `cloud` (x y z, plus nx ny nz when it has normals) as
/// `float` for S = float and `double` for S = double. `encoding`: ascii, binary (little endian)
/// or binary_big_endian; ascii numbers are written shortest-round-trip, so they read back
/// exactly. Throws Error(unsupported) for binary_compressed. O(N).
template <std::floating_point S>
[[nodiscard]] std::string format_ply(const Cloud<S>& cloud, Encoding encoding = Encoding::binary) {
  return detail::io::format_ply<S>(cloud.points, &cloud.normals, nullptr, encoding);
}
/// The bytes of a PLY file holding `mesh` (vertex x y z and a face element of triangles). O(V + F).
template <std::floating_point S>
[[nodiscard]] std::string format_ply(const TriangleMesh<S>& mesh,
                                     Encoding encoding = Encoding::binary) {
  return detail::io::format_ply<S>(mesh.vertices, nullptr, &mesh.triangles, encoding);
}

}  // namespace cadfit
