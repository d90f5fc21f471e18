#pragma once
/// \file
/// A model library indexed once and reused: every mesh of a folder is sampled (grid samples with
/// normals, for the registration) and described (`describe_mesh_views`, for the pruning), and
/// the result is saved to one binary file, so that a later query reads that file instead of the
/// meshes. Only the candidates a query keeps get a kd-tree (`LibraryIndex::library`).
///
/// File layout (little-endian, as written by the machine; version 1):
///   "CADFITLX" u32 version u32 0 | f64 sampling.spacing u64 sampling.target_points |
///   i32 d2_bins f64 d2_range i32 radial_bins f64 radial_range i32 max_points i32 view_count
///   i32 view_pixels | u64 model count | per model: u32 name length, name bytes, u64 file size,
///   i64 mtime (file clock ticks), f64 spacing, u64 n, 3n f32 points, 3n f32 normals, u64 m,
///   m f32 view descriptors | u64 unreadable count | per unreadable file: u32 name length,
///   name bytes, u64 file size, i64 mtime | "CADFITEND".
/// A file with another magic or version, or one cut short, is a clear `Error(parse_error)`;
/// `stale_reason` says whether the folder or the settings changed since it was built.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/init/descriptor.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/io/io.hpp"
#include "cadfit/mesh/sample.hpp"

namespace cadfit {

/// One model of a `LibraryIndex`.
struct IndexedModel {
  std::string name;             ///< path relative to the library root ('/' separators)
  std::uint64_t file_size = 0;  ///< bytes of the mesh file when indexed
  std::int64_t mtime = 0;       ///< its last write time (std::filesystem clock ticks)
  double spacing = 0.0;         ///< grid spacing of the samples (model units)
  Eigen::Matrix3Xf points;      ///< grid samples (model frame and units)
  Eigen::Matrix3Xf normals;     ///< their face normals
  std::vector<float> views;     ///< `describe_mesh_views` of the mesh
};

/// A described, sampled model folder (see the file comment). Plain value; concurrent reads safe.
struct LibraryIndex {
  static constexpr std::uint32_t format_version = 1;  ///< bumped on any layout change

  SamplingSpec sampling;             ///< how every model was sampled
  DescriptorOptions descriptor;      ///< how every model was described (weights: query time only)
  std::vector<IndexedModel> models;  ///< sorted by name
  /// Mesh files the build could not read (name, size and mtime as in `IndexedModel`; no
  /// samples): listed so that an unchanged bad file does not make the index stale.
  std::vector<IndexedModel> unreadable;

  /// Samples and describes every mesh under `root` (as `ModelLibrary::load_directory` lists
  /// them) on `threads` threads (0: the machine's count; the result does not depend on it).
  /// A bad mesh file is skipped with its message appended to `skipped` when given, else thrown.
  /// Throws `Error(io_error)` for a missing folder, `Error(empty_input)` when it holds no mesh,
  /// `Error(parse_error)` when no mesh could be read, `Error(invalid_argument)` for a
  /// `sampling.max_points` other than 0 (the file does not store it).
  [[nodiscard]] static LibraryIndex build(const std::filesystem::path& root,
                                          const SamplingSpec& sampling = {},
                                          const DescriptorOptions& descriptor = {},
                                          std::vector<std::string>* skipped = nullptr,
                                          int threads = 1) {
    descriptor.validate();
    if (sampling.max_points != 0)
      throw Error(Status::invalid_argument,
                  "LibraryIndex: SamplingSpec::max_points is not stored by format version " +
                      std::to_string(format_version) + "; build the index with 0");
    const auto files = list_files(root);
    std::vector<IndexedModel> built(files.size());
    std::vector<std::string> errors(files.size());
    const int n_threads = threads > 0 ? threads : OpenMP{}.threads();
    detail::parallel_for_dynamic(n_threads, static_cast<std::ptrdiff_t>(files.size()),
                                 [&](std::ptrdiff_t i) {
                                   const auto k = static_cast<std::size_t>(i);
                                   try {
                                     built[k] = index_one(root, files[k], sampling, descriptor);
                                   } catch (const Error& e) {
                                     errors[k] = e.what();
                                   }
                                 });
    LibraryIndex out;
    out.sampling = sampling;
    out.descriptor = descriptor;
    for (std::size_t k = 0; k < files.size(); ++k) {
      if (errors[k].empty()) {
        out.models.push_back(std::move(built[k]));
        continue;
      }
      if (!skipped) throw Error(Status::parse_error, errors[k]);
      skipped->push_back(errors[k]);
      IndexedModel bad;
      bad.name = std::filesystem::relative(files[k], root).generic_string();
      std::error_code ec;
      bad.file_size = std::filesystem::file_size(files[k], ec);
      bad.mtime = static_cast<std::int64_t>(
          std::filesystem::last_write_time(files[k], ec).time_since_epoch().count());
      out.unreadable.push_back(std::move(bad));
    }
    if (out.models.empty())
      throw Error(Status::parse_error, "model directory " + root.string() + ": none of its " +
                                           std::to_string(files.size()) +
                                           " meshes could be read (" + errors.front() + ")");
    return out;
  }

