#pragma once
/// \file
/// Planar patches of an unorganised scan and the ground plane — the first stage of semantic
/// mapping with CAD models (Günther et al., "Matching CAD Object Models in Semantic Mapping";
/// Nüchter & Hertzberg, "Towards semantic maps for mobile robots", RAS 2008): planes become
/// furniture hypotheses through the rules of `scene/rules.hpp`.
///
/// Method: PCA normals over k neighbours (Hoppe 1992), then region growing over normal and
/// distance continuity (Rabbani et al., "Segmentation of point clouds using smoothness
/// constraint", 2006), seeded in order of increasing surface variation. Region growing is used
/// rather than iterated RANSAC because (1) it is deterministic without a random generator or a
/// fixed iteration count, (2) it separates coplanar but disconnected surfaces (two desks at the
/// same height) by construction, where RANSAC needs a connectivity pass afterwards, and (3) its
/// cost is one k-NN pass plus O(N·k) growing, independent of the number of planes.
///
/// Frames and units: everything in the cloud's frame and units (metres for the default
/// thresholds); `up` is a cloud axis (x, y or z, default z); heights are signed distances above
/// the detected ground plane.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numbers>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Eigenvalues>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/scene/detail/local_geometry.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// A coordinate axis of the cloud's frame.
enum class Axis { x, y, z };

/// The unit vector of an axis.
[[nodiscard]] inline Eigen::Vector3d axis_vector(Axis a) {
  return a == Axis::x   ? Eigen::Vector3d::UnitX()
         : a == Axis::y ? Eigen::Vector3d::UnitY()
                        : Eigen::Vector3d::UnitZ();
}

/// How a plane lies relative to the up axis.
enum class PlaneOrientation {
  horizontal,  ///< normal within the tolerance of ±up
  vertical,    ///< normal within the tolerance of perpendicular to up
  other        ///< anything between
};

/// "horizontal", "vertical" or "other".
[[nodiscard]] inline std::string_view to_string(PlaneOrientation o) {
  return o == PlaneOrientation::horizontal ? "horizontal"
         : o == PlaneOrientation::vertical ? "vertical"
                                           : "other";
}

/// An oriented rectangle lying in a plane: `centre ± extents(0)/2·major_axis ±
/// extents(1)/2·minor_axis`. `major_axis` and `minor_axis` are orthonormal and span the plane;
/// `extents(0) ≥ extents(1)` is not guaranteed (the axes come from PCA of the occupied area, the
/// extents from the points).
struct PlaneRectangle {
  Eigen::Vector3d centre = Eigen::Vector3d::Zero();  ///< in the plane, scan frame
  Eigen::Vector3d major_axis =
      Eigen::Vector3d::UnitX();  ///< largest-variance direction of the patch
  Eigen::Vector3d minor_axis = Eigen::Vector3d::UnitY();  ///< normal × major_axis
  Eigen::Vector2d extents = Eigen::Vector2d::Zero();      ///< full side lengths along major, minor

  /// The four corners, counter-clockwise about normal = major × minor.
  [[nodiscard]] std::array<Eigen::Vector3d, 4> corners() const {
    const Eigen::Vector3d a = 0.5 * extents(0) * major_axis, b = 0.5 * extents(1) * minor_axis;
    return {centre - a - b, centre + a - b, centre + a + b, centre - a + b};
  }
};

/// One planar patch of a cloud.
struct Plane {
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  ///< unit; points satisfy normal·x ≈ offset
  double offset = 0.0;                                ///< normal·x on the plane
  std::vector<std::uint32_t> inliers;                 ///< indices into the cloud, ascending
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();  ///< mean of the inliers
  PlaneRectangle rectangle;                            ///< PCA-oriented bounding rectangle
  double area = 0.0;  ///< occupied area: cells of the in-plane grid holding a point × cell²
  double rms = 0.0;   ///< RMS distance of the inliers to the plane
  PlaneOrientation orientation = PlaneOrientation::other;  ///< from the normal and the up axis
  double height = 0.0;      ///< of the rectangle centre above the ground plane
  double height_min = 0.0;  ///< lowest inlier above the ground plane
  double height_max = 0.0;  ///< highest inlier above the ground plane

