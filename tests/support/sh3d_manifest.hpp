// The cadfit-models.txt manifest of the Sweet Home 3D furniture in ../shared/data
// (meshes/sweethome3d/furniture): y up, front +z, centimetres, origin on the top surface or
// seat, and the class of each desk, table and chair. Shared by the real-scan planes tests and
// bench_pipelines (no Catch2 here).
#pragma once
#include <filesystem>
#include <fstream>
#include <string>

namespace cadfit_test {

/// Writes the manifest to `file` and returns it.
inline std::filesystem::path write_sh3d_manifest(const std::filesystem::path& file) {
  std::ofstream(file) << "# Sweet Home 3D: y up, front +z, centimetres\n"
                         "up = y\nfront = z\nunit = cm\norigin = surface\n"
                         "[desk/desk.obj]\nclass = desk\n"
                         "[white_kitchen_table/white_kitchen_table.obj]\nclass = desk\n"
                         "[oakTable/oakTable.obj]\nclass = desk\n"
                         "[chair4/chair4.obj]\nclass = chair\n"
                         "[cafe_set_mota_chair/cafe_set_mota_chair.obj]\nclass = chair\n"
                         "[dining-chair/dining-chair.obj]\nclass = chair\nheight = 1.0\n";
  return file;
}

}  // namespace cadfit_test
