#pragma once
/// \file
/// Surface sampling of a `TriangleMesh`: the deterministic grid sampler
/// ("Matching CAD Object Models in Semantic Mapping", Algorithm 1), a whole-mesh grid sampler
/// that emits each shared-edge point once, an area-weighted random sampler, and the choice of
/// the grid spacing from a scan's density.
///
/// All samplers compute in double internally and return points in the mesh frame.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/mesh/detail/point_merge.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Tolerance of the grid sampler's inside test, in barycentric units: a lattice point is inside
/// when u ≥ 0, v ≥ 0 and u + v ≤ 1 + `grid_inside_tolerance` (u, v along the two generators).
/// Points that lie exactly on an edge (up to rounding) are therefore always kept.
inline constexpr double grid_inside_tolerance = 1e-9;

/// Relative tolerance below which a triangle counts as degenerate in the grid sampler:
/// |(b−a)×(c−a)| ≤ `grid_degenerate_tolerance`·|b−a|² (the sine of its angle at a is tiny) or a
/// side of zero length.
inline constexpr double grid_degenerate_tolerance = 1e-12;

namespace detail {

/// The lattice of Algorithm 1 for one triangle: p(i, j) = a + (i·d)·e1 + (j·d)·e2 with e1 the
/// unit direction of the longest side a→b and e2 that of the shortest side a→c.
struct GridFrame {
  Eigen::Vector3d a, e1, e2;
  double l1 = 0.0;  ///< |b − a|, the longest side
  double l2 = 0.0;  ///< |c − a|, the shortest side
};

/// Labels the vertices as the paper does. Sides are ranked by (length, index of the opposite
/// vertex), so ties (isosceles, equilateral) resolve deterministically. Returns false for a
/// degenerate triangle.
inline bool make_grid_frame(const Eigen::Vector3d& v0, const Eigen::Vector3d& v1,
                            const Eigen::Vector3d& v2, GridFrame& f) {
  const Eigen::Vector3d* v[3] = {&v0, &v1, &v2};
  // side k is opposite vertex k
  const double len[3] = {(v2 - v1).norm(), (v0 - v2).norm(), (v1 - v0).norm()};
  int order[3] = {0, 1, 2};
  std::sort(order, order + 3,
            [&](int x, int y) { return len[x] < len[y] || (len[x] == len[y] && x < y); });
  const int shortest = order[0], medium = order[1], longest = order[2];
  // a joins the shortest and longest sides: it is the vertex opposite the medium side;
  // b joins the longest and medium sides (opposite the shortest); c is opposite the longest.
  const Eigen::Vector3d& a = *v[medium];
  const Eigen::Vector3d& b = *v[shortest];
  const Eigen::Vector3d& c = *v[longest];
  f.l1 = len[longest];
  f.l2 = len[shortest];
  if (!(f.l2 > 0.0) || !std::isfinite(f.l1)) return false;
  if (!((b - a).cross(c - a).norm() > grid_degenerate_tolerance * f.l1 * f.l1)) return false;
  f.a = a;
  f.e1 = (b - a) / f.l1;
  f.e2 = (c - a) / f.l2;
  return true;
}

/// Calls `emit(p)` for every lattice point of the triangle at spacing d (> 0), rows along e1.
template <class Emit>
void for_each_grid_point(const GridFrame& f, double d, Emit&& emit) {
  const double limit = 1.0 + grid_inside_tolerance;
  for (std::int64_t i = 0;; ++i) {
    const double si = static_cast<double>(i) * d;  // i·d, so that the lattice at d/2 holds it
    const double u = si / f.l1;
    if (!(u <= limit)) break;
    const Eigen::Vector3d row = f.a + si * f.e1;
    for (std::int64_t j = 0;; ++j) {
      const double sj = static_cast<double>(j) * d;
      if (!(u + sj / f.l2 <= limit)) break;
      emit(Eigen::Vector3d(row + sj * f.e2));
    }
  }
}

/// Number of points `for_each_grid_point` emits, computed row by row in O(l1/d) (it may differ
/// from the true count by a point per row where a row ends on the tolerance; used to reserve).
inline double grid_point_estimate(const GridFrame& f, double d) {
  double total = 0.0;
  const double rows = std::floor(f.l1 / d * (1.0 + grid_inside_tolerance));
  for (double i = 0.0; i <= rows; i += 1.0) {
    const double u = i * d / f.l1;
    total += std::floor(std::max(0.0, 1.0 + grid_inside_tolerance - u) * f.l2 / d) + 1.0;
  }
  return total;
}

inline void require_spacing(double d, const char* what) {
  if (!(d > 0.0) || !std::isfinite(d))
    throw Error(Status::invalid_argument, std::string(what) +
                                              ": the spacing d must be positive and finite, got " +
                                              std::to_string(d));
}

/// Uniform double in [0, 1) from the top 53 bits of a 64-bit draw: independent of the standard
/// library's distributions, so sequences are the same on every platform.
inline double uniform01(std::mt19937_64& rng) {
  return static_cast<double>(rng() >> 11) * 0x1.0p-53;
}

}  // namespace detail