  /// Signed distance of `p` to the plane (positive on the side the normal points to).
  [[nodiscard]] double distance(const Eigen::Vector3d& p) const { return normal.dot(p) - offset; }
};

/// Options of `extract_planes` (lengths in cloud units, metres for the defaults).
struct PlaneExtractionOptions {
  Axis up = Axis::z;          ///< the cloud's up axis
  int normal_neighbors = 20;  ///< k of the PCA normals and of region growing's neighbourhood (≥ 3)
  double max_normal_angle_deg =
      25.0;  ///< a point joins when its normal is within this of the region's
  double max_plane_distance = 0.02;  ///< ... and it lies within this of the region's current plane
  double max_neighbor_distance =
      0.2;  ///< ... and it is a k-neighbour within this distance of a member
  double max_seed_curvature = 0.1;  ///< seeds only where λ₀/(λ₀+λ₁+λ₂) is below this
  std::size_t min_points = 40;      ///< smaller regions are dropped (their points stay unlabelled)
  double min_area = 0.0;            ///< planes with a smaller occupied area are dropped
  double area_cell = 0.05;          ///< cell side of the in-plane occupancy grid (area, axes)
  /// Morphological closing radius of the occupancy grid, in cells: bridges gaps up to
  /// 2·area_closing_cells cells wide (the spacing of scan lines on surfaces seen at grazing
  /// angles).
  int area_closing_cells = 2;
  double orientation_tolerance_deg = 10.0;  ///< horizontal / vertical classification tolerance
  double ground_max_height =
      0.3;  ///< ground candidates: horizontal planes at most this above the lowest one
  /// Sensor noise model: the range error of a point at distance r from `sensor` has standard
  /// deviation σ(r) = range_noise_per_m2·r² (structured-light and time-of-flight RGB-D cameras:
  /// the depth step and noise grow with the square of the depth; Khoshelham & Elberink,
  /// "Accuracy and resolution of Kinect depth data", Sensors 2012, measure σ ≈ 1.4e-3·z² m for
  /// the Kinect v1 and a quantisation step of ≈ 2.9e-3·z²). 0 (the default) is a laser
  /// scanner's fixed error: every threshold stays as set. When positive, region growing accepts
  /// a point within max(max_plane_distance, noise_sigmas·σ(r)) of the plane.
  double range_noise_per_m2 = 0.0;
  double noise_sigmas = 3.0;  ///< thresholds are this many σ(r)
  /// The sensor's position in the cloud frame (range origin of the noise model); the origin
  /// when unset (the camera frame of a back-projected depth image).
  std::optional<Eigen::Vector3d> sensor;
  /// Merge coplanar fragments: two touching regions (a k-neighbour pair within
  /// max_neighbor_distance) become one when the plane fitted to their union has an RMS distance
  /// of at most max(merge_rms, noise_sigmas/2·σ(r̄)) (r̄: range of the union's centroid) and,
  /// without a noise model, its normal is within max_normal_angle_deg of both fragments'
  /// (with one, a quantisation slab's own normal is the viewing ray, not the surface's, so only
  /// the union's RMS decides). This joins the slabs that
  /// depth quantisation cuts out of one surface (each slab alone looks like a plane facing the
  /// camera) and the pieces region growing leaves at creases and gaps. Fragments are merged
  /// before `min_points` is applied, so small slabs count.
  bool merge_coplanar = true;
  double merge_rms = 0.006;  ///< RMS floor of the merge test (cloud units)
  /// Vertical planes get normals pointing towards this point; by default towards the centroid of
  /// the cloud (inside a room, so that wall normals face the room). Non-vertical planes always
  /// get normals with a non-negative up component.
  std::optional<Eigen::Vector3d> viewpoint;
};

/// The result of `extract_planes`.
struct PlaneSegmentation {
  /// Planes, most inliers first (ties: lower first inlier index).
  std::vector<Plane> planes;
  /// Index of the ground plane in `planes` (the largest-area horizontal plane among those at most
  /// `ground_max_height` above the lowest horizontal plane); empty when there is no horizontal
  /// plane, and then heights are the plain up coordinate.
  std::optional<std::size_t> ground;
  Eigen::Vector3d up = Eigen::Vector3d::UnitZ();  ///< unit up vector of the cloud frame
  /// Per point: index into `planes`, or −1 for points in no plane.
  std::vector<std::int32_t> labels;
};

