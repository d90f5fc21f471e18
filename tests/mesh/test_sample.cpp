// Grid triangle sampler ("Matching CAD Object Models in Semantic Mapping", Algorithm 1), whole-mesh
// grid sampler, random sampler and scan spacing, checked against closed-form counts and brute
// force.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/mesh/sample.hpp"
#include "mesh/fixtures.hpp"
#include "support/catch.hpp"

namespace {

using V3 = Eigen::Vector3d;
using Points = std::vector<V3>;

/// Closed form of the count, in long double: Σ_i (⌊(L2/d)(1 − i·d/L1)⌋ + 1), with a tolerance
/// that keeps rows ending exactly on the far edge (the boundary values are chosen away from it).
std::size_t closed_form_count(long double l1, long double l2, long double d) {
  std::size_t n = 0;
  const long double tol = 1e-12L;
  for (long double i = 0; i * d / l1 <= 1 + tol; i += 1)
    n += static_cast<std::size_t>(std::floor(l2 / d * (1 - i * d / l1) + tol)) + 1;
  return n;
}

/// Barycentric coordinates of p in (a, b, c) (p assumed in the plane), plus its distance to it.
Eigen::Vector4d barycentric(const V3& p, const V3& a, const V3& b, const V3& c) {
  const V3 n = (b - a).cross(c - a);
  const double area2 = n.squaredNorm();
  const double wa = (b - p).cross(c - p).dot(n) / area2;
  const double wb = (c - p).cross(a - p).dot(n) / area2;
  const double wc = 1.0 - wa - wb;
  const double off = std::abs((p - a).dot(n.normalized()));
  return {wa, wb, wc, off};
}

double min_pair_distance(const Points& p) {
  double best = std::numeric_limits<double>::infinity();
  for (std::size_t i = 0; i < p.size(); ++i)
    for (std::size_t j = i + 1; j < p.size(); ++j) best = std::min(best, (p[i] - p[j]).norm());
  return best;
}

Eigen::Matrix3d random_rotation(std::mt19937_64& rng) {
  std::normal_distribution<double> g;
  return Eigen::Quaterniond(g(rng), g(rng), g(rng), g(rng)).normalized().toRotationMatrix();
}

}  // namespace

TEST_CASE("grid sampler: 3-4-5 right triangle matches the integer closed form at d = 1/k",
          "[mesh][grid]") {
  std::mt19937_64 rng(7);
  for (int k = 1; k <= 6; ++k) {
    // Integer form with L1 = 5k, L2 = 3k grid steps: Σ_{i=0}^{5k} (⌊3(5k − i)/5⌋ + 1).
    std::size_t expected = 0;
    for (int i = 0; i <= 5 * k; ++i)
      expected += static_cast<std::size_t>((3 * (5 * k - i)) / 5 + 1);
    const Eigen::Matrix3d R = random_rotation(rng);
    const V3 t(0.3, -1.2, 2.5);
    // Right angle at q; sides 3 (q–r), 4 (q–s), 5 (r–s).
    const V3 q = R * V3(0, 0, 0) + t, r = R * V3(3, 0, 0) + t, s = R * V3(0, 4, 0) + t;
    const double d = 1.0 / k;
    Points out;
    REQUIRE(cadfit::sample_triangle_grid(q, r, s, d, out) == expected);
    REQUIRE(out.size() == expected);
    // a joins the shortest (3) and longest (5) sides: it is r. The first step runs along the
    // shortest side a→c = r→q, the rows step along the longest side a→b = r→s.
    CHECK((out[0] - r).norm() < 1e-12);
    CHECK((out[1] - (r + d * (q - r).normalized())).norm() < 1e-12);
    const std::size_t first_row = static_cast<std::size_t>(3 * k + 1);
    CHECK((out[first_row] - (r + d * (s - r).normalized())).norm() < 1e-12);
    // All three vertices are lattice points here (the sides are multiples of d).
    for (const V3& v : {q, r, s}) {
      double best = 1e9;
      for (const V3& p : out) best = std::min(best, (p - v).norm());
      CHECK(best < 1e-9);
    }
    // The lattice angle at a is 53.1° (cos = 3/5) < 60°, so its shortest vector is
    // g1 − g2 with |g1 − g2| = d·sqrt(2 − 2·cos) = 0.894d.
    const double cos_a = 0.6;
    const double lattice_min = std::min(d, d * std::sqrt(2.0 - 2.0 * cos_a));
    CHECK(min_pair_distance(out) == Approx(lattice_min).epsilon(1e-9));
  }
}

