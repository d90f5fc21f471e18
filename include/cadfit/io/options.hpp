#pragma once
/// \file
/// Options and the common result type of cadfit's file readers and writers.

#include <cstddef>
#include <cstdint>
#include <utility>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// How a writer encodes a file. Text-only formats (OFF, OBJ, XYZ/CSV) always write text and
/// ignore the choice; STL knows `ascii` and `binary`; PLY knows `ascii`, `binary`
/// (= little endian) and `binary_big_endian`; PCD knows `ascii`, `binary` and
/// `binary_compressed` (LZF).
enum class Encoding {
  ascii,              ///< human-readable text
  binary,             ///< native binary (little endian where the format has a choice)
  binary_big_endian,  ///< PLY `binary_big_endian`
  binary_compressed,  ///< PCD `binary_compressed` (LZF, field-major)
};

/// Options of the cloud readers.
struct ReadOptions {
  /// Keep points with a NaN/Inf coordinate (the invalid pixels of an organised PCD). When false
  /// (the default) they are dropped, so the cloud is no longer organised (its size is then the
  /// finite count, not width × height).
  bool keep_non_finite = false;
  /// Reject a file whose content has no signature (OBJ and point lists have none) and whose
  /// extension is not one `format_from_extension` knows, with `Error(unsupported)` naming it,
  /// instead of guessing OBJ or a point list from its first statement (the default, false).
  bool known_format_only = false;
};

/// Options of the writers.
struct WriteOptions {
  Encoding encoding = Encoding::binary;  ///< see `Encoding` for what each format accepts
};

/// What a reader found in a file: the points (the vertices of a mesh file) with their normals
/// when the file stores them, the faces fan-triangulated into `triangles`, and the organisation
/// of the points (PCD WIDTH × HEIGHT; width = point count and height = 1 for other formats).
/// `polygon_count` is the number of faces as stored in the file (before triangulation; faces
/// with fewer than 3 corners count but make no triangle).
template <std::floating_point S>
struct FileContents {
  /// Triangle index type, the one `TriangleMesh` uses (3×F, 32-bit, 0-based).
  using Indices = typename TriangleMesh<S>::Indices;

  Cloud<S> cloud;                 ///< 3×N points, 3×N or 3×0 normals
  Indices triangles;              ///< 3×F 0-based vertex indices, all below `cloud.size()`
  std::size_t polygon_count = 0;  ///< faces in the file before fan triangulation
  std::size_t width = 0;          ///< organised width (PCD), else the point count
  std::size_t height = 1;         ///< organised height (PCD), else 1

  /// The vertices and triangles as a mesh (normals are not part of `TriangleMesh`). O(V + F).
  [[nodiscard]] TriangleMesh<S> mesh() const& {
    TriangleMesh<S> m;
    m.vertices = cloud.points;
    m.triangles = triangles;
    return m;
  }
  /// Moves the vertices and triangles out as a mesh.
  [[nodiscard]] TriangleMesh<S> mesh() && {
    TriangleMesh<S> m;
    m.vertices = std::move(cloud.points);
    m.triangles = std::move(triangles);
    return m;
  }
};

}  // namespace cadfit
