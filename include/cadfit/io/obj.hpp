#pragma once
/// \file
/// Wavefront OBJ reader and writer (geometry only): `v x y z [w]` and `f` lines with corners
/// `i`, `i/t`, `i//n` or `i/t/n` (1-based, negative = relative to the vertices read so far);
/// polygons are fan-triangulated. Every other statement (vt, vn, vp, usemtl, mtllib, o, g, s,
/// l, p, ...) is ignored.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/options.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// Parses an OBJ file held in memory (`name` is used in messages). Returns the `v` vertices,
/// the `f` faces fan-triangulated and `polygon_count` = the number of `f` lines. Throws
/// Error(parse_error) naming the file and line of a bad number, a zero index or an index
/// outside the vertices. O(file size).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_obj(std::string_view bytes, std::string_view name = "<obj>") {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  ColumnBuffer<S> verts;
  std::vector<std::uint32_t> flat, corners;
  std::size_t forward_line = 0;  // first line with an index beyond the vertices read so far
  std::size_t polygons = 0;
  while (!cur.at_end()) {
    cur.skip_blanks();
    if (cur.at_eol()) {
      cur.next_line();
      continue;
    }
    const char c0 = *cur.p;
    const char c1 = cur.p + 1 < cur.end ? cur.p[1] : '\n';
    if (c0 == 'v' && is_blank(c1)) {
      ++cur.p;
      const S x = cur.number<S>("a vertex x", false);
      const S y = cur.number<S>("a vertex y", false);
      const S z = cur.number<S>("a vertex z", false);
      verts.push(x, y, z);
      cur.next_line();
    } else if (c0 == 'f' && is_blank(c1)) {
      ++cur.p;
      corners.clear();
      const std::size_t line_no = cur.line;
      for (;;) {
        cur.skip_blanks();
        if (cur.at_eol()) break;
        if (*cur.p == '\\') {  // line continuation
          cur.next_line();
          continue;
        }
        std::int64_t idx = 0;
        const char* e = parse_number(cur.p, cur.end, idx);
        if (e == nullptr) cur.fail("expected a vertex index, found " + quote(cur.peek_token()));
        if (idx == 0) cur.fail("vertex index 0 (OBJ indices start at 1)");
        const auto nvert = static_cast<std::int64_t>(verts.cols());
        std::int64_t zero_based = idx > 0 ? idx - 1 : nvert + idx;
        if (zero_based < 0)
          cur.fail("relative vertex index " + std::to_string(idx) + " before the first vertex");
        if (zero_based > 0xfffffffeLL)
          cur.fail("vertex index " + std::to_string(idx) + " too large");
        cur.p = e;
        while (cur.p < cur.end &&
               !is_space(*cur.p)) {  // skip /t/n, checking it is numbers and slashes
          const char ch = *cur.p;
          if (ch != '/' && ch != '-' && ch != '+' && (ch < '0' || ch > '9'))
            cur.fail("bad face corner " + quote(cur.peek_token()));
          ++cur.p;
        }
        if (zero_based >= nvert && forward_line == 0) forward_line = line_no;
        corners.push_back(static_cast<std::uint32_t>(zero_based));
      }
      fan_triangulate(corners, flat);
      ++polygons;
      cur.next_line();
    } else {
      cur.next_line();
    }
  }
  FileContents<S> out;
  out.cloud.points = verts.matrix();
  for (std::size_t i = 0; i < flat.size(); ++i)
    if (flat[i] >= verts.cols())
      fail_line(name, forward_line,
                "face vertex " + std::to_string(flat[i] + 1) + " is beyond the " +
                    std::to_string(verts.cols()) + " vertices of the file");
  out.triangles = to_triangles(flat);
  out.polygon_count = polygons;
  out.width = verts.cols();
  return out;
}

namespace detail::io {
template <class S>
std::string format_obj(const Eigen::Matrix<S, 3, Eigen::Dynamic>& v,
                       const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>* tri) {
  std::string out = "# written by cadfit\n";
  out.reserve(static_cast<std::size_t>(v.cols()) * 60 +
              (tri ? static_cast<std::size_t>(tri->cols()) * 30 : 0));
  for (Eigen::Index i = 0; i < v.cols(); ++i) {
    out += 'v';
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_number(out, v(k, i));
    }
    out += '\n';
  }
  if (tri)
    for (Eigen::Index j = 0; j < tri->cols(); ++j) {
      out += 'f';
      for (int k = 0; k < 3; ++k) {
        out += ' ';
        append_number(out, static_cast<std::uint64_t>((*tri)(k, j)) + 1);
      }
      out += '\n';
    }
  return out;
}
}  // namespace detail::io

/// The text of an OBJ file holding `mesh` (v and f lines, shortest round-trip numbers). O(V + F).
template <std::floating_point S>
[[nodiscard]] std::string format_obj(const TriangleMesh<S>& mesh) {
  return detail::io::format_obj<S>(mesh.vertices, &mesh.triangles);
}
/// The text of an OBJ file holding the points of `cloud` as `v` lines (normals are not written).
template <std::floating_point S>
[[nodiscard]] std::string format_obj(const Cloud<S>& cloud) {
  return detail::io::format_obj<S>(cloud.points, nullptr);
}

}  // namespace cadfit
