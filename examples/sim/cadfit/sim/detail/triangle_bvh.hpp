#pragma once
/// \file
/// A bounding-volume hierarchy over the triangles of a mesh and nearest-hit ray casting with the
/// Möller–Trumbore ray–triangle test (Möller & Trumbore, "Fast, minimum storage ray-triangle
/// intersection", JGT 1997). Used by the simulated scanners of `cadfit/sim/`.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <numeric>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/status.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"

namespace cadfit::sim::detail {

/// The nearest intersection of a ray with a mesh.
struct RayHit {
  double distance =
      std::numeric_limits<double>::infinity();  ///< ray parameter t (|direction| = 1: metres)
  std::uint32_t triangle =
      std::numeric_limits<std::uint32_t>::max();  ///< index of the hit triangle
};

/// Median-split BVH over a triangle mesh (double precision). Build O(F log² F); a query visits
/// O(log F) nodes on typical scenes. Immutable after construction: `intersect` is const and safe
/// to call from many threads. Results do not depend on the tree layout: among hits at the same
/// distance the lowest triangle index wins.
class TriangleBvh {
 public:
  /// Builds the hierarchy. Throws `Error(empty_input)` for a mesh without triangles and what
  /// `TriangleMesh::validate` throws for a malformed one.
  explicit TriangleBvh(const TriangleMesh<double>& mesh) {
    if (mesh.empty()) throw Error(Status::empty_input, "TriangleBvh: the mesh has no triangles");
    mesh.validate("TriangleBvh: mesh");
    const std::size_t f = mesh.triangle_count();
    v0_.resize(f);
    e1_.resize(f);
    e2_.resize(f);
    std::vector<Eigen::Vector3d> lo(f), hi(f), centre(f);
    for (std::size_t i = 0; i < f; ++i) {
      const Eigen::Vector3d a = mesh.corner(i, 0), b = mesh.corner(i, 1), c = mesh.corner(i, 2);
      v0_[i] = a;
      e1_[i] = b - a;
      e2_[i] = c - a;
      lo[i] = a.cwiseMin(b).cwiseMin(c);
      hi[i] = a.cwiseMax(b).cwiseMax(c);
      centre[i] = (lo[i] + hi[i]) * 0.5;
    }
    order_.resize(f);
    std::iota(order_.begin(), order_.end(), std::uint32_t{0});
    nodes_.reserve(2 * f);
    struct Task {
      std::uint32_t node, begin, end;
    };
    std::vector<Task> tasks;
    nodes_.push_back({});
    tasks.push_back({0, 0, static_cast<std::uint32_t>(f)});
    while (!tasks.empty()) {
      const Task task = tasks.back();
      tasks.pop_back();
      Node node;
      Eigen::Vector3d bmin = Eigen::Vector3d::Constant(std::numeric_limits<double>::infinity());
      Eigen::Vector3d bmax = -bmin, cmin = bmin, cmax = -bmin;
      for (std::uint32_t k = task.begin; k < task.end; ++k) {
        const std::uint32_t t = order_[k];
        bmin = bmin.cwiseMin(lo[t]);
        bmax = bmax.cwiseMax(hi[t]);
        cmin = cmin.cwiseMin(centre[t]);
        cmax = cmax.cwiseMax(centre[t]);
      }
      node.lo = bmin;
      node.hi = bmax;
      const std::uint32_t count = task.end - task.begin;
      Eigen::Index axis = 0;
      const double spread = (cmax - cmin).maxCoeff(&axis);
      if (count <= kLeafSize || !(spread > 0.0)) {
        node.first = task.begin;
        node.count = count;
        nodes_[task.node] = node;
        continue;
      }
      const std::uint32_t mid = task.begin + count / 2;
      std::nth_element(order_.begin() + task.begin, order_.begin() + mid, order_.begin() + task.end,
                       [&](std::uint32_t a, std::uint32_t b) {
                         return centre[a](axis) < centre[b](axis) ||
                                (centre[a](axis) == centre[b](axis) && a < b);
                       });
      node.first = static_cast<std::uint32_t>(nodes_.size());  // left child; right is first + 1
      node.count = 0;
      nodes_[task.node] = node;
      nodes_.push_back({});
      nodes_.push_back({});
      tasks.push_back({node.first, task.begin, mid});
      tasks.push_back({node.first + 1, mid, task.end});
    }
  }