TEST_CASE("grid sampler: the count does not depend on the vertex order", "[mesh][grid]") {
  const V3 v[3] = {V3(0.1, 0.2, 0.3), V3(2.7, 0.4, -0.1), V3(0.9, 1.9, 0.5)};
  const int perms[6][3] = {{0, 1, 2}, {1, 2, 0}, {2, 0, 1}, {0, 2, 1}, {2, 1, 0}, {1, 0, 2}};
  Points ref;
  cadfit::sample_triangle_grid(v[0], v[1], v[2], 0.13, ref);
  REQUIRE(ref.size() > 50);
  for (const auto& p : perms) {
    Points out;
    cadfit::sample_triangle_grid(v[p[0]], v[p[1]], v[p[2]], 0.13, out);
    REQUIRE(out.size() == ref.size());
    for (std::size_t i = 0; i < out.size(); ++i) CHECK((out[i] - ref[i]).norm() == 0.0);
  }
}

TEST_CASE("grid sampler: obtuse and needle triangles match the closed form and lie on the triangle",
          "[mesh][grid]") {
  struct Case {
    V3 a, b, c;
    double d;
  };
  const Case cases[] = {
      {V3(0, 0, 0), V3(10, 0, 0), V3(1.3, 1.1, 0), 0.37},           // obtuse at c
      {V3(0, 0, 0), V3(10, 0, 0), V3(-2.1, 0.7, 0.2), 0.29},        // obtuse at a of the input
      {V3(0, 0, 0), V3(100, 0, 0), V3(50.3, 0.01, 0), 1.01},        // needle (flat)
      {V3(0, 0, 0), V3(100, 0, 0), V3(100.3, 0.002, 0.001), 0.77},  // needle (sliver past b)
      {V3(1, 1, 1), V3(1.5, 1.2, 0.9), V3(1.1, 1.45, 1.3), 0.011},  // small, general
  };
  for (const Case& cs : cases) {
    // Independent labelling: the longest side, then the shortest.
    const double lab = (cs.b - cs.a).norm(), lbc = (cs.c - cs.b).norm(), lca = (cs.a - cs.c).norm();
    const double l1 = std::max({lab, lbc, lca}), l2 = std::min({lab, lbc, lca});
    Points out;
    const std::size_t n = cadfit::sample_triangle_grid(cs.a, cs.b, cs.c, cs.d, out);
    CHECK(n == closed_form_count(l1, l2, cs.d));
    const double scale = l1;
    for (const V3& p : out) {
      const Eigen::Vector4d w = barycentric(p, cs.a, cs.b, cs.c);
      INFO("p = " << p.transpose() << "  w = " << w.transpose());
      // Distance outside the triangle is bounded by the inside tolerance times a side.
      CHECK(w(3) < 1e-9 * scale);
      CHECK(w.head<3>().minCoeff() > -1e-6);
    }
  }
}

TEST_CASE("grid sampler: float input gives the same points as double", "[mesh][grid]") {
  const Eigen::Vector3f a(0, 0, 0), b(1, 0, 0), c(0.25f, 0.5f, 0);
  std::vector<Eigen::Vector3f> out_f;
  Points out_d;
  cadfit::sample_triangle_grid(a, b, c, 0.125f, out_f);
  cadfit::sample_triangle_grid(V3(a.cast<double>()), V3(b.cast<double>()), V3(c.cast<double>()),
                               0.125, out_d);
  REQUIRE(out_f.size() == out_d.size());
  for (std::size_t i = 0; i < out_f.size(); ++i)
    CHECK((out_f[i].cast<double>() - out_d[i]).norm() < 1e-6);
}