  /// Samples and describes one mesh file (`name` relative to `root`). Throws the reader's or
  /// the sampler's `Error`, naming the file.
  [[nodiscard]] static IndexedModel index_one(const std::filesystem::path& root,
                                              const std::filesystem::path& file,
                                              const SamplingSpec& sampling,
                                              const DescriptorOptions& descriptor) {
    IndexedModel m;
    m.name = std::filesystem::relative(file, root).generic_string();
    try {
      m.file_size = std::filesystem::file_size(file);
      m.mtime = static_cast<std::int64_t>(
          std::filesystem::last_write_time(file).time_since_epoch().count());
      TriangleMeshD mesh = read_mesh<double>(file);
      ModelLibrary one;  // the library's own sampling rules and checks
      one.add(m.name, mesh, sampling);
      const LibraryModel& lm = one[0];
      m.spacing = lm.spacing;
      m.points = lm.samples.points.cast<float>();
      m.normals = lm.samples.has_normals() ? Eigen::Matrix3Xf(lm.samples.normals.cast<float>())
                                           : Eigen::Matrix3Xf(3, 0);
      m.views = describe_mesh_views(mesh, descriptor);
    } catch (const Error& e) {
      const std::string what = e.what();
      throw Error(e.status(), what.find(file.string()) == std::string::npos
                                  ? file.string() + ": " + what
                                  : what);
    } catch (const std::filesystem::filesystem_error& e) {
      throw Error(Status::io_error, file.string() + ": " + e.what());
    }
    return m;
  }

  /// Writes the index to `path` (through a temporary file renamed into place, so a reader never
  /// sees half a file). Throws `Error(io_error)` when it cannot be written.
  void save(const std::filesystem::path& path) const {
    std::string b;
    put_bytes(b, "CADFITLX", 8);
    put(b, format_version);
    put(b, std::uint32_t{0});
    put(b, sampling.spacing);
    put(b, static_cast<std::uint64_t>(sampling.target_points));
    put_descriptor(b, descriptor);
    put(b, static_cast<std::uint64_t>(models.size()));
    for (const auto& m : models) {
      put(b, static_cast<std::uint32_t>(m.name.size()));
      put_bytes(b, m.name.data(), m.name.size());
      put(b, m.file_size);
      put(b, m.mtime);
      put(b, m.spacing);
      put(b, static_cast<std::uint64_t>(m.points.cols()));
      put_bytes(b, m.points.data(), sizeof(float) * 3 * static_cast<std::size_t>(m.points.cols()));
      Eigen::Matrix3Xf n = m.normals.cols() == m.points.cols()
                               ? m.normals
                               : Eigen::Matrix3Xf::Zero(3, m.points.cols());
      put_bytes(b, n.data(), sizeof(float) * 3 * static_cast<std::size_t>(n.cols()));
      put(b, static_cast<std::uint64_t>(m.views.size()));
      put_bytes(b, m.views.data(), sizeof(float) * m.views.size());
    }
    put(b, static_cast<std::uint64_t>(unreadable.size()));
    for (const auto& m : unreadable) {
      put(b, static_cast<std::uint32_t>(m.name.size()));
      put_bytes(b, m.name.data(), m.name.size());
      put(b, m.file_size);
      put(b, m.mtime);
    }
    put_bytes(b, "CADFITEND", 9);
    std::filesystem::path tmp = path;
    tmp += ".tmp";
    {
      std::ofstream f(tmp, std::ios::binary | std::ios::trunc);
      if (!f) throw Error(Status::io_error, "cannot write the index " + tmp.string());
      f.write(b.data(), static_cast<std::streamsize>(b.size()));
      if (!f) throw Error(Status::io_error, "cannot write the index " + tmp.string());
    }
    std::error_code ec, ec2;
    std::filesystem::rename(tmp, path, ec);
    if (ec) std::filesystem::remove(tmp, ec2);
    if (ec)
      throw Error(Status::io_error,
                  "cannot move the index into place at " + path.string() + ": " + ec.message());
  }

