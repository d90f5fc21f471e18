#pragma once
/// \file
/// `TriangleMesh<S>`: an indexed triangle mesh (the CAD model), with face normals, areas and
/// the bounding box computed on demand.

#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <string>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"

namespace cadfit {

/// Indexed triangle mesh. `vertices` holds one vertex per column; `triangles` one triangle per
/// column as three 0-based vertex indices, counter-clockwise seen from outside (so that the face
/// normal `(b−a)×(c−a)` points out). Invariant checked by `validate()`: every index is below the
/// vertex count and every vertex is finite. As a `PointCloud` it is its vertices.
template <std::floating_point S>
struct TriangleMesh {
  /// The coordinate type, `float` or `double`.
  using Scalar = S;
  /// One vertex, in the mesh's own (model) frame and units.
  using Vector3 = Eigen::Matrix<S, 3, 1>;
  /// Vertices, one per column.
  using Matrix3X = Eigen::Matrix<S, 3, Eigen::Dynamic>;
  /// Triangles, one per column of three 0-based vertex indices (32 bits: 4·10⁹ vertices is
  /// beyond any CAD model, and half the memory of `Eigen::Index`).
  using Indices = Eigen::Matrix<std::uint32_t, 3, Eigen::Dynamic>;

  Matrix3X vertices;  ///< 3×V vertex positions, model frame
  Indices triangles;  ///< 3×F vertex indices, counter-clockwise seen from outside

  /// V, the number of vertices.
  [[nodiscard]] std::size_t vertex_count() const noexcept {
    return static_cast<std::size_t>(vertices.cols());
  }
  /// F, the number of triangles.
  [[nodiscard]] std::size_t triangle_count() const noexcept {
    return static_cast<std::size_t>(triangles.cols());
  }
  /// True when the mesh has no triangle (vertices alone make no surface to sample).
  [[nodiscard]] bool empty() const noexcept { return triangles.cols() == 0; }

  /// Vertex `k` (0, 1 or 2) of triangle `f`.
  [[nodiscard]] Vector3 corner(std::size_t f, int k) const {
    return vertices.col(static_cast<Eigen::Index>(triangles(k, static_cast<Eigen::Index>(f))));
  }

  /// Unnormalised face normal (b−a)×(c−a); its norm is twice the area.
  [[nodiscard]] Vector3 face_cross(std::size_t f) const {
    const Vector3 a = corner(f, 0);
    return (corner(f, 1) - a).cross(corner(f, 2) - a);
  }
  /// Unit face normal; zero for a degenerate (zero-area) triangle.
  [[nodiscard]] Vector3 face_normal(std::size_t f) const {
    const Vector3 c = face_cross(f);
    const S n = c.norm();
    return n > S(0) ? Vector3(c / n) : Vector3::Zero();
  }
  /// Area of triangle `f`.
  [[nodiscard]] S face_area(std::size_t f) const { return S(0.5) * face_cross(f).norm(); }

  /// Unit normals of all faces (3×F).
  [[nodiscard]] Matrix3X face_normals() const {
    Matrix3X n(3, triangles.cols());
    for (Eigen::Index f = 0; f < triangles.cols(); ++f)
      n.col(f) = face_normal(static_cast<std::size_t>(f));
    return n;
  }
  /// Areas of all faces.
  [[nodiscard]] Eigen::Matrix<S, Eigen::Dynamic, 1> face_areas() const {
    Eigen::Matrix<S, Eigen::Dynamic, 1> a(triangles.cols());
    for (Eigen::Index f = 0; f < triangles.cols(); ++f)
      a(f) = face_area(static_cast<std::size_t>(f));
    return a;
  }
  /// Total surface area (accumulated in double).
  [[nodiscard]] double surface_area() const {
    double total = 0.0;
    for (Eigen::Index f = 0; f < triangles.cols(); ++f)
      total += static_cast<double>(face_area(static_cast<std::size_t>(f)));
    return total;
  }
  /// Axis-aligned bounding box of the vertices (empty box for an empty mesh).
  [[nodiscard]] Eigen::AlignedBox<S, 3> bounding_box() const {
    Eigen::AlignedBox<S, 3> box;
    for (Eigen::Index i = 0; i < vertices.cols(); ++i) box.extend(vertices.col(i));
    return box;
  }

  /// Throws `Error` naming `what` when a triangle index is out of range (invalid_argument) or
  /// a vertex is not finite (non_finite_input). O(V + F).
  void validate(const std::string& what = "mesh") const {
    for (Eigen::Index i = 0; i < vertices.cols(); ++i)
      if (!vertices.col(i).allFinite())
        throw Error(Status::non_finite_input,
                    what + ": vertex " + std::to_string(i) + " is not finite");
    const auto v = static_cast<std::uint32_t>(vertices.cols());
    for (Eigen::Index f = 0; f < triangles.cols(); ++f)
      for (int k = 0; k < 3; ++k)
        if (triangles(k, f) >= v)
          throw Error(Status::invalid_argument,
                      what + ": triangle " + std::to_string(f) + " refers to vertex " +
                          std::to_string(triangles(k, f)) + " of " + std::to_string(v));
  }

  /// The mesh with every vertex mapped by `T` (s·R·x + t). Orientation is preserved (s > 0).
  [[nodiscard]] TriangleMesh transformed(const Similarity3<S>& T) const {
    TriangleMesh out = *this;
    for (Eigen::Index i = 0; i < vertices.cols(); ++i)
      out.vertices.col(i) = T * Vector3(vertices.col(i));
    return out;
  }
};

/// A single-precision mesh: half the memory of `TriangleMeshD`;
/// float keeps about 0.1 µm on a metre-sized model.
using TriangleMeshF = TriangleMesh<float>;
/// A double-precision mesh.
using TriangleMeshD = TriangleMesh<double>;

/// A mesh is a `PointCloud` of its vertices.
template <class S>
struct cloud_traits<TriangleMesh<S>> {
  /// The mesh's coordinate type.
  using scalar_type = S;
  /// V, the vertex count.
  static std::size_t size(const TriangleMesh<S>& m) { return m.vertex_count(); }
  /// Vertex `i` as a column view (no copy), model frame.
  static auto point(const TriangleMesh<S>& m, std::size_t i) {
    return m.vertices.col(static_cast<Eigen::Index>(i));
  }
};

}  // namespace cadfit