TEST_CASE("grid sampler: degenerate triangles emit nothing, bad spacing throws", "[mesh][grid]") {
  Points out;
  CHECK(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(1, 1, 1), V3(2, 2, 2), 0.1, out) ==
        0);  // collinear
  CHECK(cadfit::sample_triangle_grid(V3(1, 2, 3), V3(1, 2, 3), V3(1, 2, 3), 0.1, out) ==
        0);  // a point
  CHECK(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(0, 0, 0), V3(0, 1, 0), 0.1, out) ==
        0);  // a segment
  CHECK(out.empty());
  CHECK_THROWS_AS(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), 0.0, out),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0), -1.0, out),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(1, 0, 0), V3(0, 1, 0),
                                               std::numeric_limits<double>::quiet_NaN(), out),
                  cadfit::Error);
  // A triangle smaller than d still emits its vertex a.
  CHECK(cadfit::sample_triangle_grid(V3(0, 0, 0), V3(0.01, 0, 0), V3(0, 0.02, 0), 1.0, out) == 1);
}

TEST_CASE("grid sampler: the samples at d are a subset of the samples at d/2", "[mesh][grid]") {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (int trial = 0; trial < 20; ++trial) {
    const V3 a(u(rng), u(rng), u(rng)), b(u(rng), u(rng), u(rng)), c(u(rng), u(rng), u(rng));
    const double d = 0.05 + 0.1 * (u(rng) + 1);
    Points coarse, fine;
    cadfit::sample_triangle_grid(a, b, c, d, coarse);
    cadfit::sample_triangle_grid(a, b, c, d / 2, fine);
    CHECK(fine.size() >= coarse.size());
    for (const V3& p : coarse) {
      // Exact membership: the positions are computed identically.
      CHECK(std::find(fine.begin(), fine.end(), p) != fine.end());
    }
  }
}

TEST_CASE("mesh grid sampler: a square of two triangles emits its shared diagonal once",
          "[mesh][grid]") {
  cadfit::TriangleMeshD m;
  m.vertices.resize(3, 4);
  m.vertices << 0, 1, 1, 0, 0, 0, 1, 1, 0, 0, 0, 0;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  for (double d : {0.25, 0.1, 0.07}) {
    Points all;
    cadfit::sample_triangle_grid(m.corner(0, 0), m.corner(0, 1), m.corner(0, 2), d, all);
    cadfit::sample_triangle_grid(m.corner(1, 0), m.corner(1, 1), m.corner(1, 2), d, all);
    // Brute-force union: points within 1e-9 of an earlier one are the same point.
    Points unique;
    for (const V3& p : all)
      if (std::none_of(unique.begin(), unique.end(),
                       [&](const V3& q) { return (p - q).norm() < 1e-9; }))
        unique.push_back(p);
    REQUIRE(unique.size() < all.size());  // the diagonal is shared
    const cadfit::CloudD cloud = cadfit::sample_mesh_grid(m, d);
    CHECK(cloud.size() == unique.size());
    REQUIRE(cloud.has_normals());
    Points got;
    for (std::size_t i = 0; i < cloud.size(); ++i) {
      got.push_back(cloud.point(i));
      CHECK((cloud.normal(i) - V3(0, 0, 1)).norm() < 1e-12);
    }
    // Both lattices put the same points on the diagonal here, so no two samples are closer
    // than the lattice's own minimum (45° at a: 2d·sin(22.5°) = 0.765d).
    CHECK(min_pair_distance(got) > 0.76 * d);
  }
}