  /// Reads an index written by `save`. Throws `Error(io_error)` when the file cannot be read and
  /// `Error(parse_error)` naming the file when it is not an index, has another format version,
  /// or is cut short or corrupt.
  [[nodiscard]] static LibraryIndex load(const std::filesystem::path& path) {
    std::error_code ec;
    if (std::filesystem::is_directory(path, ec))
      throw Error(Status::io_error, "the index " + path.string() + " is a directory");
    std::ifstream f(path, std::ios::binary);
    if (!f) throw Error(Status::io_error, "cannot open the index " + path.string());
    std::string b;
    try {
      b.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
    } catch (const std::exception& e) {
      throw Error(Status::io_error, "cannot read the index " + path.string() + ": " + e.what());
    }
    if (f.bad()) throw Error(Status::io_error, "cannot read the index " + path.string());
    Reader r{b, 0, path.string()};
    char magic[8];
    r.bytes(magic, 8);
    if (std::memcmp(magic, "CADFITLX", 8) != 0)
      throw Error(Status::parse_error, path.string() + " is not a cadfit library index");
    const auto version = r.get<std::uint32_t>();
    if (version != format_version)
      throw Error(Status::parse_error, "index " + path.string() + " has format version " +
                                           std::to_string(version) + ", this build reads " +
                                           std::to_string(format_version) + " (rebuild it)");
    (void)r.get<std::uint32_t>();
    LibraryIndex out;
    out.sampling.spacing = r.get<double>();
    out.sampling.target_points = static_cast<std::size_t>(r.get<std::uint64_t>());
    out.descriptor.d2_bins = r.get<std::int32_t>();
    out.descriptor.d2_range = r.get<double>();
    out.descriptor.radial_bins = r.get<std::int32_t>();
    out.descriptor.radial_range = r.get<double>();
    out.descriptor.max_points = r.get<std::int32_t>();
    out.descriptor.view_count = r.get<std::int32_t>();
    out.descriptor.view_pixels = r.get<std::int32_t>();
    try {
      out.descriptor.validate();
    } catch (const Error& e) {
      r.corrupt(e.what());
    }
    const auto count = r.get<std::uint64_t>();
    if (count > b.size()) r.corrupt("model count " + std::to_string(count));
    const auto dsize = static_cast<std::uint64_t>(out.descriptor.size());
    out.models.resize(static_cast<std::size_t>(count));
    for (auto& m : out.models) {
      const auto len = r.get<std::uint32_t>();
      m.name.resize(r.checked(len, 1));
      r.bytes(m.name.data(), len);
      m.file_size = r.get<std::uint64_t>();
      m.mtime = r.get<std::int64_t>();
      m.spacing = r.get<double>();
      const auto n = r.checked(r.get<std::uint64_t>(), 6 * sizeof(float));
      m.points.resize(3, static_cast<Eigen::Index>(n));
      r.bytes(m.points.data(), sizeof(float) * 3 * n);
      m.normals.resize(3, static_cast<Eigen::Index>(n));
      r.bytes(m.normals.data(), sizeof(float) * 3 * n);
      const auto v = r.checked(r.get<std::uint64_t>(), sizeof(float));
      if (v == 0 || v % dsize != 0)
        r.corrupt("model " + m.name + " has " + std::to_string(v) + " descriptor floats");
      m.views.resize(v);
      r.bytes(m.views.data(), sizeof(float) * v);
      if (n < 3 || !m.points.allFinite() || !(m.spacing > 0))
        r.corrupt("model " + m.name + " has bad samples");
    }
    const auto bad_count = r.checked(r.get<std::uint64_t>(), 20);
    out.unreadable.resize(bad_count);
    for (auto& m : out.unreadable) {
      const auto len = r.get<std::uint32_t>();
      m.name.resize(r.checked(len, 1));
      r.bytes(m.name.data(), len);
      m.file_size = r.get<std::uint64_t>();
      m.mtime = r.get<std::int64_t>();
    }
    char end[9];
    r.bytes(end, 9);
    if (std::memcmp(end, "CADFITEND", 9) != 0 || r.pos != b.size()) r.corrupt("bad end marker");
    return out;
  }

