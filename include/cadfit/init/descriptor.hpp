#pragma once
/// \file
/// A global shape descriptor that prunes a model library before any registration (the future
/// work the RGB-D CAD paper names): each model is described by the point sets of `view_count`
/// depth views rendered around it, a scan by its own points, and a scan's candidates are the
/// models with the nearest view.
///
/// One descriptor of a point set concatenates three parts, each invariant to rotation and to
/// a uniform scale (distances are divided by the set's RMS spread about its centroid):
///  - the D2 shape distribution of Osada, Funkhouser, Chazelle and Dobkin, "Shape
///    distributions" (ACM TOG 2002): the histogram of pairwise point distances;
///  - the radial distribution: the histogram of the points' distances from their centroid;
///  - the PCA extent ratios sqrt(λ2/λ1), sqrt(λ3/λ1) of the covariance's eigenvalues.
/// Describing rendered views instead of the whole surface makes the comparison robust to partial
/// views: a scan sees one side of an object, and so does the nearest of the model's views.
/// Which parts and weights to use was chosen by measured recall (bench/bench_library.cpp, the
/// recall table in tests/library/test_descriptor.cpp).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/core/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit {

/// Settings of the shape descriptor. Defaults: chosen by recall@k on the real meshes of
/// ../shared/data with rendered partial views as queries (see the file comment).
struct DescriptorOptions {
  int d2_bins = 32;           ///< D2 histogram bins over [0, d2_range) RMS-spread units
  double d2_range = 4.0;      ///< pair distances at or beyond it fall in the last bin
  int radial_bins = 16;       ///< radial histogram bins over [0, radial_range) RMS-spread units
  double radial_range = 3.0;  ///< radii at or beyond it fall in the last bin
  /// Points used per descriptor (an evenly strided subset; D2 then uses all pairs of them):
  /// 256 keeps a descriptor near 0.2 ms; 384 measured no better recall@5/10.
  int max_points = 256;
  double weight_d2 = 1.0;      ///< weight of the D2 part's L1 distance (histograms sum to 1)
  double weight_radial = 1.0;  ///< weight of the radial part's L1 distance
  double weight_pca = 1.0;     ///< weight of the PCA ratios' L1 distance
  /// Views rendered around each model (Fibonacci sphere directions). Measured on 28 real
  /// meshes, 168 partial views: recall@10 0.77 with 1 view, 0.98 with 8, 12, 20 or 40 views;
  /// 12 costs 60% of 20's time at the same recall@5 (0.95).
  int view_count = 12;
  /// Square view image side (pixels): 48 (~1,000 points a view) measured the recall of 64.
  int view_pixels = 48;

  /// The number of floats of one descriptor.
  [[nodiscard]] int size() const noexcept { return d2_bins + radial_bins + 2; }

  /// Throws `Error(invalid_argument)` naming the bad field.
  void validate() const {
    auto bad = [](const std::string& m) {
      throw Error(Status::invalid_argument, "DescriptorOptions: " + m);
    };
    if (d2_bins < 1 || d2_bins > 4096) bad("d2_bins must lie in [1, 4096]");
    if (radial_bins < 1 || radial_bins > 4096) bad("radial_bins must lie in [1, 4096]");
    if (!(d2_range > 0) || !std::isfinite(d2_range)) bad("d2_range must be positive");
    if (!(radial_range > 0) || !std::isfinite(radial_range)) bad("radial_range must be positive");
    if (max_points < 8) bad("max_points must be at least 8");
    if (!(weight_d2 >= 0) || !(weight_radial >= 0) || !(weight_pca >= 0) ||
        !std::isfinite(weight_d2 + weight_radial + weight_pca))
      bad("weights must be finite and non-negative");
    if (view_count < 1 || view_count > 1000) bad("view_count must lie in [1, 1000]");
    if (view_pixels < 8 || view_pixels > 2048) bad("view_pixels must lie in [8, 2048]");
  }
};

/// One descriptor: `DescriptorOptions::size()` floats (D2 bins, radial bins, two PCA ratios).
using ShapeDescriptor = std::vector<float>;