namespace detail::scene {

/// Orthonormal in-plane basis (u, v) with u × v = n, deterministic in n.
inline std::pair<Eigen::Vector3d, Eigen::Vector3d> plane_basis(const Eigen::Vector3d& n) {
  Eigen::Index least = 0;
  n.cwiseAbs().minCoeff(&least);
  const Eigen::Vector3d e = Eigen::Vector3d::Unit(least);
  const Eigen::Vector3d u = n.cross(e).normalized();
  return {u, n.cross(u)};
}

/// Binary dilation (`dilate`) or erosion of an na × nb row-major bitmap by a (2r+1)² square,
/// separably (rows, then columns) with running counts: O(na·nb). Outside the bitmap counts as
/// empty for both.
inline std::vector<std::uint8_t> square_filter(const std::vector<std::uint8_t>& in,
                                               std::ptrdiff_t na, std::ptrdiff_t nb, int r,
                                               bool dilate) {
  const std::ptrdiff_t full = 2 * r + 1;
  auto pass = [&](const std::vector<std::uint8_t>& src, bool along_b) {
    std::vector<std::uint8_t> dst(src.size(), 0);
    const std::ptrdiff_t lines = along_b ? na : nb, len = along_b ? nb : na;
    for (std::ptrdiff_t l = 0; l < lines; ++l) {
      auto at = [&](std::ptrdiff_t k) -> std::uint8_t {
        if (k < 0 || k >= len) return 0;
        return src[static_cast<std::size_t>(along_b ? l * nb + k : k * nb + l)];
      };
      std::ptrdiff_t count = 0;
      for (std::ptrdiff_t k = -r; k < r; ++k) count += at(k);
      for (std::ptrdiff_t k = 0; k < len; ++k) {
        count += at(k + r);
        const bool on = dilate ? count > 0 : count == full;
        dst[static_cast<std::size_t>(along_b ? l * nb + k : k * nb + l)] = on ? 1 : 0;
        count -= at(k - r);
      }
    }
    return dst;
  };
  return pass(pass(in, true), false);
}

/// Makes the largest-magnitude component of `v` positive (a deterministic sign).
inline Eigen::Vector3d canonical_sign(const Eigen::Vector3d& v) {
  Eigen::Index largest = 0;
  v.cwiseAbs().maxCoeff(&largest);
  return v(largest) < 0.0 ? Eigen::Vector3d(-v) : v;
}

/// Moments of a point set about a fixed reference: n, Σ(p − ref), Σ(p − ref)(p − ref)ᵀ.
struct Moments {
  double n = 0.0;
  Eigen::Vector3d s1 = Eigen::Vector3d::Zero();
  Eigen::Matrix3d s2 = Eigen::Matrix3d::Zero();
  void add(const Moments& o) {
    n += o.n;
    s1 += o.s1;
    s2 += o.s2;
  }
  /// Least-squares plane: (unit normal, RMS distance, centroid offset from ref).
  [[nodiscard]] std::pair<Eigen::Vector3d, double> plane() const {
    const Eigen::Vector3d mean = s1 / n;
    const Eigen::Matrix3d cov = s2 / n - mean * mean.transpose();
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    return {eig.eigenvectors().col(0).normalized(), std::sqrt(std::max(0.0, eig.eigenvalues()(0)))};
  }
};

/// Greedy merge of touching coplanar regions (see `PlaneExtractionOptions::merge_coplanar`):
/// region pairs joined by a k-neighbour pair closer than √nb_sq are tried in order of the RMS
/// of their union plane, smallest first, and merged while that RMS is at most `rms_limit(union
/// centroid)` and the union's normal is within acos(cos_angle) of both regions' planes;
/// passes repeat until nothing merges (union-find over region ids). `label` maps points to
/// region ids (other values: no region). Deterministic. O(passes · pairs + N k).
template <class Matrix, class RmsLimit>
std::vector<std::vector<std::uint32_t>> merge_coplanar_regions(
    const Matrix& P, const LocalGeometry& g, const std::vector<std::int32_t>& label,
    std::vector<std::vector<std::uint32_t>> regions, double nb_sq, double cos_angle,
    RmsLimit rms_limit) {
  const std::size_t R = regions.size();
  if (R < 2) return regions;
  const Eigen::Vector3d ref = P.col(regions.front().front());
  std::vector<Moments> mom(R);
  for (std::size_t r = 0; r < R; ++r)
    for (const auto i : regions[r]) {
      const Eigen::Vector3d d = Eigen::Vector3d(P.col(i)) - ref;
      mom[r].n += 1.0;
      mom[r].s1 += d;
      mom[r].s2.noalias() += d * d.transpose();
    }
  std::vector<std::uint64_t> edges;
  for (std::size_t r = 0; r < R; ++r)
    for (const auto i : regions[r])
      for (std::size_t q = 0; q < g.k; ++q) {
        const std::uint32_t j = g.neighbors[i * g.k + q];
        const std::int32_t lj = label[j];
        if (lj < 0 || static_cast<std::size_t>(lj) <= r) continue;
        if ((Eigen::Vector3d(P.col(j)) - Eigen::Vector3d(P.col(i))).squaredNorm() > nb_sq) continue;
        edges.push_back((static_cast<std::uint64_t>(r) << 32) | static_cast<std::uint32_t>(lj));
      }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  std::vector<std::size_t> parent(R);
  for (std::size_t r = 0; r < R; ++r) parent[r] = r;
  auto find = [&](std::size_t x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  // Plane normal of each root, for the angle test.
  std::vector<Eigen::Vector3d> normal(R);
  for (std::size_t r = 0; r < R; ++r) normal[r] = mom[r].plane().first;
  for (bool merged = true; merged;) {
    merged = false;
    std::vector<std::pair<double, std::uint64_t>> cand;
    for (const auto e : edges) {
      const std::size_t a = find(e >> 32), b = find(e & 0xffffffffu);
      if (a == b) continue;
      Moments u = mom[a];
      u.add(mom[b]);
      const auto [n, rms] = u.plane();
      const Eigen::Vector3d c = ref + u.s1 / u.n;
      if (rms <= rms_limit(c) && std::abs(n.dot(normal[a])) >= cos_angle &&
          std::abs(n.dot(normal[b])) >= cos_angle)
        cand.emplace_back(rms, e);
    }
    std::sort(cand.begin(), cand.end());
    for (const auto& [rms0, e] : cand) {
      const std::size_t a = find(e >> 32), b = find(e & 0xffffffffu);
      if (a == b) continue;
      Moments u = mom[a];
      u.add(mom[b]);
      const auto [n, rms] = u.plane();
      const Eigen::Vector3d c = ref + u.s1 / u.n;
      if (!(rms <= rms_limit(c) && std::abs(n.dot(normal[a])) >= cos_angle &&
            std::abs(n.dot(normal[b])) >= cos_angle))
        continue;
      const std::size_t keep = std::min(a, b), gone = std::max(a, b);
      parent[gone] = keep;
      mom[keep] = u;
      normal[keep] = n;
      merged = true;
    }
  }
  std::vector<std::vector<std::uint32_t>> out;
  std::vector<std::int64_t> slot(R, -1);
  for (std::size_t r = 0; r < R; ++r) {
    const std::size_t root = find(r);
    if (slot[root] < 0) {
      slot[root] = static_cast<std::int64_t>(out.size());
      out.emplace_back();
    }
    auto& dst = out[static_cast<std::size_t>(slot[root])];
    dst.insert(dst.end(), regions[r].begin(), regions[r].end());
  }
  for (auto& r : out) std::sort(r.begin(), r.end());
  return out;
}

}  // namespace detail::scene

/// Fits a plane to the points `indices` of `cloud` and describes the patch: least-squares plane
/// (PCA), RMS, occupied area from an in-plane grid of `cell` × `cell` cells (after a
/// morphological closing by a square of `closing_cells` cells, which fills the gaps between scan
/// lines without growing a convex outline; the grid is aligned with the points' principal axes
/// and centred on their extent), and the bounding
/// rectangle whose axes are the principal axes of the occupied cells' centres. Using the cells
/// rather than the points makes the axes independent of the scan density, which on laser scans
/// falls with range and would bias a point PCA towards the scanner (the source of the 3–9°
/// errors reported for point PCA in Günther et al., Table I). The normal's sign: non-negative
/// component along `up` unless the plane is vertical (within `tolerance_deg`), then towards
/// `towards`. Heights are left 0 (see `extract_planes`). Throws `Error(too_few_points)` for
/// fewer than 3 indices and `Error(invalid_argument)` for cell ≤ 0, closing_cells < 0 or a
/// patch spanning more than 6.7e7 cells. O(n log n + cells) in the indices.
template <PointCloud C>
[[nodiscard]] Plane describe_plane(const C& cloud, std::span<const std::uint32_t> indices,
                                   const Eigen::Vector3d& up, double cell = 0.05,
                                   int closing_cells = 2, double tolerance_deg = 10.0,
                                   const Eigen::Vector3d& towards = Eigen::Vector3d::Zero()) {
  if (indices.size() < 3)
    throw Error(Status::too_few_points, "describe_plane: fewer than 3 points");
  if (!(cell > 0.0) || closing_cells < 0)
    throw Error(Status::invalid_argument,
                "describe_plane: cell must be positive and closing_cells non-negative");
  auto pt = [&](std::uint32_t i) -> Eigen::Vector3d {
    return point_at(cloud, i).template cast<double>();
  };
  Plane plane;
  plane.inliers.assign(indices.begin(), indices.end());
  std::sort(plane.inliers.begin(), plane.inliers.end());
  const Eigen::Vector3d ref = pt(plane.inliers.front());
  Eigen::Vector3d sum = Eigen::Vector3d::Zero();
  for (const auto i : plane.inliers) sum += pt(i) - ref;
  const double n = static_cast<double>(plane.inliers.size());
  const Eigen::Vector3d mean = sum / n;
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto i : plane.inliers) {
    const Eigen::Vector3d d = pt(i) - ref - mean;
    cov.noalias() += d * d.transpose();
  }
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov / n);
  Eigen::Vector3d normal = eig.eigenvectors().col(0).normalized();
  plane.centroid = ref + mean;
  plane.rms = std::sqrt(std::max(0.0, eig.eigenvalues()(0)));
  const double up_dot = normal.dot(up);
  const double tol = tolerance_deg * std::numbers::pi / 180.0;
  if (std::abs(up_dot) >= std::cos(tol))
    plane.orientation = PlaneOrientation::horizontal;
  else if (std::abs(up_dot) <= std::sin(tol))
    plane.orientation = PlaneOrientation::vertical;
  else
    plane.orientation = PlaneOrientation::other;
  if (plane.orientation == PlaneOrientation::vertical) {
    const double side = normal.dot(towards - plane.centroid);
    if (side < 0.0 || (side == 0.0 && detail::scene::canonical_sign(normal) != normal))
      normal = -normal;
  } else if (up_dot < 0.0) {
    normal = -normal;
  }
  plane.normal = normal;
  plane.offset = normal.dot(plane.centroid);

  // Occupancy grid in the plane (a dense bitmap), aligned with the principal axes of the points
  // and centred on their extent, so that it is intrinsic to the patch (the same for a rotated
  // cloud) and a rectangle's sides fall on cell boundaries; closed morphologically to bridge the
  // gaps between scan lines. Cells are counted in a fixed order, so the result does not depend
  // on the order of the indices.
  const auto [u0, v0] = detail::scene::plane_basis(normal);
  double puu = 0, pvv = 0, puv = 0;
  for (const auto i : plane.inliers) {
    const Eigen::Vector3d d = pt(i) - plane.centroid;
    const double a = d.dot(u0), b = d.dot(v0);
    puu += a * a;
    pvv += b * b;
    puv += a * b;
  }
  const double theta_points = 0.5 * std::atan2(2.0 * puv, puu - pvv);
  const Eigen::Vector3d u = std::cos(theta_points) * u0 + std::sin(theta_points) * v0;
  const Eigen::Vector3d v = normal.cross(u);
  double amin = std::numeric_limits<double>::infinity(), amax = -amin, bmin = amin, bmax = -amin;
  for (const auto i : plane.inliers) {
    const Eigen::Vector3d d = pt(i) - plane.centroid;
    amin = std::min(amin, d.dot(u));
    amax = std::max(amax, d.dot(u));
    bmin = std::min(bmin, d.dot(v));
    bmax = std::max(bmax, d.dot(v));
  }
  const int r = closing_cells;
  const double span_a = std::max(1.0, std::ceil((amax - amin) / cell)),
               span_b = std::max(1.0, std::ceil((bmax - bmin) / cell));
  if (!(span_a * span_b <= 6.7e7))
    throw Error(Status::invalid_argument,
                "describe_plane: the patch spans more than 6.7e7 grid cells; use a larger cell");
  const double a0 = 0.5 * (amin + amax) - 0.5 * span_a * cell,
               b0 = 0.5 * (bmin + bmax) - 0.5 * span_b * cell;
  const auto na = static_cast<std::ptrdiff_t>(span_a) + 2 * r,
             nb = static_cast<std::ptrdiff_t>(span_b) + 2 * r;
  std::vector<std::uint8_t> grid(static_cast<std::size_t>(na * nb), 0);
  for (const auto i : plane.inliers) {
    const Eigen::Vector3d d = pt(i) - plane.centroid;
    const auto a =
        std::clamp<std::ptrdiff_t>(static_cast<std::ptrdiff_t>(std::floor((d.dot(u) - a0) / cell)),
                                   0, na - 2 * r - 1) +
        r;
    const auto b =
        std::clamp<std::ptrdiff_t>(static_cast<std::ptrdiff_t>(std::floor((d.dot(v) - b0) / cell)),
                                   0, nb - 2 * r - 1) +
        r;
    grid[static_cast<std::size_t>(a * nb + b)] = 1;
  }
  if (r > 0) {
    grid = detail::scene::square_filter(grid, na, nb, r, true);   // dilation
    grid = detail::scene::square_filter(grid, na, nb, r, false);  // erosion
  }
  double m = 0, ma = 0, mb = 0;
  for (std::ptrdiff_t a = 0; a < na; ++a)
    for (std::ptrdiff_t b = 0; b < nb; ++b)
      if (grid[static_cast<std::size_t>(a * nb + b)]) {
        m += 1;
        ma += static_cast<double>(a);
        mb += static_cast<double>(b);
      }
  plane.area = m * cell * cell;
  ma /= m;
  mb /= m;
  double saa = 0, sbb = 0, sab = 0;
  for (std::ptrdiff_t a = 0; a < na; ++a)
    for (std::ptrdiff_t b = 0; b < nb; ++b)
      if (grid[static_cast<std::size_t>(a * nb + b)]) {
        const double x = static_cast<double>(a) - ma, y = static_cast<double>(b) - mb;
        saa += x * x;
        sbb += y * y;
        sab += x * y;
      }
  const double theta = 0.5 * std::atan2(2.0 * sab, saa - sbb);
  const Eigen::Vector3d major =
      detail::scene::canonical_sign(std::cos(theta) * u + std::sin(theta) * v);
  const Eigen::Vector3d minor = normal.cross(major);
  double lo0 = std::numeric_limits<double>::infinity(), hi0 = -lo0, lo1 = lo0, hi1 = -lo0;
  for (const auto i : plane.inliers) {
    const Eigen::Vector3d d = pt(i) - plane.centroid;
    lo0 = std::min(lo0, d.dot(major));
    hi0 = std::max(hi0, d.dot(major));
    lo1 = std::min(lo1, d.dot(minor));
    hi1 = std::max(hi1, d.dot(minor));
  }
  plane.rectangle.major_axis = major;
  plane.rectangle.minor_axis = minor;
  plane.rectangle.extents = {hi0 - lo0, hi1 - lo1};
  plane.rectangle.centre = plane.centroid + 0.5 * (lo0 + hi0) * major + 0.5 * (lo1 + hi1) * minor;
  return plane;
}

