#pragma once
/// \file
/// cadfit's file I/O in one header: the per-format parsers and formatters (PLY, PCD, OFF, OBJ,
/// STL, XYZ/CSV, legacy VTK) and one entry point that picks the format from the content
/// (magic lines, the binary STL size) and, failing that, the extension.
///
/// Thread safety: every function is re-entrant; none keeps state.

#include <cstddef>
#include <filesystem>
#include <string>
#include <string_view>
#include <utility>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/io/detail/buffer.hpp"
#include "cadfit/io/obj.hpp"
#include "cadfit/io/off.hpp"
#include "cadfit/io/options.hpp"
#include "cadfit/io/pcd.hpp"
#include "cadfit/io/ply.hpp"
#include "cadfit/io/stl.hpp"
#include "cadfit/io/vtk.hpp"
#include "cadfit/io/xyz.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// The file formats cadfit reads and writes.
enum class FileFormat { unknown, ply, pcd, off, obj, stl, xyz, vtk };

/// Stable lower-case name of a format ("ply").
constexpr std::string_view to_string(FileFormat f) noexcept {
  switch (f) {
    case FileFormat::ply:
      return "ply";
    case FileFormat::pcd:
      return "pcd";
    case FileFormat::off:
      return "off";
    case FileFormat::obj:
      return "obj";
    case FileFormat::stl:
      return "stl";
    case FileFormat::xyz:
      return "xyz";
    case FileFormat::vtk:
      return "vtk";
    case FileFormat::unknown:
      return "unknown";
  }
  return "unknown";
}

/// The format named by a file extension (case-insensitive): .ply .pcd .off .obj .stl .vtk,
/// and .xyz .csv .txt .pts .asc for point lists; `unknown` otherwise.
inline FileFormat format_from_extension(const std::filesystem::path& path) {
  const std::string e = detail::io::lower(path.extension().string());
  if (e == ".ply") return FileFormat::ply;
  if (e == ".pcd") return FileFormat::pcd;
  if (e == ".off") return FileFormat::off;
  if (e == ".obj") return FileFormat::obj;
  if (e == ".stl") return FileFormat::stl;
  if (e == ".vtk") return FileFormat::vtk;
  if (e == ".xyz" || e == ".csv" || e == ".txt" || e == ".pts" || e == ".asc")
    return FileFormat::xyz;
  return FileFormat::unknown;
}

/// The format a file's content announces: "ply" magic, a PCD header ("# .PCD", VERSION,
/// FIELDS), "# vtk DataFile", an OFF keyword line, the exact binary STL size, or "solid" with
/// "facet"; `unknown` when the content has no signature (OBJ, XYZ). O(size of the first lines).
inline FileFormat format_from_content(std::string_view bytes) {
  using namespace detail::io;
  if (bytes.size() >= 4 && bytes.substr(0, 3) == "ply" && (bytes[3] == '\n' || bytes[3] == '\r'))
    return FileFormat::ply;
  if (bytes.substr(0, 14) == "# vtk DataFile") return FileFormat::vtk;
  if (bytes.substr(0, 6) == "# .PCD") return FileFormat::pcd;
  if (stl_is_binary(bytes)) return FileFormat::stl;
  // First line that is neither blank nor a '#' comment.
  std::size_t i = 0;
  while (i < bytes.size()) {
    while (i < bytes.size() && is_space(bytes[i])) ++i;
    if (i < bytes.size() && bytes[i] == '#') {
      while (i < bytes.size() && bytes[i] != '\n') ++i;
      continue;
    }
    break;
  }
  const std::string_view first = bytes.substr(i, 64);
  auto starts = [&](std::string_view w) {
    return first.substr(0, w.size()) == w &&
           (first.size() == w.size() || is_space(first[w.size()]));
  };
  if (starts("VERSION") || starts("FIELDS")) return FileFormat::pcd;
  {
    std::size_t k = 0;
    while (k < first.size() && k < 4 &&
           (first[k] == 'C' || first[k] == 'N' || first[k] == 'S' || first[k] == 'T' ||
            first[k] == '4' || first[k] == 'n'))
      ++k;
    if (first.substr(k, 3) == "OFF" && (first.size() == k + 3 || is_space(first[k + 3]) ||
                                        (first[k + 3] >= '0' && first[k + 3] <= '9')))
      return FileFormat::off;
  }
  if (starts("solid") && bytes.substr(0, 4096).find("facet") != std::string_view::npos)
    return FileFormat::stl;
  return FileFormat::unknown;
}