/// Appends to `out` the grid samples of triangle (a, b, c) at spacing `d` — Algorithm 1 of
/// "Matching CAD Object Models in Semantic Mapping".
///
/// The vertices are relabelled so that a is the common vertex of the shortest and the longest
/// side and b that of the longest and the medium side (c the remaining one; ties in length are
/// broken by the position of the vertex in the argument list). With the generators
/// g1 = d·(b−a)/|b−a| (along the longest side) and g2 = d·(c−a)/|c−a| (along the shortest side),
/// the samples are p = a + i·g1 + j·g2 for all integers i, j ≥ 0 with p inside the triangle,
/// i.e. i·d/|b−a| + j·d/|c−a| ≤ 1 + `grid_inside_tolerance`. Points on an edge, and the vertex a,
/// are always emitted; b and c are emitted when |b−a| (resp. |c−a|) is a multiple of d.
///
/// Count: Σ_{i=0}^{⌊L1/d⌋} (⌊(L2/d)·(1 − i·d/L1)⌋ + 1), L1 = |b−a|, L2 = |c−a|.
/// Property the paper relies on: the samples at d are a subset of the samples at d/2 (the
/// positions are computed as a + (i·d)·e1 + (j·d)·e2, so they are even bit-identical).
///
/// Degenerate triangles (collinear or coincident vertices, see `grid_degenerate_tolerance`) emit
/// nothing: they have no area and no normal, and their edges belong to the neighbouring faces.
///
/// Returns the number of points appended. Throws `Error(invalid_argument)` when d is not
/// positive and finite. Complexity O(area/d² + perimeter/d). Thread safety: pure function.
template <std::floating_point S, class Alloc>
std::size_t sample_triangle_grid(const Eigen::Matrix<S, 3, 1>& a, const Eigen::Matrix<S, 3, 1>& b,
                                 const Eigen::Matrix<S, 3, 1>& c, S d,
                                 std::vector<Eigen::Matrix<S, 3, 1>, Alloc>& out) {
  detail::require_spacing(static_cast<double>(d), "sample_triangle_grid");
  detail::GridFrame f;
  if (!detail::make_grid_frame(a.template cast<double>(), b.template cast<double>(),
                               c.template cast<double>(), f))
    return 0;
  const std::size_t before = out.size();
  detail::for_each_grid_point(f, static_cast<double>(d), [&](const Eigen::Vector3d& p) {
    out.push_back(p.template cast<S>());
  });
  return out.size() - before;
}

/// Options of `sample_mesh_grid`.
struct GridSampleOptions {
  /// Points closer than `merge_fraction`·d to an earlier emitted point are dropped (greedy, in
  /// face order). The default, ≪ 1, removes only the copies that neighbouring faces emit on a
  /// shared edge or vertex (and points of duplicated faces) and keeps the subset property
  /// between d and d/2. Values up to 1 thin the cloud to a minimum distance of merge_fraction·d
  /// (this drops lattice points next to edges and breaks the subset property). 0 disables.
  double merge_fraction = 1e-3;
  /// Upper bound on the number of emitted points; a spacing that would exceed it (estimated
  /// before sampling) throws `Error(invalid_argument)` instead of exhausting memory.
  std::size_t max_points = 200'000'000;
};