/// Finds the ground (see `PlaneSegmentation::ground`) and fills every plane's `height`,
/// `height_min` and `height_max` above it (signed distances to the ground plane, whose normal
/// points up); without a ground plane, heights are up·x. O(total inliers).
template <PointCloud C>
void assign_heights(const C& cloud, PlaneSegmentation& seg, double ground_max_height) {
  seg.ground.reset();
  double lowest = std::numeric_limits<double>::infinity();
  for (const Plane& p : seg.planes)
    if (p.orientation == PlaneOrientation::horizontal)
      lowest = std::min(lowest, seg.up.dot(p.centroid));
  for (std::size_t i = 0; i < seg.planes.size(); ++i) {
    const Plane& p = seg.planes[i];
    if (p.orientation != PlaneOrientation::horizontal ||
        seg.up.dot(p.centroid) > lowest + ground_max_height)
      continue;
    if (!seg.ground || p.area > seg.planes[*seg.ground].area) seg.ground = i;
  }
  Eigen::Vector3d n = seg.up;
  double d = 0.0;
  if (seg.ground) {
    n = seg.planes[*seg.ground].normal;
    d = seg.planes[*seg.ground].offset;
  }
  for (Plane& p : seg.planes) {
    p.height = n.dot(p.rectangle.centre) - d;
    p.height_min = std::numeric_limits<double>::infinity();
    p.height_max = -p.height_min;
    for (const auto i : p.inliers) {
      const double h = n.dot(point_at(cloud, i).template cast<double>()) - d;
      p.height_min = std::min(p.height_min, h);
      p.height_max = std::max(p.height_max, h);
    }
  }
}

