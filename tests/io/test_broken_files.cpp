// A corpus of broken files generated here: truncated bodies, wrong and absurd counts, bad
// numbers, missing header lines, random byte damage. Each must give a cadfit::Error (never a
// crash, a hang or another exception), and the targeted cases a parse_error whose message names
// the file and the line or byte offset.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <initializer_list>
#include <random>
#include <string>
#include <vector>

#include "cadfit/io/io.hpp"
#include "support/catch.hpp"

namespace {

cadfit::CloudF small_cloud(bool normals) {
  cadfit::CloudF c;
  c.points = Eigen::Matrix3Xf::Random(3, 16);
  if (normals) c.normals = Eigen::Matrix3Xf::Random(3, 16);
  return c;
}

cadfit::TriangleMeshF small_mesh() {
  cadfit::TriangleMeshF m;
  m.vertices = Eigen::Matrix3Xf::Random(3, 5);
  m.triangles.resize(3, 4);
  m.triangles << 0, 1, 2, 3, 1, 2, 3, 4, 2, 3, 4, 0;
  return m;
}

using Parser = std::function<void(std::string_view)>;

// Parses `bytes`; returns true when it threw cadfit::Error, false when it parsed. Any other
// exception fails the test.
bool throws_error(const Parser& parse, std::string_view bytes) {
  try {
    parse(bytes);
  } catch (const cadfit::Error&) {
    return true;
  }
  return false;
}

// Expects parse_error with a message naming "bad.<ext>" and containing `where`.
void expect_parse_error(const Parser& parse, const std::string& bytes, const std::string& where) {
  INFO(bytes.substr(0, 200));
  try {
    parse(bytes);
    FAIL("no error");
  } catch (const cadfit::Error& e) {
    INFO(e.what());
    CHECK(e.status() == cadfit::Status::parse_error);
    CHECK(std::string(e.what()).find("bad.") != std::string::npos);
    CHECK(std::string(e.what()).find(where) != std::string::npos);
  }
}

// Concatenation without operator+ (g++ 12 -Wrestrict false positive on chained string +).
std::string cat(std::initializer_list<std::string_view> parts) {
  std::string s;
  for (auto p : parts) s.append(p.data(), p.size());
  return s;
}

const Parser ply = [](std::string_view b) { (void)cadfit::parse_ply<float>(b, "bad.ply"); };
const Parser pcd = [](std::string_view b) { (void)cadfit::parse_pcd<float>(b, "bad.pcd"); };
const Parser off = [](std::string_view b) { (void)cadfit::parse_off<float>(b, "bad.off"); };
const Parser obj = [](std::string_view b) { (void)cadfit::parse_obj<float>(b, "bad.obj"); };
const Parser stl = [](std::string_view b) { (void)cadfit::parse_stl<float>(b, "bad.stl"); };
const Parser xyz = [](std::string_view b) { (void)cadfit::parse_xyz<float>(b, "bad.xyz"); };
const Parser vtk = [](std::string_view b) { (void)cadfit::parse_vtk<float>(b, "bad.vtk"); };

}  // namespace

