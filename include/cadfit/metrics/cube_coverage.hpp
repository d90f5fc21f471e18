#pragma once
/// \file
/// Cube coverage: the verification heuristic of "Matching CAD Object Models in
/// Semantic Mapping". The posed model's points are binned into cubes of edge c; a cube is
/// *present* when at least k scan points lie within δ of the cube's model points; the coverage
/// is the share of present cubes among the non-empty ones, and a fit is accepted when it
/// reaches a threshold. Unlike a mean point distance, the score barely depends on how densely
/// the model was sampled (at d or d/2 the same cubes hold points and see the same scan points).

#include <algorithm>
#include <array>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <numeric>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Settings of `cube_coverage`. Distances are in scan-frame units (metres for a metric scan);
/// the defaults are for metric scans of furniture- to cup-sized objects: 5 cm cubes leave a
/// half-seen object with empty cubes, and δ = 1 cm is about the residual of a converged fit to
/// depth-camera data, so noise does not empty a cube the model really explains. Scale both with
/// the object (the tests use 0.1–0.15 for metre-sized synthetic shapes).
struct CoverageOptions {
  double cube_edge = 0.05;  ///< c: edge of the cubes the posed model is binned into
  double support_distance =
      0.01;  ///< δ: a scan point supports a cube when it is within δ of one of its model points
  std::size_t min_support = 1;    ///< k: scan points a cube needs to be present (≥ 1)
  double accept_threshold = 0.5;  ///< a fit is accepted when coverage ≥ this, in [0, 1]
};

/// Outcome of `cube_coverage`: coverage = present / total (0 when total = 0).
struct CoverageResult {
  double coverage = 0.0;    ///< present / total, in [0, 1]; 0 when no cube holds a model point
  std::size_t present = 0;  ///< cubes with at least min_support supporting scan points
  std::size_t total = 0;    ///< cubes holding at least one model point
  bool accepted = false;    ///< coverage ≥ accept_threshold
};