TEST_CASE("mesh grid sampler: box and sphere have no duplicates, normals face out",
          "[mesh][grid]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  const cadfit::CloudD c = cadfit::sample_mesh_grid(box, 0.05);
  Points p;
  for (std::size_t i = 0; i < c.size(); ++i) p.push_back(c.point(i));
  CHECK(min_pair_distance(p) >= 1e-3 * 0.05);
  // Each point lies on the face plane its normal names.
  for (std::size_t i = 0; i < c.size(); ++i) {
    const V3 n = c.normal(i), x = c.point(i);
    int axis;
    n.cwiseAbs().maxCoeff(&axis);
    REQUIRE(std::abs(n(axis)) == Approx(1.0));
    const double plane = n(axis) > 0 ? V3(1.0, 0.6, 0.4)(axis) : 0.0;
    CHECK(std::abs(x(axis) - plane) < 1e-12);
  }
  // Surface area / spacing² bounds the count: the lattice cell of a right isosceles triangle
  // sampled along hypotenuse and leg is d²·sin45°, plus boundary rows.
  const double area = box.surface_area();
  CHECK(static_cast<double>(c.size()) > area / (0.05 * 0.05));

  const auto sphere = cadfit_test::make_uv_sphere(16, 24, 1.0f);
  const cadfit::CloudF s = cadfit::sample_mesh_grid(sphere, 0.1f);
  Points q;
  for (std::size_t i = 0; i < s.size(); ++i) {
    q.push_back(s.point(i).cast<double>());
    CHECK(s.normal(i).dot(s.point(i)) > 0.9f);  // outward, nearly radial
  }
  CHECK(min_pair_distance(q) >= 1e-3 * 0.1 * 0.99);

  // Thinning mode: every pair at least merge_fraction·d apart.
  cadfit::GridSampleOptions thin;
  thin.merge_fraction = 0.5;
  const cadfit::CloudF t = cadfit::sample_mesh_grid(sphere, 0.1f, thin);
  Points r;
  for (std::size_t i = 0; i < t.size(); ++i) r.push_back(t.point(i).cast<double>());
  CHECK(t.size() < s.size());
  CHECK(min_pair_distance(r) >= 0.5 * 0.1 * 0.999);
}

TEST_CASE("mesh grid sampler: samples at d are (numerically) in the samples at d/2",
          "[mesh][grid]") {
  const auto sphere = cadfit_test::make_uv_sphere(10, 14, 2.0);
  const cadfit::CloudD coarse = cadfit::sample_mesh_grid(sphere, 0.2);
  const cadfit::CloudD fine = cadfit::sample_mesh_grid(sphere, 0.1);
  const cadfit::KdTree<double> tree(fine.points);
  double worst = 0;
  for (std::size_t i = 0; i < coarse.size(); ++i)
    worst = std::max(worst, std::sqrt(tree.nearest(coarse.point(i)).squared_distance));
  CHECK(worst < 1e-3 * 0.1);
  CHECK(fine.size() * 2 > 5 * coarse.size());
}

TEST_CASE("mesh grid sampler: rejects bad input", "[mesh][grid]") {
  auto box = cadfit_test::make_box(1.0, 1.0, 1.0);
  CHECK_THROWS_AS(cadfit::sample_mesh_grid(box, 0.0), cadfit::Error);
  cadfit::GridSampleOptions o;
  o.max_points = 100;
  CHECK_THROWS_AS(cadfit::sample_mesh_grid(box, 0.01, o), cadfit::Error);
  o = {};
  o.merge_fraction = 2.0;
  CHECK_THROWS_AS(cadfit::sample_mesh_grid(box, 0.1, o), cadfit::Error);
  box.triangles(0, 0) = 99;
  CHECK_THROWS_AS(cadfit::sample_mesh_grid(box, 0.1), cadfit::Error);
  CHECK_THROWS_AS(cadfit::sample_mesh_grid(cadfit::TriangleMeshD{}, 0.1), cadfit::Error);
}

