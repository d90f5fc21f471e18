// Every PLY, PCD, OFF, OBJ, XYZ, CSV and VTK file of shared/data is read with the point and
// face counts SOURCES.md states.
#include <cmath>
#include <cstddef>
#include <string>

#include "cadfit/io/io.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"

namespace {

std::size_t finite_count(const cadfit::CloudD& c) {
  std::size_t n = 0;
  for (Eigen::Index i = 0; i < c.points.cols(); ++i) n += c.points.col(i).allFinite() ? 1 : 0;
  return n;
}

struct MeshCase {
  const char* path;
  std::size_t vertices;
  std::size_t polygons;   // faces as SOURCES.md counts them
  std::size_t triangles;  // after fan split
};

void check_mesh(const MeshCase& m) {
  CADFIT_REQUIRE_DATA(path, m.path);
  INFO(m.path);
  const auto contents = cadfit::read_file<double>(path);
  CHECK(contents.cloud.size() == m.vertices);
  CHECK(contents.polygon_count == m.polygons);
  CHECK(static_cast<std::size_t>(contents.triangles.cols()) == m.triangles);
  const auto mesh = cadfit::read_mesh<float>(path);
  CHECK(mesh.vertex_count() == m.vertices);
  CHECK(mesh.triangle_count() == m.triangles);
  CHECK_NOTHROW(mesh.validate(m.path));
  CHECK(mesh.surface_area() > 0.0);
}

}  // namespace

TEST_CASE("PLY files of shared/data have the stated counts", "[io][ply][data]") {
  const MeshCase cases[] = {
      {"pcl/cube.ply", 24, 12, 12},
      {"stanford_bunny/reconstruction/bun_zipper.ply", 35947, 69451, 69451},
      {"stanford_bunny/reconstruction/bun_zipper_res2.ply", 8171, 16301, 16301},
      {"stanford_bunny/reconstruction/bun_zipper_res3.ply", 1889, 3851, 3851},
      {"stanford_bunny/reconstruction/bun_zipper_res4.ply", 453, 948, 948},
      {"probreg/horse.ply", 48485, 96966, 96966},
  };
  for (const auto& m : cases) check_mesh(m);
}

TEST_CASE("PLY point sets with normals (CGAL hippo, binary doubles)", "[io][ply][data]") {
  for (auto [rel, n] : {std::pair{"meshes/cgal/hippo1.ply", std::size_t{6104}},
                        std::pair{"meshes/cgal/hippo2.ply", std::size_t{4387}}}) {
    CADFIT_REQUIRE_DATA(path, rel);
    const auto c = cadfit::read_cloud<double>(path);
    CHECK(c.size() == n);
    REQUIRE(c.has_normals());
    // Normals stored by CGAL are unit vectors (a few are zero): a check that the columns line up.
    std::size_t unit = 0;
    for (Eigen::Index i = 0; i < c.normals.cols(); ++i)
      unit += std::abs(c.normals.col(i).norm() - 1.0) < 1e-6 ? 1 : 0;
    CHECK(unit >= n * 99 / 100);
  }
}

TEST_CASE("Stanford range-grid scans (ascii PLY with a range_grid element)", "[io][ply][data]") {
  CADFIT_REQUIRE_DATA(path, "stanford_bunny/scans/bun000.ply");
  const auto c = cadfit::read_file<float>(path);
  CHECK(c.cloud.size() > 1000);
  CHECK(c.cloud.points.allFinite());
  // The bunny scans are in metres, within a 0.3 m box.
  CHECK(c.cloud.points.cwiseAbs().maxCoeff() < 0.3f);
}

