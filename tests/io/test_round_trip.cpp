// Round trips through every format and encoding, float and double, with and without normals,
// plus the format quirks the issue lists (ModelNet OFF, "solid" binary STL, OBJ relative
// indices, PCD NaNs, CSV headers in any column order, big-endian PLY with skipped properties).
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <limits>
#include <random>
#include <string>

#include "cadfit/io/io.hpp"
#include "support/catch.hpp"

namespace {

template <class S>
cadfit::Cloud<S> random_cloud(Eigen::Index n, bool normals, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> u(-10.0, 10.0);
  cadfit::Cloud<S> c;
  c.points.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i)
    for (int k = 0; k < 3; ++k)
      c.points(k, i) = static_cast<S>(u(rng)) / S(3);  // non-terminating decimals
  if (normals) {
    c.normals.resize(3, n);
    for (Eigen::Index i = 0; i < n; ++i) {
      Eigen::Matrix<S, 3, 1> v(static_cast<S>(u(rng)), static_cast<S>(u(rng)),
                               static_cast<S>(u(rng)));
      c.normals.col(i) = v.normalized();
    }
  }
  return c;
}

// A closed octahedron on a jittered sphere plus one quad-like fan: distinct vertices.
template <class S>
cadfit::TriangleMesh<S> test_mesh() {
  cadfit::TriangleMesh<S> m;
  m.vertices.resize(3, 6);
  m.vertices << S(1.1), S(-1), S(0), S(0), S(0), S(0),  //
      S(0), S(0), S(1.3), S(-1), S(0), S(0),            //
      S(0), S(0), S(0), S(0), S(0.7), S(-1) / S(3);
  m.triangles.resize(3, 8);
  m.triangles << 0, 2, 1, 3, 2, 1, 3, 0,  //
      2, 1, 3, 0, 0, 2, 1, 3,             //
      4, 4, 4, 4, 5, 5, 5, 5;
  return m;
}

const std::filesystem::path& temp_dir() {
  static const std::filesystem::path dir = [] {
    auto d = std::filesystem::path(CADFIT_TEST_BINARY_DIR) / "io_round_trip";
    std::filesystem::create_directories(d);
    return d;
  }();
  return dir;
}

}  // namespace

TEMPLATE_TEST_CASE("cloud round trips are exact in every format and encoding", "[io][round_trip]",
                   float, double) {
  using S = TestType;
  for (bool normals : {false, true}) {
    const auto c = random_cloud<S>(257, normals, normals ? 7u : 3u);
    INFO("normals " << normals);
    auto check = [&](const cadfit::FileContents<S>& r, bool expect_normals, const char* what) {
      INFO(what);
      REQUIRE(r.cloud.size() == c.size());
      CHECK(r.cloud.points == c.points);
      CHECK(r.cloud.has_normals() == expect_normals);
      if (expect_normals) CHECK(r.cloud.normals == c.normals);
    };
    for (auto e :
         {cadfit::Encoding::ascii, cadfit::Encoding::binary, cadfit::Encoding::binary_big_endian})
      check(cadfit::parse_ply<S>(cadfit::format_ply(c, e), "rt.ply"), normals, "ply");
    for (auto e :
         {cadfit::Encoding::ascii, cadfit::Encoding::binary, cadfit::Encoding::binary_compressed})
      check(cadfit::parse_pcd<S>(cadfit::format_pcd(c, e), "rt.pcd"), normals, "pcd");
    check(cadfit::parse_xyz<S>(cadfit::format_xyz(c, false), "rt.xyz"), normals, "xyz");
    check(cadfit::parse_xyz<S>(cadfit::format_xyz(c, true), "rt.csv"), normals, "csv");
    check(cadfit::parse_off<S>(cadfit::format_off(c), "rt.off"), normals, "off");
    check(cadfit::parse_vtk<S>(cadfit::format_vtk(c), "rt.vtk"), normals, "vtk");
    check(cadfit::parse_obj<S>(cadfit::format_obj(c), "rt.obj"), false, "obj");
  }
}