/// Grid-samples every face of `mesh` at spacing `d` (see `sample_triangle_grid`) and merges the
/// points that neighbouring faces both emit on their shared edges and vertices (see
/// `GridSampleOptions::merge_fraction`), keeping the first emission (faces in index order).
///
/// Returns a `Cloud<S>` in the mesh frame whose normal per point is the unit face normal
/// (b−a)×(c−a) of the face that emitted it (the mesh's winding, not the sampler's relabelling).
/// Degenerate faces emit nothing.
///
/// Throws `Error`: invalid_argument for a bad d, options or mesh indices, non_finite_input for a
/// non-finite vertex, empty_input for a mesh with no faces. Complexity O(F + N) expected for N
/// samples. Thread safety: pure function.
template <std::floating_point S>
[[nodiscard]] Cloud<S> sample_mesh_grid(const TriangleMesh<S>& mesh, S d,
                                        const GridSampleOptions& options = {}) {
  detail::require_spacing(static_cast<double>(d), "sample_mesh_grid");
  if (!(options.merge_fraction >= 0.0) || !(options.merge_fraction <= 1.0))
    throw Error(Status::invalid_argument, "sample_mesh_grid: merge_fraction must lie in [0, 1]");
  mesh.validate("sample_mesh_grid: mesh");
  if (mesh.empty()) throw Error(Status::empty_input, "sample_mesh_grid: mesh has no triangles");
  const double dd = static_cast<double>(d);
  const std::size_t faces = mesh.triangle_count();

  // The frames are cheap to rebuild, so the two passes (estimate, sample) each make their own
  // rather than keep an F-sized array.
  const auto frame_of = [&](std::size_t f, detail::GridFrame& frame) {
    return detail::make_grid_frame(mesh.corner(f, 0).template cast<double>(),
                                   mesh.corner(f, 1).template cast<double>(),
                                   mesh.corner(f, 2).template cast<double>(), frame);
  };
  double estimate = 0.0, area = 0.0;
  for (std::size_t f = 0; f < faces; ++f) {
    detail::GridFrame frame;
    if (!frame_of(f, frame)) continue;
    estimate += detail::grid_point_estimate(frame, dd);
    area += 0.5 * frame.l1 * frame.l2 * frame.e1.cross(frame.e2).norm();
    if (estimate > static_cast<double>(options.max_points))
      throw Error(Status::invalid_argument, "sample_mesh_grid: spacing " + std::to_string(dd) +
                                                " would emit more than max_points = " +
                                                std::to_string(options.max_points) + " points");
  }
  if (estimate >= static_cast<double>(std::numeric_limits<std::uint32_t>::max()))
    throw Error(Status::invalid_argument, "sample_mesh_grid: more than 2^32-1 points");

  // Unit normals in the mesh's winding (the frame's relabelling may flip orientation).
  const auto face_normal = [&](std::size_t f) -> Eigen::Matrix<S, 3, 1> {
    const Eigen::Vector3d a = mesh.corner(f, 0).template cast<double>();
    const Eigen::Vector3d n = (mesh.corner(f, 1).template cast<double>() - a)
                                  .cross(mesh.corner(f, 2).template cast<double>() - a);
    const double len = n.norm();
    return (len > 0.0 ? Eigen::Vector3d(n / len) : Eigen::Vector3d::Zero()).template cast<S>();
  };

  // The survivors go straight into the output (sized from the estimate, grown if the estimate
  // falls short, trimmed at the end): no per-point temporaries beyond the merger's.
  Cloud<S> out;
  Eigen::Index capacity = static_cast<Eigen::Index>(estimate) + 16;
  out.points.resize(3, capacity);
  out.normals.resize(3, capacity);
  Eigen::Index k = 0;
  const auto append = [&](const Eigen::Vector3d& p, const Eigen::Matrix<S, 3, 1>& n) {
    if (k == capacity) {
      capacity += capacity / 2 + 16;
      out.points.conservativeResize(3, capacity);
      out.normals.conservativeResize(3, capacity);
    }
    out.points.col(k) = p.template cast<S>();
    out.normals.col(k) = n;
    ++k;
  };
  if (options.merge_fraction > 0.0) {
    Eigen::Vector3d lo = mesh.vertices.col(0).template cast<double>(), hi = lo;
    for (Eigen::Index v = 1; v < mesh.vertices.cols(); ++v) {
      lo = lo.cwiseMin(mesh.vertices.col(v).template cast<double>());
      hi = hi.cwiseMax(mesh.vertices.col(v).template cast<double>());
    }
    // Cells of edge 2d hold a few lattice points each and neighbouring points share cells, so
    // the table stays small and hot in cache (cells of edge 2·radius would each hold a single
    // point and every query would miss). A surface meets about 1.5·area/h² cells of edge h.
    const double h = 2.0 * dd;
    detail::PointMerger merger(lo, hi, options.merge_fraction * dd, h,
                               static_cast<std::size_t>(estimate) + 16,
                               static_cast<std::size_t>(2.0 * area / (h * h)) + 16);
    for (std::size_t f = 0; f < faces; ++f) {
      detail::GridFrame frame;
      if (!frame_of(f, frame)) continue;
      const Eigen::Matrix<S, 3, 1> n = face_normal(f);
      detail::for_each_grid_point(frame, dd, [&](const Eigen::Vector3d& p) {
        if (merger.insert(p)) append(p, n);
      });
    }
  } else {
    for (std::size_t f = 0; f < faces; ++f) {
      detail::GridFrame frame;
      if (!frame_of(f, frame)) continue;
      const Eigen::Matrix<S, 3, 1> n = face_normal(f);
      detail::for_each_grid_point(frame, dd, [&](const Eigen::Vector3d& p) { append(p, n); });
    }
  }
  out.points.conservativeResize(3, k);
  out.normals.conservativeResize(3, k);
  return out;
}

