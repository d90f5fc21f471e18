// Procedural UV meshes for tests and benchmarks: one generator of the latitude-longitude grid
// (poles, rings, slices, outward winding) under every sphere- or ellipsoid-like fixture.
#pragma once
#include <cstdint>
#include <numbers>

#include <Eigen/Core>

#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit_test {

/// A closed UV mesh of the surface `at(theta, phi)` (theta ∈ [0, π] from the +z pole, phi ∈
/// [0, 2π)): vertex 0 is the +z pole (0, 0, z of `at(0, 0)`), vertex 1 the −z pole (0, 0, z of
/// `at(π, 0)`; exactly on the axis, where sin π would leave 1e-16), then `stacks − 1` rings of
/// `slices` vertices; 2·slices·(stacks−1) triangles, wound outward for a surface that encloses the
/// origin like a sphere does. `at` returns anything assignable to a 3-vector of `S`.
template <class S, class Surface>
cadfit::TriangleMesh<S> make_uv_mesh(int stacks, int slices, Surface&& at) {
  cadfit::TriangleMesh<S> m;
  const int rings = stacks - 1;
  m.vertices.resize(3, 2 + rings * slices);
  m.vertices.col(0) << S(0), S(0), static_cast<S>(at(0.0, 0.0)(2));
  m.vertices.col(1) << S(0), S(0), static_cast<S>(at(std::numbers::pi, 0.0)(2));
  for (int k = 0; k < rings; ++k) {
    const double th = std::numbers::pi * (k + 1) / stacks;
    for (int s = 0; s < slices; ++s) {
      const double ph = 2.0 * std::numbers::pi * s / slices;
      m.vertices.col(2 + k * slices + s) = at(th, ph).template cast<S>();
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
