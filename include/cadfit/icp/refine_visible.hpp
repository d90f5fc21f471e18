#pragma once
/// \file
/// Visible-surface refinement of a model pose against a partial view: symmetric scale-ICP
/// between the scan and the model's camera-facing samples (`refine_visible`). Used by the RGB-D
/// pipeline (pipeline/rgbd.hpp) after the multi-start fits; it needs only a kd-tree, the
/// Umeyama estimator and a similarity, so it lives with the other ICP variants.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/search/cell_index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Settings of `refine_visible`.
struct VisibleRefineOptions {
  int max_iterations = 40;  ///< at most this many match-and-solve rounds
  /// Fraction of the visible-model → scan pairs kept (the nearest ones): the rest are model
  /// surface the scan does not see (hidden by another object, outside the eroded mask). The
  /// default keeps all: on a partial view every visible sample must find scan support, which is
  /// what pins the scale; an occluded object keeps its unrefined fit when that scores higher.
  double model_keep = 1.0;
  double scan_keep = 0.95;  ///< fraction of the scan → visible-model pairs kept
  /// A sample is visible when cos(angle between its normal and the ray to the camera) exceeds
  /// this: grazing samples at the silhouette are left out, because depth cameras lose those
  /// pixels (mixed depth, mask erosion) and unsupported rim samples would shrink the model.
  double min_facing = 0.3;
  double epsilon = 1e-6;  ///< stop once an update moves no model point by more than ε × extent
  /// Model → camera scale bounds (camera units per model unit); lo == hi: scale fixed.
  ScaleBounds scale{};
  /// Optional occlusion test: true when a camera-frame point is hidden behind a nearer observed
  /// surface (another object in front). Hidden samples are not visible. `occlusion_test` makes
  /// one from a depth image; empty: only back-facing samples are culled.
  std::function<bool(const Eigen::Vector3d&)> hidden{};
};

namespace detail {
/// The diagonal of the points' axis-aligned bounding box (0 for no points).
inline double diagonal_of(const Eigen::Matrix3Xd& p) {
  return p.cols() ? (p.rowwise().maxCoeff() - p.rowwise().minCoeff()).norm() : 0.0;
}
}  // namespace detail

/// What `refine_visible` returns.
struct VisibleRefinement {
  Similarity3d T_camera_model;  ///< the refined pose
  int iterations = 0;           ///< rounds run
  std::size_t visible = 0;      ///< model samples facing the camera at the final pose
  double rmse = 0.0;  ///< RMS distance of the kept pairs at the final round (camera units)
  /// The last update moved no point by more than `epsilon` × extent before `max_iterations`.
  bool converged = false;
};

namespace detail {
/// The indexes `refine_visible` searches the scan and the samples through: a kd-tree or a cell
/// index over it (the same nearest points but for exact ties).
template <class Index>
concept VisibleRefineIndex =
    std::same_as<Index, KdTree<double>> || std::same_as<Index, CellIndex<double>>;

/// The inputs both `refine_visible` overloads refuse before any work: samples without normals,
/// and a scan or model of fewer than 3 points (throws `Error`).
template <PointCloud Scan>
void check_refine_visible_clouds(const Scan& scan, const CloudD& samples) {
  if (!samples.has_normals())
    throw Error(Status::invalid_argument, "refine_visible: the model samples have no normals");
  if (point_count(scan) < 3 || samples.size() < 3)
    throw Error(Status::too_few_points,
                "refine_visible: scan and model need at least 3 points each");
}
}  // namespace detail

/// Refines a model pose against an object cloud by *symmetric* scale-ICP on the model's visible
/// surface. A scan → model fit alone (what scale-ICP minimises) cannot see model surface that
/// has no scan support, so on a partial view it can shrink the scan into a narrower part of the
/// model (a bottle's neck) or slide it along a cylinder; matching the model's camera-facing
/// samples back to the scan as well penalises exactly that. Each round: the model samples are
/// moved to the camera frame, those whose normal faces the camera (−n·p/‖p‖ > `min_facing`,
/// camera at the origin) are the visible set; every scan point is paired with its nearest visible
/// sample and every visible sample with its nearest scan point (each set trimmed to its `keep`
/// fraction of nearest pairs); one similarity (Umeyama, scale clamped to `options.scale`) moves the
/// model.
///
/// `scan` is in the camera frame, `scan_tree` its kd-tree or a `CellIndex` of it (built once by
/// the caller and shared; a cell index gives the same pairs but for exact ties, at less cost when
/// many poses are refined against one scan),
/// `samples` the model's samples with outward normals (model frame), `samples_tree` a kd-tree of
/// `samples.points` in the same order, or a `CellIndex` of them (e.g. `LibraryModel::tree` or
/// `LibraryModel::cell_index()`: the same pairs but for exact ties; the overload without it
/// builds a kd-tree). The visible set changes every round, but the nearest visible sample of a scan
/// point is found in `samples_tree` (the scan point taken to the model frame, the samples that are
/// not visible skipped), so no tree is built per round; both searches start from the previous
/// round's match (`KdTree::nearest_near`: its ring of neighbours usually certifies the answer
/// without a search; exact either way, the same pairs as searching a tree of the visible
/// samples but for exact ties). Throws `Error` for samples without normals, empty
/// inputs, a `samples_tree` of another size, or options out of range. Returns the start pose
/// unchanged when fewer than 3 samples are visible. O(iterations × (N + M) log(N + M)), no
/// allocation per round. Pure.
template <PointCloud Scan, detail::VisibleRefineIndex ScanIndex,
          detail::VisibleRefineIndex SamplesIndex>
