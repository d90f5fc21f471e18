#pragma once
/// \file
/// Internals of cadfit's readers and writers: whole-file reading and writing, a text cursor
/// that counts lines, number parsing with `std::from_chars`, byte-order helpers and the
/// message helpers that name the file, line or byte offset of a problem.

#include <algorithm>
#include <charconv>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>
#include <string_view>
#include <system_error>
#include <type_traits>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit::detail::io {

/// A token shown in a message: at most 40 characters, non-printable bytes as '?'.
inline std::string quote(std::string_view token) {
  std::string out = "'";
  const std::size_t n = std::min<std::size_t>(token.size(), 40);
  for (std::size_t i = 0; i < n; ++i) {
    const auto c = static_cast<unsigned char>(token[i]);
    out += (c >= 32 && c < 127) ? static_cast<char>(c) : '?';
  }
  if (token.size() > n) out += "...";
  out += "'";
  return out;
}

/// Throws parse_error "name: what".
[[noreturn]] inline void fail(std::string_view name, const std::string& what) {
  throw Error(Status::parse_error, std::string(name) + ": " + what);
}
/// Throws parse_error "name:line: what" (text formats).
[[noreturn]] inline void fail_line(std::string_view name, std::size_t line,
                                   const std::string& what) {
  throw Error(Status::parse_error, std::string(name) + ":" + std::to_string(line) + ": " + what);
}
/// Throws parse_error "name: byte offset N: what" (binary formats).
[[noreturn]] inline void fail_offset(std::string_view name, std::size_t offset,
                                     const std::string& what) {
  throw Error(Status::parse_error,
              std::string(name) + ": byte offset " + std::to_string(offset) + ": " + what);
}

/// The whole file as bytes. Throws io_error when it cannot be opened or read, or names a
/// directory (whose "size" is not a byte count: reading one threw std::bad_alloc).
inline std::string read_file_bytes(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw Error(Status::io_error, path.string() + ": is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(Status::io_error, path.string() + ": cannot open for reading");
  in.seekg(0, std::ios::end);
  const std::streamoff size = in.tellg();
  if (size < 0) throw Error(Status::io_error, path.string() + ": cannot determine the file size");
  std::string bytes(static_cast<std::size_t>(size), '\0');
  in.seekg(0, std::ios::beg);
  if (size > 0) in.read(bytes.data(), size);
  if (!in) throw Error(Status::io_error, path.string() + ": read failed");
  return bytes;
}

/// Writes `bytes` as the whole file. Throws io_error on failure.
inline void write_file_bytes(const std::filesystem::path& path, std::string_view bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw Error(Status::io_error, path.string() + ": cannot open for writing");
  out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  out.flush();
  if (!out) throw Error(Status::io_error, path.string() + ": write failed");
}

inline bool is_blank(char c) noexcept {
  return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f';
}
inline bool is_space(char c) noexcept {
  return is_blank(c) || c == '\n';
}

/// Lower-case ASCII copy.
inline std::string lower(std::string_view s) {
  std::string out(s);
  for (char& c : out)
    if (c >= 'A' && c <= 'Z') c = static_cast<char>(c - 'A' + 'a');
  return out;
}
inline bool iequals(std::string_view a, std::string_view b) noexcept {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    char x = a[i], y = b[i];
    if (x >= 'A' && x <= 'Z') x = static_cast<char>(x - 'A' + 'a');
    if (y >= 'A' && y <= 'Z') y = static_cast<char>(y - 'A' + 'a');
    if (x != y) return false;
  }
  return true;
}

/// Parses a number at [p, end) with std::from_chars (a leading '+' is accepted; for floating
/// types also nan/inf, and out-of-range values become ±inf or 0 as strtod would). Returns the
/// end of the number, or nullptr when there is no number there.
template <class T>
const char* parse_number(const char* p, const char* end, T& out) noexcept {
  const char* q = p;
  if (q < end && *q == '+') {
    ++q;
    if (q < end && *q == '-') return nullptr;
  }
  if constexpr (std::is_floating_point_v<T>) {
    const auto r = std::from_chars(q, end, out, std::chars_format::general);
    if (r.ec == std::errc{}) return r.ptr;
    if (r.ec == std::errc::result_out_of_range) {
      // Too large or too small for T: fall back on strtod semantics (±inf, 0 or a subnormal).
      char buf[128];
      const std::size_t n = static_cast<std::size_t>(r.ptr - p);
      if (n >= sizeof(buf)) return nullptr;
      std::memcpy(buf, p, n);
      buf[n] = '\0';
      out = static_cast<T>(std::strtod(buf, nullptr));
      return r.ptr;
    }
    return nullptr;
  } else {
    const auto r = std::from_chars(q, end, out);
    if (r.ec != std::errc{}) return nullptr;
    return r.ptr;
  }
}

/// A read position in a text buffer that counts lines (1-based) for messages.
struct TextCursor {
  const char* begin = nullptr;
  const char* p = nullptr;
  const char* end = nullptr;
  std::size_t line = 1;
  std::string_view name;

  TextCursor(std::string_view bytes, std::string_view file_name)
      : begin(bytes.data()), p(bytes.data()), end(bytes.data() + bytes.size()), name(file_name) {}