TEMPLATE_TEST_CASE("mesh round trips keep vertices and triangles", "[io][round_trip]", float,
                   double) {
  using S = TestType;
  const auto m = test_mesh<S>();
  auto same = [&](const cadfit::TriangleMesh<S>& r, const char* what) {
    INFO(what);
    CHECK(r.vertices == m.vertices);
    CHECK(r.triangles == m.triangles);
  };
  for (auto e :
       {cadfit::Encoding::ascii, cadfit::Encoding::binary, cadfit::Encoding::binary_big_endian})
    same(cadfit::parse_ply<S>(cadfit::format_ply(m, e), "m.ply").mesh(), "ply");
  same(cadfit::parse_off<S>(cadfit::format_off(m), "m.off").mesh(), "off");
  same(cadfit::parse_obj<S>(cadfit::format_obj(m), "m.obj").mesh(), "obj");
  same(cadfit::parse_vtk<S>(cadfit::format_vtk(m), "m.vtk").mesh(), "vtk");
  // STL stores float corners and welds them: compare the corners of each triangle.
  for (auto e : {cadfit::Encoding::ascii, cadfit::Encoding::binary}) {
    const auto r = cadfit::parse_stl<S>(cadfit::format_stl(m, e), "m.stl").mesh();
    REQUIRE(r.triangle_count() == m.triangle_count());
    CHECK(r.vertex_count() == m.vertex_count());
    for (std::size_t f = 0; f < m.triangle_count(); ++f)
      for (int k = 0; k < 3; ++k)
        CHECK(r.corner(f, k) == m.corner(f, k).template cast<float>().template cast<S>());
  }
}

TEMPLATE_TEST_CASE("write_cloud / read_cloud and write_mesh / read_mesh through files",
                   "[io][files]", float, double) {
  using S = TestType;
  const auto c = random_cloud<S>(100, true, 11);
  const char* names[] = {"c.ply", "c.pcd", "c.xyz", "c.csv", "c.off", "c.vtk", "c.txt"};
  for (const char* n : names)
    for (auto e : {cadfit::Encoding::ascii, cadfit::Encoding::binary}) {
      INFO(n);
      const auto path = temp_dir() / n;
      cadfit::write_cloud(path, c, cadfit::WriteOptions{e});
      const auto r = cadfit::read_cloud<S>(path);
      CHECK(r.points == c.points);
      CHECK(r.normals == c.normals);
    }
  const auto m = test_mesh<S>();
  for (const char* n : {"m.ply", "m.off", "m.obj", "m.vtk"}) {
    INFO(n);
    const auto path = temp_dir() / n;
    cadfit::write_mesh(path, m);
    const auto r = cadfit::read_mesh<S>(path);
    CHECK(r.vertices == m.vertices);
    CHECK(r.triangles == m.triangles);
    CHECK(cadfit::read_cloud<S>(path).points ==
          m.vertices);  // a mesh read as a cloud: its vertices
  }
  cadfit::write_mesh(temp_dir() / "m.stl", m);
  CHECK(cadfit::read_mesh<S>(temp_dir() / "m.stl").triangle_count() == m.triangle_count());
  CHECK_THROWS_AS(cadfit::write_cloud(temp_dir() / "c.stl", c), cadfit::Error);
  CHECK_THROWS_AS(cadfit::write_mesh(temp_dir() / "m.pcd", m), cadfit::Error);
  CHECK_THROWS_AS(cadfit::read_cloud<S>(temp_dir() / "does_not_exist.ply"), cadfit::Error);
}

TEST_CASE("the dispatcher trusts content over a lying extension", "[io][dispatch]") {
  const auto m = test_mesh<double>();
  const auto c = random_cloud<double>(20, false, 5);
  struct Case {
    const char* file;
    std::string bytes;
    cadfit::FileFormat format;
  };
  const Case cases[] = {
      {"off_content.ply", cadfit::format_off(m), cadfit::FileFormat::off},
      {"ply_content.obj", cadfit::format_ply(m, cadfit::Encoding::binary), cadfit::FileFormat::ply},
      {"pcd_content.xyz", cadfit::format_pcd(c, cadfit::Encoding::binary), cadfit::FileFormat::pcd},
      {"stl_content.off", cadfit::format_stl(m, cadfit::Encoding::binary), cadfit::FileFormat::stl},
      {"vtk_content.txt", cadfit::format_vtk(c), cadfit::FileFormat::vtk},
      {"obj_content.dat", cadfit::format_obj(m), cadfit::FileFormat::obj},
  };
  for (const auto& k : cases) {
    INFO(k.file);
    CHECK(cadfit::detect_format(k.file, k.bytes) == k.format);
    const auto path = temp_dir() / k.file;
    cadfit::detail::io::write_file_bytes(path, k.bytes);
    CHECK(cadfit::read_cloud<double>(path).size() ==
          (k.format == cadfit::FileFormat::pcd || k.format == cadfit::FileFormat::vtk ? 20u : 6u));
  }
}

