// One object rendered before a wall, for the RGB-D tests with a known truth (test_duel.cpp,
// test_flip_starts.cpp): the camera, the frame (depth and the object's mask) and the upright
// pose of a model seen a little from above.
#pragma once
#include <numbers>

#include <cadfit/pipeline/rgbd.hpp>

namespace rendered_frame {

inline const cadfit::PinholeIntrinsics K{525.0, 525.0, 319.5, 239.5, 640, 480, {}};

// A frame of one object (millimetre mesh, scale 0.001) at `T_camera_model` before a wall at
// 1.2 m: depth in metres (0: none) and the object's mask.
struct Frame {
  cadfit::Image<float> depth;
  cadfit::Mask mask;
};

inline Frame render(const cadfit::TriangleMeshD& mesh, const cadfit::Similarity3d& T_camera_model) {
  cadfit::DepthRenderer r(K, 1e-3);
  r.draw(mesh, T_camera_model, 1);
  cadfit::TriangleMeshD wall;
  wall.vertices.resize(3, 4);
  wall.vertices << -2, 2, 2, -2, -2, -2, 2, 2, 1.2, 1.2, 1.2, 1.2;
  wall.triangles.resize(3, 2);
  wall.triangles << 0, 0, 1, 2, 2, 3;
  r.draw(wall, cadfit::Similarity3d{}, 2);
  Frame f{r.depth(), cadfit::Mask(K.width, K.height)};
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) f.mask.set(u, v, r.labels()(u, v) == 1);
  return f;
}

// The model's up (z) along the camera's −y, tilted 20° toward the camera (seen a little from
// above), its +x (a mug's handle) to the right: the handle in profile. Base at (0, base_y, 0.8)
// metres.
inline cadfit::Similarity3d upright(double base_y = 0.06) {
  Eigen::Matrix3d R0;
  R0.col(0) = Eigen::Vector3d::UnitX();
  R0.col(1) = Eigen::Vector3d::UnitZ();
  R0.col(2) = -Eigen::Vector3d::UnitY();
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(-20.0 * std::numbers::pi / 180, Eigen::Vector3d::UnitX()) * R0;
  T.translation = {0.0, base_y, 0.8};
  T.scale = 0.001;
  return T;
}

}  // namespace rendered_frame
