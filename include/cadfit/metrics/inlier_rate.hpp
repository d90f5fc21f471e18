#pragma once
/// \file
/// Fit-quality scores between a scan and a posed model: the inlier rate (the "overlap score" of
/// RGB-D CAD retrieval and alignment pipelines), its symmetric variant, the inlier RMSE and
/// nearest-neighbour distance statistics.
///
/// Frames: the model is indexed once, in its own frame, by a `KdTree`; the pose is
/// `T_scan_model` (x_scan = s·R·x_model + t). Scan points are mapped into the model frame by the
/// inverse instead of re-indexing the model, and every distance is reported in the scan frame:
/// d_scan = s · d_model. Thresholds (epsilon) are scan-frame distances.
///
/// Threads: every function takes a `Parallel` policy (`Serial` or `OpenMP`, the types `Icp` uses;
/// default `OpenMP{}`, the OpenMP thread count, serial without -fopenmp). The per-point work runs
/// on its threads, but every sum is accumulated afterwards in index order, so results are
/// bit-identical for any thread count and either policy.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Result of an inlier test. `inlier_rate` = inliers / total (for the symmetric variant the
/// mean of the two directions' rates); `inlier_rmse` = sqrt(mean of squared scan-frame distances
/// over the inliers), 0 when there are none.
struct InlierScore {
  double inlier_rate = 0.0;  ///< inliers / total in [0, 1] (symmetric: mean of both directions)
  double inlier_rmse = 0.0;  ///< scan-frame RMS distance over the inliers; 0 when there are none
  std::size_t inliers = 0;   ///< query points within epsilon (symmetric: summed over directions)
  std::size_t total = 0;     ///< query points tested (symmetric: summed over both directions)
};

/// Nearest-neighbour distance statistics in the scan frame over all query points.
struct DistanceStats {
  double mean = 0.0;      ///< mean distance
  double rmse = 0.0;      ///< sqrt(mean squared distance)
  double max = 0.0;       ///< largest distance
  std::size_t count = 0;  ///< query points the statistics are over
};

namespace detail {

inline void require_pose(const Similarity3d& T, const char* what) {
  if (!T.rotation.allFinite() || !T.translation.allFinite() || !std::isfinite(T.scale) ||
      !(T.scale > 0.0))
    throw Error(Status::invalid_argument,
                std::string(what) + ": T_scan_model must be finite with scale > 0");
}

/// Scan-frame distance from every scan point to the nearest model point, into `out` (resized),
/// on `threads` threads.
template <PointCloud Scan, std::floating_point M>
void scan_to_model_distances(const Scan& scan, const KdTree<M>& model,
                             const Similarity3d& T_scan_model, std::vector<double>& out,
                             const char* what, int threads) {
  require_pose(T_scan_model, what);
  const std::size_t n = point_count(scan);
  if (n == 0) throw Error(Status::empty_input, std::string(what) + ": scan is empty");
  const Similarity3d T_model_scan = T_scan_model.inverse();
  const double s = T_scan_model.scale;
  out.resize(n);
  const auto count = static_cast<std::int64_t>(n);
  // Per-block "all finite" flags (unsigned char, not vector<bool>: blocks write concurrently),
  // and-ed in block order; each index writes only its own distance.
  std::vector<unsigned char> block_finite;
  unsigned char finite = 1;
  blocked_reduce(
      threads, count, 1024, block_finite, finite,
      [&](std::ptrdiff_t begin, std::ptrdiff_t end) {
        unsigned char ok = 1;
        for (std::ptrdiff_t i = begin; i < end; ++i) {
          const Eigen::Vector3d x =
              point_at(scan, static_cast<std::size_t>(i)).template cast<double>();
          if (!x.allFinite()) {
            ok = 0;
            out[static_cast<std::size_t>(i)] = 0.0;
            continue;
          }
          const Eigen::Matrix<M, 3, 1> y = (T_model_scan * x).template cast<M>();
          out[static_cast<std::size_t>(i)] =
              s * std::sqrt(static_cast<double>(model.nearest(y).squared_distance));
        }
        return ok;
      },
      [](unsigned char& into, unsigned char from) { into = into && from ? 1 : 0; });
  if (!finite)
    throw Error(Status::non_finite_input, std::string(what) + ": scan has a non-finite point");
}

/// Scan-frame distance from every model point, posed by T_scan_model, to the nearest scan point,
/// on `threads` threads.
template <std::floating_point A, std::floating_point M>
void model_to_scan_distances(const KdTree<A>& scan, const KdTree<M>& model,
                             const Similarity3d& T_scan_model, std::vector<double>& out,
                             int threads) {
  const std::size_t n = model.size();
  out.resize(n);
  parallel_for(threads, static_cast<std::ptrdiff_t>(n), [&](std::ptrdiff_t i) {
    const Eigen::Vector3d y = model.point(static_cast<std::size_t>(i)).template cast<double>();
    const Eigen::Matrix<A, 3, 1> x = (T_scan_model * y).template cast<A>();
    out[static_cast<std::size_t>(i)] =
        std::sqrt(static_cast<double>(scan.nearest(x).squared_distance));
  });
}

struct InlierSums {
  std::size_t inliers = 0;
  double sum_sq = 0.0;
};

inline InlierSums sum_inliers(const std::vector<double>& d, double epsilon) {
  InlierSums r;
  for (const double v : d)
    if (v <= epsilon) {
      ++r.inliers;
      r.sum_sq += v * v;
    }
  return r;
}

inline void require_epsilon(double epsilon, const char* what) {
  if (!(epsilon > 0.0) || !std::isfinite(epsilon))
    throw Error(Status::invalid_argument,
                std::string(what) + ": epsilon must be positive and finite");
}

}  // namespace detail

