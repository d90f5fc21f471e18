#pragma once
/// \file
/// PCD (Point Cloud Library) reader and writer: DATA ascii, binary and binary_compressed
/// (LZF, field-major). Reads x y z and, when present, normal_x normal_y normal_z; every other
/// field (rgb, rgba, intensity, curvature, labels, descriptors with COUNT > 1...) is skipped.

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/detail/lzf.hpp"
#include "cadfit/io/options.hpp"

namespace cadfit {

namespace detail::io {

struct PcdField {
  std::string name;
  std::size_t size = 4;
  char type = 'F';
  std::size_t count = 1;
  ScalarType scalar = ScalarType::f32;
  std::size_t offset = 0;  // byte offset inside a point (binary) / first value index (ascii)
};

inline int pcd_slot(std::string_view n) {
  if (n == "x") return 0;
  if (n == "y") return 1;
  if (n == "z") return 2;
  if (n == "normal_x") return 3;
  if (n == "normal_y") return 4;
  if (n == "normal_z") return 5;
  return -1;
}

}  // namespace detail::io

/// Parses a PCD file held in memory (`name` is used in messages). Header lines FIELDS, SIZE,
/// TYPE, COUNT (optional, default 1), WIDTH, HEIGHT, VIEWPOINT (ignored), POINTS (optional,
/// must equal WIDTH × HEIGHT) and DATA (last); VERSION and '#' comments are skipped.
/// binary_compressed is a uint32 compressed size, a uint32 uncompressed size and an LZF block
/// holding each field for all points in turn (PCL's layout).
/// Points with a non-finite x, y or z are dropped unless `options.keep_non_finite`; `width`
/// and `height` always report the header's organisation. Throws Error(parse_error) naming the
/// file and line (header, ascii) or byte offset (binary) of a problem. O(file size).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_pcd(std::string_view bytes, std::string_view name = "<pcd>",
                                        const ReadOptions& options = {}) {
  using namespace detail::io;
  TextCursor cur(bytes, name);
  std::vector<PcdField> fields;
  bool have_size = false, have_type = false, have_count = false, have_width = false,
       have_height = false, have_points = false;
  std::uint64_t width = 0, height = 0, points = 0;
  std::string data;
  std::size_t data_line = 0, fields_line = 0;
  while (!cur.at_end()) {
    const std::size_t line_no = cur.line;
    TextCursor lc(cur.take_line(), name);
    lc.line = line_no;
    const std::string_view key = lc.token();
    if (key.empty() || key[0] == '#') continue;
    auto values = [&]() {
      std::vector<std::string_view> v;
      for (std::string_view t = lc.token(); !t.empty(); t = lc.token()) v.push_back(t);
      return v;
    };
    auto count_check = [&](std::size_t n, const char* what) {
      if (fields.empty()) lc.fail(std::string(what) + " before FIELDS");
      if (n != fields.size())
        lc.fail(std::string(what) + " has " + std::to_string(n) + " entries, FIELDS has " +
                std::to_string(fields.size()));
    };
    auto unsigned_value = [&](const char* what) {
      const auto v = lc.number<std::uint64_t>(what, false);
      lc.skip_blanks();
      if (!lc.at_eol()) lc.fail(std::string("unexpected text after ") + what);
      return v;
    };
    if (iequals(key, "VERSION")) {
      continue;
    } else if (iequals(key, "FIELDS") || iequals(key, "COLUMNS")) {
      fields.clear();
      for (std::string_view t : values()) fields.push_back(PcdField{std::string(t)});
      if (fields.empty()) lc.fail("FIELDS names no field");
      fields_line = line_no;
    } else if (iequals(key, "SIZE")) {
      const auto v = values();
      count_check(v.size(), "SIZE");
      for (std::size_t i = 0; i < v.size(); ++i) {
        std::size_t s = 0;
        const char* e = parse_number(v[i].data(), v[i].data() + v[i].size(), s);
        if (e != v[i].data() + v[i].size() || (s != 1 && s != 2 && s != 4 && s != 8))
          lc.fail("SIZE entry " + quote(v[i]) + " is not 1, 2, 4 or 8");
        fields[i].size = s;
      }
      have_size = true;
    } else if (iequals(key, "TYPE")) {
      const auto v = values();
      count_check(v.size(), "TYPE");
      for (std::size_t i = 0; i < v.size(); ++i) {
        if (v[i].size() != 1 || (v[i][0] != 'F' && v[i][0] != 'I' && v[i][0] != 'U'))
          lc.fail("TYPE entry " + quote(v[i]) + " is not F, I or U");
        fields[i].type = v[i][0];
      }
      have_type = true;
    } else if (iequals(key, "COUNT")) {
      const auto v = values();
      count_check(v.size(), "COUNT");
      for (std::size_t i = 0; i < v.size(); ++i) {
        std::size_t c = 0;
        const char* e = parse_number(v[i].data(), v[i].data() + v[i].size(), c);
        if (e != v[i].data() + v[i].size() || c == 0 || c > 1000000)
          lc.fail("COUNT entry " + quote(v[i]) + " is not a count in 1..1e6");
        fields[i].count = c;
      }
      have_count = true;
    } else if (iequals(key, "WIDTH")) {
      width = unsigned_value("the WIDTH value");
      have_width = true;
    } else if (iequals(key, "HEIGHT")) {
      height = unsigned_value("the HEIGHT value");
      have_height = true;
    } else if (iequals(key, "POINTS")) {
      points = unsigned_value("the POINTS value");
      have_points = true;
    } else if (iequals(key, "VIEWPOINT")) {
      continue;
    } else if (iequals(key, "DATA")) {
      data = lower(lc.token());
      data_line = line_no;
      break;
    } else {
      lc.fail("unknown PCD header keyword " + quote(key));
    }
  }
  if (data_line == 0) fail_line(name, cur.line, "the header has no DATA line");
  if (fields.empty()) fail_line(name, data_line, "the header has no FIELDS line");
  if (!have_size || !have_type) fail_line(name, data_line, "the header lacks a SIZE or TYPE line");
  (void)have_count;
  if (!have_width) fail_line(name, data_line, "the header has no WIDTH line");
  if (!have_height) height = 1;
  if (height != 0 && width > (std::uint64_t{1} << 62) / height)
    fail_line(name, data_line, "WIDTH x HEIGHT overflows");
  if (!have_points) points = width * height;
  if (points != width * height)
    fail_line(name, data_line,
              "POINTS " + std::to_string(points) + " differs from WIDTH x HEIGHT = " +
                  std::to_string(width) + " x " + std::to_string(height));

  int slot_field[6] = {-1, -1, -1, -1, -1, -1};
  std::size_t point_size = 0, values_per_point = 0;
  for (std::size_t i = 0; i < fields.size(); ++i) {
    PcdField& f = fields[i];
    const char t = f.type;
    if (t == 'F' && f.size == 4)
      f.scalar = ScalarType::f32;
    else if (t == 'F' && f.size == 8)
      f.scalar = ScalarType::f64;
    else if (t == 'F')
      fail_line(name, fields_line,
                "field " + quote(f.name) + " has TYPE F with SIZE " + std::to_string(f.size));
    else if (f.size == 1)
      f.scalar = t == 'I' ? ScalarType::i8 : ScalarType::u8;
    else if (f.size == 2)
      f.scalar = t == 'I' ? ScalarType::i16 : ScalarType::u16;
    else if (f.size == 4)
      f.scalar = t == 'I' ? ScalarType::i32 : ScalarType::u32;
    else
      f.scalar = t == 'I' ? ScalarType::i64 : ScalarType::u64;
    const int s = pcd_slot(f.name);
    if (s >= 0 && slot_field[s] < 0) slot_field[s] = static_cast<int>(i);
    f.offset = data == "ascii" ? values_per_point : point_size;
    point_size += f.size * f.count;
    values_per_point += f.count;
  }
  if (slot_field[0] < 0 || slot_field[1] < 0 || slot_field[2] < 0)
    fail_line(name, fields_line, "FIELDS lacks one of x, y, z");
  const bool has_normals = slot_field[3] >= 0 && slot_field[4] >= 0 && slot_field[5] >= 0;
  const int nslots = has_normals ? 6 : 3;

  const std::size_t body_offset = cur.offset();
  const std::size_t body_size = bytes.size() - body_offset;
  FileContents<S> out;
  out.width = static_cast<std::size_t>(width);
  out.height = static_cast<std::size_t>(height);

  auto check_points = [&](std::uint64_t bytes_per_point, std::uint64_t available) {
    if (points > 0 && points > available / bytes_per_point)
      fail_line(name, data_line,
                "POINTS " + std::to_string(points) + " needs at least " +
                    std::to_string(bytes_per_point) + " bytes per point but only " +
                    std::to_string(available) + " bytes follow the header");
  };

  auto allocate = [&]() {
    out.cloud.points.resize(3, static_cast<Eigen::Index>(points));
    if (has_normals) out.cloud.normals.resize(3, static_cast<Eigen::Index>(points));
  };

  if (data == "ascii") {
    check_points(values_per_point * 2 - 1, body_size + 1);
    allocate();
    S* dst[6] = {};
    std::size_t idx[6] = {};
    for (int s = 0; s < nslots; ++s)
      idx[s] = fields[static_cast<std::size_t>(slot_field[s])].offset;
    for (std::uint64_t i = 0; i < points; ++i) {
      cur.skip_space();
      if (cur.at_end())
        cur.fail("expected point " + std::to_string(i) + " of " + std::to_string(points) +
                 ", found the end of the file");
      for (int s = 0; s < 3; ++s)
        dst[s] = out.cloud.points.data() + 3 * i + static_cast<std::uint64_t>(s);
      for (int s = 3; s < nslots; ++s)
        dst[s] = out.cloud.normals.data() + 3 * i + static_cast<std::uint64_t>(s - 3);
      for (std::size_t v = 0; v < values_per_point; ++v) {
        bool taken = false;
        for (int s = 0; s < nslots; ++s)
          if (idx[s] == v) {
            *dst[s] = cur.number<S>("a coordinate", false);
            taken = true;
            break;
          }
        if (!taken) {
          const std::string_view t = cur.token();
          if (t.empty())
            cur.fail("point " + std::to_string(i) + " has " + std::to_string(v) +
                     " values, expected " + std::to_string(values_per_point));
          double d;
          const char* e = parse_number(t.data(), t.data() + t.size(), d);
          if (e != t.data() + t.size()) cur.fail("expected a number, found " + quote(t));
        }
      }
      cur.skip_blanks();
      if (!cur.at_eol())
        cur.fail("point " + std::to_string(i) + " has more than " +
                 std::to_string(values_per_point) + " values: " + quote(cur.peek_token()));
    }
  } else if (data == "binary" || data == "binary_compressed") {
    const char* base = bytes.data() + body_offset;
    std::vector<unsigned char> unpacked;
    const bool compressed = data == "binary_compressed";
    if (compressed) {
      if (body_size < 8)
        fail_offset(name, body_offset,
                    "file truncated: expected the two uint32 sizes of binary_compressed data");
      const std::uint32_t csize = load<std::uint32_t>(base, !host_is_little_endian());
      const std::uint32_t usize = load<std::uint32_t>(base + 4, !host_is_little_endian());
      if (csize > body_size - 8)
        fail_offset(name, body_offset,
                    "compressed size " + std::to_string(csize) + " exceeds the " +
                        std::to_string(body_size - 8) + " bytes left");
      if (static_cast<std::uint64_t>(usize) != points * point_size)
        fail_offset(
            name, body_offset + 4,
            "uncompressed size " + std::to_string(usize) +
                " differs from POINTS x point size = " + std::to_string(points * point_size));
      // An LZF byte expands to at most 88 bytes (a 3-byte reference of 264 bytes).
      if (static_cast<std::uint64_t>(usize) > static_cast<std::uint64_t>(csize) * 88)
        fail_offset(name, body_offset + 4,
                    "uncompressed size " + std::to_string(usize) + " is impossible for " +
                        std::to_string(csize) + " compressed bytes");
      unpacked.resize(usize);
      if (!lzf_decompress(reinterpret_cast<const unsigned char*>(base + 8), csize, unpacked.data(),
                          usize))
        fail_offset(name, body_offset + 8, "corrupt LZF data");
    } else {
      check_points(point_size, body_size);
    }
    allocate();
    const char* src = compressed ? reinterpret_cast<const char*>(unpacked.data()) : base;
    const bool swap = !host_is_little_endian();
    // No points: nothing to copy (and no buffer to point into: data() is null).
    for (int s = 0; s < nslots && points > 0; ++s) {
      const PcdField& f = fields[static_cast<std::size_t>(slot_field[s])];
      // AoS: point i at i * point_size + offset. SoA (compressed): field block at points * offset.
      const std::size_t start = compressed ? static_cast<std::size_t>(points) * f.offset : f.offset;
      const std::size_t step = compressed ? f.size * f.count : point_size;
      S* dst = s < 3 ? out.cloud.points.data() + s : out.cloud.normals.data() + (s - 3);
      const char* q = src + start;
      if (f.scalar == ScalarType::f32) {
        for (std::uint64_t i = 0; i < points; ++i, q += step)
          dst[3 * i] = static_cast<S>(load<float>(q, swap));
      } else {
        for (std::uint64_t i = 0; i < points; ++i, q += step)
          dst[3 * i] = static_cast<S>(load_as_double(q, f.scalar, swap));
      }
    }
  } else {
    fail_line(name, data_line,
              "DATA " + quote(data) + " is not ascii, binary or binary_compressed");
  }
  if (!options.keep_non_finite) drop_non_finite(out.cloud);
  return out;
}