/// Draws `count` points uniformly over the surface of `mesh` (faces chosen with probability
/// proportional to their area, then a uniform point inside the face by the square-root
/// barycentric map p = (1−√r1)·a + √r1·(1−r2)·b + √r1·r2·c). Each point carries the unit
/// normal of its face. Reproducible: the same mesh, count and seed give the same cloud on every
/// platform (std::mt19937_64 with cadfit's own mapping to [0, 1), not the standard library's
/// distributions).
///
/// Throws `Error`: invalid_argument / non_finite_input for a malformed mesh, empty_input for a
/// mesh without faces, degenerate_input when the total area is zero, invalid_argument for
/// 2^32−1 or more faces. Complexity O(F + count): the face is drawn from a Walker/Vose alias
/// table (one draw per point: its integer part picks a face, its fraction face or alias).
/// Thread safety: pure function.
template <std::floating_point S>
[[nodiscard]] Cloud<S> sample_mesh_random(const TriangleMesh<S>& mesh, std::size_t count,
                                          std::uint64_t seed) {
  mesh.validate("sample_mesh_random: mesh");
  if (mesh.empty()) throw Error(Status::empty_input, "sample_mesh_random: mesh has no triangles");
  const std::size_t faces = mesh.triangle_count();
  if (faces >= std::numeric_limits<std::uint32_t>::max())
    throw Error(Status::invalid_argument, "sample_mesh_random: more than 2^32-2 triangles");
  // Walker/Vose alias table: face f is drawn with probability (prob[f] + Σ_{g: alias[g]=f}
  // (1 − prob[g])) / F = area_f / total, in O(1) per draw.
  std::vector<double> prob(faces);
  std::vector<std::uint32_t> alias(faces, std::numeric_limits<std::uint32_t>::max());
  double total = 0.0;
  std::size_t last_positive = 0;
  for (std::size_t f = 0; f < faces; ++f) {
    const Eigen::Vector3d a = mesh.corner(f, 0).template cast<double>();
    prob[f] = 0.5 * (mesh.corner(f, 1).template cast<double>() - a)
                        .cross(mesh.corner(f, 2).template cast<double>() - a)
                        .norm();
    total += prob[f];
    if (prob[f] > 0.0) last_positive = f;
  }
  if (!(total > 0.0))
    throw Error(Status::degenerate_input, "sample_mesh_random: mesh has zero surface area");
  {
    const double scale = static_cast<double>(faces) / total;
    std::vector<std::uint32_t> small, large;
    for (std::size_t f = 0; f < faces; ++f) {
      prob[f] *= scale;
      (prob[f] < 1.0 ? small : large).push_back(static_cast<std::uint32_t>(f));
    }
    while (!small.empty() && !large.empty()) {
      const std::uint32_t s = small.back(), l = large.back();
      small.pop_back();
      alias[s] = l;
      prob[l] -= 1.0 - prob[s];
      if (prob[l] < 1.0) {
        large.pop_back();
        small.push_back(l);
      }
    }
    // What is left holds probability 1 up to rounding; a zero-area face (prob 0 throughout)
    // always defers to a face with area.
    for (std::size_t f = 0; f < faces; ++f) {
      if (alias[f] != std::numeric_limits<std::uint32_t>::max()) continue;
      alias[f] = static_cast<std::uint32_t>(last_positive);
      if (prob[f] > 0.0) prob[f] = 1.0;
    }
  }

  std::mt19937_64 rng(seed);
  Cloud<S> out;
  const auto n = static_cast<Eigen::Index>(count);
  out.points.resize(3, n);
  out.normals.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    const double u = detail::uniform01(rng) * static_cast<double>(faces);
    std::size_t f = std::min(static_cast<std::size_t>(u), faces - 1);
    if (!(u - static_cast<double>(f) < prob[f])) f = alias[f];
    const Eigen::Vector3d a = mesh.corner(f, 0).template cast<double>();
    const Eigen::Vector3d b = mesh.corner(f, 1).template cast<double>();
    const Eigen::Vector3d c = mesh.corner(f, 2).template cast<double>();
    const double s1 = std::sqrt(detail::uniform01(rng));
    const double r2 = detail::uniform01(rng);
    const Eigen::Vector3d p = (1.0 - s1) * a + s1 * (1.0 - r2) * b + s1 * r2 * c;
    out.points.col(i) = p.template cast<S>();
    out.normals.col(i) = (b - a).cross(c - a).normalized().template cast<S>();
  }
  return out;
}

