#pragma once
/// \file
/// OFF (Object File Format) reader and writer. Reads OFF, COFF, NOFF, CNOFF, STOFF...
/// (vertex lines start with x y z, NOFF variants continue with nx ny nz; anything after is
/// ignored, as are face colours), '#' comments, and ModelNet40's quirk where the counts follow
/// the keyword on the same line ("OFF490 518 0"). Polygons are fan-triangulated.

#include <cstddef>
#include <cstdint>
#include <limits>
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

namespace detail::io {

/// Moves `cur` to the start of the next line holding data (skipping blank and '#' lines) and
/// returns that line without any trailing '#' comment; false at the end of the buffer.
inline bool next_data_line(TextCursor& cur, std::string_view& line, std::size_t& line_no) {
  while (!cur.at_end()) {
    line_no = cur.line;
    std::string_view l = cur.take_line();
    const std::size_t hash = l.find('#');
    if (hash != std::string_view::npos) l = l.substr(0, hash);
    std::size_t b = 0;
    while (b < l.size() && is_blank(l[b])) ++b;
    if (b == l.size()) continue;
    line = l.substr(b);
    return true;
  }
  return false;
}

}  // namespace detail::io

/// Parses an OFF file held in memory (`name` is used in messages). Returns the vertices (with
/// normals for NOFF), the faces fan-triangulated and `polygon_count` = the face count. Throws
/// Error(parse_error) naming the file and line of a problem (bad keyword, counts the file
/// cannot hold, a short vertex line, an index out of range), Error(unsupported) for binary
/// OFF and 4OFF / nOFF. O(file size).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_off(std::string_view bytes, std::string_view name = "<off>") {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  std::string_view line;
  std::size_t line_no = 1;
  if (!next_data_line(cur, line, line_no)) fail(name, "empty file, expected 'OFF'");
  const std::size_t kw = line.find("OFF");
  std::string_view prefix = kw == std::string_view::npos ? line : line.substr(0, kw);
  bool ok = kw != std::string_view::npos && kw <= 4;
  bool normals = false;
  for (char c : prefix) {
    if (c == 'N')
      normals = true;
    else if (c == '4' || c == 'n')
      throw Error(Status::unsupported, std::string(name) + ":" + std::to_string(line_no) +
                                           ": 4OFF / nOFF is not supported");
    else if (c != 'C' && c != 'S' && c != 'T')
      ok = false;
  }
  if (!ok) fail_line(name, line_no, "expected the keyword 'OFF', found " + quote(line));
  std::string_view counts = line.substr(kw + 3);
  {
    TextCursor t(counts, name);
    const std::string_view first = t.token();
    if (first == "BINARY")
      throw Error(Status::unsupported, std::string(name) + ": binary OFF is not supported");
  }
  std::size_t counts_line = line_no;
  {
    std::size_t b = 0;
    while (b < counts.size() && is_blank(counts[b])) ++b;
    if (b == counts.size()) {
      if (!next_data_line(cur, counts, counts_line))
        fail_line(name, cur.line, "expected the vertex, face and edge counts");
    }
  }
  TextCursor cl(counts, name);
  cl.line = counts_line;
  const auto nv = cl.number<std::uint64_t>("the vertex count", false);
  const auto nf = cl.number<std::uint64_t>("the face count", false);
  const std::size_t remaining = cur.remaining();
  // A vertex line takes at least 6 bytes ("0 0 0\n"), a face line at least 2 ("0\n").
  if (nv > remaining / 6 + 1 || nv > std::numeric_limits<std::uint32_t>::max())
    fail_line(name, counts_line,
              "vertex count " + std::to_string(nv) + " does not fit in the " +
                  std::to_string(remaining) + " bytes left");
  if (nf > remaining / 2 + 1)
    fail_line(name, counts_line,
              "face count " + std::to_string(nf) + " does not fit in the " +
                  std::to_string(remaining) + " bytes left");

  FileContents<S> out;
  const auto V = static_cast<Eigen::Index>(nv);
  out.cloud.points.resize(3, V);
  if (normals) out.cloud.normals.resize(3, V);
  for (Eigen::Index i = 0; i < V; ++i) {
    if (!next_data_line(cur, line, line_no))
      fail_line(name, cur.line,
                "file ends after " + std::to_string(i) + " of " + std::to_string(nv) + " vertices");
    TextCursor lc(line, name);
    lc.line = line_no;
    for (int k = 0; k < 3; ++k) out.cloud.points(k, i) = lc.number<S>("a vertex coordinate", false);
    if (normals)
      for (int k = 0; k < 3; ++k)
        out.cloud.normals(k, i) = lc.number<S>("a normal component", false);
  }
  std::vector<std::uint32_t> flat, corners;
  flat.reserve(static_cast<std::size_t>(std::min<std::uint64_t>(nf, remaining / 8)) * 3);
  for (std::uint64_t f = 0; f < nf; ++f) {
    if (!next_data_line(cur, line, line_no))
      fail_line(name, cur.line,
                "file ends after " + std::to_string(f) + " of " + std::to_string(nf) + " faces");
    TextCursor lc(line, name);
    lc.line = line_no;
    const auto k = lc.number<std::uint64_t>("a face corner count", false);
    if (k > line.size()) lc.fail("face corner count " + std::to_string(k) + " exceeds the line");
    corners.clear();
    for (std::uint64_t c = 0; c < k; ++c) {
      const auto idx = lc.number<std::int64_t>("a vertex index", false);
      if (idx < 0 || static_cast<std::uint64_t>(idx) >= nv)
        lc.fail("face " + std::to_string(f) + " refers to vertex " + std::to_string(idx) + " of " +
                std::to_string(nv));
      corners.push_back(static_cast<std::uint32_t>(idx));
    }
    fan_triangulate(corners, flat);
  }
  out.polygon_count = static_cast<std::size_t>(nf);
  out.triangles = to_triangles(flat);
  out.width = static_cast<std::size_t>(nv);
  return out;
}

