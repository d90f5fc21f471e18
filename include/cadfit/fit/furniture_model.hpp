#pragma once
/// \file
/// Furniture models for the planes pipeline (Günther et al., "Matching CAD Object Models in
/// Semantic Mapping"): one CAD model of a furniture class, brought into its canonical frame
/// (`prepare_model`, mesh/prepare.hpp), grid-sampled and indexed once (`make_furniture_model`),
/// and a whole library laid out as `root/<class>/<file>` with optional manifests
/// (`load_furniture_models`). The fits (fit/furniture.hpp) share these read-only.
///
/// Frames: model frames are canonical (z up, x along the long side, origin on the top surface or
/// the seat; see scene/hypotheses.hpp). Units: metres for the defaults.

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/prepare.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

// ---------------------------------------------------------------------------------------------
// Models

/// One CAD model of a furniture class, sampled and indexed once and then shared (read-only) by
/// every fit of every instance of its class, on any thread.
struct FurnitureModel {
  std::string name;        ///< e.g. "desk/desk.ply" (the path relative to the library root)
  std::string class_name;  ///< the hypothesis class it explains ("desk")
  TriangleMeshD mesh;      ///< in its canonical model frame
  CloudD samples;          ///< grid samples of the surface (`sample_mesh_grid`), model frame
  std::shared_ptr<const KdTree<double>> tree;         ///< kd-tree of `samples`
  double spacing = 0.0;                               ///< grid spacing of `samples` (model units)
  Eigen::Vector3d box_min = Eigen::Vector3d::Zero();  ///< bounding box of `samples`
  Eigen::Vector3d box_max = Eigen::Vector3d::Zero();  ///< see `box_min`
};

/// Grid-samples `mesh` at `spacing` (Algorithm 1 of the paper, `sample_mesh_grid`) and indexes
/// the samples. Throws `Error`: invalid_argument for a non-positive spacing or an empty class
/// name, empty_input / non_finite_input / invalid_argument for a bad mesh (naming `name`).
/// O(F + N log N) for N samples.
[[nodiscard]] inline FurnitureModel make_furniture_model(std::string class_name, std::string name,
                                                         TriangleMeshD mesh,
                                                         double spacing = 0.02) {
  if (!(spacing > 0.0) || !std::isfinite(spacing))
    throw Error(Status::invalid_argument,
                "make_furniture_model: spacing must be positive and finite");
  if (class_name.empty())
    throw Error(Status::invalid_argument, "make_furniture_model: model " + name + " has no class");
  mesh.validate("model " + name);
  if (mesh.empty()) throw Error(Status::empty_input, "model " + name + " has no triangles");
  FurnitureModel m;
  m.samples = sample_mesh_grid(mesh, spacing);
  if (m.samples.size() < 3) m.samples = sample_mesh_random(mesh, 1000, 1);
  m.tree = std::make_shared<const KdTree<double>>(m.samples.points);
  m.box_min = m.samples.points.rowwise().minCoeff();
  m.box_max = m.samples.points.rowwise().maxCoeff();
  m.spacing = spacing;
  m.name = std::move(name);
  m.class_name = std::move(class_name);
  m.mesh = std::move(mesh);
  return m;
}

/// The manifest file name `load_furniture_models` looks for in every folder of a library.
inline constexpr const char* model_manifest_name = "cadfit-models.txt";