TEST_CASE("random sampler: reproducible, on the surface, area-weighted", "[mesh][random]") {
  // Two coplanar triangles with areas 1 and 3.
  cadfit::TriangleMeshD m;
  m.vertices.resize(3, 6);
  m.vertices << 0, 2, 0, 10, 13, 10, 0, 0, 1, 0, 0, 2, 0, 0, 0, 0, 0, 0;
  m.triangles.resize(3, 2);
  m.triangles << 0, 3, 1, 4, 2, 5;
  REQUIRE(m.face_area(0) == Approx(1.0));
  REQUIRE(m.face_area(1) == Approx(3.0));
  const std::size_t n = 40000;
  const cadfit::CloudD a = cadfit::sample_mesh_random(m, n, 42);
  const cadfit::CloudD b = cadfit::sample_mesh_random(m, n, 42);
  const cadfit::CloudD c = cadfit::sample_mesh_random(m, n, 43);
  REQUIRE(a.size() == n);
  REQUIRE(a.has_normals());
  CHECK(a.points == b.points);
  CHECK(a.points != c.points);
  std::size_t in_first = 0;
  V3 mean_first = V3::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const V3 p = a.point(i);
    const bool first = p.x() < 5;
    const int f = first ? 0 : 1;
    const Eigen::Vector4d w = barycentric(p, m.corner(f, 0), m.corner(f, 1), m.corner(f, 2));
    CHECK(w.head<3>().minCoeff() > -1e-12);
    CHECK((a.normal(i) - V3(0, 0, 1)).norm() < 1e-12);
    if (first) {
      ++in_first;
      mean_first += p;
    }
  }
  // Binomial: p = 0.25, σ = sqrt(n·p·(1−p)) ≈ 87; 5σ.
  CHECK(std::abs(static_cast<double>(in_first) - 0.25 * n) < 5 * 87.0);
  // Uniform inside the triangle: the mean is the centroid (σ of each coordinate ≲ 0.5/√n1).
  mean_first /= static_cast<double>(in_first);
  const V3 centroid = (m.corner(0, 0) + m.corner(0, 1) + m.corner(0, 2)) / 3.0;
  CHECK((mean_first - centroid).norm() < 0.03);
  CHECK(cadfit::sample_mesh_random(m, 0, 1).empty());

  cadfit::TriangleMeshD flat = m;
  flat.vertices.row(1).setZero();
  CHECK_THROWS_AS(cadfit::sample_mesh_random(flat, 10, 1), cadfit::Error);
}

TEST_CASE("scan spacing: median nearest-neighbour distance of a regular grid", "[mesh][spacing]") {
  const double h = 0.013;
  std::vector<Eigen::Vector3f> grid;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 30; ++j) grid.emplace_back(float(i * h), float(j * h), 0.5f);
  CHECK(cadfit::scan_spacing(grid) == Approx(h).epsilon(1e-5));
  CHECK(cadfit::spacing_for_scan(grid) == Approx(0.8 * h).epsilon(1e-5));
  CHECK(cadfit::spacing_for_scan(grid, 0.5) == Approx(0.5 * h).epsilon(1e-5));
  CHECK(cadfit::scan_spacing(grid, 7) == Approx(h).epsilon(1e-5));  // subsampled queries
  // Brute-force median on random points.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0, 1);
  Eigen::Matrix3Xd r(3, 301);
  for (int i = 0; i < 301; ++i) r.col(i) = V3(u(rng), u(rng), u(rng));
  std::vector<double> nn;
  for (int i = 0; i < 301; ++i) {
    double best = 1e9;
    for (int j = 0; j < 301; ++j)
      if (j != i) best = std::min(best, (r.col(i) - r.col(j)).norm());
    nn.push_back(best);
  }
  std::sort(nn.begin(), nn.end());
  CHECK(cadfit::scan_spacing(r) == Approx(nn[150]).epsilon(1e-12));
  CHECK_THROWS_AS(cadfit::scan_spacing(std::vector<Eigen::Vector3f>(1)), cadfit::Error);
  CHECK_THROWS_AS(cadfit::spacing_for_scan(grid, 0.0), cadfit::Error);
}

TEST_CASE("scan spacing looks past exact duplicates; all-coincident clouds are named",
          "[mesh][spacing]") {
  const double h = 0.02;
  std::vector<Eigen::Vector3d> grid;
  for (int i = 0; i < 30; ++i)
    for (int j = 0; j < 20; ++j) grid.emplace_back(i * h, j * h, 1.0);
  const std::size_t distinct = grid.size();
  // Real scans repeat points (PCL's room_scan1: half of them): every point twice, some 5 times.
  for (std::size_t i = 0; i < distinct; ++i) grid.push_back(grid[i]);
  for (std::size_t i = 0; i < distinct; i += 7)
    for (int c = 0; c < 3; ++c) grid.push_back(grid[i]);
  CHECK(cadfit::scan_spacing(grid) == Approx(h).epsilon(1e-9));
  const std::vector<Eigen::Vector3d> same(10, Eigen::Vector3d(1, 2, 3));
  try {
    (void)cadfit::scan_spacing(same);
    FAIL("no error for coincident points");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::degenerate_input);
    CHECK(std::string(e.what()).find("coincide") != std::string::npos);
  }
}

