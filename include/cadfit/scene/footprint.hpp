#pragma once
/// \file
/// Floor footprints of posed objects: how much of one object's floor area another one takes
/// (the planes pipeline's overlap resolution, fit/furniture.hpp: two desks cannot occupy the
/// same floor).

#include <Eigen/Core>

#include "cadfit/core/similarity.hpp"

namespace cadfit {

/// Share of the footprint of object a (the x, y extent [a_min, a_max] of its model-frame
/// bounding box, posed by `T_scene_a`) that lies inside the footprint of object b (likewise),
/// estimated on a 16 × 16 grid of cell centres over a's footprint; in [0, 1]. The model frames
/// are z up (their x, y span the floor). O(256).
[[nodiscard]] inline double footprint_overlap(
    const Similarity3d& T_scene_a, const Eigen::Vector3d& a_min, const Eigen::Vector3d& a_max,
    const Similarity3d& T_scene_b, const Eigen::Vector3d& b_min, const Eigen::Vector3d& b_max) {
  const Similarity3d T_b_a = T_scene_b.inverse() * T_scene_a;
  constexpr int n = 16;
  int inside = 0;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) {
      const double u = (i + 0.5) / n, v = (j + 0.5) / n;
      const Eigen::Vector3d p(a_min.x() + u * (a_max.x() - a_min.x()),
                              a_min.y() + v * (a_max.y() - a_min.y()), 0.0);
      const Eigen::Vector3d q = T_b_a * p;
      if (q.x() >= b_min.x() && q.x() <= b_max.x() && q.y() >= b_min.y() && q.y() <= b_max.y())
        ++inside;
    }
  return static_cast<double>(inside) / (n * n);
}

}  // namespace cadfit