TEST_CASE("binary STL whose header starts with 'solid' is read as binary", "[io][stl]") {
  auto bytes = cadfit::format_stl(test_mesh<float>(), cadfit::Encoding::binary);
  bytes.replace(0, 11, "solid cube ");
  CHECK(cadfit::detect_format("x.stl", bytes) == cadfit::FileFormat::stl);
  const auto r = cadfit::parse_stl<float>(bytes, "x.stl");
  CHECK(r.triangles.cols() == 8);
  CHECK(r.cloud.size() == 6);  // 24 corners welded into 6 vertices
}

TEST_CASE("OFF: ModelNet counts on the keyword line, comments, polygons, NOFF and COFF",
          "[io][off]") {
  const std::string modelnet =
      "OFF490 2 0\n0 0 0\n1 0 0\n1 1 0\n0 1 0\n# quad and triangle\n4 0 1 2 3\n3 0 2 3\n";
  // "OFF490" claims 490 vertices: the file is too short for them.
  CHECK_THROWS_AS(cadfit::parse_off<double>(modelnet, "m.off"), cadfit::Error);
  const std::string ok =
      "OFF4 2 0\n0 0 0\n1 0 0\n1 1 0 # comment\n0 1 0\n\n4 0 1 2 3\n3 0 2 3 255 0 0\n";
  const auto r = cadfit::parse_off<double>(ok, "m.off");
  CHECK(r.cloud.size() == 4);
  CHECK(r.polygon_count == 2);
  REQUIRE(r.triangles.cols() == 3);
  CHECK(r.triangles.col(1) == Eigen::Matrix<std::uint32_t, 3, 1>(0, 2, 3));
  const auto n = cadfit::parse_off<float>("NOFF\n1 0 0\n1 2 3 0 0 1\n", "n.off");
  REQUIRE(n.cloud.has_normals());
  CHECK(n.cloud.normals(2, 0) == 1.0f);
  const auto colored = cadfit::parse_off<float>(
      "COFF\n3 1 0\n0 0 0 255 0 0 255\n1 0 0 255 0 0 255\n0 1 0 1 1 1 1\n3 0 1 2\n", "c.off");
  CHECK(colored.triangles.cols() == 1);
}

TEST_CASE("OBJ: negative indices, v/vt/vn corners, ignored statements", "[io][obj]") {
  const std::string text =
      "mtllib a.mtl\no thing\nv 0 0 0\nv 1 0 0\nv 1 1 0 0.5 0.5 0.5\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"
      "usemtl m\ns off\ng grp\nf 1/1/1 2/1/1 3/1/1 4/1/1\nf -4//1 -2//1 -1//1\nl 1 2\n";
  const auto r = cadfit::parse_obj<double>(text, "t.obj");
  CHECK(r.cloud.size() == 4);
  CHECK(r.polygon_count == 2);
  REQUIRE(r.triangles.cols() == 3);
  CHECK(r.triangles.col(2) == Eigen::Matrix<std::uint32_t, 3, 1>(0, 2, 3));
}

TEST_CASE("PCD: NaN points kept or dropped, organisation reported", "[io][pcd]") {
  cadfit::CloudF c = random_cloud<float>(12, true, 9);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  c.points.col(3).setConstant(nan);
  c.points(1, 7) = nan;
  for (auto e :
       {cadfit::Encoding::ascii, cadfit::Encoding::binary, cadfit::Encoding::binary_compressed}) {
    const std::string bytes = cadfit::format_pcd(c, 4, 3, e);
    cadfit::ReadOptions keep;
    keep.keep_non_finite = true;
    const auto all = cadfit::parse_pcd<float>(bytes, "o.pcd", keep);
    CHECK(all.width == 4);
    CHECK(all.height == 3);
    REQUIRE(all.cloud.size() == 12);
    CHECK(std::isnan(all.cloud.points(0, 3)));
    CHECK(all.cloud.points.col(5) == c.points.col(5));
    const auto finite = cadfit::parse_pcd<float>(bytes, "o.pcd");
    CHECK(finite.width == 4);
    REQUIRE(finite.cloud.size() == 10);
    CHECK(finite.cloud.points.col(3) == c.points.col(4));  // the points after the NaN move up
    CHECK(finite.cloud.normals.col(3) == c.normals.col(4));
  }
}

TEST_CASE("PCD: skipped fields of every type and COUNT > 1", "[io][pcd]") {
  const std::string text =
      "# .PCD v0.7\nVERSION 0.7\nFIELDS label x y z rgb sig normal_x normal_y normal_z\nSIZE 2 8 8 "
      "8 4 1 4 4 4\n"
      "TYPE U F F F F I F F F\nCOUNT 1 1 1 1 1 3 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 "
      "0\nPOINTS 2\nDATA ascii\n"
      "7 1.5 2.5 3.5 4.2e-38 -1 2 3 0 0 1\n8 -1 -2 -3 0 1 1 1 0 1 0\n";
  const auto r = cadfit::parse_pcd<double>(text, "f.pcd");
  REQUIRE(r.cloud.size() == 2);
  CHECK(r.cloud.points.col(0) == Eigen::Vector3d(1.5, 2.5, 3.5));
  CHECK(r.cloud.normals.col(1) == Eigen::Vector3d(0, 1, 0));
}

