// CAD models as users have them (cadfit/mesh/prepare.hpp and load_furniture_models): up axis,
// front, unit, automatic origin and the model manifest, against known transforms of the
// procedural furniture and the Sweet Home 3D catalogue sizes.
#include <cadfit/io/io.hpp>
#include <cadfit/mesh/prepare.hpp>
#include <cadfit/pipeline/planes.hpp>
#include <cadfit/sim/office.hpp>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/catch.hpp"
#include "support/data.hpp"

using Eigen::Vector3d;
namespace fs = std::filesystem;

namespace {

/// `canonical` as a file stored under `c`: x_file = (R⁻¹ x + offset) / unit, so that
/// prepare_model(file, c) must give back `canonical` (up to the origin `c.origin` chooses).
cadfit::TriangleMeshD as_stored(const cadfit::TriangleMeshD& canonical,
                                const cadfit::ModelConvention& c, const Vector3d& offset) {
  const Eigen::Matrix3d R = cadfit::convention_rotation(c.up, c.front);
  cadfit::TriangleMeshD m = canonical;
  m.vertices = ((R.transpose() * canonical.vertices).colwise() + offset) / c.metres_per_unit;
  return m;
}

double max_vertex_error(const cadfit::TriangleMeshD& a, const cadfit::TriangleMeshD& b) {
  return (a.vertices - b.vertices).colwise().norm().maxCoeff();
}

}  // namespace

TEST_CASE("convention_rotation maps up to +z and front to -y", "[prepare]") {
  using cadfit::parse_signed_axis;
  // Sweet Home 3D: y up, front +z.
  const Eigen::Matrix3d R =
      cadfit::convention_rotation(parse_signed_axis("y"), parse_signed_axis("z"));
  CHECK((R * Vector3d::UnitY() - Vector3d::UnitZ()).norm() < 1e-12);
  CHECK((R * Vector3d::UnitZ() + Vector3d::UnitY()).norm() < 1e-12);
  CHECK(std::abs(R.determinant() - 1.0) < 1e-12);
  // ShapeNet-like: y up, front -z.
  const Eigen::Matrix3d S =
      cadfit::convention_rotation(parse_signed_axis("+y"), parse_signed_axis("-z"));
  CHECK((S * Vector3d::UnitZ() - Vector3d::UnitY()).norm() < 1e-12);
  CHECK(std::abs(S.determinant() - 1.0) < 1e-12);
  CHECK_THROWS_AS(cadfit::convention_rotation(parse_signed_axis("y"), parse_signed_axis("-y")),
                  cadfit::Error);
  CHECK_THROWS_AS(parse_signed_axis("w"), cadfit::Error);
}

TEST_CASE("prepare_model recovers the canonical desk and chair from y-up centimetre files",
          "[prepare]") {
  cadfit::ModelConvention sh3d;
  sh3d.up = cadfit::parse_signed_axis("y");
  sh3d.front = cadfit::parse_signed_axis("z");
  sh3d.metres_per_unit = 0.01;
  sh3d.origin = cadfit::ModelOrigin::surface;
  const cadfit::TriangleMeshD desk = cadfit::sim::make_table({});
  const cadfit::TriangleMeshD chair = cadfit::sim::make_chair({});
  for (const auto* canonical : {&desk, &chair}) {
    const cadfit::TriangleMeshD file = as_stored(*canonical, sh3d, Vector3d(0.3, -0.2, 0.7));
    const cadfit::PreparedModel p = cadfit::prepare_model(file, sh3d);
    REQUIRE(p.surface);
    // The origin is the centre of the top / seat: the procedural models' own origin.
    CHECK(max_vertex_error(p.mesh, *canonical) < 1e-9);
    CHECK(std::abs(p.T_canonical_file.scale - 0.01) < 1e-15);
  }
  // The chair's backrest ends up at +y (the canonical frame's back), since the file's front is +z.
  const cadfit::PreparedModel c =
      cadfit::prepare_model(as_stored(chair, sh3d, Vector3d::Zero()), sh3d);
  CHECK(c.mesh.vertices.row(1).maxCoeff() > 0.2);
  // Scaling to a height instead of a unit: a file in arbitrary units (×37).
  cadfit::ModelConvention arbitrary = sh3d;
  arbitrary.metres_per_unit = 1.0 / 37.0;
  cadfit::TriangleMeshD file = as_stored(desk, arbitrary, Vector3d::Zero());
  cadfit::ModelConvention by_height = sh3d;
  by_height.height_m = 0.72;  // make_table's default height, floor to the top
  CHECK(max_vertex_error(cadfit::prepare_model(file, by_height).mesh, desk) < 1e-9);
  // origin = floor puts the origin below the centre, on the lowest point.
  by_height.origin = cadfit::ModelOrigin::floor;
  const cadfit::PreparedModel f = cadfit::prepare_model(file, by_height);
  CHECK(std::abs(f.mesh.vertices.row(2).minCoeff()) < 1e-9);
  CHECK(std::abs(f.mesh.vertices.row(2).maxCoeff() - 0.72) < 1e-9);
  // Bad conventions are named.
  cadfit::ModelConvention bad = sh3d;
  bad.metres_per_unit = 0.0;
  CHECK_THROWS_AS(cadfit::prepare_model(file, bad, "x.obj"), cadfit::Error);
  bad = sh3d;
  bad.up = cadfit::parse_signed_axis("x");
  bad.front = cadfit::parse_signed_axis("x");
  CHECK_THROWS_AS(cadfit::prepare_model(file, bad), cadfit::Error);
}

