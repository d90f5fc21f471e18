// Shared by tests/library and bench/bench_library.cpp: the real meshes of ../shared/data, partial
// views rendered from them as scans, recall@k of the descriptor, and folders of stretched and
// turned distractors generated at run time (never committed).
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cadfit/camera/intrinsics.hpp>
#include <cadfit/init/descriptor.hpp>
#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/mesh/render.hpp>

#include "support/random.hpp"

namespace cadfit_test {

/// Every mesh file under `root` (recursively), sorted.
inline std::vector<std::filesystem::path> mesh_files_under(const std::filesystem::path& root) {
  std::vector<std::filesystem::path> out;
  for (const auto& e : std::filesystem::recursive_directory_iterator(root))
    if (e.is_regular_file() && cadfit::ModelLibrary::is_mesh_file(e.path()))
      out.push_back(e.path());
  std::sort(out.begin(), out.end());
  return out;
}

/// A partial view of `mesh` as a depth camera sees it: the object scaled to a bounding radius of
/// `radius_m` metres (CAD units differ from the scan's), seen from a random direction with a
/// random roll at 0.8-1.2 m by a 640x480 camera (f = 525 px), depth noise `noise_m` (1 sigma).
/// Camera-frame points in metres.
inline Eigen::Matrix3Xd render_partial_view(const cadfit::TriangleMeshD& mesh, std::mt19937_64& rng,
                                            double noise_m = 0.001, double radius_m = 0.12) {
  const Eigen::Vector3d lo = mesh.vertices.rowwise().minCoeff();
  const Eigen::Vector3d hi = mesh.vertices.rowwise().maxCoeff();
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  const double radius = (mesh.vertices.colwise() - centre).colwise().norm().maxCoeff();
  cadfit::Similarity3d S;  // model -> metres, centred
  S.scale = radius_m / radius;
  S.translation = -S.scale * centre;
  const Eigen::Matrix3d R = uniform_rotation(rng);  // random direction and roll
  const double dist = uniform(rng, 0.8, 1.2);
  cadfit::Similarity3d P = cadfit::Similarity3d::rigid(R, Eigen::Vector3d(0, 0, dist));
  cadfit::PinholeIntrinsics K;
  K.fx = K.fy = 525;
  K.cx = 319.5;
  K.cy = 239.5;
  K.width = 640;
  K.height = 480;
  cadfit::DepthRenderer r(K, 1e-3);
  r.draw(mesh, P * S);
  const auto& depth = r.depth();
  std::vector<Eigen::Vector3d> pts;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
      if (const float z = depth(u, v); z > 0.f)
        pts.push_back(K.unproject(u, v, z + noise_m * gaussian(rng)));
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) out.col(static_cast<Eigen::Index>(i)) = pts[i];
  return out;
}

/// Recall@k of descriptor pruning: for every query (points, index of its true model), the rank
/// of the true model among `views` (one view-set per model) by `view_set_distance`.
/// Returns the 0-based ranks.
inline std::vector<std::size_t> descriptor_ranks(
    const std::vector<std::vector<float>>& views,
    const std::vector<std::pair<Eigen::Matrix3Xd, std::size_t>>& queries,
    const cadfit::DescriptorOptions& opt) {
  std::vector<std::size_t> ranks;
  for (const auto& [pts, truth] : queries) {
    const auto q = cadfit::describe_points(pts, opt);
    const double dt = cadfit::view_set_distance(q, views[truth], opt);
    std::size_t rank = 0;
    for (std::size_t m = 0; m < views.size(); ++m)
      if (m != truth) {
        const double d = cadfit::view_set_distance(q, views[m], opt);
        if (d < dt || (d == dt && m < truth)) ++rank;
      }
    ranks.push_back(rank);
  }
  return ranks;
}

/// The fraction of `ranks` below k.
inline double recall_at(const std::vector<std::size_t>& ranks, std::size_t k) {
  if (ranks.empty()) return 0.0;
  return static_cast<double>(
             std::count_if(ranks.begin(), ranks.end(), [&](std::size_t r) { return r < k; })) /
         static_cast<double>(ranks.size());
}

/// `mesh` stretched by `factor` along a random axis and turned by a random rotation: a
/// distractor no similarity maps onto the original (for factor != 1).
inline cadfit::TriangleMeshD stretched_and_turned(const cadfit::TriangleMeshD& mesh,
                                                  std::mt19937_64& rng, double factor) {
  const Eigen::Vector3d axis = random_unit(rng);
  const Eigen::Matrix3d A = uniform_rotation(rng) * (Eigen::Matrix3d::Identity() +
                                                     (factor - 1.0) * axis * axis.transpose());
  cadfit::TriangleMeshD out = mesh;
  out.vertices = A * mesh.vertices;
  return out;
}

/// Writes `count` distractors (binary PLY) into `dir`: stretched (1.3-1.8x along a random axis)
/// and turned copies of `sources` in turn, named distractor_NNNN.ply. The caller adds the real
/// mesh itself.
inline void write_distractors(const std::filesystem::path& dir,
                              const std::vector<cadfit::TriangleMeshD>& sources, int count,
                              std::uint64_t seed) {
  std::filesystem::create_directories(dir);
  std::mt19937_64 rng(seed);
  cadfit::WriteOptions wo;
  wo.encoding = cadfit::Encoding::binary;
  for (int i = 0; i < count; ++i) {
    const auto& src = sources[static_cast<std::size_t>(i) % sources.size()];
    const double f = uniform(rng, 1.3, 1.8);
    char name[64];
    std::snprintf(name, sizeof name, "distractor_%04d.ply", i);
    cadfit::write_mesh(dir / name, stretched_and_turned(src, rng, f), wo);
  }
}

}  // namespace cadfit_test