/// Extracts the planar patches of `cloud` by region growing (see the file comment), describes
/// each (`describe_plane`), detects the ground and measures heights from it.
///
/// Growing: seeds are taken in order of increasing curvature (ties: lower index); a k-neighbour
/// j of a member joins when it is free, within `max_neighbor_distance` of that member, its normal
/// is within `max_normal_angle_deg` of the region's normal (either sign) and it lies within
/// `max_plane_distance` of the region's plane, refitted each time the region grows by half.
/// Regions under `min_points` are dropped and their points are not reused.
///
/// Deterministic: the result depends only on the cloud and the options (not on the thread
/// count). Throws what `KdTree` throws (empty or non-finite cloud) and `Error(invalid_argument)`
/// for normal_neighbors < 3 or non-positive thresholds. Cost O(N k log N) for the normals plus
/// O(N k) growing. Thread safety: reads `cloud` only.
template <PointCloud C>
[[nodiscard]] PlaneSegmentation extract_planes(const C& cloud,
                                               const PlaneExtractionOptions& options = {}) {
  const PlaneExtractionOptions& o = options;
  if (o.normal_neighbors < 3)
    throw Error(Status::invalid_argument, "extract_planes: normal_neighbors must be at least 3");
  if (!(o.max_normal_angle_deg > 0 && o.max_plane_distance > 0 && o.max_neighbor_distance > 0 &&
        o.area_cell > 0 && o.area_closing_cells >= 0 && o.orientation_tolerance_deg > 0 &&
        o.range_noise_per_m2 >= 0 && std::isfinite(o.range_noise_per_m2) && o.noise_sigmas > 0 &&
        o.merge_rms >= 0 && o.orientation_tolerance_deg < 45 && o.ground_max_height >= 0))
    throw Error(Status::invalid_argument,
                "extract_planes: angles, distances and the area cell must be positive (orientation "
                "tolerance < 45°)");
  const KdTree<double> tree(cloud);
  const std::size_t n = tree.size();
  const detail::scene::LocalGeometry g =
      detail::scene::local_geometry(tree, static_cast<std::size_t>(o.normal_neighbors));

  std::vector<std::uint32_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = static_cast<std::uint32_t>(i);
  std::stable_sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return g.curvature[a] < g.curvature[b];
  });

  constexpr std::int32_t free_point = -1, dropped = -2;
  std::vector<std::int32_t> label(n, free_point);
  std::vector<std::vector<std::uint32_t>> regions;
  std::vector<std::uint32_t> members;
  const double cos_angle = std::cos(o.max_normal_angle_deg * std::numbers::pi / 180.0);
  const double nb_sq = o.max_neighbor_distance * o.max_neighbor_distance;
  const auto& P = tree.points();
  const Eigen::Vector3d sensor = o.sensor ? *o.sensor : Eigen::Vector3d::Zero();
  // σ(r) of the noise model (0 without one).
  auto sigma_at = [&](const Eigen::Vector3d& x) {
    return o.range_noise_per_m2 * (x - sensor).squaredNorm();
  };
  auto distance_limit = [&](std::uint32_t j) {
    return o.range_noise_per_m2 > 0.0
               ? std::max(o.max_plane_distance, o.noise_sigmas * sigma_at(P.col(j)))
               : o.max_plane_distance;
  };
  for (const std::uint32_t seed : order) {
    if (label[seed] != free_point || !(g.curvature[seed] <= o.max_seed_curvature)) continue;
    const auto id = static_cast<std::int32_t>(regions.size());
    const Eigen::Vector3d ref = P.col(seed);
    Eigen::Vector3d normal = g.normals[seed], centre = ref;
    Eigen::Vector3d s1 = Eigen::Vector3d::Zero();
    Eigen::Matrix3d s2 = Eigen::Matrix3d::Zero();
    members.clear();
    auto add = [&](std::uint32_t j) {
      label[j] = id;
      members.push_back(j);
      const Eigen::Vector3d d = Eigen::Vector3d(P.col(j)) - ref;
      s1 += d;
      s2.noalias() += d * d.transpose();
    };
    add(seed);
    std::size_t next_refit = 8;
    for (std::size_t head = 0; head < members.size(); ++head) {
      const std::uint32_t i = members[head];
      const Eigen::Vector3d pi = P.col(i);
      for (std::size_t q = 0; q < g.k; ++q) {
        const std::uint32_t j = g.neighbors[i * g.k + q];
        if (label[j] != free_point) continue;
        const Eigen::Vector3d pj = P.col(j);
        if ((pj - pi).squaredNorm() > nb_sq) continue;
        if (std::abs(g.normals[j].dot(normal)) < cos_angle) continue;
        if (std::abs((pj - centre).dot(normal)) > distance_limit(j)) continue;
        add(j);
      }
      if (members.size() >= next_refit) {
        const double m = static_cast<double>(members.size());
        const Eigen::Vector3d mean = s1 / m;
        const Eigen::Matrix3d cov = s2 / m - mean * mean.transpose();
        const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
        const Eigen::Vector3d fitted = eig.eigenvectors().col(0).normalized();
        if (fitted.allFinite()) {
          normal = fitted;
          centre = ref + mean;
        }
        next_refit = members.size() + members.size() / 2 + 1;
      }
    }
    if (members.size() < o.min_points && !o.merge_coplanar) {
      for (const auto j : members) label[j] = dropped;
      continue;
    }
    regions.push_back(members);
  }
  (void)dropped;
  if (o.merge_coplanar) {
    regions = detail::scene::merge_coplanar_regions(
        P, g, label, std::move(regions), nb_sq, o.range_noise_per_m2 > 0.0 ? -1.0 : cos_angle,
        [&](const Eigen::Vector3d& x) {
          return std::max(o.merge_rms, 0.5 * o.noise_sigmas * sigma_at(x));
        });
    std::erase_if(regions, [&](const auto& r) { return r.size() < o.min_points; });
  }

  PlaneSegmentation seg;
  seg.up = axis_vector(o.up);
  const Eigen::Vector3d towards = o.viewpoint ? *o.viewpoint : Eigen::Vector3d(P.rowwise().mean());
  for (const auto& r : regions) {
    Plane p = describe_plane(tree.points(), std::span<const std::uint32_t>(r), seg.up, o.area_cell,
                             o.area_closing_cells, o.orientation_tolerance_deg, towards);
    if (p.area >= o.min_area) seg.planes.push_back(std::move(p));
  }
  std::stable_sort(seg.planes.begin(), seg.planes.end(), [](const Plane& a, const Plane& b) {
    return a.inliers.size() > b.inliers.size() ||
           (a.inliers.size() == b.inliers.size() && a.inliers.front() < b.inliers.front());
  });
  seg.labels.assign(n, -1);
  for (std::size_t i = 0; i < seg.planes.size(); ++i)
    for (const auto j : seg.planes[i].inliers) seg.labels[j] = static_cast<std::int32_t>(i);
  assign_heights(tree.points(), seg, o.ground_max_height);
  return seg;
}

}  // namespace cadfit
