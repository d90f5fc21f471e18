// Procedural meshes shared by the mesh and metrics tests.
#pragma once
#include <cmath>
#include <cstdint>
#include <numbers>

#include <Eigen/Core>

#include "cadfit/mesh/triangle_mesh.hpp"
#include "support/meshes.hpp"

namespace cadfit_test {

/// Axis-aligned box [0,ex]×[0,ey]×[0,ez], 12 triangles, outward winding.
template <class S>
cadfit::TriangleMesh<S> make_box(S ex, S ey, S ez) {
  cadfit::TriangleMesh<S> m;
  m.vertices.resize(3, 8);
  for (int i = 0; i < 8; ++i)
    m.vertices.col(i) << ((i & 1) ? ex : S(0)), ((i & 2) ? ey : S(0)), ((i & 4) ? ez : S(0));
  const std::uint32_t f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                                  {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  m.triangles.resize(3, 12);
  for (int t = 0; t < 12; ++t) m.triangles.col(t) << f[t][0], f[t][1], f[t][2];
  return m;
}

/// UV sphere of radius r centred at the origin: `stacks` × `slices` quads (triangles at the
/// poles), 2·slices·(stacks−1) triangles, outward winding.
template <class S>
cadfit::TriangleMesh<S> make_uv_sphere(int stacks, int slices, S r) {
  return make_uv_mesh<S>(stacks, slices, [r](double th, double ph) {
    return Eigen::Vector3d(r * std::sin(th) * std::cos(ph), r * std::sin(th) * std::sin(ph),
                           r * std::cos(th));
  });
}

}  // namespace cadfit_test