namespace {

/// Reference for `sample_mesh_grid`: every face's lattice (sample_triangle_grid in double, faces
/// in index order), then the greedy merge by brute force over the kept points.
template <class S>
void reference_grid(const cadfit::TriangleMesh<S>& m, double d, double merge_fraction,
                    Points& points, Points& normals) {
  const double r = merge_fraction * d;
  for (std::size_t f = 0; f < m.triangle_count(); ++f) {
    const V3 a = m.corner(f, 0).template cast<double>(), b = m.corner(f, 1).template cast<double>(),
             c = m.corner(f, 2).template cast<double>();
    Points face;
    cadfit::sample_triangle_grid(a, b, c, d, face);
    const V3 n = (b - a).cross(c - a).normalized();
    for (const V3& p : face) {
      if (r > 0 && std::any_of(points.begin(), points.end(),
                               [&](const V3& q) { return (p - q).squaredNorm() < r * r; }))
        continue;
      points.push_back(p);
      normals.push_back(n);
    }
  }
}

template <class S>
void check_grid_matches_reference(const cadfit::TriangleMesh<S>& m, double d,
                                  double merge_fraction) {
  Points ref_p, ref_n;
  reference_grid(m, static_cast<double>(static_cast<S>(d)), merge_fraction, ref_p, ref_n);
  cadfit::GridSampleOptions o;
  o.merge_fraction = merge_fraction;
  const cadfit::Cloud<S> got = cadfit::sample_mesh_grid(m, static_cast<S>(d), o);
  INFO("d = " << d << ", merge_fraction = " << merge_fraction << ", faces " << m.triangle_count());
  REQUIRE(got.size() == ref_p.size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    INFO("point " << i);
    CHECK(got.point(i) == ref_p[i].cast<S>());
    CHECK(got.normal(i) == ref_n[i].cast<S>());
  }
}

/// The faces of a mesh, for `holding`: the lowest index of a face of positive area that holds p
/// (barycentric coordinates ≥ −1e-9, within 1e-9 of the plane), or −1. The plane test comes
/// first (as `barycentric` computes it, so the same bits), which rejects nearly every face
/// before the barycentric coordinates: 200,000 points against 169 faces took 2 s without it.
struct FaceLocator {
  struct Face {
    V3 a, b, c, unit_normal;
    std::size_t index;
  };
  std::vector<Face> faces;
  explicit FaceLocator(const cadfit::TriangleMeshD& m) {
    for (std::size_t f = 0; f < m.triangle_count(); ++f) {
      if (!(m.face_area(f) > 0)) continue;
      const V3 a = m.corner(f, 0), b = m.corner(f, 1), c = m.corner(f, 2);
      faces.push_back({a, b, c, (b - a).cross(c - a).normalized(), f});
    }
  }
  [[nodiscard]] int holding(const V3& p) const {
    for (const Face& f : faces) {
      if (!(std::abs((p - f.a).dot(f.unit_normal)) < 1e-9)) continue;
      const Eigen::Vector4d w = barycentric(p, f.a, f.b, f.c);
      if (w.head<3>().minCoeff() > -1e-9 && w(3) < 1e-9) return static_cast<int>(f.index);
    }
    return -1;
  }
};

}  // namespace

TEST_CASE("mesh grid sampler: identical to per-face lattices plus a brute-force greedy merge",
          "[mesh][grid]") {
  const auto box = cadfit_test::make_box(1.0, 0.6, 0.4);
  check_grid_matches_reference(box, 0.05, 1e-3);
  check_grid_matches_reference(box, 0.07, 0.0);
  check_grid_matches_reference(box, 0.05, 0.7);
  const auto sphere = cadfit_test::make_uv_sphere(10, 14, 2.0);
  check_grid_matches_reference(sphere, 0.2, 1e-3);
  check_grid_matches_reference(sphere, 0.2, 0.5);
  check_grid_matches_reference(cadfit_test::make_uv_sphere(16, 24, 1.0f), 0.1, 1e-3);
  // Duplicated and reversed faces: their copies go, the first emission (and its normal) stays.
  cadfit::TriangleMeshD twice = cadfit_test::make_box(1.0, 1.0, 1.0);
  const Eigen::Index t = twice.triangles.cols();
  twice.triangles.conservativeResize(3, 2 * t);
  twice.triangles.rightCols(t) = twice.triangles.leftCols(t).colwise().reverse();
  check_grid_matches_reference(twice, 0.1, 1e-3);
  // Faces far smaller than d: each emits its vertex a, most of which are shared.
  check_grid_matches_reference(cadfit_test::make_uv_sphere(30, 40, 1.0), 0.3, 1e-3);
}

