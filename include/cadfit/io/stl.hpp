#pragma once
/// \file
/// STL reader and writer, ascii and binary. Binary is recognised by its size (84 + 50 n
/// bytes for the n in its header) even when it starts with "solid", as many exporters do.
/// Corners are welded: exactly equal positions become one vertex.

#include <array>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <type_traits>
#include <unordered_map>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/options.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

namespace detail::io {

/// Welds corners with bit-identical coordinates (−0 and +0 are the same) into shared vertices.
template <class S>
class Welder {
 public:
  explicit Welder(std::size_t expected) { map_.reserve(expected); }
  std::uint32_t add(S x, S y, S z) {
    Key k{bits(x), bits(y), bits(z)};
    const auto [it, inserted] = map_.try_emplace(k, static_cast<std::uint32_t>(verts_.cols()));
    if (inserted) verts_.push(x, y, z);
    return it->second;
  }
  [[nodiscard]] Eigen::Matrix<S, 3, Eigen::Dynamic> matrix() const { return verts_.matrix(); }

 private:
  using Bits = std::conditional_t<sizeof(S) == 4, std::uint32_t, std::uint64_t>;
  using Key = std::array<Bits, 3>;
  struct Hash {
    std::size_t operator()(const Key& k) const noexcept {
      std::uint64_t h = 1469598103934665603ull;
      for (Bits b : k) h = (h ^ static_cast<std::uint64_t>(b)) * 1099511628211ull, h ^= h >> 29;
      return static_cast<std::size_t>(h);
    }
  };
  static Bits bits(S v) noexcept {
    if (v == S(0)) v = S(0);
    Bits b;
    std::memcpy(&b, &v, sizeof(S));
    return b;
  }
  std::unordered_map<Key, std::uint32_t, Hash> map_;
  ColumnBuffer<S> verts_;
};

/// True when `bytes` has the exact size of a binary STL for the count in its header.
inline bool stl_is_binary(std::string_view bytes) noexcept {
  if (bytes.size() < 84) return false;
  const std::uint32_t n = load<std::uint32_t>(bytes.data() + 80, !host_is_little_endian());
  return static_cast<std::uint64_t>(bytes.size()) == 84 + 50 * static_cast<std::uint64_t>(n);
}

inline bool stl_starts_with_solid(std::string_view bytes) noexcept {
  std::size_t i = 0;
  while (i < bytes.size() && is_space(bytes[i])) ++i;
  return bytes.substr(i, 5) == "solid";
}

}  // namespace detail::io

/// Parses an STL file held in memory (`name` is used in messages). Binary when the size is
/// 84 + 50 n, ascii when the text starts with "solid", otherwise an error. Returns the welded
/// vertices and the triangles (`polygon_count` = the facets in the file; an ascii facet
/// with more than 3 vertices is fan-triangulated). Facet normals are not returned. Throws
/// Error(parse_error) naming the file and the line (ascii) or byte offset (binary). O(file size)
/// expected (hash map).
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_stl(std::string_view bytes, std::string_view name = "<stl>") {
  using namespace detail::io;
  FileContents<S> out;
  std::vector<std::uint32_t> flat;
  if (stl_is_binary(bytes) || !stl_starts_with_solid(bytes)) {
    if (bytes.size() < 84)
      fail_offset(name, bytes.size(), "file truncated: a binary STL has an 84-byte header");
    const bool swap = !host_is_little_endian();
    const std::uint32_t n = load<std::uint32_t>(bytes.data() + 80, swap);
    if (!stl_is_binary(bytes))
      fail_offset(name, 80,
                  "binary STL declares " + std::to_string(n) + " triangles, which need " +
                      std::to_string(84 + 50 * std::uint64_t{n}) + " bytes, but the file has " +
                      std::to_string(bytes.size()));
    Welder<S> weld(n);
    flat.reserve(std::size_t{n} * 3);
    const char* p = bytes.data() + 84;
    for (std::uint32_t f = 0; f < n; ++f, p += 50)
      for (int c = 0; c < 3; ++c) {
        const char* q = p + 12 + 12 * c;
        flat.push_back(weld.add(static_cast<S>(load<float>(q, swap)),
                                static_cast<S>(load<float>(q + 4, swap)),
                                static_cast<S>(load<float>(q + 8, swap))));
      }
    out.cloud.points = weld.matrix();
    out.polygon_count = n;
  } else {
    TextCursor cur(bytes, name);
    Welder<S> weld(bytes.size() / 200);
    std::vector<std::uint32_t> corners;
    bool in_facet = false;
    std::size_t facets = 0;
    for (;;) {
      cur.skip_space();
      if (cur.at_end()) break;
      const std::string_view t = cur.token();
      if (t == "vertex") {
        if (!in_facet) cur.fail("'vertex' outside a facet");
        // STL is a single-precision format: ascii values are rounded to float like binary ones.
        const auto x = static_cast<S>(cur.number<float>("a vertex x", false));
        const auto y = static_cast<S>(cur.number<float>("a vertex y", false));
        const auto z = static_cast<S>(cur.number<float>("a vertex z", false));
        corners.push_back(weld.add(x, y, z));
      } else if (t == "facet") {
        if (in_facet) cur.fail("'facet' inside a facet (missing 'endfacet')");
        in_facet = true;
        corners.clear();
        cur.next_line();  // normal nx ny nz: ignored
      } else if (t == "endfacet") {
        if (!in_facet) cur.fail("'endfacet' without 'facet'");
        if (corners.size() < 3)
          cur.fail("facet with " + std::to_string(corners.size()) + " vertices, expected 3");
        fan_triangulate(corners, flat);
        in_facet = false;
        ++facets;
      } else if (t == "solid" || t == "endsolid") {
        cur.next_line();  // the solid's name
      } else if (t == "outer" || t == "loop" || t == "endloop") {
        continue;
      } else {
        cur.fail("unexpected " + quote(t) + " in ascii STL");
      }
    }
    if (in_facet) cur.fail("file ends inside a facet");
    out.cloud.points = weld.matrix();
    out.polygon_count = facets;
  }
  out.triangles = to_triangles(flat);
  out.width = out.cloud.size();
  return out;
}