TEST_CASE("find_support_surface ignores surfaces hidden under the top", "[prepare]") {
  // A desk with a plinth (a floor-level board as large as the top) and a shelf between: seen
  // from above only the top is visible.
  cadfit::TriangleMeshD desk = cadfit::sim::make_table({});
  const cadfit::TriangleMeshD plinth = cadfit::sim::make_table({});
  cadfit::TriangleMeshD both = desk;
  const Eigen::Index v0 = both.vertices.cols();
  both.vertices.conservativeResize(3, 2 * v0);
  both.vertices.rightCols(v0) = plinth.vertices;
  both.vertices.rightCols(v0).row(2).array() -= 0.69;  // its top 3 cm above the floor
  both.triangles.conservativeResize(3, 2 * desk.triangles.cols());
  both.triangles.rightCols(desk.triangles.cols()) =
      desk.triangles.array() + static_cast<std::uint32_t>(v0);
  const auto s = cadfit::find_support_surface(both);
  REQUIRE(s);
  CHECK(std::abs(s->height) < 1e-9);
  CHECK(std::abs(s->extents.x() - 1.4) < 1e-9);
  CHECK(std::abs(s->extents.y() - 0.7) < 1e-9);
}

TEST_CASE("model manifest: keys, sections and named errors", "[prepare]") {
  const cadfit::ModelManifest m = cadfit::parse_model_manifest(
      "# Sweet Home 3D\nup = y\nfront = z\nunit = cm\norigin = surface\n\n[chair/odd.obj]\n"
      "height = 1.0\nclass = chair\n",
      "m.txt");
  const cadfit::ModelConvention c = m.folder.apply({});
  CHECK(c.up == cadfit::parse_signed_axis("y"));
  CHECK(c.metres_per_unit == 0.01);
  CHECK(c.origin == cadfit::ModelOrigin::surface);
  REQUIRE(m.files.count("chair/odd.obj") == 1);
  const cadfit::ModelConvention odd = m.files.at("chair/odd.obj").apply(c);
  CHECK(odd.height_m == 1.0);
  CHECK(m.files.at("chair/odd.obj").class_name == std::string("chair"));
  auto message = [](const std::string& text) {
    try {
      (void)cadfit::parse_model_manifest(text, "m.txt");
    } catch (const cadfit::Error& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  CHECK(message("up = y\nunit = furlong\n").find("m.txt:2:") != std::string::npos);
  CHECK(message("up = q\n").find("m.txt:1:") != std::string::npos);
  CHECK(message("colour = red\n").find("unknown key") != std::string::npos);
  CHECK(message("just words\n").find("key = value") != std::string::npos);
  CHECK(message("[a.obj]\n[a.obj]\n").find("duplicate") != std::string::npos);
  CHECK(message("height = -1\n").find("height") != std::string::npos);
}

TEST_CASE("load_furniture_models applies folder manifests and an outside manifest", "[prepare]") {
  const fs::path root = fs::path(CADFIT_TEST_BINARY_DIR) / "prepare_library";
  fs::remove_all(root);
  fs::create_directories(root / "desk");
  fs::create_directories(root / "seats");
  cadfit::ModelConvention sh3d;
  sh3d.up = cadfit::parse_signed_axis("y");
  sh3d.front = cadfit::parse_signed_axis("z");
  sh3d.metres_per_unit = 0.01;
  const cadfit::TriangleMeshD desk = cadfit::sim::make_table({});
  const cadfit::TriangleMeshD chair = cadfit::sim::make_chair({});
  cadfit::write_mesh(root / "desk" / "desk.ply", as_stored(desk, sh3d, Vector3d(0, 0.72, 0)));
  cadfit::write_mesh(root / "seats" / "chair.ply", as_stored(chair, sh3d, Vector3d(0, 0.45, 0)));
  std::ofstream(root / cadfit::model_manifest_name)
      << "up = y\nfront = z\nunit = cm\norigin = surface\n";
  std::ofstream(root / "seats" / cadfit::model_manifest_name) << "class = chair\n";
  const auto models = cadfit::load_furniture_models(root, 0.02);
  REQUIRE(models.size() == 2);
  CHECK(models[0].class_name == "desk");
  CHECK(max_vertex_error(models[0].mesh, desk) < 1e-6);
  CHECK(models[1].class_name == "chair");
  CHECK(max_vertex_error(models[1].mesh, chair) < 1e-6);
  // An outside manifest (the library is read-only) overrides per file; the folder manifests
  // still apply after it.
  const fs::path extra = root.parent_path() / "prepare_extra.txt";
  std::ofstream(extra) << "[desk/desk.ply]\nclass = table\n";
  const auto again = cadfit::load_furniture_models(root, 0.02, {}, extra);
  CHECK(again[0].class_name == "table");
  // A broken manifest names its file and line.
  std::ofstream(root / "desk" / cadfit::model_manifest_name) << "\nunit = parsec\n";
  try {
    (void)cadfit::load_furniture_models(root, 0.02);
    FAIL("no error");
  } catch (const cadfit::Error& e) {
    CHECK(std::string(e.what()).find("cadfit-models.txt:2:") != std::string::npos);
  }
}

TEST_CASE("Sweet Home 3D tables: top found at the catalogue height", "[prepare][data]") {
  CADFIT_REQUIRE_DATA(table,
                      "meshes/sweethome3d/furniture/white_kitchen_table/white_kitchen_table.obj");
  CADFIT_REQUIRE_DATA(oak, "meshes/sweethome3d/furniture/oakTable/oakTable.obj");
  cadfit::ModelConvention sh3d;
  sh3d.up = cadfit::parse_signed_axis("y");
  sh3d.front = cadfit::parse_signed_axis("z");
  sh3d.metres_per_unit = 0.01;
  sh3d.origin = cadfit::ModelOrigin::surface;
  // SOURCES.md: catalogue sizes W×D×H 110×70.1×75 and 124×124×74.1 cm; a table's top is its
  // highest surface, so the origin must sit at the catalogue height above the floor, centred.
  for (const auto& [path, w, d, h] :
       {std::tuple{table, 1.10, 0.701, 0.75}, std::tuple{oak, 1.24, 1.24, 0.741}}) {
    const cadfit::PreparedModel p = cadfit::prepare_model(cadfit::read_mesh<double>(path), sh3d);
    const Vector3d lo = p.mesh.vertices.rowwise().minCoeff(),
                   hi = p.mesh.vertices.rowwise().maxCoeff();
    CHECK(std::abs(-lo.z() - h) < 0.01);
    CHECK(std::abs(hi.x() - lo.x() - w) < 0.01);
    CHECK(std::abs(hi.y() - lo.y() - d) < 0.01);
    CHECK(std::abs(lo.x() + hi.x()) < 0.01);
    CHECK(std::abs(lo.y() + hi.y()) < 0.01);
  }
}