/// The typical point spacing of a scan: the median over points of the distance to the nearest
/// *distinct* other point (a kd-tree over all points; the median over at most `max_samples`
/// query points taken at a fixed stride, so the result is deterministic). Exact duplicates are
/// looked past (real scans repeat points: PCL's room_scan1 has 112,586 points, 56,159
/// distinct); a query point with more than 15 copies of itself is left out of the median. For
/// an even number of queries the mean of the two middle values is returned.
///
/// Throws `Error`: too_few_points for fewer than 2 points, degenerate_input when no sampled
/// point has a distinct neighbour (all points coincide), non_finite_input for NaN/Inf,
/// invalid_argument for max_samples = 0. Complexity O(N log N). Thread safety: pure function.
/// The overload on a `KdTree` reuses an index the caller already has (same result).
template <std::floating_point S>
[[nodiscard]] double scan_spacing(const KdTree<S>& tree, std::size_t max_samples = 20000) {
  const std::size_t n = tree.size();
  if (n < 2) throw Error(Status::too_few_points, "scan_spacing: the cloud needs at least 2 points");
  if (max_samples == 0)
    throw Error(Status::invalid_argument, "scan_spacing: max_samples must be positive");
  const std::size_t m = std::min(n, max_samples);
  std::vector<double> nn;
  nn.reserve(m);
  constexpr std::size_t k = 16;
  Neighbor<S> found[k];
  for (std::size_t q = 0; q < m; ++q) {
    const std::size_t i = static_cast<std::size_t>((static_cast<unsigned long long>(q) * n) / m);
    const std::size_t got = tree.knn(tree.point(i), k, found);
    // Ascending: the query point itself and its exact copies come first (distance 0).
    for (std::size_t j = 0; j < got; ++j) {
      if (found[j].squared_distance > S(0)) {
        nn.push_back(std::sqrt(static_cast<double>(found[j].squared_distance)));
        break;
      }
    }
  }
  if (nn.empty())
    throw Error(Status::degenerate_input,
                "scan_spacing: the cloud's points all coincide (fewer than 2 distinct points)");
  std::sort(nn.begin(), nn.end());
  const std::size_t c = nn.size();
  return (c % 2 == 1) ? nn[c / 2] : 0.5 * (nn[c / 2 - 1] + nn[c / 2]);
}

/// `scan_spacing` of a cloud (builds the kd-tree; see the overload above for the contract).
template <PointCloud C>
[[nodiscard]] double scan_spacing(const C& cloud, std::size_t max_samples = 20000) {
  if (point_count(cloud) < 2)
    throw Error(Status::too_few_points, "scan_spacing: the cloud needs at least 2 points");
  return scan_spacing(KdTree<cloud_scalar_t<C>>(cloud), max_samples);
}

/// A grid spacing for sampling a model to compare with `cloud`: `factor`·`scan_spacing(cloud)`,
/// by default 0.8 ("slightly denser than the scan"). Throws as `scan_spacing`, and
/// invalid_argument for a factor that is not positive and finite.
template <PointCloud C>
[[nodiscard]] double spacing_for_scan(const C& cloud, double factor = 0.8) {
  if (!(factor > 0.0) || !std::isfinite(factor))
    throw Error(Status::invalid_argument, "spacing_for_scan: factor must be positive and finite");
  return factor * scan_spacing(cloud);
}

}  // namespace cadfit