/// Loads a model library laid out as `root/<class>/<file>` (.off .ply .obj .stl, case-insensitive;
/// other files are ignored): each sub-folder names a class, each mesh in it (recursively) is one
/// model of that class. Classes and files are sorted by path, so the order is deterministic.
///
/// Each model is brought into the canonical frame by `prepare_model` (mesh/prepare.hpp) with the
/// convention `defaults`, overridden by the manifests (`cadfit-models.txt`, format in
/// mesh/prepare.hpp) on the way from `root` down to the file's folder: first `extra_manifest`
/// (whose paths are relative to `root`; for libraries one cannot write into), then each folder's
/// own, outer before inner, folder keys before the file's `[section]`. A manifest's `class` key
/// replaces the class folder name. The defaults (canonical, metres, origin kept) load
/// canonical libraries unchanged.
/// Throws `Error`: io_error when `root` is not a directory, empty_input when no class folder
/// holds a mesh, what the manifest parser throws, and the reader's / `prepare_model`'s /
/// `make_furniture_model`'s error naming the bad file.
[[nodiscard]] inline std::vector<FurnitureModel> load_furniture_models(
    const std::filesystem::path& root, double spacing = 0.02, const ModelConvention& defaults = {},
    const std::filesystem::path& extra_manifest = {}) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(root, ec))
    throw Error(Status::io_error,
                "model directory " + root.string() + " does not exist or is not a directory");
  auto is_mesh = [](const fs::path& p) {
    std::string ext = p.extension().string();
    for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return ext == ".off" || ext == ".ply" || ext == ".obj" || ext == ".stl";
  };
  std::map<fs::path, ModelManifest> manifests;  // folder -> its manifest (loaded once)
  auto manifest_of = [&](const fs::path& dir) -> const ModelManifest* {
    auto it = manifests.find(dir);
    if (it == manifests.end()) {
      const fs::path p = dir / model_manifest_name;
      std::error_code e;
      it = manifests
               .emplace(dir, fs::is_regular_file(p, e) ? load_model_manifest(p) : ModelManifest{})
               .first;
    }
    return &it->second;
  };
  std::optional<ModelManifest> extra;
  if (!extra_manifest.empty()) extra = load_model_manifest(extra_manifest);
  auto apply = [](const ModelManifest& m, const std::string& rel, ModelConvention& c,
                  std::optional<std::string>& cls) {
    c = m.folder.apply(c);
    if (m.folder.class_name) cls = m.folder.class_name;
    if (const auto it = m.files.find(rel); it != m.files.end()) {
      c = it->second.apply(c);
      if (it->second.class_name) cls = it->second.class_name;
    }
  };
  std::vector<fs::path> classes;
  for (const auto& e : fs::directory_iterator(root, ec))
    if (e.is_directory()) classes.push_back(e.path());
  if (ec)
    throw Error(Status::io_error,
                "cannot list model directory " + root.string() + ": " + ec.message());
  std::sort(classes.begin(), classes.end());
  std::vector<FurnitureModel> out;
  for (const auto& dir : classes) {
    std::vector<fs::path> files;
    for (const auto& e : fs::recursive_directory_iterator(dir, ec))
      if (e.is_regular_file() && is_mesh(e.path())) files.push_back(e.path());
    if (ec) throw Error(Status::io_error, "cannot list " + dir.string() + ": " + ec.message());
    std::sort(files.begin(), files.end());
    for (const auto& f : files) {
      const std::string name = fs::relative(f, root).generic_string();
      ModelConvention convention = defaults;
      std::optional<std::string> cls;
      if (extra) apply(*extra, name, convention, cls);
      // Folders from the root down to the file's own.
      std::vector<fs::path> chain{root};
      for (const auto& part : fs::relative(f.parent_path(), root))
        chain.push_back(chain.back() / part);
      for (const auto& d : chain)
        apply(*manifest_of(d), fs::relative(f, d).generic_string(), convention, cls);
      TriangleMeshD mesh = read_mesh<double>(f);
      if (mesh.empty())
        throw Error(Status::empty_input, "model file " + f.string() + " holds no triangles");
      PreparedModel prepared = prepare_model(mesh, convention, f.string());
      out.push_back(make_furniture_model(cls ? *cls : dir.filename().string(), name,
                                         std::move(prepared.mesh), spacing));
    }
  }
  if (out.empty())
    throw Error(Status::empty_input,
                "model directory " + root.string() +
                    " holds no <class>/ folder with an .off/.ply/.obj/.stl mesh");
  return out;
}

}  // namespace cadfit
