#pragma once
/// \file
/// The policy roles of `cadfit::Icp` — Estimator, Matcher, Rejector — each a named concept, and
/// the policies cadfit ships. A policy is a small aggregate: its type is the compile-time choice,
/// its members (with defaults) the run-time settings. See icp/icp.hpp for the loop they plug into.

#include <algorithm>
#include <cmath>
#include <concepts>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <memory>
#include <span>
#include <vector>

#include <Eigen/Core>

#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/normals.hpp"
#include "cadfit/estimate/point_to_plane.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/search/index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// Index value meaning "no correspondence".
inline constexpr std::uint32_t no_match = std::numeric_limits<std::uint32_t>::max();

/// A prepared ICP target: its search index (shared, immutable; may be reused by many solves and
/// threads), its normals when the estimator needs them (3×N, else empty), and its centroid.
/// `Index` is any `SearchIndex` over double points (the default: cadfit's `KdTree<double>`).
template <SearchIndex Index = KdTree<double>>
struct BasicIcpTarget {
  static_assert(std::same_as<index_scalar_t<Index>, double>,
                "ICP target: the search index must hold double points (ICP solves in double)");
  /// The search index type (`SearchIndex` of double points).
  using IndexType = Index;
  /// The target's points and their index (target frame, target units); shared so one index
  /// serves many solves and threads (it is immutable after `prepare`). The name `tree` is kept
  /// from when it could only be a kd-tree.
  std::shared_ptr<const Index> tree;
  /// Unit normal per target point, column i for point i (target frame); empty (0 columns) when
  /// the estimator needs none.
  Eigen::Matrix3Xd normals;
  /// Mean of the target points (target frame): the pivot of the estimators' sums, which keeps
  /// their accumulation well conditioned far from the origin.
  Eigen::Vector3d centroid = Eigen::Vector3d::Zero();
  /// The target's search index (precondition: prepared, `tree` set). Matchers and the
  /// multi-start driver take the index from here instead of being handed a second one.
  [[nodiscard]] const Index& index() const { return *tree; }
};

/// The prepared target of the ICP solvers over cadfit's own kd-tree.
using IcpTarget = BasicIcpTarget<>;

/// What a matcher sees of the current solve, over the target's index type `Index`.
template <SearchIndex Index = KdTree<double>>
struct BasicMatchContext {
  const BasicIcpTarget<Index>& target;  ///< the prepared target (its index: `target.index()`)
  /// The source in its own frame (source units), when the matcher asks for it
  /// (`needs_source_index`); else null. Always cadfit's kd-tree: ICP builds it per solve.
  const KdTree<double>* source_tree;
  const Similarity3d& T_target_source;  ///< the current transform (source → target)
  const Similarity3d& T_source_target;  ///< its inverse (target → source), computed once per pass
};

/// The match context of the ICP solvers over cadfit's own kd-tree.
using MatchContext = BasicMatchContext<>;

// ---------------------------------------------------------------------------------------------
// Estimator role

/// Estimator role: turns weighted correspondences into a new transform.
/// Required: `Sums` (mergeable statistics with `merge(const Sums&)`), `needs_target_normals`,
/// `estimates_scale`, `make_sums(source_centroid, target_centroid, T)`, `add(sums, p_source,
/// p_transformed, q, n, w)`, `update(sums, T_current) -> Similarity3d` (may throw `Error`).
/// Models: `PointToPoint`, `PointToPlane`, `ScaledPointToPoint`, `ScaledPointToPlane`.
template <class E>
concept IcpEstimator = requires(const E& e, typename E::Sums& sums, const typename E::Sums& csums,
                                const Eigen::Vector3d& v, const Similarity3d& T) {
  typename E::Sums;
  { E::needs_target_normals } -> std::convertible_to<bool>;
  { E::estimates_scale } -> std::convertible_to<bool>;
  { e.make_sums(v, v, T) } -> std::same_as<typename E::Sums>;
  e.add(sums, v, v, v, v, 1.0);
  sums.merge(csums);
  { e.update(csums, T) } -> std::same_as<Similarity3d>;
};