TEST_CASE("PCD files of shared/data have the stated counts", "[io][pcd][data]") {
  struct Case {
    const char* path;
    std::size_t width, height, finite;
    bool normals;
  };
  const Case cases[] = {
      {"pcl/bun0.pcd", 397, 1, 397, true},
      {"pcl/bun4.pcd", 361, 1, 361, false},
      {"pcl/bunny.pcd", 397, 1, 397, false},
      {"pcl/bun01.pcd", 200, 1, 200, false},
      {"pcl/bun02.pcd", 217, 1, 217, false},
      {"pcl/bun03.pcd", 197, 1, 197, false},
      {"pcl/milk.pcd", 13704, 1, 13704, false},
      {"pcl/milk_color.pcd", 13704, 1, 13704, false},
      {"pcl/milk_cartoon_all_small_clorox.pcd", 640, 480, 241407, false},
      {"pcl/table_scene_mug_stereo_textured.pcd", 640, 480, 209280, false},
      {"pcl/office1.pcd", 640, 480, 254456, false},
      {"pcl/office1_keypoints.pcd", 1318, 1, 1318, false},
      {"pcl/office2_keypoints.pcd", 1123, 1, 1123, false},
      {"pcl/sac_plane_test.pcd", 3283, 1, 3283, true},
      {"pcl/tutorial_alignment_prerejective/chef.pcd", 5092, 1, 5092, true},
      {"pcl/tutorial_alignment_prerejective/rs1.pcd", 289541, 1, 289541, false},
      {"pcl_data_repo/room_scan1.pcd", 112586, 1, 112586, false},
      {"pcl_data_repo/room_scan2.pcd", 112624, 1, 112624, false},
      {"pcl_tutorial_data/table_scene_lms400_downsampled.pcd", 41049, 1, 41049, false},
  };
  for (const auto& c : cases) {
    CADFIT_REQUIRE_DATA(path, c.path);
    INFO(c.path);
    cadfit::ReadOptions keep;
    keep.keep_non_finite = true;
    const auto all = cadfit::read_pcd<double>(path, keep);
    CHECK(all.width == c.width);
    CHECK(all.height == c.height);
    CHECK(all.cloud.size() == c.width * c.height);
    CHECK(finite_count(all.cloud) == c.finite);
    CHECK(all.cloud.has_normals() == c.normals);
    const auto finite = cadfit::read_cloud<float>(path);
    CHECK(finite.size() == c.finite);
    CHECK(finite.points.allFinite());
  }
}

TEST_CASE("milk.pcd and milk_color.pcd hold the same xyz", "[io][pcd][data]") {
  CADFIT_REQUIRE_DATA(a, "pcl/milk.pcd");
  CADFIT_REQUIRE_DATA(b, "pcl/milk_color.pcd");
  const auto ca = cadfit::read_cloud<float>(a);
  const auto cb = cadfit::read_cloud<float>(b);
  REQUIRE(ca.size() == cb.size());
  CHECK(ca.points == cb.points);
}

TEST_CASE("bunny.pcd has the xyz of bun0.pcd", "[io][pcd][data]") {
  CADFIT_REQUIRE_DATA(a, "pcl/bun0.pcd");
  CADFIT_REQUIRE_DATA(b, "pcl/bunny.pcd");
  // Same values, printed to different digits (0.0054215998 vs 0.0054216).
  const auto ca = cadfit::read_cloud<double>(a);
  const auto cb = cadfit::read_cloud<double>(b);
  REQUIRE(ca.size() == cb.size());
  CHECK((ca.points - cb.points).cwiseAbs().maxCoeff() < 1e-7);
}

TEST_CASE("OFF files of shared/data have the stated counts", "[io][off][data]") {
  const MeshCase cases[] = {
      {"meshes/cgal/elephant.off", 2775, 5558, 5558},
      {"meshes/cgal/cow.off", 2904, 5804, 5804},
      {"meshes/cgal/cylinder.off", 1200, 2262, 2262},
  };
  for (const auto& m : cases) check_mesh(m);
}