/// The bytes of an STL file holding `mesh`: binary (default; coordinates stored as float) or
/// ascii (shortest round-trip text of float values). Facet normals are the unit face normals.
/// Throws Error(unsupported) for the other encodings. O(V + F).
template <std::floating_point S>
[[nodiscard]] std::string format_stl(const TriangleMesh<S>& mesh,
                                     Encoding encoding = Encoding::binary) {
  using namespace detail::io;
  const Eigen::Index f = mesh.triangles.cols();
  std::string out;
  if (encoding == Encoding::binary) {
    if (static_cast<std::uint64_t>(f) > 0xffffffffu)
      throw Error(Status::unsupported, "write STL: more than 2^32 - 1 triangles");
    out.assign(80, '\0');
    const char title[] = "binary STL written by cadfit";
    std::memcpy(out.data(), title, sizeof(title) - 1);
    const bool swap = !host_is_little_endian();
    store<std::uint32_t>(out, static_cast<std::uint32_t>(f), swap);
    out.reserve(84 + 50 * static_cast<std::size_t>(f));
    for (Eigen::Index j = 0; j < f; ++j) {
      const auto n = mesh.face_normal(static_cast<std::size_t>(j));
      for (int k = 0; k < 3; ++k) store<float>(out, static_cast<float>(n(k)), swap);
      for (int c = 0; c < 3; ++c)
        for (int k = 0; k < 3; ++k)
          store<float>(out, static_cast<float>(mesh.corner(static_cast<std::size_t>(j), c)(k)),
                       swap);
      store<std::uint16_t>(out, 0, swap);
    }
  } else if (encoding == Encoding::ascii) {
    out = "solid cadfit\n";
    for (Eigen::Index j = 0; j < f; ++j) {
      const auto n = mesh.face_normal(static_cast<std::size_t>(j));
      out += "facet normal";
      for (int k = 0; k < 3; ++k) (out += ' '), append_number(out, static_cast<float>(n(k)));
      out += "\n outer loop\n";
      for (int c = 0; c < 3; ++c) {
        out += "  vertex";
        for (int k = 0; k < 3; ++k)
          (out += ' '),
              append_number(out,
                            static_cast<float>(mesh.corner(static_cast<std::size_t>(j), c)(k)));
        out += '\n';
      }
      out += " endloop\nendfacet\n";
    }
    out += "endsolid cadfit\n";
  } else {
    throw Error(Status::unsupported, "write STL: only ascii and binary encodings exist");
  }
  return out;
}

}  // namespace cadfit