  /// Why this index does not describe the folder `root` as built with `sampling` and
  /// `descriptor` (a mesh added, removed, or changed in size or write time; other settings), or
  /// "" when it still does. A file the build could not read makes it stale only when it changes.
  [[nodiscard]] std::string stale_reason(const std::filesystem::path& root,
                                         const SamplingSpec& want_sampling,
                                         const DescriptorOptions& want_descriptor) const {
    if (want_sampling.spacing != sampling.spacing ||
        want_sampling.target_points != sampling.target_points ||
        want_sampling.max_points != sampling.max_points)
      return "it was sampled with other settings";
    const DescriptorOptions& a = want_descriptor;
    const DescriptorOptions& d = descriptor;
    if (a.d2_bins != d.d2_bins || a.d2_range != d.d2_range || a.radial_bins != d.radial_bins ||
        a.radial_range != d.radial_range || a.max_points != d.max_points ||
        a.view_count != d.view_count || a.view_pixels != d.view_pixels)
      return "it was described with other settings";
    // Every listed file must be in `models` or `unreadable` (both sorted) with its size and time.
    std::vector<const IndexedModel*> known;
    for (const auto& m : models) known.push_back(&m);
    for (const auto& m : unreadable) known.push_back(&m);
    std::sort(known.begin(), known.end(),
              [](const IndexedModel* a, const IndexedModel* b) { return a->name < b->name; });
    const auto files = list_files(root);
    std::size_t k = 0;
    for (const auto& f : files) {
      const std::string name = std::filesystem::relative(f, root).generic_string();
      if (k >= known.size() || known[k]->name != name)
        return "mesh " + name + " is not in the index";
      std::error_code ec;
      const auto size = std::filesystem::file_size(f, ec);
      const auto t = std::filesystem::last_write_time(f, ec);
      if (ec || size != known[k]->file_size ||
          static_cast<std::int64_t>(t.time_since_epoch().count()) != known[k]->mtime)
        return "mesh " + name + " changed since it was indexed";
      ++k;
    }
    if (k != known.size()) return "mesh " + known[k]->name + " is gone from the folder";
    return "";
  }

  /// Indices of the `k` models whose views are nearest to `scan` (descriptor distance, then
  /// index), best first; every model when k ≥ size. Throws `Error` for a scan with fewer than
  /// 8 points or no spread. `distances`, when given, receives every model's distance.
  [[nodiscard]] std::vector<std::size_t> candidates(
      const Eigen::Matrix3Xd& scan, std::size_t k, std::vector<double>* distances = nullptr,
      const DescriptorOptions* weights = nullptr) const {
    DescriptorOptions opt = descriptor;
    if (weights) {
      opt.weight_d2 = weights->weight_d2;
      opt.weight_radial = weights->weight_radial;
      opt.weight_pca = weights->weight_pca;
    }
    const ShapeDescriptor q = describe_points(scan, opt);
    std::vector<double> d(models.size());
    for (std::size_t i = 0; i < models.size(); ++i)
      d[i] = view_set_distance(q, models[i].views, opt);
    auto out = smallest_k(d, k);
    if (distances) *distances = std::move(d);
    return out;
  }