/// Point-to-point (Kabsch): min Σ w‖ΔR·p' + Δt − q‖² over the currently transformed source
/// points p' = T·p, then T ← ΔT·T, so the initial guess's scale is kept (Besl & McKay, "A method
/// for registration of 3-D shapes", 1992).
struct PointToPoint {
  static constexpr bool needs_target_normals = false;  ///< point distances need no normals
  static constexpr bool estimates_scale = false;       ///< keeps the initial guess's scale
  using Sums = CorrespondenceSums;                     ///< Kabsch's weighted sums
  /// Empty sums pivoted at the transformed source centroid and the target centroid.
  [[nodiscard]] Sums make_sums(const Eigen::Vector3d& source_centroid,
                               const Eigen::Vector3d& target_centroid,
                               const Similarity3d& T) const {
    return Sums(T * source_centroid, target_centroid);
  }
  /// Adds the pair (transformed source point pt → target point q) with weight w.
  void add(Sums& s, const Eigen::Vector3d&, const Eigen::Vector3d& pt, const Eigen::Vector3d& q,
           const Eigen::Vector3d&, double w) const {
    s.add(pt, q, w);
  }
  /// The next transform ΔT·T, ΔT the Kabsch fit of the pairs. Throws `Error` for fewer than 3
  /// pairs or collinear ones.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d& T) const {
    return kabsch(s) * T;
  }
};

/// Scale-ICP step: min Σ w‖s R p + t − q‖² with s ∈ [bounds.lo, bounds.hi] (Umeyama with the exact
/// scale clamp; Du et al., "Scaling iterative closest point algorithm for registration of m-D
/// point sets", 2010). The bounds keep the scale from collapsing onto a part of the target.
struct ScaledPointToPoint {
  static constexpr bool needs_target_normals = false;  ///< point distances need no normals
  static constexpr bool estimates_scale = true;        ///< solves for s too
  /// Bounds of the total scale (source → target). Unbounded by default: the multi-start
  /// driver, retrieval and the tools bound it by a window around the size-ratio guess
  /// (init/scale_window.hpp), which works whatever the units; set them when you know the range.
  ScaleBounds bounds{};
  using Sums = CorrespondenceSums;  ///< Umeyama's weighted sums
  /// Empty sums pivoted at the source centroid (source frame) and the target centroid.
  [[nodiscard]] Sums make_sums(const Eigen::Vector3d& source_centroid,
                               const Eigen::Vector3d& target_centroid, const Similarity3d&) const {
    return Sums(source_centroid, target_centroid);
  }
  /// Adds the pair (source point p, source frame → target point q) with weight w.
  void add(Sums& s, const Eigen::Vector3d& p, const Eigen::Vector3d&, const Eigen::Vector3d& q,
           const Eigen::Vector3d&, double w) const {
    s.add(p, q, w);
  }
  /// The next transform: the bounded Umeyama fit of the pairs (a full similarity, not an
  /// increment). Throws `Error` for fewer than 3 pairs or degenerate ones.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d&) const {
    return umeyama(s, bounds);
  }
};

/// Point-to-plane: min Σ w((R p + t − q)·n)², linearised per iteration (Chen & Medioni 1992).
/// Needs target normals; when the target has none, `prepare` estimates them with `normals`.
/// The scale of the initial guess is kept.
struct PointToPlane {
  static constexpr bool needs_target_normals = true;  ///< residuals along the target normals
  static constexpr bool estimates_scale = false;      ///< keeps the initial guess's scale
  /// How `prepare` estimates target normals when the cloud has none (k = 10 neighbours, as
  /// PCL's tests do).
  NormalOptions normals{};
  using Sums = PointToPlaneSums;  ///< the 6×6 normal equations
  /// Empty sums linearised about the target centroid.
  [[nodiscard]] Sums make_sums(const Eigen::Vector3d&, const Eigen::Vector3d& target_centroid,
                               const Similarity3d&) const {
    return Sums(target_centroid);
  }
  /// Adds the pair (transformed source point pt → q with target normal n) with weight w.
  void add(Sums& s, const Eigen::Vector3d&, const Eigen::Vector3d& pt, const Eigen::Vector3d& q,
           const Eigen::Vector3d& n, double w) const {
    s.add(pt, q, n, w);
  }
  /// Squared point-to-plane residual ((p' − q)·n)², the error `Icp` tests for convergence and
  /// that Anderson acceleration's safeguard compares (optional member of the Estimator role; the
  /// squared distance is used when an estimator has none).
  [[nodiscard]] double residual2(const Eigen::Vector3d& pt, const Eigen::Vector3d& q,
                                 const Eigen::Vector3d& n) const {
    const double r = (pt - q).dot(n);
    return r * r;
  }
  /// The next transform ΔT·T, ΔT the linearised point-to-plane step. Throws `Error` for
  /// fewer than 3 pairs or an empty system.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d& T) const {
    return point_to_plane_step(s) * T;
  }
};