/// The format of a file: its content's signature when it has one (so a file whose extension
/// lies is still read right), else its extension, else OBJ when the first statement is an OBJ
/// one (v, f, o, g, mtllib...), else a point list.
inline FileFormat detect_format(const std::filesystem::path& path, std::string_view bytes) {
  const FileFormat by_content = format_from_content(bytes);
  if (by_content != FileFormat::unknown) return by_content;
  const FileFormat by_ext = format_from_extension(path);
  if (by_ext != FileFormat::unknown) return by_ext;
  using detail::io::is_space;
  std::size_t i = 0;
  while (i < bytes.size()) {  // skip blank and '#' comment lines
    while (i < bytes.size() && is_space(bytes[i])) ++i;
    if (i < bytes.size() && bytes[i] == '#') {
      while (i < bytes.size() && bytes[i] != '\n') ++i;
      continue;
    }
    break;
  }
  const std::string_view w = bytes.substr(i, 7);
  for (std::string_view k : {"v ", "f ", "o ", "g ", "vn ", "vt ", "mtllib", "usemtl"})
    if (w.substr(0, k.size()) == k) return FileFormat::obj;
  return FileFormat::xyz;
}

/// Parses `bytes` as `format` (`name` is used in messages). `options` applies to PCD only
/// here (non-finite points); see `read_cloud` for all formats. Throws Error(invalid_argument)
/// for `unknown`, else what the format's parser throws.
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> parse_file(std::string_view bytes, FileFormat format,
                                         std::string_view name, const ReadOptions& options = {}) {
  switch (format) {
    case FileFormat::ply:
      return parse_ply<S>(bytes, name);
    case FileFormat::pcd:
      return parse_pcd<S>(bytes, name, options);
    case FileFormat::off:
      return parse_off<S>(bytes, name);
    case FileFormat::obj:
      return parse_obj<S>(bytes, name);
    case FileFormat::stl:
      return parse_stl<S>(bytes, name);
    case FileFormat::xyz:
      return parse_xyz<S>(bytes, name);
    case FileFormat::vtk:
      return parse_vtk<S>(bytes, name);
    case FileFormat::unknown:
      break;
  }
  throw Error(Status::invalid_argument, std::string(name) + ": unknown file format");
}

/// Reads any supported file whole (format from `detect_format`) and returns everything it
/// holds. Error(io_error) when the file cannot be read or is a directory; Error(unsupported)
/// for an unknown extension without a content signature under `options.known_format_only`;
/// otherwise the parser's errors.
///
/// Memory: while parsing, the file's bytes and the parsed contents are held at once, nothing
/// else: every parser writes its points straight into the cloud (3 × sizeof(S) bytes a point,
/// as much again for normals) with no intermediate copy, except binary_compressed PCD (its
/// decompressed block too) and the mesh formats OBJ/STL (vertices gathered, then copied once).
/// The bytes are freed on return. A 2M-point binary PLY (24 MB) read as double peaks at 73 MB;
/// a 2M-point ASCII XYZ (54.5 MB) at 103 MB.
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> read_file(const std::filesystem::path& path,
                                        const ReadOptions& options = {}) {
  const std::string bytes = detail::io::read_file_bytes(path);
  const std::string name = path.string();
  if (options.known_format_only && format_from_content(bytes) == FileFormat::unknown &&
      format_from_extension(path) == FileFormat::unknown)
    throw Error(Status::unsupported,
                name + ": unknown file extension " + detail::io::quote(path.extension().string()) +
                    " and no format signature in the file (use .ply .pcd .off .obj .stl .vtk, "
                    "or .xyz .csv .txt .pts .asc for point lists)");
  return parse_file<S>(bytes, detect_format(path, bytes), name, options);
}

/// Reads the points of any supported file as a cloud: a mesh file gives its vertices (with
/// normals when the file has vertex normals). Points with a non-finite coordinate are dropped
/// unless `options.keep_non_finite`. Errors as `read_file`. O(file size).
template <std::floating_point S = double>
[[nodiscard]] Cloud<S> read_cloud(const std::filesystem::path& path,
                                  const ReadOptions& options = {}) {
  FileContents<S> c = read_file<S>(path, options);
  if (!options.keep_non_finite) detail::io::drop_non_finite(c.cloud);
  return std::move(c.cloud);
}