/// The inlier test of a posed model: the share of the scan's points whose nearest model point
/// is within `epsilon` (scan-frame distance, ≤), and the RMSE over those inliers.
///
/// `model` indexes the model in the model frame; `T_scan_model` poses it in the scan (see the
/// file comment for the scale). Throws `Error`: empty_input for an empty scan, non_finite_input
/// for a NaN/Inf scan point, invalid_argument for epsilon ≤ 0 or a non-finite / non-positive-scale
/// pose. Complexity O(N log M). Thread safety: pure; the tree is only read. Threads: `parallel`.
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] InlierScore inlier_score(const Scan& scan, const KdTree<M>& model,
                                       const Similarity3d& T_scan_model, double epsilon,
                                       const Parallel& parallel = {}) {
  detail::require_epsilon(epsilon, "inlier_score");
  std::vector<double> d;
  detail::scan_to_model_distances(scan, model, T_scan_model, d, "inlier_score",
                                  static_cast<int>(parallel.threads()));
  const detail::InlierSums sums = detail::sum_inliers(d, epsilon);
  InlierScore r;
  r.inliers = sums.inliers;
  r.total = d.size();
  r.inlier_rate = static_cast<double>(sums.inliers) / static_cast<double>(d.size());
  r.inlier_rmse =
      sums.inliers > 0 ? std::sqrt(sums.sum_sq / static_cast<double>(sums.inliers)) : 0.0;
  return r;
}

/// The inlier rate alone: `inlier_score(scan, model, T_scan_model, epsilon).inlier_rate`.
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] double inlier_rate(const Scan& scan, const KdTree<M>& model,
                                 const Similarity3d& T_scan_model, double epsilon,
                                 const Parallel& parallel = {}) {
  return inlier_score(scan, model, T_scan_model, epsilon, parallel).inlier_rate;
}

/// The symmetric inlier test: scan → model (scan points within epsilon of the posed model) and
/// model → scan (posed model points within epsilon of the scan), both measured in the scan
/// frame. `inlier_rate` is the mean of the two rates (so a model that covers only part of a
/// large scan, or a scan that sees only part of the model, both score low); `inliers` and
/// `total` add up both directions; `inlier_rmse` is over the inliers of both.
///
/// `scan` indexes the scan in the scan frame, `model` the model in the model frame. Throws as
/// `inlier_score`. Complexity O(N log M + M log N). Thread safety: pure. Threads: `parallel`.
template <std::floating_point A, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] InlierScore symmetric_inlier_score(const KdTree<A>& scan, const KdTree<M>& model,
                                                 const Similarity3d& T_scan_model, double epsilon,
                                                 const Parallel& parallel = {}) {
  detail::require_epsilon(epsilon, "symmetric_inlier_score");
  const int threads = static_cast<int>(parallel.threads());
  std::vector<double> d;
  detail::scan_to_model_distances(scan.points(), model, T_scan_model, d, "symmetric_inlier_score",
                                  threads);
  const detail::InlierSums forward = detail::sum_inliers(d, epsilon);
  const std::size_t n_scan = d.size();
  detail::model_to_scan_distances(scan, model, T_scan_model, d, threads);
  const detail::InlierSums backward = detail::sum_inliers(d, epsilon);
  const std::size_t n_model = d.size();
  InlierScore r;
  r.inliers = forward.inliers + backward.inliers;
  r.total = n_scan + n_model;
  r.inlier_rate = 0.5 * (static_cast<double>(forward.inliers) / static_cast<double>(n_scan) +
                         static_cast<double>(backward.inliers) / static_cast<double>(n_model));
  r.inlier_rmse =
      r.inliers > 0 ? std::sqrt((forward.sum_sq + backward.sum_sq) / static_cast<double>(r.inliers))
                    : 0.0;
  return r;
}

/// Statistics of the scan-frame distance from every scan point to the nearest point of the
/// posed model (no threshold). Throws as `inlier_score` (without epsilon). O(N log M). Pure.
/// Threads: `parallel`.
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] DistanceStats nn_distance_stats(const Scan& scan, const KdTree<M>& model,
                                              const Similarity3d& T_scan_model,
                                              const Parallel& parallel = {}) {
  std::vector<double> d;
  detail::scan_to_model_distances(scan, model, T_scan_model, d, "nn_distance_stats",
                                  static_cast<int>(parallel.threads()));
  DistanceStats r;
  double sum = 0.0, sum_sq = 0.0;
  for (const double v : d) {
    sum += v;
    sum_sq += v * v;
    r.max = std::max(r.max, v);
  }
  r.count = d.size();
  r.mean = sum / static_cast<double>(d.size());
  r.rmse = std::sqrt(sum_sq / static_cast<double>(d.size()));
  return r;
}

/// Mean scan-frame distance from the scan's points to the posed model (`nn_distance_stats().mean`).
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] double mean_nn_distance(const Scan& scan, const KdTree<M>& model,
                                      const Similarity3d& T_scan_model,
                                      const Parallel& parallel = {}) {
  return nn_distance_stats(scan, model, T_scan_model, parallel).mean;
}

/// Root-mean-square scan-frame distance from the scan's points to the posed model, over all
/// points (`nn_distance_stats().rmse`).
template <PointCloud Scan, std::floating_point M, ParallelPolicy Parallel = OpenMP>
[[nodiscard]] double nn_rmse(const Scan& scan, const KdTree<M>& model,
                             const Similarity3d& T_scan_model, const Parallel& parallel = {}) {
  return nn_distance_stats(scan, model, T_scan_model, parallel).rmse;
}

}  // namespace cadfit