TEST_CASE("random sampler: per-face counts follow the area shares (chi-square)", "[mesh][random]") {
  // UV sphere: the pole triangles are far smaller than the equator's, so a sampler that ignored
  // area (or mixed up faces) fails by far; plus a zero-area face that must get nothing.
  cadfit::TriangleMeshD m = cadfit_test::make_uv_sphere(8, 12, 1.0);
  const Eigen::Index t = m.triangles.cols();
  m.triangles.conservativeResize(3, t + 1);
  m.triangles.col(t) << 2, 2, 3;
  const std::size_t faces = m.triangle_count(), n = 200'000;
  const cadfit::CloudD c = cadfit::sample_mesh_random(m, n, 2024);
  REQUIRE(c.size() == n);
  // Failures counted, one assertion each after the loop (400,000 REQUIREs were most of this
  // case's time under the sanitizers).
  std::vector<double> count(faces, 0.0);
  std::size_t off_surface = 0, bad_normals = 0;
  const FaceLocator locator(m);
  for (std::size_t i = 0; i < n; ++i) {
    const int f = locator.holding(c.point(i));
    if (f < 0) {
      ++off_surface;
      continue;
    }
    if (!std::isfinite(c.normal(i).norm())) ++bad_normals;
    count[static_cast<std::size_t>(f)] += 1;
  }
  REQUIRE(off_surface == 0);
  REQUIRE(bad_normals == 0);
  CHECK(count[faces - 1] == 0.0);
  const double total = m.surface_area();
  // faces − 2 = 167 degrees of freedom: mean 167, σ = √334 ≈ 18.3; the bound is mean + 8σ.
  const double bound = 167.0 + 8 * 18.3;
  double chi2 = 0.0, chi2_face_uniform = 0.0;
  for (std::size_t f = 0; f + 1 < faces; ++f) {
    const double expected = m.face_area(f) / total * static_cast<double>(n);
    chi2 += (count[f] - expected) * (count[f] - expected) / expected;
    // What a sampler that picked faces uniformly (ignoring area) would score, in expectation.
    const double uniform = static_cast<double>(n) / static_cast<double>(faces - 1);
    chi2_face_uniform += (uniform - expected) * (uniform - expected) / expected;
  }
  REQUIRE(chi2_face_uniform > 20 * bound);  // the test tells area weighting from face count
  INFO("chi2 = " << chi2);
  CHECK(chi2 < bound);
}

TEST_CASE("point merge: greedy merge matches brute force, any radius", "[mesh][grid]") {
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  for (const double radius : {0.002, 0.05, 0.3}) {
    Points p;
    for (int i = 0; i < 2000; ++i) p.emplace_back(u(rng), u(rng), 0.1 * u(rng));
    for (int i = 0; i < 200; ++i) p.push_back(p[static_cast<std::size_t>(i) * 7]);  // copies
    // Pairs just outside the radius (kept) and just inside it (dropped).
    p.push_back(V3(2, 2, 2));
    p.push_back(V3(2 + 1.001 * radius, 2, 2));
    p.push_back(V3(3, 3, 3));
    p.push_back(V3(3, 3, 3 + 0.999 * radius));
    const std::vector<char> keep = cadfit::detail::merge_close_points(p, radius);
    Points kept;
    std::size_t mismatches = 0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const bool expect = std::none_of(kept.begin(), kept.end(), [&](const V3& q) {
        return (p[i] - q).squaredNorm() < radius * radius;
      });
      if (expect) kept.push_back(p[i]);
      if (static_cast<bool>(keep[i]) != expect) ++mismatches;
    }
    CHECK(mismatches == 0);
    CHECK(keep[p.size() - 3] == 1);
    CHECK(keep[p.size() - 1] == 0);
  }
}