namespace detail::io {

template <class S>
std::string format_pcd(const Cloud<S>& cloud, Encoding encoding, std::size_t width,
                       std::size_t height) {
  const Eigen::Index n = cloud.points.cols();
  const bool nrm = cloud.has_normals();
  const int k = nrm ? 6 : 3;
  const char* sz = sizeof(S) == 4 ? "4" : "8";
  std::string out =
      "# .PCD v0.7 - Point Cloud Data file format (written by cadfit)\nVERSION 0.7\nFIELDS x y z";
  if (nrm) out += " normal_x normal_y normal_z";
  out += "\nSIZE";
  for (int i = 0; i < k; ++i) (out += ' ') += sz;
  out += "\nTYPE";
  for (int i = 0; i < k; ++i) out += " F";
  out += "\nCOUNT";
  for (int i = 0; i < k; ++i) out += " 1";
  out += "\nWIDTH " + std::to_string(width) + "\nHEIGHT " + std::to_string(height) +
         "\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS " + std::to_string(n) + "\nDATA ";
  auto value = [&](int c, Eigen::Index i) {
    return c < 3 ? cloud.points(c, i) : cloud.normals(c - 3, i);
  };
  const bool swap = !host_is_little_endian();
  if (encoding == Encoding::ascii) {
    out += "ascii\n";
    for (Eigen::Index i = 0; i < n; ++i) {
      for (int c = 0; c < k; ++c) {
        if (c) out += ' ';
        append_number(out, value(c, i));
      }
      out += '\n';
    }
  } else if (encoding == Encoding::binary) {
    out += "binary\n";
    out.reserve(out.size() + static_cast<std::size_t>(n) * static_cast<std::size_t>(k) * sizeof(S));
    for (Eigen::Index i = 0; i < n; ++i)
      for (int c = 0; c < k; ++c) store<S>(out, value(c, i), swap);
  } else if (encoding == Encoding::binary_compressed) {
    out += "binary_compressed\n";
    std::string soa;
    soa.reserve(static_cast<std::size_t>(n) * static_cast<std::size_t>(k) * sizeof(S));
    for (int c = 0; c < k; ++c)
      for (Eigen::Index i = 0; i < n; ++i) store<S>(soa, value(c, i), swap);
    const std::string packed =
        lzf_compress(reinterpret_cast<const unsigned char*>(soa.data()), soa.size());
    if (packed.size() > 0xffffffffu || soa.size() > 0xffffffffu)
      throw Error(Status::unsupported, "write PCD: binary_compressed data exceeds 4 GiB");
    store<std::uint32_t>(out, static_cast<std::uint32_t>(packed.size()), swap);
    store<std::uint32_t>(out, static_cast<std::uint32_t>(soa.size()), swap);
    out += packed;
  } else {
    throw Error(Status::unsupported, "write PCD: binary_big_endian is not a PCD encoding");
  }
  return out;
}

}  // namespace detail::io

/// The bytes of a PCD v0.7 file holding `cloud` (FIELDS x y z [normal_x normal_y normal_z],
/// TYPE F, SIZE 4 for float and 8 for double), unorganised (WIDTH = N, HEIGHT = 1).
/// `encoding`: ascii (shortest round-trip text), binary or binary_compressed (LZF).
/// Throws Error(unsupported) for binary_big_endian. O(N).
template <std::floating_point S>
[[nodiscard]] std::string format_pcd(const Cloud<S>& cloud, Encoding encoding = Encoding::binary) {
  return detail::io::format_pcd(cloud, encoding, cloud.size(), 1);
}
/// As above, organised as `width` × `height` (Error(invalid_argument) unless the product is N).
template <std::floating_point S>
[[nodiscard]] std::string format_pcd(const Cloud<S>& cloud, std::size_t width, std::size_t height,
                                     Encoding encoding = Encoding::binary) {
  if (width * height != cloud.size())
    throw Error(Status::invalid_argument,
                "write PCD: width x height = " + std::to_string(width * height) +
                    " differs from the " + std::to_string(cloud.size()) + " points");
  return detail::io::format_pcd(cloud, encoding, width, height);
}

}  // namespace cadfit