TEST_CASE("every truncation of a binary PLY, PCD or STL is an error", "[io][broken]") {
  struct Case {
    std::string bytes;
    Parser parse;
  };
  const Case cases[] = {
      {cadfit::format_ply(small_mesh(), cadfit::Encoding::binary), ply},
      {cadfit::format_ply(small_cloud(true), cadfit::Encoding::binary_big_endian), ply},
      {cadfit::format_ply(small_mesh(), cadfit::Encoding::ascii), ply},
      {cadfit::format_pcd(small_cloud(true), cadfit::Encoding::binary), pcd},
      {cadfit::format_pcd(small_cloud(false), cadfit::Encoding::binary_compressed), pcd},
      {cadfit::format_pcd(small_cloud(false), cadfit::Encoding::ascii), pcd},
      {cadfit::format_stl(small_mesh(), cadfit::Encoding::binary), stl},
      {cadfit::format_off(small_mesh()), off},
  };
  // (Ascii STL, OBJ, XYZ and VTK have no counts, or optional sections: their prefixes can be
  // valid files; they are in the random-damage test below.)
  for (const auto& c : cases) {
    REQUIRE_FALSE(throws_error(c.parse, c.bytes));
    std::size_t end = c.bytes.size();
    while (end > 0 && cadfit::detail::io::is_space(c.bytes[end - 1]))
      --end;  // trailing white space may go
    for (std::size_t n = 0; n + 1 < end; ++n) {
      // A text number cut short still reads as a number ("0.12" from "0.123"): only whole
      // missing tokens are sure to be detected, so text prefixes must end at white space.
      if (c.bytes.compare(0, 3, "ply") == 0 && c.bytes.find("binary") == std::string::npos &&
          !cadfit::detail::io::is_space(c.bytes[n]))
        continue;
      const bool text = c.bytes.find("ascii") != std::string::npos ||
                        c.bytes.compare(0, 5, "solid") == 0 || c.bytes.compare(0, 3, "OFF") == 0 ||
                        c.bytes.compare(0, 5, "# vtk") == 0;
      if (text && !cadfit::detail::io::is_space(c.bytes[n])) continue;
      INFO("prefix of " << n << " bytes of " << c.bytes.substr(0, 40));
      CHECK(throws_error(c.parse, std::string_view(c.bytes).substr(0, n)));
    }
  }
}

TEST_CASE("random byte damage gives a result or a cadfit::Error, nothing else", "[io][broken]") {
  std::mt19937 rng(42);
  const std::pair<std::string, Parser> seeds[] = {
      {cadfit::format_ply(small_mesh(), cadfit::Encoding::binary), ply},
      {cadfit::format_ply(small_mesh(), cadfit::Encoding::ascii), ply},
      {cadfit::format_pcd(small_cloud(true), cadfit::Encoding::binary_compressed), pcd},
      {cadfit::format_pcd(small_cloud(true), cadfit::Encoding::ascii), pcd},
      {cadfit::format_off(small_mesh()), off},
      {cadfit::format_obj(small_mesh()), obj},
      {cadfit::format_stl(small_mesh(), cadfit::Encoding::ascii), stl},
      {cadfit::format_xyz(small_cloud(true), true), xyz},
      {cadfit::format_vtk(small_mesh()), vtk},
  };
  const char specials[] = {'\0', '\n', ' ', '-', '9', 'e', '/', '#', '\xff', '\x80'};
  for (const auto& [seed, parse] : seeds)
    for (int trial = 0; trial < 400; ++trial) {
      std::string b = seed;
      const int edits = 1 + static_cast<int>(rng() % 4);
      for (int e = 0; e < edits; ++e) {
        const std::size_t at = rng() % b.size();
        switch (rng() % 3) {
          case 0:
            b[at] = specials[rng() % sizeof(specials)];
            break;
          case 1:
            b[at] = static_cast<char>(rng());
            break;
          default: {
            const std::size_t len = std::min<std::size_t>(1 + rng() % 8, b.size() - at);
            b = b.substr(0, at) + b.substr(at + len);
            break;
          }
        }
        if (b.empty()) b.push_back('x');
      }
      (void)throws_error(parse, b);  // must return (no crash, no hang, no foreign exception)
    }
  SUCCEED();
}