/// Describes a point set (3×N, any units and frame; N ≥ 8 distinct points). Deterministic.
/// Throws `Error(empty_input)` for fewer than 8 points, `Error(degenerate_input)` when the
/// points have no spread or are not finite.
[[nodiscard]] inline ShapeDescriptor describe_points(const Eigen::Matrix3Xd& points,
                                                     const DescriptorOptions& opt = {}) {
  opt.validate();
  const Eigen::Index n_all = points.cols();
  if (n_all < 8)
    throw Error(Status::empty_input,
                "describe_points: needs at least 8 points, got " + std::to_string(n_all));
  if (!points.allFinite())
    throw Error(Status::degenerate_input, "describe_points: a point is not finite");
  // An evenly strided subset (deterministic; keeps the spatial spread of row-major views).
  const Eigen::Index m = std::min<Eigen::Index>(n_all, opt.max_points);
  Eigen::Matrix3Xd p(3, m);
  for (Eigen::Index i = 0; i < m; ++i) p.col(i) = points.col((i * n_all) / m);
  const Eigen::Vector3d c = p.rowwise().mean();
  p.colwise() -= c;
  const double rms = std::sqrt(p.colwise().squaredNorm().mean());
  if (!(rms > 0) || !std::isfinite(rms))
    throw Error(Status::degenerate_input, "describe_points: the points have no spread");
  p /= rms;

  ShapeDescriptor out(static_cast<std::size_t>(opt.size()), 0.f);
  // D2: all pairs of the subset.
  {
    const double to_bin = opt.d2_bins / opt.d2_range;
    std::vector<double> h(static_cast<std::size_t>(opt.d2_bins), 0.0);
    for (Eigen::Index i = 0; i < m; ++i)
      for (Eigen::Index j = i + 1; j < m; ++j) {
        const double d = (p.col(i) - p.col(j)).norm();
        const auto b = std::min<long>(static_cast<long>(d * to_bin), opt.d2_bins - 1);
        h[static_cast<std::size_t>(b)] += 1.0;
      }
    const double total = static_cast<double>(m) * static_cast<double>(m - 1) / 2.0;
    for (int b = 0; b < opt.d2_bins; ++b)
      out[static_cast<std::size_t>(b)] = static_cast<float>(h[static_cast<std::size_t>(b)] / total);
  }
  // Radial distribution.
  {
    const double to_bin = opt.radial_bins / opt.radial_range;
    for (Eigen::Index i = 0; i < m; ++i) {
      const auto b =
          std::min<long>(static_cast<long>(p.col(i).norm() * to_bin), opt.radial_bins - 1);
      out[static_cast<std::size_t>(opt.d2_bins + b)] += static_cast<float>(1.0 / m);
    }
  }
  // PCA extent ratios (eigenvalues ascending from Eigen).
  {
    const Eigen::Matrix3d cov = (p * p.transpose()) / static_cast<double>(m);
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> es(cov, Eigen::EigenvaluesOnly);
    const Eigen::Vector3d l = es.eigenvalues().cwiseMax(0.0);
    const double l1 = std::max(l(2), std::numeric_limits<double>::min());
    out[static_cast<std::size_t>(opt.d2_bins + opt.radial_bins)] =
        static_cast<float>(std::sqrt(l(1) / l1));
    out[static_cast<std::size_t>(opt.d2_bins + opt.radial_bins + 1)] =
        static_cast<float>(std::sqrt(l(0) / l1));
  }
  return out;
}

/// Weighted L1 distance between two descriptors made with the same `opt` (0 = the same shape
/// distribution; each histogram part is at most 2 × its weight). Throws `Error(invalid_argument)`
/// when a size differs from `opt.size()`.
[[nodiscard]] inline double descriptor_distance(const float* a, const float* b,
                                                const DescriptorOptions& opt) noexcept {
  double d2 = 0, rad = 0, pca = 0;
  int i = 0;
  for (; i < opt.d2_bins; ++i) d2 += std::abs(static_cast<double>(a[i]) - b[i]);
  for (; i < opt.d2_bins + opt.radial_bins; ++i) rad += std::abs(static_cast<double>(a[i]) - b[i]);
  for (; i < opt.size(); ++i) pca += std::abs(static_cast<double>(a[i]) - b[i]);
  return opt.weight_d2 * d2 + opt.weight_radial * rad + opt.weight_pca * pca;
}