  [[nodiscard]] bool at_end() const noexcept { return p >= end; }
  [[nodiscard]] std::size_t offset() const noexcept { return static_cast<std::size_t>(p - begin); }
  [[nodiscard]] std::size_t remaining() const noexcept { return static_cast<std::size_t>(end - p); }
  /// Skips spaces and tabs (not line ends).
  void skip_blanks() noexcept {
    while (p < end && is_blank(*p)) ++p;
  }
  /// Skips all white space, line ends included.
  void skip_space() noexcept {
    while (p < end) {
      if (*p == '\n') {
        ++line;
        ++p;
      } else if (is_blank(*p)) {
        ++p;
      } else {
        break;
      }
    }
  }
  /// After `skip_blanks`: true at a line end or the end of the buffer.
  [[nodiscard]] bool at_eol() const noexcept { return p >= end || *p == '\n'; }
  /// Moves past the next '\n' (or to the end).
  void next_line() noexcept {
    const void* nl = p < end ? std::memchr(p, '\n', static_cast<std::size_t>(end - p)) : nullptr;
    if (nl == nullptr) {
      p = end;
    } else {
      p = static_cast<const char*>(nl) + 1;
      ++line;
    }
  }
  /// The rest of the current line without its '\r\n', and moves to the next line.
  std::string_view take_line() noexcept {
    const char* b = p;
    const void* nl = p < end ? std::memchr(p, '\n', static_cast<std::size_t>(end - p)) : nullptr;
    const char* e = nl ? static_cast<const char*>(nl) : end;
    p = nl ? e + 1 : end;
    if (nl) ++line;
    const char* t = e;
    while (t > b && is_blank(t[-1])) --t;
    return {b, static_cast<std::size_t>(t - b)};
  }
  /// The next run of non-space characters (empty at a line end or the end), blanks skipped first.
  std::string_view token() noexcept {
    skip_blanks();
    const char* b = p;
    while (p < end && !is_space(*p)) ++p;
    return {b, static_cast<std::size_t>(p - b)};
  }
  /// The text from here to the next space, for messages.
  [[nodiscard]] std::string_view peek_token() const noexcept {
    const char* e = p;
    while (e < end && !is_space(*e) && e - p < 40) ++e;
    return {p, static_cast<std::size_t>(e - p)};
  }
  [[noreturn]] void fail(const std::string& what) const { fail_line(name, line, what); }

  /// Reads a number of type T. `across_lines`: line ends count as white space before it.
  template <class T>
  T number(const char* what, bool across_lines) {
    if (across_lines)
      skip_space();
    else
      skip_blanks();
    if (at_end() || *p == '\n')
      fail(std::string("expected ") + what + ", found the end of the " +
           (at_end() ? "file" : "line"));
    T v{};
    const char* q = parse_number(p, end, v);
    if (q == nullptr || (q < end && !is_space(*q)))
      fail(std::string("expected ") + what + ", found " + quote(peek_token()));
    p = q;
    return v;
  }
};

/// Byte-swaps a trivially copyable value in place.
template <class T>
inline void byteswap_inplace(T& v) noexcept {
  unsigned char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  std::reverse(b, b + sizeof(T));
  std::memcpy(&v, b, sizeof(T));
}

inline bool host_is_little_endian() noexcept {
  const std::uint16_t one = 1;
  unsigned char b;
  std::memcpy(&b, &one, 1);
  return b == 1;
}

/// Loads a T from unaligned bytes; `swap` reverses the byte order.
template <class T>
inline T load(const char* p, bool swap) noexcept {
  T v;
  std::memcpy(&v, p, sizeof(T));
  if (swap) byteswap_inplace(v);
  return v;
}
/// Appends T in the given byte order (`swap` relative to the host).
template <class T>
inline void store(std::string& out, T v, bool swap) {
  if (swap) byteswap_inplace(v);
  char b[sizeof(T)];
  std::memcpy(b, &v, sizeof(T));
  out.append(b, sizeof(T));
}

/// The scalar types of binary PLY and PCD.
enum class ScalarType : std::uint8_t { i8, u8, i16, u16, i32, u32, i64, u64, f32, f64 };

inline std::size_t type_size(ScalarType t) noexcept {
  switch (t) {
    case ScalarType::i8:
    case ScalarType::u8:
      return 1;
    case ScalarType::i16:
    case ScalarType::u16:
      return 2;
    case ScalarType::i32:
    case ScalarType::u32:
    case ScalarType::f32:
      return 4;
    case ScalarType::i64:
    case ScalarType::u64:
    case ScalarType::f64:
      return 8;
  }
  return 1;
}

inline bool is_integer_type(ScalarType t) noexcept {
  return t != ScalarType::f32 && t != ScalarType::f64;
}

