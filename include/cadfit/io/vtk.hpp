#pragma once
/// \file
/// Legacy VTK reader (ASCII POLYDATA, as libpointmatcher writes it): POINTS, VERTICES, LINES,
/// TRIANGLE_STRIPS (skipped), POLYGONS (fan-triangulated), POINT_DATA with NORMALS (read) and
/// SCALARS / COLOR_SCALARS / VECTORS / TEXTURE_COORDINATES / FIELD arrays (skipped),
/// CELL_DATA (skipped). Also a writer of the same subset.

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

/// Parses a legacy ASCII VTK POLYDATA file held in memory (`name` is used in messages).
/// Returns the POINTS (with POINT_DATA NORMALS when present) and the POLYGONS fan-triangulated.
/// Throws Error(unsupported) for BINARY files and datasets other than POLYDATA, and
/// Error(parse_error) naming the file and line of any other problem. O(file size).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_vtk(std::string_view bytes, std::string_view name = "<vtk>") {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  const std::string_view magic = cur.take_line();
  if (magic.substr(0, 14) != "# vtk DataFile")
    fail_line(name, 1, "expected '# vtk DataFile Version ...', found " + quote(magic));
  (void)cur.take_line();  // title
  {
    const std::size_t line_no = cur.line;
    const std::string_view enc = cur.take_line();
    if (iequals(enc, "BINARY"))
      throw Error(Status::unsupported, std::string(name) + ": binary legacy VTK is not supported");
    if (!iequals(enc, "ASCII"))
      fail_line(name, line_no, "expected ASCII or BINARY, found " + quote(enc));
  }
  FileContents<S> out;
  std::vector<std::uint32_t> flat, corners;
  std::uint64_t npoints = 0;
  bool have_points = false, in_point_data = false, dataset = false;
  std::uint64_t attribute_count = 0;  // tuples of the current POINT_DATA / CELL_DATA block
  auto count = [&](const char* what) {
    const auto n = cur.number<std::uint64_t>(what, false);
    if (n > cur.remaining())
      cur.fail(std::string(what) + " " + std::to_string(n) + " exceeds the bytes left in the file");
    return n;
  };
  auto skip_numbers = [&](std::uint64_t n, const char* what) {
    if (n > cur.remaining())
      cur.fail(std::string("expected ") + std::to_string(n) + " values, more than the bytes left");
    for (std::uint64_t i = 0; i < n; ++i) {
      cur.skip_space();
      if (cur.token().empty()) cur.fail(std::string("file ends inside ") + what);
    }
  };
  for (;;) {
    cur.skip_space();
    if (cur.at_end()) break;
    const std::string_view key = cur.token();
    if (key == "DATASET") {
      const std::string_view type = cur.token();
      if (type != "POLYDATA")
        throw Error(Status::unsupported, std::string(name) + ": VTK dataset " + quote(type) +
                                             " is not supported (POLYDATA only)");
      dataset = true;
    } else if (key == "POINTS") {
      if (!dataset) cur.fail("POINTS before DATASET POLYDATA");
      npoints = count("the point count");
      if (npoints > 0xffffffffu) cur.fail("too many points");
      (void)cur.token();  // type
      out.cloud.points.resize(3, static_cast<Eigen::Index>(npoints));
      S* d = out.cloud.points.data();
      for (std::uint64_t i = 0; i < 3 * npoints; ++i)
        d[i] = cur.number<S>("a point coordinate", true);
      have_points = true;
    } else if (key == "VERTICES" || key == "LINES" || key == "TRIANGLE_STRIPS") {
      (void)count("the cell count");
      skip_numbers(count("the cell list size"), "a cell list");
    } else if (key == "POLYGONS") {
      if (!have_points) cur.fail("POLYGONS before POINTS");
      const auto n = count("the polygon count");
      const auto size = count("the polygon list size");
      std::uint64_t used = 0;
      flat.reserve(static_cast<std::size_t>(n) * 3);
      for (std::uint64_t i = 0; i < n; ++i) {
        const auto k = cur.number<std::uint64_t>("a polygon size", true);
        used += k + 1;
        if (used > size) cur.fail("polygons exceed the declared list size " + std::to_string(size));
        corners.clear();
        for (std::uint64_t c = 0; c < k; ++c) {
          const auto idx = cur.number<std::int64_t>("a point index", true);
          if (idx < 0 || static_cast<std::uint64_t>(idx) >= npoints)
            cur.fail("polygon " + std::to_string(i) + " refers to point " + std::to_string(idx) +
                     " of " + std::to_string(npoints));
          corners.push_back(static_cast<std::uint32_t>(idx));
        }
        fan_triangulate(corners, flat);
        ++out.polygon_count;
      }
    } else if (key == "POINT_DATA" || key == "CELL_DATA") {
      attribute_count = count("the attribute tuple count");
      in_point_data = key == "POINT_DATA";
      if (in_point_data && attribute_count != npoints)
        cur.fail("POINT_DATA " + std::to_string(attribute_count) + " differs from the " +
                 std::to_string(npoints) + " points");
    } else if (key == "NORMALS") {
      (void)cur.token();
      (void)cur.token();
      if (in_point_data) {
        out.cloud.normals.resize(3, static_cast<Eigen::Index>(npoints));
        S* d = out.cloud.normals.data();
        for (std::uint64_t i = 0; i < 3 * npoints; ++i)
          d[i] = cur.number<S>("a normal component", true);
      } else {
        skip_numbers(3 * attribute_count, "NORMALS");
      }
    } else if (key == "SCALARS") {
      (void)cur.token();
      (void)cur.token();
      cur.skip_blanks();
      std::uint64_t comps = 1;
      if (!cur.at_eol()) comps = cur.number<std::uint64_t>("the component count", false);
      if (comps == 0 || comps > 4) cur.fail("SCALARS component count must be 1..4");
      cur.skip_space();
      if (cur.token() == "LOOKUP_TABLE") {
        (void)cur.token();
      } else {
        cur.fail("expected LOOKUP_TABLE after SCALARS");
      }
      skip_numbers(comps * attribute_count, "SCALARS");
    } else if (key == "LOOKUP_TABLE") {
      (void)cur.token();
      skip_numbers(4 * count("the lookup table size"), "LOOKUP_TABLE");
    } else if (key == "COLOR_SCALARS") {
      (void)cur.token();
      const auto k = count("the colour component count");
      skip_numbers(k * attribute_count, "COLOR_SCALARS");
    } else if (key == "VECTORS") {
      (void)cur.token();
      (void)cur.token();
      skip_numbers(3 * attribute_count, "VECTORS");
    } else if (key == "TEXTURE_COORDINATES") {
      (void)cur.token();
      const auto k = count("the texture dimension");
      (void)cur.token();
      skip_numbers(k * attribute_count, "TEXTURE_COORDINATES");
    } else if (key == "FIELD") {
      (void)cur.token();
      const auto arrays = count("the array count");
      for (std::uint64_t a = 0; a < arrays; ++a) {
        (void)cur.token();
        const auto comps = count("the component count");
        const auto tuples = count("the tuple count");
        (void)cur.token();
        if (comps != 0 && tuples > cur.remaining() / comps)
          cur.fail("FIELD array larger than the file");
        skip_numbers(comps * tuples, "a FIELD array");
      }
    } else {
      cur.fail("unexpected VTK keyword " + quote(key));
    }
  }
  if (!have_points) fail(name, "no POINTS section");
  out.triangles = to_triangles(flat);
  out.width = static_cast<std::size_t>(npoints);
  return out;
}

