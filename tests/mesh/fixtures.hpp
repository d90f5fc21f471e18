// Procedural meshes shared by the mesh and metrics tests.
#pragma once
#include <cmath>
#include <cstdint>
#include <numbers>

#include <Eigen/Core>

#include "cadfit/mesh/triangle_mesh.hpp"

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
  cadfit::TriangleMesh<S> m;
  const int rings = stacks - 1;
  m.vertices.resize(3, 2 + rings * slices);
  m.vertices.col(0) << 0, 0, r;
  m.vertices.col(1) << 0, 0, -r;
  for (int k = 0; k < rings; ++k) {
    const double th = std::numbers::pi * (k + 1) / stacks;
    for (int s = 0; s < slices; ++s) {
      const double ph = 2.0 * std::numbers::pi * s / slices;
      m.vertices.col(2 + k * slices + s) << S(r * std::sin(th) * std::cos(ph)),
          S(r * std::sin(th) * std::sin(ph)), S(r * std::cos(th));
    }
  }
  const auto v = [&](int k, int s) {
    return static_cast<std::uint32_t>(2 + k * slices + (s % slices));
  };
  m.triangles.resize(3, 2 * slices * rings);
  int t = 0;
  for (int s = 0; s < slices; ++s) {
    m.triangles.col(t++) << 0, v(0, s), v(0, s + 1);
    m.triangles.col(t++) << 1, v(rings - 1, s + 1), v(rings - 1, s);
  }
  for (int k = 0; k + 1 < rings; ++k)
    for (int s = 0; s < slices; ++s) {
      m.triangles.col(t++) << v(k, s), v(k + 1, s), v(k + 1, s + 1);
      m.triangles.col(t++) << v(k, s), v(k + 1, s + 1), v(k, s + 1);
    }
  return m;
}

}  // namespace cadfit_test