/// Reads one binary value of type t as double.
inline double load_as_double(const char* p, ScalarType t, bool swap) noexcept {
  switch (t) {
    case ScalarType::i8:
      return static_cast<double>(load<std::int8_t>(p, false));
    case ScalarType::u8:
      return static_cast<double>(load<std::uint8_t>(p, false));
    case ScalarType::i16:
      return static_cast<double>(load<std::int16_t>(p, swap));
    case ScalarType::u16:
      return static_cast<double>(load<std::uint16_t>(p, swap));
    case ScalarType::i32:
      return static_cast<double>(load<std::int32_t>(p, swap));
    case ScalarType::u32:
      return static_cast<double>(load<std::uint32_t>(p, swap));
    case ScalarType::i64:
      return static_cast<double>(load<std::int64_t>(p, swap));
    case ScalarType::u64:
      return static_cast<double>(load<std::uint64_t>(p, swap));
    case ScalarType::f32:
      return static_cast<double>(load<float>(p, swap));
    case ScalarType::f64:
      return load<double>(p, swap);
  }
  return 0.0;
}

/// Reads one binary integer of type t (floating types are truncated; a NaN becomes -1) as
/// int64, for list counts and indices.
inline std::int64_t load_as_int(const char* p, ScalarType t, bool swap) noexcept {
  switch (t) {
    case ScalarType::i8:
      return load<std::int8_t>(p, false);
    case ScalarType::u8:
      return load<std::uint8_t>(p, false);
    case ScalarType::i16:
      return load<std::int16_t>(p, swap);
    case ScalarType::u16:
      return load<std::uint16_t>(p, swap);
    case ScalarType::i32:
      return load<std::int32_t>(p, swap);
    case ScalarType::u32:
      return load<std::uint32_t>(p, swap);
    case ScalarType::i64:
      return load<std::int64_t>(p, swap);
    case ScalarType::u64: {
      const std::uint64_t v = load<std::uint64_t>(p, swap);
      return v > static_cast<std::uint64_t>(std::numeric_limits<std::int64_t>::max())
                 ? -1
                 : static_cast<std::int64_t>(v);
    }
    case ScalarType::f32:
    case ScalarType::f64: {
      const double d = load_as_double(p, t, swap);
      if (!(d >= -9.0e18 && d <= 9.0e18)) return -1;
      return static_cast<std::int64_t>(d);
    }
  }
  return -1;
}

/// Appends the shortest text that reads back as exactly `v` (std::to_chars).
template <class T>
inline void append_number(std::string& out, T v) {
  char buf[64];
  const auto r = std::to_chars(buf, buf + sizeof(buf), v);
  out.append(buf, static_cast<std::size_t>(r.ptr - buf));
}

/// Growable 3×N column store used by readers whose count is not known in advance.
template <class S>
struct ColumnBuffer {
  std::vector<S> values;
  void push(S a, S b, S c) {
    values.push_back(a);
    values.push_back(b);
    values.push_back(c);
  }
  [[nodiscard]] std::size_t cols() const noexcept { return values.size() / 3; }
  [[nodiscard]] Eigen::Matrix<S, 3, Eigen::Dynamic> matrix() const {
    Eigen::Matrix<S, 3, Eigen::Dynamic> m(3, static_cast<Eigen::Index>(cols()));
    if (!values.empty()) std::memcpy(m.data(), values.data(), values.size() * sizeof(S));
    return m;
  }
};

/// Copies a flat index list (3 per triangle) into a 3×F matrix.
inline Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic> to_triangles(
    const std::vector<std::uint32_t>& flat) {
  Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic> t(3, static_cast<Eigen::Index>(flat.size() / 3));
  if (!flat.empty())
    std::memcpy(t.data(), flat.data(), (flat.size() / 3) * 3 * sizeof(std::uint32_t));
  return t;
}

/// Appends the fan triangulation (c0, ci, ci+1) of a polygon's corners to `flat`.
inline void fan_triangulate(const std::vector<std::uint32_t>& corners,
                            std::vector<std::uint32_t>& flat) {
  for (std::size_t i = 1; i + 1 < corners.size(); ++i) {
    flat.push_back(corners[0]);
    flat.push_back(corners[i]);
    flat.push_back(corners[i + 1]);
  }
}

/// Throws parse_error naming `name` when a triangle index is not below `vertex_count`.
inline void check_indices(const std::vector<std::uint32_t>& flat, std::size_t vertex_count,
                          std::string_view name) {
  for (std::size_t i = 0; i < flat.size(); ++i)
    if (flat[i] >= vertex_count)
      fail(name, "face " + std::to_string(i / 3) + " (after triangulation) refers to vertex " +
                     std::to_string(flat[i]) + " but the file has " + std::to_string(vertex_count) +
                     " vertices");
}

/// Removes the points with a non-finite coordinate (and their normals). O(N).
template <class S>
void drop_non_finite(Cloud<S>& c) {
  const Eigen::Index n = c.points.cols();
  const bool normals = c.normals.cols() == n && n > 0;
  Eigen::Index k = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!c.points.col(i).allFinite()) continue;
    if (k != i) {
      c.points.col(k) = c.points.col(i);
      if (normals) c.normals.col(k) = c.normals.col(i);
    }
    ++k;
  }
  if (k != n) {
    c.points.conservativeResize(3, k);
    if (normals) c.normals.conservativeResize(3, k);
  }
}

}  // namespace cadfit::detail::io