namespace detail::io {
template <class S>
std::string format_vtk(const Eigen::Matrix<S, 3, Eigen::Dynamic>& v,
                       const Eigen::Matrix<S, 3, Eigen::Dynamic>* normals,
                       const Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>* tri) {
  const Eigen::Index n = v.cols();
  const char* type = sizeof(S) == 4 ? "float" : "double";
  std::string out =
      "# vtk DataFile Version 3.0\nwritten by cadfit\nASCII\nDATASET POLYDATA\nPOINTS " +
      std::to_string(n) + " " + type + "\n";
  for (Eigen::Index i = 0; i < n; ++i) {
    for (int k = 0; k < 3; ++k) {
      if (k) out += ' ';
      append_number(out, v(k, i));
    }
    out += '\n';
  }
  if (tri && tri->cols() > 0) {
    out += "POLYGONS " + std::to_string(tri->cols()) + " " + std::to_string(4 * tri->cols()) + "\n";
    for (Eigen::Index j = 0; j < tri->cols(); ++j) {
      out += '3';
      for (int k = 0; k < 3; ++k) (out += ' '), append_number(out, (*tri)(k, j));
      out += '\n';
    }
  } else if (n > 0) {
    out += "VERTICES " + std::to_string(n) + " " + std::to_string(2 * n) + "\n";
    for (Eigen::Index i = 0; i < n; ++i)
      (out += "1 "), append_number(out, static_cast<std::uint64_t>(i)), out += '\n';
  }
  if (normals && normals->cols() == n && n > 0) {
    out += "POINT_DATA " + std::to_string(n) + "\nNORMALS normals " + type + "\n";
    for (Eigen::Index i = 0; i < n; ++i) {
      for (int k = 0; k < 3; ++k) {
        if (k) out += ' ';
        append_number(out, (*normals)(k, i));
      }
      out += '\n';
    }
  }
  return out;
}
}  // namespace detail::io

/// The text of a legacy ASCII VTK POLYDATA file holding `cloud` (POINTS, VERTICES, NORMALS). O(N).
template <std::floating_point S>
[[nodiscard]] std::string format_vtk(const Cloud<S>& cloud) {
  return detail::io::format_vtk<S>(cloud.points, &cloud.normals, nullptr);
}
/// The text of a legacy ASCII VTK POLYDATA file holding `mesh` (POINTS, POLYGONS). O(V + F).
template <std::floating_point S>
[[nodiscard]] std::string format_vtk(const TriangleMesh<S>& mesh) {
  return detail::io::format_vtk<S>(mesh.vertices, nullptr, &mesh.triangles);
}

}  // namespace cadfit