  /// A `ModelLibrary` of the models `which` (in that order; kd-trees built now), for `retrieve`.
  /// Their meshes are not stored in the index: `LibraryModel::mesh` stays empty.
  [[nodiscard]] ModelLibrary library(const std::vector<std::size_t>& which) const {
    ModelLibrary lib;
    for (const std::size_t i : which) {
      const IndexedModel& m = models.at(i);
      lib.add_samples(m.name, CloudD(m.points.cast<double>(), m.normals.cast<double>()), m.spacing);
    }
    return lib;
  }

  /// The mesh files under `root` as `ModelLibrary::load_directory` lists them (sorted). Throws
  /// `Error(io_error)` for a missing folder, `Error(empty_input)` when it holds no mesh.
  [[nodiscard]] static std::vector<std::filesystem::path> list_files(
      const std::filesystem::path& root) {
    std::error_code ec;
    if (!std::filesystem::is_directory(root, ec))
      throw Error(Status::io_error,
                  "model directory " + root.string() + " does not exist or is not a directory");
    std::vector<std::filesystem::path> files;
    for (const auto& entry : std::filesystem::recursive_directory_iterator(root, ec))
      if (entry.is_regular_file() && ModelLibrary::is_mesh_file(entry.path()))
        files.push_back(entry.path());
    if (ec) throw Error(Status::io_error, "cannot list " + root.string() + ": " + ec.message());
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw Error(Status::empty_input,
                  "model directory " + root.string() + " holds no .off/.ply/.obj/.stl mesh");
    return files;
  }

 private:
  /// A bounds-checked cursor over an index file's bytes.
  struct Reader {
    const std::string& b;  ///< the whole file
    std::size_t pos;       ///< the next byte to read
    std::string path;      ///< for messages
    /// Throws the parse error that names the file and `why`.
    [[noreturn]] void corrupt(const std::string& why) const {
      throw Error(Status::parse_error,
                  "index " + path + " is corrupt or cut short (" + why + "); rebuild it");
    }
    /// The next `n` bytes into `out`, or `corrupt` when fewer are left.
    void bytes(void* out, std::size_t n) {
      if (n > b.size() - pos) corrupt("ends at byte " + std::to_string(b.size()));
      std::memcpy(out, b.data() + pos, n);
      pos += n;
    }
    /// The next trivially copyable `T`.
    template <class T>
    T get() {
      T v;
      bytes(&v, sizeof v);
      return v;
    }
    /// `n` elements of `unit` bytes must fit in what is left.
    std::size_t checked(std::uint64_t n, std::size_t unit) const {
      if (n > (b.size() - pos) / unit) corrupt("a length of " + std::to_string(n));
      return static_cast<std::size_t>(n);
    }
  };
  static void put_bytes(std::string& b, const void* p, std::size_t n) {
    b.append(static_cast<const char*>(p), n);
  }
  template <class T>
  static void put(std::string& b, const T& v) {
    put_bytes(b, &v, sizeof v);
  }
  static void put_descriptor(std::string& b, const DescriptorOptions& d) {
    put(b, static_cast<std::int32_t>(d.d2_bins));
    put(b, d.d2_range);
    put(b, static_cast<std::int32_t>(d.radial_bins));
    put(b, d.radial_range);
    put(b, static_cast<std::int32_t>(d.max_points));
    put(b, static_cast<std::int32_t>(d.view_count));
    put(b, static_cast<std::int32_t>(d.view_pixels));
  }
};

}  // namespace cadfit