/// Scaled point-to-plane: min Σ w [((s R p + t − q)·n)² + λ‖s R p + t − q‖²] over R, t and
/// s ∈ [bounds.lo, bounds.hi], linearised per iteration about the current transform (7
/// unknowns: rotation and translation increments and the relative scale increment σ, the
/// total scale e^σ·s; `scaled_point_to_plane_step`), then T ← ΔT·T. Point-to-plane (Chen &
/// Medioni 1992) converges in few iterations near the optimum where point-to-point ICP's
/// convergence is linear; the scale unknown is scale-ICP's (Du et al. 2010). The scale is kept
/// in `bounds` by a bounded solve (σ held on the bound it would cross, rotation and translation
/// re-solved), so the step is the exact minimiser of the linearised objective in the window.
/// λ = `point_weight` adds a point-to-point term that pins what the planes leave free (sliding
/// along a plane or a cylinder's axis, the scale of a flat patch); 0: pure point-to-plane.
/// Needs target normals (exact ones for a library model, `detail::prepare_library_model`;
/// else estimated by `prepare` with `normals`).
struct ScaledPointToPlane {
  static constexpr bool needs_target_normals = true;  ///< residuals along the target normals
  static constexpr bool estimates_scale = true;       ///< solves for s too
  /// Bounds of the total scale (source → target), as `ScaledPointToPoint::bounds`. Unbounded
  /// by default.
  ScaleBounds bounds{};
  /// λ ≥ 0, the weight of the point-to-point term relative to the plane term (0: none).
  double point_weight = 0.0;
  /// How `prepare` estimates target normals when the cloud has none.
  NormalOptions normals{};
  using Sums = ScaledPointToPlaneSums;  ///< the 7×7 normal equations
  /// Empty sums linearised about the target centroid.
  [[nodiscard]] Sums make_sums(const Eigen::Vector3d&, const Eigen::Vector3d& target_centroid,
                               const Similarity3d&) const {
    return Sums(target_centroid, point_weight);
  }
  /// Adds the pair (transformed source point pt → q with target normal n) with weight w.
  void add(Sums& s, const Eigen::Vector3d&, const Eigen::Vector3d& pt, const Eigen::Vector3d& q,
           const Eigen::Vector3d& n, double w) const {
    s.add(pt, q, n, w);
  }
  /// Squared residual ((p' − q)·n)² + λ‖p' − q‖², the error `Icp` tests for convergence
  /// (optional member of the Estimator role).
  [[nodiscard]] double residual2(const Eigen::Vector3d& pt, const Eigen::Vector3d& q,
                                 const Eigen::Vector3d& n) const {
    const Eigen::Vector3d d = pt - q;
    const double r = d.dot(n);
    return r * r + point_weight * d.squaredNorm();
  }
  /// The next transform ΔT·T, ΔT the bounded linearised step. Throws `Error` for fewer than 3
  /// pairs, a negative or non-finite `point_weight`, or an empty system.
  [[nodiscard]] Similarity3d update(const Sums& s, const Similarity3d& T) const {
    if (!(point_weight >= 0.0) || !std::isfinite(point_weight))
      throw Error(Status::invalid_argument, "ScaledPointToPlane: point_weight must be >= 0");
    return scaled_point_to_plane_step(s, T.scale, bounds) * T;
  }
};

// ---------------------------------------------------------------------------------------------
// Matcher role

/// Matcher role: finds the target point matched to one transformed source point.
/// Required: `needs_source_index` and `match(ctx, i, p_transformed, previous) -> Neighbor<double>`
/// for a `BasicMatchContext<Index>` ctx
/// (index `no_match` for none; squared distance in target units). `previous` is the match of
/// the previous iteration (or `no_match`). Models: `KdTreeMatcher`, `BruteForceMatcher`,
/// `ReciprocalMatcher`.
/// `Index` is the target's search index type (a matcher may work with any `SearchIndex`; the
/// shipped ones do).
template <class M, class Index = KdTree<double>>
concept IcpMatcher = SearchIndex<Index> &&
    requires(const M& m, const BasicMatchContext<Index>& ctx, const Eigen::Vector3d& p) {
  { M::needs_source_index } -> std::convertible_to<bool>;
  { m.match(ctx, std::size_t{0}, p, std::uint32_t{0}) } -> std::same_as<Neighbor<double>>;
};

namespace detail {
/// Exact nearest neighbour, starting from the bound given by a previous match: a correct upper
/// bound on the nearest distance prunes most of the tree without changing the answer.
template <SearchIndex Index>
inline Neighbor<double> nearest_from(const Index& index, const Eigen::Vector3d& p,
                                     std::uint32_t previous) {
  if (previous == no_match) return index_nearest(index, p);
  const double bound = (index_point(index, previous) - p).squaredNorm();
  return index_nearest_within(index, p, previous, bound);
}
}  // namespace detail