TEST_CASE("absurd counts are rejected before anything is allocated", "[io][broken]") {
  expect_parse_error(ply,
                     "ply\nformat binary_little_endian 1.0\nelement vertex 999999999999\nproperty "
                     "float x\nproperty float y\nproperty float z\nend_header\n",
                     ":3:");
  expect_parse_error(ply,
                     "ply\nformat ascii 1.0\nelement vertex 99999999999999999\nproperty float "
                     "x\nproperty float y\nproperty float z\nend_header\n0 0 0\n",
                     ":3:");
  expect_parse_error(ply,
                     "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                     "y\nproperty float z\nelement face 1\nproperty list uint int "
                     "vertex_indices\nend_header\n0 0 0\n4000000000 0 0 0\n",
                     ":11:");
  expect_parse_error(ply,
                     cat({"ply\nformat binary_little_endian 1.0\nelement vertex 1\nproperty float "
                          "x\nproperty float y\nproperty float z\nelement face 1\nproperty list "
                          "uint int vertex_indices\nend_header\n",
                          std::string(12, '\0'), std::string("\xff\xff\xff\x7f", 4)}),
                     "byte offset");
  expect_parse_error(pcd,
                     "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 999999999\nHEIGHT 999999\nPOINTS "
                     "999999998000001\nDATA binary\n",
                     ":7:");
  expect_parse_error(pcd,
                     cat({"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 100000000\nHEIGHT 1\nDATA "
                          "binary_compressed\n",
                          std::string("\x04\x00\x00\x00\x00\x84\xd7\x17\x00\x00\x00\x00", 12)}),
                     "byte offset");
  expect_parse_error(off, "OFF\n999999999999 1 0\n0 0 0\n", ":2:");
  expect_parse_error(off, "OFF 3 99999999999 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", ":1:");
  expect_parse_error(
      stl, cat({std::string(80, 'x'), std::string("\xff\xff\xff\x0f", 4), std::string(50, '\0')}),
      "byte offset 80");
  expect_parse_error(
      vtk, "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 99999999999 float\n",
      ":5:");
}