TEST_CASE("OBJ files of shared/data have the stated counts", "[io][obj][data]") {
  const MeshCase cases[] = {
      {"meshes/sweethome3d/cups/caffe_final/caffe_final.obj", 3445, 3662, 6838},
      {"meshes/sweethome3d/cups/plasticCup/plasticCup.obj", 5760, 5506, 11260},
      {"meshes/sweethome3d/cups/coffee_cup/coffee_cup.obj", 2962, 2944, 5760},
      {"meshes/sweethome3d/cups/glass/glass.obj", 850, 1696, 1696},
      {"meshes/sweethome3d/cups/coffee-mug/coffee-mug.obj", 2290, 2272, 4544},
      {"meshes/sweethome3d/cups/highball-glass/highball-glass.obj", 866, 864, 1728},
      {"meshes/sweethome3d/cups/12-oz-glass/12-oz-glass.obj", 866, 864, 1728},
      {"meshes/sweethome3d/bottles/mamadeira/mamadeira.obj", 1408, 1314, 2684},
      {"meshes/sweethome3d/bottles/yogurtBottle/yogurtBottle.obj", 8486, 8480, 16960},
      {"meshes/sweethome3d/bottles/red-wine-bottle-01/red-wine-bottle-01.obj", 3357, 3334, 6668},
      {"meshes/sweethome3d/bottles/spray-bottle/spray-bottle.obj", 4363, 3430, 6860},
      {"meshes/sweethome3d/bottles/wine_bottle/wine_bottle.obj", 3377, 3328, 6534},
      {"meshes/sweethome3d/bottles/com_bath/com_bath.obj", 644, 1246, 1246},
      {"meshes/sweethome3d/bottles/medicoscopia_bottle/medicoscopia_bottle.obj", 898, 1792, 1792},
      {"meshes/sweethome3d/bottles/medicoscopia_bottle2/medicoscopia_bottle2.obj", 706, 1408, 1408},
      {"meshes/sweethome3d/furniture/oakTable/oakTable.obj", 2641, 2532, 5160},
      {"meshes/sweethome3d/furniture/desk/desk.obj", 2571, 1481, 3013},
      {"meshes/sweethome3d/furniture/white_kitchen_table/white_kitchen_table.obj", 110, 216, 216},
      {"meshes/sweethome3d/furniture/chair4/chair4.obj", 219, 196, 392},
      {"meshes/sweethome3d/furniture/dining-chair/dining-chair.obj", 814, 750, 1404},
      {"meshes/sweethome3d/furniture/cafe_set_mota_chair/cafe_set_mota_chair.obj", 3090, 3038,
       6076},
      {"meshes/ycb/robosandbox_google16k/025_mug_visual.obj", 8185, 16384, 16384},
      {"meshes/ycb/robosandbox_google16k/006_mustard_bottle_visual.obj", 8193, 16384, 16384},
      {"meshes/ycb/robosandbox_google16k/024_bowl_visual.obj", 8191, 16384, 16384},
      {"meshes/ycb/robosandbox_google16k/005_tomato_soup_can_visual.obj", 8177, 16384, 16384},
  };
  for (const auto& m : cases) check_mesh(m);
}

TEST_CASE("XYZ, CSV and TXT point lists of shared/data", "[io][xyz][data]") {
  struct Case {
    const char* path;
    std::size_t points;
    bool normals;
  };
  const Case cases[] = {
      {"meshes/ycb/posecnn_points_xyz/002_master_chef_can.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/005_tomato_soup_can.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/006_mustard_bottle.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/019_pitcher_base.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/021_bleach_cleanser.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/024_bowl.xyz", 0, false},
      {"meshes/ycb/posecnn_points_xyz/025_mug.xyz", 0, false},
      {"libpointmatcher/car_cloud400.csv", 24989, true},
      {"libpointmatcher/car_cloud400_scaled.csv", 24989, true},
      {"libpointmatcher/car_cloud401.csv", 25193, false},
      {"cpd/face.csv", 392, false},
      {"cpd/face_distorted.csv", 392, false},
      {"cpd/helheim.csv", 7990, false},
      {"pycpd/bunny_target.txt", 453, false},
      {"pycpd/bunny_source.txt", 453, false},
  };
  for (const auto& c : cases) {
    CADFIT_REQUIRE_DATA(path, c.path);
    INFO(c.path);
    const auto cloud = cadfit::read_cloud<double>(path);
    if (c.points == 0) {  // SOURCES.md: 2620-2621 points each
      CHECK(cloud.size() >= 2620);
      CHECK(cloud.size() <= 2621);
    } else {
      CHECK(cloud.size() == c.points);
    }
    CHECK(cloud.has_normals() == c.normals);
    CHECK(cloud.points.allFinite());
  }
}

TEST_CASE("pycpd bunny_target.txt equals the vertices of bun_zipper_res4.ply",
          "[io][xyz][ply][data]") {
  CADFIT_REQUIRE_DATA(a, "pycpd/bunny_target.txt");
  CADFIT_REQUIRE_DATA(b, "stanford_bunny/reconstruction/bun_zipper_res4.ply");
  const auto ta = cadfit::read_cloud<double>(a);
  const auto mb = cadfit::read_mesh<double>(b);
  REQUIRE(ta.size() == mb.vertex_count());
  CHECK((ta.points - mb.vertices).cwiseAbs().maxCoeff() < 1e-6);
}

TEST_CASE("libpointmatcher VTK scans have the stated counts", "[io][vtk][data]") {
  const std::pair<const char*, std::size_t> cases[] = {{"libpointmatcher/cloud.00000.vtk", 24989},
                                                       {"libpointmatcher/cloud.00001.vtk", 25193},
                                                       {"libpointmatcher/cloud.00002.vtk", 24154}};
  for (auto [rel, n] : cases) {
    CADFIT_REQUIRE_DATA(path, rel);
    const auto c = cadfit::read_cloud<float>(path);
    CHECK(c.size() == n);
    CHECK(c.points.cwiseAbs().maxCoeff() < 100.0f);  // outdoor scans, +-60 m
  }
}
