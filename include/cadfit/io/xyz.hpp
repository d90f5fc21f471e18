#pragma once
/// \file
/// Plain-text point lists (.xyz, .csv, .txt, .pts): one point per line, values separated by
/// white space and/or commas (or semicolons). An optional first row of names picks the columns
/// x, y, z and nx, ny, nz (also normal_x..., in any order, case-insensitive). Without a header:
/// columns 1-3 are x y z, and with exactly 6 columns 4-6 are the normal. Lines starting with
/// '#' or '//' are comments.

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/detail/fields.hpp"
#include "cadfit/io/options.hpp"

namespace cadfit {

namespace detail::io {

inline bool is_separator(char c) noexcept {
  return is_blank(c) || c == ',' || c == ';';
}

/// Splits one line into fields at runs of separators.
inline void split_fields(std::string_view line, std::vector<std::string_view>& out) {
  out.clear();
  std::size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && is_separator(line[i])) ++i;
    const std::size_t b = i;
    while (i < line.size() && !is_separator(line[i])) ++i;
    if (i > b) out.push_back(line.substr(b, i - b));
  }
}

inline int xyz_slot(std::string_view raw) {
  std::string n = lower(raw);
  if (n.size() >= 2 && n.front() == '"' && n.back() == '"') n = n.substr(1, n.size() - 2);
  return point_field_slot(n);
}

}  // namespace detail::io

/// Parses a point list held in memory (`name` is used in messages); see the file comment for
/// the layout. Every data row must have the same number of columns as the first one. Throws
/// Error(parse_error) naming the file and line of a bad number, a short row, a header without
/// x y z, or fewer than 3 columns. O(file size).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_xyz(std::string_view bytes, std::string_view name = "<xyz>") {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  std::vector<std::string_view> f;
  int column_of[6] = {-1, -1, -1, -1, -1, -1};
  std::size_t columns = 0;
  bool has_normals = false, layout_known = false;
  // The values go straight into the cloud, sized once for the most rows the text can hold (its
  // line count) and shrunk in place at the end: no second copy of the points while parsing.
  FileContents<S> out;
  const auto lines = static_cast<Eigen::Index>(std::count(bytes.begin(), bytes.end(), '\n')) + 1;
  out.cloud.points.resize(3, lines);
  Eigen::Index n = 0;  // rows stored
  while (!cur.at_end()) {
    const std::size_t line_no = cur.line;
    const std::string_view line = cur.take_line();
    std::size_t b = 0;
    while (b < line.size() && is_separator(line[b])) ++b;
    if (b == line.size() || line[b] == '#' || line.substr(b, 2) == "//") continue;
    split_fields(line, f);
    if (!layout_known) {
      double probe;
      const char* e = parse_number(f[0].data(), f[0].data() + f[0].size(), probe);
      const bool header = e != f[0].data() + f[0].size();
      columns = f.size();
      if (header) {
        for (std::size_t i = 0; i < f.size(); ++i) {
          const int s = xyz_slot(f[i]);
          if (s >= 0 && column_of[s] < 0) column_of[s] = static_cast<int>(i);
        }
        if (column_of[0] < 0 || column_of[1] < 0 || column_of[2] < 0)
          fail_line(name, line_no, "the header row " + quote(line) + " does not name x, y and z");
        has_normals = column_of[3] >= 0 && column_of[4] >= 0 && column_of[5] >= 0;
        layout_known = true;
        continue;
      }
      if (columns < 3)
        fail_line(name, line_no,
                  "expected at least 3 columns (x y z), found " + std::to_string(columns));
      for (int s = 0; s < 3; ++s) column_of[s] = s;
      if (columns == 6) {
        for (int s = 3; s < 6; ++s) column_of[s] = s;
        has_normals = true;
      }
      layout_known = true;
    }
    if (has_normals && out.cloud.normals.cols() != lines) out.cloud.normals.resize(3, lines);
    if (f.size() != columns)
      fail_line(
          name, line_no,
          "expected " + std::to_string(columns) + " columns, found " + std::to_string(f.size()));
    for (int s = 0; s < (has_normals ? 6 : 3); ++s) {
      const std::string_view t = f[static_cast<std::size_t>(column_of[s])];
      S v{};
      const char* e = parse_number(t.data(), t.data() + t.size(), v);
      if (e != t.data() + t.size())
        fail_line(name, line_no, "expected a number, found " + quote(t));
      (s < 3 ? out.cloud.points : out.cloud.normals)(s % 3, n) = v;
    }
    ++n;
  }
  out.cloud.points.conservativeResize(3, n);  // realloc to fewer columns: in place
  if (has_normals && n > 0)
    out.cloud.normals.conservativeResize(3, n);
  else
    out.cloud.normals.resize(3, 0);
  out.width = static_cast<std::size_t>(n);
  return out;
}

/// The text of a point list holding `cloud`: "x y z [nx ny nz]" rows separated by spaces, or
/// with `csv` a header row "x,y,z[,nx,ny,nz]" and comma-separated rows. Shortest round-trip
/// numbers. O(N).
template <std::floating_point S>
[[nodiscard]] std::string format_xyz(const Cloud<S>& cloud, bool csv = false) {
  using namespace detail::io;
  const bool nrm = cloud.has_normals();
  const char sep = csv ? ',' : ' ';
  std::string out;
  if (csv) out = nrm ? "x,y,z,nx,ny,nz\n" : "x,y,z\n";
  out.reserve(out.size() + cloud.size() * (nrm ? 120 : 60));
  for (Eigen::Index i = 0; i < cloud.points.cols(); ++i) {
    for (int k = 0; k < (nrm ? 6 : 3); ++k) {
      if (k) out += sep;
      append_number(out, k < 3 ? cloud.points(k, i) : cloud.normals(k - 3, i));
    }
    out += '\n';
  }
  return out;
}

}  // namespace cadfit
