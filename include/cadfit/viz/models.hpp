#pragma once
/// \file
/// Outputs of the RGB-D pipeline: CAD models placed in the camera frame drawn over an image
/// (`draw_models`), and merged with the scans into one virtual reconstruction (`scene_mesh`).

#include <algorithm>
#include <array>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/viz/draw.hpp"
#include "cadfit/viz/text.hpp"

namespace cadfit {

/// A CAD model placed in the camera frame, for the picture and the scene.
struct PlacedModel {
  const TriangleMeshD* mesh = nullptr;  ///< the model (not owned; must outlive the call)
  Similarity3d T_camera_model;          ///< model → camera
  Rgb colour{0, 255, 0};                ///< fill and outline colour
  /// Text drawn by `draw_models` above the model's silhouette (e.g. its name, score and scale);
  /// empty: none.
  std::string label{};
};

/// Draws `models` onto `picture` (8-bit RGB/RGBA of the intrinsics' size, e.g. the colour image
/// or `colorize_depth`): each model is rendered with the z-buffer renderer (so models occlude
/// each other correctly; the real scene does not occlude them), its silhouette blended with
/// its colour at `alpha` and its outline (silhouette border pixels) drawn solid. Returns the
/// number of pixels covered per model. Each model's `label` is written above its silhouette in
/// its colour on black (`draw_text`). Throws `Error` for a picture/intrinsics size mismatch,
/// invalid intrinsics or a null mesh. O(pixels + triangles).
inline std::vector<std::size_t> draw_models(Image<std::uint8_t>& picture,
                                            const PinholeIntrinsics& K,
                                            const std::vector<PlacedModel>& models,
                                            double alpha = 0.35) {
  detail::require_rgb(picture, "draw_models: picture");
  K.validate("draw_models: intrinsics");
  if (picture.width != K.width || picture.height != K.height)
    throw Error(Status::invalid_argument, "draw_models: picture and intrinsics differ in size");
  if (!(alpha >= 0 && alpha <= 1))
    throw Error(Status::invalid_argument, "draw_models: alpha must be in [0, 1]");
  PinholeIntrinsics Kr = K;
  Kr.distortion = {};
  DepthRenderer renderer(Kr, 1e-3);
  for (std::size_t i = 0; i < models.size(); ++i) {
    if (!models[i].mesh) throw Error(Status::invalid_argument, "draw_models: null mesh");
    renderer.draw(*models[i].mesh, models[i].T_camera_model, static_cast<std::int32_t>(i + 1));
  }
  const Image<std::int32_t>& labels = renderer.labels();
  std::vector<std::size_t> covered(models.size(), 0);
  std::vector<std::array<int, 4>> box(models.size(), {picture.width, picture.height, -1, -1});
  for (int y = 0; y < picture.height; ++y)
    for (int x = 0; x < picture.width; ++x) {
      const std::int32_t l = labels(x, y);
      if (l <= 0) continue;
      const Rgb& c = models[static_cast<std::size_t>(l - 1)].colour;
      ++covered[static_cast<std::size_t>(l - 1)];
      auto& b = box[static_cast<std::size_t>(l - 1)];
      b = {std::min(b[0], x), std::min(b[1], y), std::max(b[2], x), std::max(b[3], y)};
      bool border = false;
      for (int dy = -1; dy <= 1 && !border; ++dy)
        for (int dx = -1; dx <= 1 && !border; ++dx)
          border = !labels.contains(x + dx, y + dy) || labels(x + dx, y + dy) != l;
      for (int k = 0; k < 3; ++k) {
        const double in = picture(x, y, k), col = c[static_cast<std::size_t>(k)];
        picture(x, y, k) =
            static_cast<std::uint8_t>(std::lround(border ? col : (1 - alpha) * in + alpha * col));
      }
    }
  // Labels above each visible silhouette (below it when there is no room), kept in the picture.
  const Rgb black{0, 0, 0};
  for (std::size_t i = 0; i < models.size(); ++i) {
    const std::string& text = models[i].label;
    if (text.empty() || box[i][2] < 0) continue;
    const int w = text_width(text);
    int x = std::clamp(box[i][0], 1, std::max(1, picture.width - w - 1));
    int y = box[i][1] - 10;
    if (y < 1) y = std::min(box[i][3] + 3, picture.height - 8);
    draw_text(picture, x, y, text, models[i].colour, 1, &black);
  }
  return covered;
}

/// A virtual reconstruction in the camera frame: every placed model's mesh transformed by its
/// pose, merged into one mesh, followed by the points of `scans` as extra vertices that no face
/// uses (so a PLY viewer shows the scan beside the models). Throws for a null mesh.
/// O(total vertices + faces).
template <std::floating_point S>
[[nodiscard]] TriangleMeshD scene_mesh(const std::vector<PlacedModel>& models,
                                       const std::vector<Cloud<S>>& scans = {}) {
  Eigen::Index nv = 0, nf = 0;
  for (const auto& m : models) {
    if (!m.mesh) throw Error(Status::invalid_argument, "scene_mesh: null mesh");
    nv += m.mesh->vertices.cols();
    nf += m.mesh->triangles.cols();
  }
  for (const auto& s : scans) nv += s.points.cols();
  TriangleMeshD out;
  out.vertices.resize(3, nv);
  out.triangles.resize(3, nf);
  Eigen::Index v = 0, f = 0;
  for (const auto& m : models) {
    const auto offset = static_cast<std::uint32_t>(v);
    for (Eigen::Index i = 0; i < m.mesh->vertices.cols(); ++i)
      out.vertices.col(v++) = m.T_camera_model * Eigen::Vector3d(m.mesh->vertices.col(i));
    for (Eigen::Index j = 0; j < m.mesh->triangles.cols(); ++j)
      out.triangles.col(f++) = m.mesh->triangles.col(j).array() + offset;
  }
  for (const auto& s : scans)
    for (Eigen::Index i = 0; i < s.points.cols(); ++i)
      out.vertices.col(v++) = s.points.col(i).template cast<double>();
  return out;
}

}  // namespace cadfit