/// Reads a PCD file (or any file) keeping its organisation: `width` × `height` as in the
/// header; the cloud holds all width × height points when `options.keep_non_finite`, else the
/// finite ones only.
template <std::floating_point S = double>
[[nodiscard]] FileContents<S> read_pcd(const std::filesystem::path& path,
                                       const ReadOptions& options = {}) {
  const std::string bytes = detail::io::read_file_bytes(path);
  return parse_pcd<S>(bytes, path.string(), options);
}

/// Reads a mesh (PLY, OFF, OBJ, STL or VTK; polygons fan-triangulated, STL corners welded).
/// A file without faces gives a mesh with no triangles. Throws Error(unsupported) for PCD and
/// point lists, which hold no faces; errors as `read_file` otherwise. O(file size).
template <std::floating_point S = double>
[[nodiscard]] TriangleMesh<S> read_mesh(const std::filesystem::path& path) {
  const std::string bytes = detail::io::read_file_bytes(path);
  const FileFormat f = detect_format(path, bytes);
  if (f == FileFormat::pcd || f == FileFormat::xyz)
    throw Error(Status::unsupported, path.string() + ": a " + std::string(to_string(f)) +
                                         " file holds no faces, read it with read_cloud");
  return parse_file<S>(bytes, f, path.string()).mesh();
}

/// Writes `cloud` in the format named by the extension of `path` (.ply, .pcd, .xyz/.txt/.pts,
/// .csv with a header row, .off, .obj, .vtk) with `options.encoding` where the format has one.
/// Throws Error(unsupported) for .stl (no faces) or an unknown extension, Error(io_error) when
/// the file cannot be written. O(N).
template <std::floating_point S>
void write_cloud(const std::filesystem::path& path, const Cloud<S>& cloud,
                 const WriteOptions& options = {}) {
  const FileFormat f = format_from_extension(path);
  std::string bytes;
  switch (f) {
    case FileFormat::ply:
      bytes = format_ply(cloud, options.encoding);
      break;
    case FileFormat::pcd:
      bytes = format_pcd(cloud, options.encoding);
      break;
    case FileFormat::xyz:
      bytes = format_xyz(cloud, detail::io::lower(path.extension().string()) == ".csv");
      break;
    case FileFormat::off:
      bytes = format_off(cloud);
      break;
    case FileFormat::obj:
      bytes = format_obj(cloud);
      break;
    case FileFormat::vtk:
      bytes = format_vtk(cloud);
      break;
    case FileFormat::stl:
    case FileFormat::unknown:
      throw Error(Status::unsupported, path.string() +
                                           ": cannot write a cloud in this format (use .ply, .pcd, "
                                           ".xyz, .csv, .off, .obj or .vtk)");
  }
  detail::io::write_file_bytes(path, bytes);
}

/// Writes `mesh` in the format named by the extension of `path` (.ply, .off, .obj, .stl, .vtk)
/// with `options.encoding` where the format has one (PLY, STL). Throws Error(unsupported) for
/// point formats and unknown extensions, Error(io_error) when the file cannot be written.
template <std::floating_point S>
void write_mesh(const std::filesystem::path& path, const TriangleMesh<S>& mesh,
                const WriteOptions& options = {}) {
  const FileFormat f = format_from_extension(path);
  std::string bytes;
  switch (f) {
    case FileFormat::ply:
      bytes = format_ply(mesh, options.encoding);
      break;
    case FileFormat::off:
      bytes = format_off(mesh);
      break;
    case FileFormat::obj:
      bytes = format_obj(mesh);
      break;
    case FileFormat::stl:
      bytes = format_stl(mesh, options.encoding);
      break;
    case FileFormat::vtk:
      bytes = format_vtk(mesh);
      break;
    case FileFormat::pcd:
    case FileFormat::xyz:
    case FileFormat::unknown:
      throw Error(Status::unsupported,
                  path.string() +
                      ": cannot write a mesh in this format (use .ply, .off, .obj, .stl or .vtk)");
  }
  detail::io::write_file_bytes(path, bytes);
}

}  // namespace cadfit