TEST_CASE("XYZ/CSV: header in any column order, comma and space separators", "[io][xyz]") {
  const auto r = cadfit::parse_xyz<double>(
      "nz, ny ,nx,z,y,x,intensity\n0,0,1,3,2,1,7\n1 , 0 , 0 , 6 , 5 , 4 , 8\n", "h.csv");
  REQUIRE(r.cloud.size() == 2);
  CHECK(r.cloud.points.col(0) == Eigen::Vector3d(1, 2, 3));
  CHECK(r.cloud.normals.col(0) == Eigen::Vector3d(1, 0, 0));
  CHECK(r.cloud.normals.col(1) == Eigen::Vector3d(0, 0, 1));
  const auto plain = cadfit::parse_xyz<float>("# comment\n1 2 3 9\n4 5 6 9\n", "p.xyz");
  CHECK(plain.cloud.size() == 2);
  CHECK_FALSE(plain.cloud.has_normals());
}

TEST_CASE("PLY: big endian, skipped properties of every type, vertex_index, polygons",
          "[io][ply]") {
  // Built by hand: vertex (uchar flag, double x, float y, short s, int z, float nx ny nz, list
  // ushort char junk), a 'camera' element to skip, face (list int uint vertex_index, uchar k).
  std::string b =
      "ply\nformat binary_big_endian 1.0\ncomment hand made\nelement vertex 4\nproperty uchar "
      "flag\nproperty double x\n"
      "property float y\nproperty int16 s\nproperty int z\nproperty float nx\nproperty float "
      "ny\nproperty float nz\n"
      "property list ushort char junk\nelement camera 1\nproperty float32 f\nelement face 1\n"
      "property list int uint vertex_index\nproperty uchar k\nend_header\n";
  const bool swap = cadfit::detail::io::host_is_little_endian();
  using cadfit::detail::io::store;
  for (int i = 0; i < 4; ++i) {
    store<std::uint8_t>(b, 1, swap);
    store<double>(b, i + 0.25, swap);
    store<float>(b, static_cast<float>(-i), swap);
    store<std::int16_t>(b, -7, swap);
    store<std::int32_t>(b, 10 * i, swap);
    store<float>(b, 0.f, swap);
    store<float>(b, 1.f, swap);
    store<float>(b, 0.f, swap);
    store<std::uint16_t>(b, static_cast<std::uint16_t>(i), swap);
    for (int k = 0; k < i; ++k) store<std::int8_t>(b, 5, swap);
  }
  store<float>(b, 1.f, swap);
  store<std::int32_t>(b, 4, swap);
  for (std::uint32_t k : {3u, 2u, 1u, 0u}) store<std::uint32_t>(b, k, swap);
  store<std::uint8_t>(b, 9, swap);
  const auto r = cadfit::parse_ply<double>(b, "be.ply");
  REQUIRE(r.cloud.size() == 4);
  CHECK(r.cloud.points.col(2) == Eigen::Vector3d(2.25, -2, 20));
  REQUIRE(r.cloud.has_normals());
  CHECK(r.cloud.normals.col(3) == Eigen::Vector3d(0, 1, 0));
  CHECK(r.polygon_count == 1);
  REQUIRE(r.triangles.cols() == 2);
  CHECK(r.triangles.col(1) == Eigen::Matrix<std::uint32_t, 3, 1>(3, 1, 0));
}

TEST_CASE("LZF compressor output decompresses to the input", "[io][lzf]") {
  std::mt19937 rng(1);
  for (std::size_t n : {0u, 1u, 2u, 3u, 31u, 32u, 33u, 1000u, 70000u}) {
    std::string in(n, '\0');
    for (std::size_t i = 0; i < n; ++i)
      in[i] = static_cast<char>((i % 7 == 0) ? rng() % 256 : (i / 100) % 5);
    const std::string packed =
        cadfit::detail::io::lzf_compress(reinterpret_cast<const unsigned char*>(in.data()), n);
    std::string out(n, '\0');
    REQUIRE(cadfit::detail::io::lzf_decompress(
        reinterpret_cast<const unsigned char*>(packed.data()), packed.size(),
        reinterpret_cast<unsigned char*>(out.data()), n));
    CHECK(out == in);
    if (n >= 1000) CHECK(packed.size() < n);
  }
}