  /// Number of triangles indexed.
  [[nodiscard]] std::size_t triangle_count() const noexcept { return v0_.size(); }

  /// The nearest hit of the ray `origin + t·direction`, 0 < t ≤ max_distance (triangles are
  /// two-sided); when nothing is hit, a `RayHit` with `triangle == UINT32_MAX` and infinite
  /// distance. `direction` need not be unit length; `distance` is in units of |direction|.
  [[nodiscard]] RayHit intersect(
      const Eigen::Vector3d& origin, const Eigen::Vector3d& direction,
      double max_distance = std::numeric_limits<double>::infinity()) const {
    RayHit best;
    best.distance = max_distance;
    const Eigen::Vector3d inv(1.0 / direction.x(), 1.0 / direction.y(), 1.0 / direction.z());
    std::array<std::uint32_t, 128> stack{};
    std::size_t top = 0;
    stack[top++] = 0;
    bool found = false;
    while (top > 0) {
      const Node& node = nodes_[stack[--top]];
      if (!box_hit(node, origin, inv, best.distance)) continue;
      if (node.count > 0) {
        for (std::uint32_t k = node.first; k < node.first + node.count; ++k) {
          const std::uint32_t t = order_[k];
          double d = 0.0;
          if (triangle_hit(t, origin, direction, d) &&
              (d < best.distance || (d == best.distance && found && t < best.triangle))) {
            best.distance = d;
            best.triangle = t;
            found = true;
          }
        }
      } else if (top + 2 <= stack.size()) {
        stack[top++] = node.first + 1;
        stack[top++] = node.first;
      }
    }
    if (!found) return RayHit{};
    return best;
  }

 private:
  static constexpr std::uint32_t kLeafSize = 4;
  struct Node {
    Eigen::Vector3d lo = Eigen::Vector3d::Zero();
    Eigen::Vector3d hi = Eigen::Vector3d::Zero();
    std::uint32_t first = 0;  ///< leaf: first index into order_; inner: left child
    std::uint32_t count = 0;  ///< leaf: triangle count; inner: 0
  };

  /// Slab test; true when the ray meets the box at some t in [0, t_max].
  static bool box_hit(const Node& n, const Eigen::Vector3d& o, const Eigen::Vector3d& inv,
                      double t_max) {
    double t0 = 0.0, t1 = t_max;
    for (int a = 0; a < 3; ++a) {
      double ta = (n.lo(a) - o(a)) * inv(a);
      double tb = (n.hi(a) - o(a)) * inv(a);
      if (std::isnan(ta) || std::isnan(tb)) {  // direction component 0 and origin on a slab face
        if (o(a) < n.lo(a) || o(a) > n.hi(a)) return false;
        continue;
      }
      if (ta > tb) std::swap(ta, tb);
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
      if (t0 > t1) return false;
    }
    return true;
  }

  /// Möller–Trumbore, two-sided. Writes t and returns true on a hit with t > 0.
  bool triangle_hit(std::uint32_t t, const Eigen::Vector3d& o, const Eigen::Vector3d& d,
                    double& dist) const {
    const Eigen::Vector3d p = d.cross(e2_[t]);
    const double det = e1_[t].dot(p);
    const double scale = e1_[t].norm() * e2_[t].norm() * d.norm();
    if (!(std::abs(det) > 1e-14 * scale)) return false;  // parallel or degenerate
    const double inv_det = 1.0 / det;
    const Eigen::Vector3d s = o - v0_[t];
    const double u = s.dot(p) * inv_det;
    if (u < 0.0 || u > 1.0) return false;
    const Eigen::Vector3d q = s.cross(e1_[t]);
    const double v = d.dot(q) * inv_det;
    if (v < 0.0 || u + v > 1.0) return false;
    const double tt = e2_[t].dot(q) * inv_det;
    if (!(tt > 1e-12)) return false;
    dist = tt;
    return true;
  }

  std::vector<Eigen::Vector3d> v0_, e1_, e2_;
  std::vector<std::uint32_t> order_;
  std::vector<Node> nodes_;
};

}  // namespace cadfit::sim::detail