namespace detail::io {
template <class S>
std::string format_off(const Eigen::Matrix<S, 3, Eigen::Dynamic>& v,
                       const Eigen::Matrix<S, 3, Eigen::Dynamic>* normals,
                       const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>* tri) {
  const bool nrm = normals && normals->cols() == v.cols() && v.cols() > 0;
  const Eigen::Index f = tri ? tri->cols() : 0;
  std::string out = nrm ? "NOFF\n" : "OFF\n";
  out += std::to_string(v.cols()) + " " + std::to_string(f) + " 0\n";
  out.reserve(out.size() + static_cast<std::size_t>(v.cols()) * (nrm ? 120 : 60) +
              static_cast<std::size_t>(f) * 30);
  for (Eigen::Index i = 0; i < v.cols(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (k) out += ' ';
      append_number(out, v(k, i));
    }
    if (nrm)
      for (int k = 0; k < 3; ++k) {
        out += ' ';
        append_number(out, (*normals)(k, i));
      }
    out += '\n';
  }
  for (Eigen::Index j = 0; j < f; ++j) {
    out += '3';
    for (int k = 0; k < 3; ++k) {
      out += ' ';
      append_number(out, (*tri)(k, j));
    }
    out += '\n';
  }
  return out;
}
}  // namespace detail::io

/// The text of an OFF file holding `mesh` (shortest round-trip numbers). O(V + F).
template <std::floating_point S>
[[nodiscard]] std::string format_off(const TriangleMesh<S>& mesh) {
  return detail::io::format_off<S>(mesh.vertices, nullptr, &mesh.triangles);
}
/// The text of an OFF (NOFF when it has normals) file holding the points of `cloud`, no faces.
template <std::floating_point S>
[[nodiscard]] std::string format_off(const Cloud<S>& cloud) {
  return detail::io::format_off<S>(cloud.points, &cloud.normals, nullptr);
}

}  // namespace cadfit