TEST_CASE("malformed text is a parse_error naming the file and line", "[io][broken]") {
  const std::string ply_head =
      "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float "
      "z\n";
  expect_parse_error(ply, "plx\n", ":1:");
  expect_parse_error(ply, ply_head + "0 0 0\n1 0 0\n", ":7: unknown PLY header keyword");
  expect_parse_error(ply, ply_head + "end_header\n0 0 0\n1 0x 0\n", ":9:");
  expect_parse_error(ply, ply_head + "end_header\n0 0 0\n1 0\n", ":3:");
  expect_parse_error(ply,
                     "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float "
                     "y\nend_header\n0 0\n",
                     ":3:");
  expect_parse_error(ply, "ply\nformat ascii 2.0\nelement vertex 1\nproperty flot x\nend_header\n",
                     ":4:");
  expect_parse_error(
      ply,
      "ply\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n",
      "format");
  expect_parse_error(ply,
                     ply_head +
                         "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 "
                         "0\n1 0 0\n3 0 1 2\n",
                     ":12:");
  expect_parse_error(pcd, "FIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
                     ":2:");
  expect_parse_error(pcd, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nHEIGHT 1\n1 2 3\n",
                     ":6:");
  expect_parse_error(
      pcd, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n4 5 six\n", ":7:");
  expect_parse_error(pcd, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n",
                     ":5:");
  expect_parse_error(pcd,
                     "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nDATA ascii\n1 2 3\n\n\n\n\n",
                     "expected point 1 of 2");
  expect_parse_error(
      pcd, "FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nPOINTS 3\nDATA ascii\n1 2 3\n", ":6:");
  expect_parse_error(pcd, "FIELDS a b c\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n",
                     ":1:");
  expect_parse_error(pcd,
                     cat({"FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nDATA binary_compressed\n",
                          std::string("\x05\x00\x00\x00\x0c\x00\x00\x00\x1f\x00\x00\x00\x00", 13)}),
                     "byte offset");
  expect_parse_error(off, "OF\n", ":1:");
  expect_parse_error(off, "OFF\n3 1 0\n0 0 0\n1 0 0\n", ":5:");
  expect_parse_error(off, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", ":6:");
  expect_parse_error(off, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 nan0\n3 0 1 2\n", ":5:");
  expect_parse_error(obj, "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", ":4:");
  expect_parse_error(obj, "v 0 0 0\nv 1 0 0\nf 1 2 3\n", ":3:");
  expect_parse_error(obj, "v 0 0 0\nv 1 0 0\nf -1 -2 -3\n", ":3:");
  expect_parse_error(obj, "v 0 0 0\nv 1 zero 0\n", ":2:");
  expect_parse_error(stl,
                     "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 "
                     "0\nendloop\nendfacet\nendsolid\n",
                     ":7:");
  expect_parse_error(stl,
                     "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nvertex "
                     "1 1\nendloop\nendfacet\n",
                     ":6:");
  expect_parse_error(stl, "solid s\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\n",
                     ":5: file ends inside a facet");
  expect_parse_error(xyz, "1 2 3\n4 5\n", ":2:");
  expect_parse_error(xyz, "1 2\n4 5\n", ":1:");
  expect_parse_error(xyz, "a,b,c\n1,2,3\n", ":1:");
  expect_parse_error(xyz, "x,y,z\n1,2,3\n4,5,x\n", ":3:");
  expect_parse_error(
      vtk, "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n0 0 0 1 1\n",
      ":7:");
  expect_parse_error(vtk,
                     "# vtk DataFile Version 3.0\nt\nASCII\nDATASET POLYDATA\nPOINTS 2 float\n0 0 "
                     "0 1 1 1\nPOLYGONS 1 4\n3 0 1 2\n",
                     ":8:");
}

TEST_CASE("unsupported variants say so", "[io][broken]") {
  CHECK_THROWS_MATCHES(cadfit::parse_off<float>("OFF BINARY\n", "b.off"), cadfit::Error,
                       Catch::Matchers::Predicate<cadfit::Error>([](const cadfit::Error& e) {
                         return e.status() == cadfit::Status::unsupported;
                       }));
  CHECK_THROWS_AS(cadfit::parse_vtk<float>("# vtk DataFile Version 3.0\nt\nBINARY\n", "b.vtk"),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::format_ply(small_cloud(false), cadfit::Encoding::binary_compressed),
                  cadfit::Error);
}

TEST_CASE("a directory or an unknown extension is named, not misread", "[io][broken]") {
  namespace fs = std::filesystem;
  const fs::path dir = fs::path(CADFIT_TEST_BINARY_DIR) / "io_dir_as_file.ply";
  fs::create_directories(dir);
  try {  // its "size" was read as a byte count: std::bad_alloc
    (void)cadfit::read_cloud<double>(dir);
    FAIL("no error for a directory");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::io_error);
    CHECK(std::string(e.what()).find("io_dir_as_file.ply: is a directory") != std::string::npos);
  }
  CHECK_THROWS_AS(cadfit::read_mesh<double>(dir), cadfit::Error);

  const fs::path odd = fs::path(CADFIT_TEST_BINARY_DIR) / "points.weird";
  cadfit::detail::io::write_file_bytes(odd, "0 0 0\n1 0 0\n0 1 0\n");
  CHECK(cadfit::read_cloud<double>(odd).size() == 3);  // the default still guesses a point list
  cadfit::ReadOptions strict;
  strict.known_format_only = true;
  try {
    (void)cadfit::read_cloud<double>(odd, strict);
    FAIL("no error for an unknown extension");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::unsupported);
    CHECK(std::string(e.what()).find("points.weird: unknown file extension '.weird'") !=
          std::string::npos);
  }
  // A signature still wins over the extension under known_format_only.
  const fs::path off = fs::path(CADFIT_TEST_BINARY_DIR) / "tri.weird";
  cadfit::detail::io::write_file_bytes(off, "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  CHECK(cadfit::read_cloud<double>(off, strict).size() == 3);
}

TEST_CASE("a binary PCD with no points is read without touching its empty buffer", "[io][broken]") {
  // Found by the CI fuzz run (UBSan: a non-zero offset applied to the null data() of an empty
  // cloud): WIDTH 99 HEIGHT 0 declares no points, yet the field copy loop took its pointers.
  const std::string header =
      "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n"
      "WIDTH 99\nHEIGHT 0\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 0\nDATA binary\n";
  (void)throws_error(pcd, header);  // an empty cloud or a cadfit::Error; nothing undefined
  (void)throws_error(pcd, header + std::string(12, '\0'));
  SUCCEED();
}