/// Nearest target point through the target's kd-tree, warm-started from the previous match
/// (exact either way). O(log N) per point.
struct KdTreeMatcher {
  static constexpr bool needs_source_index = false;  ///< queries the target's tree only
  /// Start each query from the previous iteration's match as an upper bound (exact either way:
  /// the answer is the same nearest neighbour). On by default: most matches barely move between
  /// iterations, so the bound prunes most of the tree; off only to measure or test that.
  bool warm_start = true;
  /// The nearest target point of p (target frame), index and squared distance.
  template <SearchIndex Index>
  [[nodiscard]] Neighbor<double> match(const BasicMatchContext<Index>& ctx, std::size_t,
                                       const Eigen::Vector3d& p, std::uint32_t previous) const {
    return detail::nearest_from(ctx.target.index(), p, warm_start ? previous : no_match);
  }
};

/// Nearest target point by exhaustive search (for tests: the truth the kd-tree must match). O(N).
struct BruteForceMatcher {
  static constexpr bool needs_source_index = false;  ///< scans the target's points only
  /// The nearest target point of p by scanning every target point.
  template <SearchIndex Index>
  [[nodiscard]] Neighbor<double> match(const BasicMatchContext<Index>& ctx, std::size_t,
                                       const Eigen::Vector3d& p, std::uint32_t) const {
    const Index& index = ctx.target.index();
    Neighbor<double> best;
    for (std::size_t j = 0; j < index_size(index); ++j) {
      const double d = (index_point(index, j) - p).squaredNorm();
      if (d < best.squared_distance) best = {static_cast<std::uint32_t>(j), d};
    }
    return best;
  }
};

/// Mutual nearest neighbours: source point i matches target j only when j is i's nearest target
/// point and i is j's nearest source point (in the current pose). The source index is built once
/// per solve in the source frame; the back query maps j into it (nearest neighbours are invariant
/// under a similarity).
struct ReciprocalMatcher {
  static constexpr bool needs_source_index = true;  ///< needs the source's own kd-tree
  /// Source point i's nearest target point when the match is mutual, else `no_match`.
  template <SearchIndex Index>
  [[nodiscard]] Neighbor<double> match(const BasicMatchContext<Index>& ctx, std::size_t i,
                                       const Eigen::Vector3d& p, std::uint32_t) const {
    const Index& index = ctx.target.index();
    const Neighbor<double> forward = index_nearest(index, p);
    const Eigen::Vector3d back = ctx.T_source_target * index_point(index, forward.index);
    const Neighbor<double> reverse = ctx.source_tree->nearest(back);
    if (reverse.index != i) return {no_match, std::numeric_limits<double>::infinity()};
    return forward;
  }
};

// ---------------------------------------------------------------------------------------------
// Rejector role

/// Rejector role: weights the correspondences of one iteration (0 rejects).
/// Required: `uses_max_distance` (whether the solver's `max_correspondence_distance` gate applies
/// first), `prepare(squared_distances_of_gated_matches, scratch)` called once per iteration, and
/// `weight(squared_distance) -> double` in [0, 1]. Optional: `static constexpr bool
/// reads_distances = false` for a rejector whose `prepare` ignores the distances (ICP then does
/// not gather them: 8 bytes a source point less per solve), and `bool needs_distances() const`
/// for one whose settings decide it at run time (false: `prepare` is handed no distances that
/// iteration, and must then give the same weights as with them). Models: `NoRejection`,
/// `MaxDistance`, `Trimmed`, `Robust<Kernel>`.
template <class R>
concept IcpRejector = requires(R& r, const R& cr, std::span<const double> d2,
                               std::vector<double>& scratch) {
  { R::uses_max_distance } -> std::convertible_to<bool>;
  r.prepare(d2, scratch);
  { cr.weight(1.0) } -> std::convertible_to<double>;
};

/// Whether ICP must hand rejector `R`'s `prepare` the gated distances (true unless `R` says
/// `reads_distances = false`).
template <class R>
inline constexpr bool rejector_reads_distances = [] {
  if constexpr (requires { R::reads_distances; })
    return static_cast<bool>(R::reads_distances);
  else
    return true;
}();

/// Keeps every correspondence (ignores the distance gate too).
struct NoRejection {
  static constexpr bool uses_max_distance = false;                ///< not even the gate
  static constexpr bool reads_distances = false;                  ///< prepare does nothing
  void prepare(std::span<const double>, std::vector<double>&) {}  ///< nothing to prepare
  [[nodiscard]] double weight(double) const { return 1.0; }       ///< every match, weight 1
};