[[nodiscard]] VisibleRefinement refine_visible(const Scan& scan, const ScanIndex& scan_tree,
                                               const CloudD& samples,
                                               const SamplesIndex& samples_tree,
                                               const Similarity3d& T_camera_model,
                                               const VisibleRefineOptions& options = {}) {
  detail::check_refine_visible_clouds(scan, samples);
  if (samples_tree.size() != samples.size() || scan_tree.size() != point_count(scan))
    throw Error(Status::invalid_argument,
                "refine_visible: a kd-tree does not index its cloud (sizes differ)");
  if (!(options.min_facing >= 0.0 && options.min_facing < 1.0))
    throw Error(Status::invalid_argument, "refine_visible: min_facing must be in [0, 1)");
  if (!(options.model_keep > 0.0 && options.model_keep <= 1.0) ||
      !(options.scan_keep > 0.0 && options.scan_keep <= 1.0))
    throw Error(Status::invalid_argument,
                "refine_visible: model_keep and scan_keep must be in (0, 1]");
  if (!(options.scale.lo > 0.0 && options.scale.lo <= options.scale.hi) &&
      !(options.scale.lo == 0.0 && options.scale.hi > 0.0))
    throw Error(Status::invalid_argument,
                "refine_visible: scale bounds need 0 <= lo <= hi, hi > 0");
  constexpr std::uint32_t none = std::numeric_limits<std::uint32_t>::max();
  const Eigen::Matrix3Xd q = to_matrix<double>(scan);
  const Eigen::Index n = q.cols(), m = samples.points.cols();
  VisibleRefinement out;
  out.T_camera_model = T_camera_model;
  Eigen::Matrix3Xd visible(3, m);  // columns 0..v-1: the visible samples, camera frame
  std::vector<std::uint32_t> column(static_cast<std::size_t>(m), none);  // sample → column
  std::vector<std::uint32_t> sample_of(static_cast<std::size_t>(m));     // column → sample
  // The previous round's matches (warm starts): scan point → sample, sample → scan point.
  std::vector<std::uint32_t> scan_last(static_cast<std::size_t>(n), none),
      sample_last(static_cast<std::size_t>(m), none);
  std::vector<std::pair<double, Eigen::Index>> scan_pairs(static_cast<std::size_t>(n));
  std::vector<std::pair<double, Eigen::Index>> model_pairs;
  model_pairs.reserve(static_cast<std::size_t>(m));
  std::vector<std::uint32_t> scan_match(static_cast<std::size_t>(n)),
      model_match(static_cast<std::size_t>(m));
  const double extent = detail::diagonal_of(q);
  const Eigen::Vector3d centre = q.rowwise().mean();
  const auto is_visible = [&column](std::uint32_t j) { return column[j] != none; };
  Similarity3d T = T_camera_model;
  for (int it = 0; it < options.max_iterations; ++it) {
    // Visible samples at the current pose.
    const Eigen::Matrix3d sR = T.scale * T.rotation;
    Eigen::Index v = 0;
    for (Eigen::Index j = 0; j < m; ++j) {
      const Eigen::Vector3d p = sR * samples.points.col(j) + T.translation;
      const auto js = static_cast<std::size_t>(j);
      if (-(T.rotation * samples.normals.col(j)).dot(p) > options.min_facing * p.norm() &&
          !(options.hidden && options.hidden(p))) {
        visible.col(v) = p;
        column[js] = static_cast<std::uint32_t>(v);
        sample_of[static_cast<std::size_t>(v)] = static_cast<std::uint32_t>(j);
        ++v;
      } else {
        column[js] = none;
      }
    }
    out.visible = static_cast<std::size_t>(v);
    if (v < 3) break;
    // Scan → nearest visible sample, searched in the model frame among the visible samples.
    const Similarity3d T_model_camera = T.inverse();
    for (Eigen::Index i = 0; i < n; ++i) {
      const auto is = static_cast<std::size_t>(i);
      const Eigen::Vector3d qi = q.col(i);
      const Eigen::Vector3d qm = T_model_camera * qi;
      const std::uint32_t last = scan_last[is];
      const Neighbor<double> nb =
          last != none && is_visible(last)
              ? samples_tree.nearest_near_accepted(
                    qm, is_visible, last,
                    detail::kd_squared_distance<double>(qm, samples_tree.point(last)))
              : samples_tree.nearest_accepted(qm, is_visible);
      scan_last[is] = nb.index;
      const std::uint32_t c = column[nb.index];
      scan_pairs[is] = {detail::kd_squared_distance<double>(qi, visible.col(c)), i};
      scan_match[is] = c;
    }
    // Visible sample → nearest scan point.
    model_pairs.resize(static_cast<std::size_t>(v));
    for (Eigen::Index c = 0; c < v; ++c) {
      const auto cs = static_cast<std::size_t>(c);
      const Eigen::Vector3d p = visible.col(c);
      const std::uint32_t j = sample_of[cs];
      const std::uint32_t last = sample_last[j];
      Neighbor<double> nb;
      if (last == none) {
        nb = scan_tree.nearest(p);
      } else {
        const double bound = detail::kd_squared_distance<double>(p, scan_tree.point(last));
        if constexpr (std::same_as<ScanIndex, CellIndex<double>>)
          nb = scan_tree.nearest_near_accepted(p, detail::AcceptAll{}, last, bound);
        else
          nb = scan_tree.nearest_near(p, last, bound);
      }
      sample_last[j] = nb.index;
      model_pairs[cs] = {nb.squared_distance, c};
      model_match[cs] = nb.index;
    }
    const auto keep = [](std::vector<std::pair<double, Eigen::Index>>& pairs, double fraction) {
      const auto k = std::max<std::size_t>(
          1, static_cast<std::size_t>(std::ceil(fraction * static_cast<double>(pairs.size()))));
      if (k < pairs.size())
        std::nth_element(pairs.begin(), pairs.begin() + static_cast<std::ptrdiff_t>(k - 1),
                         pairs.end());
      return std::min(k, pairs.size());
    };
    const std::size_t ks = keep(scan_pairs, options.scan_keep),
                      km = keep(model_pairs, options.model_keep);
    // Pairs model point (camera frame, current pose) → scan point; one similarity for both sets.
    CorrespondenceSums sums(centre, centre);
    double sq = 0.0;
    for (std::size_t a = 0; a < ks; ++a) {
      const Eigen::Index i = scan_pairs[a].second;
      sums.add(visible.col(scan_match[static_cast<std::size_t>(i)]), q.col(i));
      sq += scan_pairs[a].first;
    }
    for (std::size_t a = 0; a < km; ++a) {
      const Eigen::Index j = model_pairs[a].second;
      sums.add(visible.col(j), q.col(model_match[static_cast<std::size_t>(j)]));
      sq += model_pairs[a].first;
    }
    out.rmse = std::sqrt(sq / static_cast<double>(ks + km));
    const ScaleBounds b{options.scale.lo / T.scale, options.scale.hi / T.scale};
    Similarity3d delta;
    try {
      delta = umeyama(sums, b);
    } catch (const Error&) {
      break;  // degenerate pairs: keep the last good pose
    }
    T = delta * T;
    out.iterations = it + 1;
    // Bound on how far the update moves a point within the scan's extent of its centre.
    const double move =
        (delta.scale * delta.rotation - Eigen::Matrix3d::Identity()).norm() * extent +
        (delta * centre - centre).norm();
    if (move <= options.epsilon * extent) {
      out.converged = true;
      break;
    }
  }
  out.T_camera_model = T;
  return out;
}

/// `refine_visible` with a kd-tree of `samples` built here (once per call). Callers that refine
/// many poses of one model pass its tree instead (`LibraryModel::tree`).
template <PointCloud Scan>
[[nodiscard]] VisibleRefinement refine_visible(const Scan& scan, const KdTree<double>& scan_tree,
                                               const CloudD& samples,
                                               const Similarity3d& T_camera_model,
                                               const VisibleRefineOptions& options = {}) {
  detail::check_refine_visible_clouds(scan, samples);
  const KdTree<double> samples_tree(samples.points);
  return refine_visible(scan, scan_tree, samples, samples_tree, T_camera_model, options);
}

}  // namespace cadfit