/// `descriptor_distance` over vectors, checking their sizes.
[[nodiscard]] inline double descriptor_distance(const ShapeDescriptor& a, const ShapeDescriptor& b,
                                                const DescriptorOptions& opt) {
  const auto n = static_cast<std::size_t>(opt.size());
  if (a.size() != n || b.size() != n)
    throw Error(Status::invalid_argument,
                "descriptor_distance: descriptor sizes " + std::to_string(a.size()) + " and " +
                    std::to_string(b.size()) + ", expected " + std::to_string(n));
  return descriptor_distance(a.data(), b.data(), opt);
}

/// `count` unit directions spread evenly over the sphere (Fibonacci lattice), deterministic.
[[nodiscard]] inline std::vector<Eigen::Vector3d> sphere_directions(int count) {
  std::vector<Eigen::Vector3d> out;
  out.reserve(static_cast<std::size_t>(std::max(count, 0)));
  const double golden = std::numbers::pi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < count; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / count;
    const double r = std::sqrt(std::max(0.0, 1.0 - z * z));
    const double phi = golden * i;
    out.emplace_back(r * std::cos(phi), r * std::sin(phi), z);
  }
  return out;
}

/// A camera pose T_camera_model looking at `centre` from `centre + distance · dir` (camera +z
/// towards the centre, a stable up vector so that the pose is deterministic).
[[nodiscard]] inline Similarity3d look_at_pose(const Eigen::Vector3d& centre,
                                               const Eigen::Vector3d& dir, double distance) {
  const Eigen::Vector3d eye = centre + distance * dir.normalized();
  const Eigen::Vector3d z = (centre - eye).normalized();
  const Eigen::Vector3d up =
      std::abs(z.z()) < 0.9 ? Eigen::Vector3d::UnitZ() : Eigen::Vector3d::UnitX();
  const Eigen::Vector3d x = up.cross(z).normalized();
  const Eigen::Vector3d y = z.cross(x);
  Eigen::Matrix3d R;
  R.row(0) = x.transpose();
  R.row(1) = y.transpose();
  R.row(2) = z.transpose();
  return Similarity3d::rigid(R, -R * eye);
}

/// The camera-frame points of a depth view of `mesh` rendered from direction `dir` (unit, model
/// frame) at 2.5 bounding radii from the bounding-box centre, `pixels` × `pixels`, the object
/// filling about 90% of the image. `renderer` must have been made with `view_intrinsics(pixels)`.
[[nodiscard]] inline Eigen::Matrix3Xd render_view_points(const TriangleMeshD& mesh,
                                                         const Eigen::Vector3d& dir,
                                                         DepthRenderer& renderer) {
  const Eigen::Vector3d lo = mesh.vertices.rowwise().minCoeff();
  const Eigen::Vector3d hi = mesh.vertices.rowwise().maxCoeff();
  const Eigen::Vector3d centre = 0.5 * (lo + hi);
  const double radius = std::max((mesh.vertices.colwise() - centre).colwise().norm().maxCoeff(),
                                 std::numeric_limits<double>::min());
  // The renderer's intrinsics are unit-free: scale the mesh into a unit-radius frame instead.
  Similarity3d T = look_at_pose(centre / radius, dir, 2.5);
  Similarity3d S;
  S.scale = 1.0 / radius;
  const Similarity3d T_camera_model = T * S;
  renderer.clear();
  renderer.draw(mesh, T_camera_model);
  const auto& depth = renderer.depth();
  const PinholeIntrinsics& K = renderer.intrinsics();
  Eigen::Index n = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) n += depth(u, v) > 0.f ? 1 : 0;
  Eigen::Matrix3Xd pts(3, n);
  Eigen::Index k = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const float z = depth(u, v);
      if (z > 0.f) pts.col(k++) = K.unproject(u, v, z);
    }
  return pts;
}