/// Keeps the correspondences within the solver's `max_correspondence_distance`.
struct MaxDistance {
  static constexpr bool uses_max_distance = true;                 ///< the gate is the rejection
  static constexpr bool reads_distances = false;                  ///< prepare does nothing
  void prepare(std::span<const double>, std::vector<double>&) {}  ///< nothing to prepare
  [[nodiscard]] double weight(double) const { return 1.0; }       ///< every gated match, weight 1
};

/// Trimmed ICP (Chetverikov et al., "The Trimmed Iterative Closest Point algorithm", 2002):
/// keeps the `overlap` fraction of gated correspondences with the smallest distances.
struct Trimmed {
  static constexpr bool uses_max_distance = true;  ///< trims among the gated matches
  /// Fraction kept, in (0, 1]. 0.8: a typical partial overlap of two scans; set it to the
  /// expected overlap when known (tests use 0.55 to 0.75).
  double overlap = 0.8;
  /// Whether `prepare` reads the distances at this `overlap` (not when it keeps them all): ICP
  /// then skips gathering them (optional member of the Rejector role).
  [[nodiscard]] bool needs_distances() const { return overlap < 1.0; }
  /// Finds the distance threshold that keeps `overlap` of `d2` (O(n), nth_element in scratch).
  void prepare(std::span<const double> d2, std::vector<double>& scratch) {
    threshold_ = std::numeric_limits<double>::infinity();
    if (d2.empty() || overlap >= 1.0) return;
    scratch.assign(d2.begin(), d2.end());
    const auto keep = static_cast<std::size_t>(
        std::ceil(std::clamp(overlap, 0.0, 1.0) * static_cast<double>(d2.size())));
    const std::size_t k = std::max<std::size_t>(keep, 1) - 1;
    std::nth_element(scratch.begin(), scratch.begin() + static_cast<std::ptrdiff_t>(k),
                     scratch.end());
    threshold_ = scratch[k];
  }
  /// 1 for a squared distance within the threshold, 0 beyond.
  [[nodiscard]] double weight(double d2) const { return d2 <= threshold_ ? 1.0 : 0.0; }
  double threshold_ = std::numeric_limits<double>::infinity();  ///< set by prepare
};

/// Robust kernel: Huber, w(r) = 1 for r ≤ k, k/r beyond (`scale` = k).
struct Huber {
  double scale = 0.01;  ///< k, target units (1 cm: a few times the noise of a depth scan)
  /// IRLS weight of residual r (target units).
  [[nodiscard]] double weight(double r) const { return r <= scale ? 1.0 : scale / r; }
};
/// Robust kernel: Tukey's biweight, w(r) = (1 − (r/c)²)² for r < c, 0 beyond (`scale` = c).
struct Tukey {
  double scale = 0.03;  ///< c, target units (3 cm: residuals beyond are outliers, weight 0)
  /// IRLS weight of residual r (target units).
  [[nodiscard]] double weight(double r) const {
    if (r >= scale) return 0.0;
    const double u = 1.0 - (r / scale) * (r / scale);
    return u * u;
  }
};
/// Robust kernel: Geman–McClure, ρ(r) = r²/(σ² + r²), IRLS weight w(r) = σ⁴/(σ² + r²)² (`scale` =
/// σ).
struct GemanMcClure {
  double scale = 0.01;  ///< σ, target units (1 cm, like Huber's k)
  /// IRLS weight of residual r (target units).
  [[nodiscard]] double weight(double r) const {
    const double s2 = scale * scale;
    const double d = s2 + r * r;
    return s2 * s2 / (d * d);
  }
};

/// A robust kernel as the role a kernel must fill: `weight(residual) -> double`.
template <class K>
concept RobustKernel = requires(const K& k) {
  { k.weight(1.0) } -> std::convertible_to<double>;
};

/// Wraps a robust kernel into a rejector: iteratively reweighted least squares with weights
/// `kernel.weight(distance)`, after the distance gate.
template <RobustKernel K>
struct Robust {
  static constexpr bool uses_max_distance = true;                 ///< weights the gated matches
  static constexpr bool reads_distances = false;                  ///< prepare does nothing
  K kernel{};                                                     ///< the kernel and its scale
  void prepare(std::span<const double>, std::vector<double>&) {}  ///< nothing to prepare
  /// The kernel's weight of the distance sqrt(d2).
  [[nodiscard]] double weight(double d2) const { return kernel.weight(std::sqrt(d2)); }
};

}  // namespace cadfit