/// Cube coverage of the model indexed by `model` (model frame) posed into the scan by
/// `T_scan_model` (x_scan = s·R·x_model + t).
///
/// The cubes move with the model: they tile the model frame with edge c/s from the model's
/// bounding-box minimum, which is the same as binning the transformed model points into cubes of
/// edge c aligned with the posed model, so the score does not change when scan and pose are moved
/// together. A scan point x supports every cube owning a model point y with s·|T⁻¹x − y| < δ
/// (strict), and counts once per cube.
///
/// Throws `Error`: invalid_argument for options out of range or a non-finite /
/// non-positive-scale pose, non_finite_input for a NaN/Inf scan point. An empty scan gives
/// coverage 0. Complexity O(M log M + N·(log M + r)) for r model points within δ of a scan
/// point. Thread safety: pure; the tree is only read. Threads: `parallel` (`Serial` or `OpenMP`,
/// default `OpenMP{}`) runs the radius queries over fixed blocks of scan points; each block lists
/// the cubes its points support, and the lists are counted in block order, so results do not
/// depend on the thread count or the policy.
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] CoverageResult cube_coverage(const Scan& scan, const KdTree<M>& model,
                                           const Similarity3d& T_scan_model,
                                           const CoverageOptions& options = {},
                                           const Parallel& parallel = {}) {
  if (!(options.cube_edge > 0.0) || !std::isfinite(options.cube_edge))
    throw Error(Status::invalid_argument, "cube_coverage: cube_edge must be positive and finite");
  if (!(options.support_distance > 0.0) || !std::isfinite(options.support_distance))
    throw Error(Status::invalid_argument,
                "cube_coverage: support_distance must be positive and finite");
  if (options.min_support < 1)
    throw Error(Status::invalid_argument, "cube_coverage: min_support must be at least 1");
  if (!(options.accept_threshold >= 0.0) || !(options.accept_threshold <= 1.0))
    throw Error(Status::invalid_argument, "cube_coverage: accept_threshold must lie in [0, 1]");
  const Similarity3d& T = T_scan_model;
  if (!T.rotation.allFinite() || !T.translation.allFinite() || !std::isfinite(T.scale) ||
      !(T.scale > 0.0))
    throw Error(Status::invalid_argument,
                "cube_coverage: T_scan_model must be finite with scale > 0");

  // Bin the model points (model frame, edge c/s) and number the non-empty cubes.
  const auto& P = model.points();
  const std::size_t m = model.size();
  const double edge = options.cube_edge / T.scale;
  const Eigen::Vector3d origin = P.rowwise().minCoeff().template cast<double>();
  using Key = std::array<std::int64_t, 3>;
  std::vector<Key> keys(m);
  for (std::size_t i = 0; i < m; ++i) {
    const Eigen::Vector3d q =
        (P.col(static_cast<Eigen::Index>(i)).template cast<double>() - origin) / edge;
    keys[i] = {static_cast<std::int64_t>(std::floor(q.x())),
               static_cast<std::int64_t>(std::floor(q.y())),
               static_cast<std::int64_t>(std::floor(q.z()))};
  }
  std::vector<std::uint32_t> order(m);
  std::iota(order.begin(), order.end(), std::uint32_t{0});
  std::sort(order.begin(), order.end(), [&](std::uint32_t a, std::uint32_t b) {
    return keys[a] < keys[b] || (keys[a] == keys[b] && a < b);
  });
  std::vector<std::uint32_t> cube_of(m);
  std::uint32_t cubes = 0;
  for (std::size_t k = 0; k < m; ++k) {
    if (k > 0 && keys[order[k]] != keys[order[k - 1]]) ++cubes;
    cube_of[order[k]] = cubes;
  }
  ++cubes;
  std::vector<std::uint32_t> support(cubes, 0);

  const Similarity3d T_model_scan = T.inverse();
  const M radius = static_cast<M>(options.support_distance / T.scale);
  const auto n = static_cast<std::ptrdiff_t>(point_count(scan));
  // Each block of scan points lists, point by point, the distinct cubes the point supports; the
  // lists are counted into `support` in block order afterwards (no shared writes while threaded).
  struct BlockSupport {
    std::vector<std::uint32_t> ids;
    bool finite = true;
  };
  std::vector<BlockSupport> blocks;
  BlockSupport all;
  detail::blocked_reduce(
      static_cast<int>(parallel.threads()), n, 256, blocks, all,
      [&](std::ptrdiff_t begin, std::ptrdiff_t end) {
        BlockSupport part;
        std::vector<Neighbor<M>> found;
        for (std::ptrdiff_t i = begin; i < end; ++i) {
          const Eigen::Vector3d x =
              point_at(scan, static_cast<std::size_t>(i)).template cast<double>();
          if (!x.allFinite()) {
            part.finite = false;
            continue;
          }
          model.radius((T_model_scan * x).template cast<M>(), radius, found, false);
          const auto first = static_cast<std::ptrdiff_t>(part.ids.size());
          for (const auto& nb : found) part.ids.push_back(cube_of[nb.index]);
          std::sort(part.ids.begin() + first, part.ids.end());
          part.ids.erase(std::unique(part.ids.begin() + first, part.ids.end()), part.ids.end());
        }
        return part;
      },
      [&](BlockSupport& into, const BlockSupport& from) {
        into.finite = into.finite && from.finite;
        for (const std::uint32_t id : from.ids) ++support[id];
      });
  const bool finite = all.finite;
  if (!finite) throw Error(Status::non_finite_input, "cube_coverage: scan has a non-finite point");

  CoverageResult r;
  r.total = cubes;
  r.present = static_cast<std::size_t>(std::count_if(
      support.begin(), support.end(), [&](std::uint32_t c) { return c >= options.min_support; }));
  r.coverage = static_cast<double>(r.present) / static_cast<double>(r.total);
  r.accepted = r.coverage >= options.accept_threshold;
  return r;
}

}  // namespace cadfit