/// Square pinhole intrinsics for `render_view_points`: a unit sphere at distance 2.5 spans
/// about 90% of the `pixels` × `pixels` image.
[[nodiscard]] inline PinholeIntrinsics view_intrinsics(int pixels) {
  PinholeIntrinsics K;
  const double half_angle_tan = std::tan(std::asin(1.0 / 2.5));
  K.fx = K.fy = 0.45 * pixels / half_angle_tan;
  K.cx = K.cy = 0.5 * (pixels - 1);
  K.width = K.height = pixels;
  return K;
}

/// Descriptors of a model's `opt.view_count` rendered views, one after another
/// (`view_count × opt.size()` floats). A view with fewer than 8 points (a flat model seen
/// edge-on) repeats the previous view's descriptor, or the next one's for the first view.
/// Throws `Error` for an invalid or empty mesh, or when no view sees 8 points.
[[nodiscard]] inline std::vector<float> describe_mesh_views(const TriangleMeshD& mesh,
                                                            const DescriptorOptions& opt = {}) {
  opt.validate();
  mesh.validate("describe_mesh_views: mesh");
  if (mesh.empty()) throw Error(Status::empty_input, "describe_mesh_views: mesh has no triangles");
  DepthRenderer renderer(view_intrinsics(opt.view_pixels), 1e-3);
  const auto dirs = sphere_directions(opt.view_count);
  const auto d = static_cast<std::size_t>(opt.size());
  std::vector<float> out(d * dirs.size(), 0.f);
  std::vector<bool> ok(dirs.size(), false);
  for (std::size_t v = 0; v < dirs.size(); ++v) {
    const Eigen::Matrix3Xd pts = render_view_points(mesh, dirs[v], renderer);
    if (pts.cols() < 8) continue;
    try {
      const ShapeDescriptor s = describe_points(pts, opt);
      std::copy(s.begin(), s.end(), out.begin() + static_cast<std::ptrdiff_t>(v * d));
      ok[v] = true;
    } catch (const Error&) {  // a degenerate view (all points coincide): filled below
    }
  }
  const auto first = std::find(ok.begin(), ok.end(), true);
  if (first == ok.end())
    throw Error(Status::degenerate_input,
                "describe_mesh_views: no rendered view of the mesh has 8 points");
  std::size_t last = static_cast<std::size_t>(first - ok.begin());
  for (std::size_t v = 0; v < dirs.size(); ++v) {
    if (ok[v]) {
      last = v;
      continue;
    }
    std::copy_n(out.begin() + static_cast<std::ptrdiff_t>(last * d), d,
                out.begin() + static_cast<std::ptrdiff_t>(v * d));
  }
  return out;
}

/// The distance of a scan's descriptor to a model described by `views` (from
/// `describe_mesh_views` with the same `opt`): the smallest distance to any of its views.
/// Throws `Error(invalid_argument)` for sizes that do not match `opt`.
[[nodiscard]] inline double view_set_distance(const ShapeDescriptor& scan,
                                              const std::vector<float>& views,
                                              const DescriptorOptions& opt) {
  const auto d = static_cast<std::size_t>(opt.size());
  if (scan.size() != d || views.empty() || views.size() % d != 0)
    throw Error(Status::invalid_argument,
                "view_set_distance: descriptor sizes do not match the options (" +
                    std::to_string(scan.size()) + " and " + std::to_string(views.size()) +
                    " floats, descriptor size " + std::to_string(d) + ")");
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t o = 0; o < views.size(); o += d)
    best = std::min(best, descriptor_distance(scan.data(), views.data() + o, opt));
  return best;
}

/// Indices of the `k` smallest of `distances` (ties by index), ascending by distance.
[[nodiscard]] inline std::vector<std::size_t> smallest_k(const std::vector<double>& distances,
                                                         std::size_t k) {
  std::vector<std::size_t> idx(distances.size());
  for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
  k = std::min(k, idx.size());
  auto less = [&](std::size_t a, std::size_t b) {
    return distances[a] != distances[b] ? distances[a] < distances[b] : a < b;
  };
  std::partial_sort(idx.begin(), idx.begin() + static_cast<std::ptrdiff_t>(k), idx.end(), less);
  idx.resize(k);
  return idx;
}

}  // namespace cadfit
