// The depth renderer against the analytic depth of a plane and a sphere, occlusion between
// objects, near-plane clipping, and consistency with back-projection.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <utility>
#include <vector>

#include <Eigen/Geometry>

#include <cadfit/camera/backproject.hpp>
#include <cadfit/mesh/render.hpp>

#include "support/catch.hpp"
#include "support/meshes.hpp"

namespace {

cadfit::PinholeIntrinsics camera() {
  return {525, 520, 319.5, 241.25, 640, 480, {}};
}

// A square of half-size h in the model's z = 0 plane, two triangles.
template <class S>
cadfit::TriangleMesh<S> square(S h) {
  cadfit::TriangleMesh<S> m;
  m.vertices.resize(3, 4);
  m.vertices << -h, h, h, -h, -h, -h, h, h, 0, 0, 0, 0;
  m.triangles.resize(3, 2);
  m.triangles << 0, 0, 1, 2, 2, 3;
  return m;
}

// A UV sphere of radius r with `seg` longitudes and seg/2 latitudes; vertices lie on the sphere.
cadfit::TriangleMesh<double> uv_sphere(double r, int seg) {
  return cadfit_test::make_uv_mesh<double>(seg / 2, seg, [r](double th, double ph) {
    return Eigen::Vector3d(r * Eigen::Vector3d(std::sin(th) * std::cos(ph),
                                               std::sin(th) * std::sin(ph), std::cos(th)));
  });
}

Eigen::Vector3d ray(const cadfit::PinholeIntrinsics& K, int u, int v) {
  return {(u - K.cx) / K.fx, (v - K.cy) / K.fy, 1.0};
}

// The renderer's pixel rule for one unclipped mesh, by brute force: every pixel centre of the
// image against every triangle (edge-function weights signed by the area, all >= 0 inside;
// 1/z interpolated; the nearest wins, the first drawn on a tie), with the projection and the
// arithmetic the class documents. Depth and triangle index per pixel.
struct Reference {
  std::vector<float> depth;
  std::vector<std::int32_t> triangle;
};
Reference brute_force_render(const cadfit::TriangleMeshD& mesh,
                             const cadfit::PinholeIntrinsics& K) {
  const auto n = static_cast<std::size_t>(K.width * K.height);
  Reference out{std::vector<float>(n, 0.f), std::vector<std::int32_t>(n, -1)};
  std::vector<double> zbuf(n, std::numeric_limits<double>::infinity());
  const auto project = [&](const Eigen::Vector3d& p) {
    return Eigen::Vector3d(K.fx * p.x() / p.z() + K.cx, K.fy * p.y() / p.z() + K.cy, 1.0 / p.z());
  };
  for (Eigen::Index f = 0; f < mesh.triangles.cols(); ++f) {
    const Eigen::Vector3d a = project(mesh.vertices.col(mesh.triangles(0, f))),
                          b = project(mesh.vertices.col(mesh.triangles(1, f))),
                          c = project(mesh.vertices.col(mesh.triangles(2, f)));
    const double area = (b.x() - a.x()) * (c.y() - a.y()) - (b.y() - a.y()) * (c.x() - a.x());
    if (!(std::abs(area) > 1e-12)) continue;
    const double inv_area = 1.0 / area;
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u) {
        const double x = u, y = v;
        if (x < std::min({a.x(), b.x(), c.x()}) || x > std::max({a.x(), b.x(), c.x()}) ||
            y < std::min({a.y(), b.y(), c.y()}) || y > std::max({a.y(), b.y(), c.y()}))
          continue;
        const double w0 = ((b.x() - x) * (c.y() - y) - (b.y() - y) * (c.x() - x)) * inv_area;
        const double w1 = ((c.x() - x) * (a.y() - y) - (c.y() - y) * (a.x() - x)) * inv_area;
        const double w2 = 1.0 - w0 - w1;
        if (w0 < 0 || w1 < 0 || w2 < 0) continue;
        const double z = 1.0 / (w0 * a.z() + w1 * b.z() + w2 * c.z());
        const auto i = static_cast<std::size_t>(v * K.width + u);
        if (!(z < zbuf[i])) continue;
        zbuf[i] = z;
        out.depth[i] = static_cast<float>(z);
        out.triangle[i] = static_cast<std::int32_t>(f);
      }
  }
  return out;
}

}  // namespace

TEST_CASE("the rasteriser draws exactly the pixels of the brute-force pixel rule", "[render]") {
  // Random triangles of every shape in front of the camera: slivers (a cylinder's side), large
  // and tiny ones, both windings, and triangles with integer pixel coordinates, whose edges pass
  // exactly through pixel centres (ties of the inside test). Depth and triangle index of every
  // pixel must have the brute force's bits.
  cadfit::PinholeIntrinsics K{100, 100, 40, 30, 80, 60, {}};
  std::mt19937 rng(17);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  for (int round = 0; round < 6; ++round) {
    cadfit::TriangleMeshD mesh;
    const int n = 300;
    mesh.vertices.resize(3, 3 * n);
    mesh.triangles.resize(3, n);
    for (int f = 0; f < n; ++f) {
      const double z = 0.5 + U(rng);
      // pixel coordinates of the three corners, then back to the camera frame at depths near z
      Eigen::Vector2d px[3];
      const int kind = f % 4;
      const Eigen::Vector2d centre(-10 + 100 * U(rng), -10 + 80 * U(rng));
      for (auto& p : px) {
        if (kind == 0) {  // sliver: long in one direction, under two pixels wide
          const double t = 60 * (U(rng) - 0.5), w = 2 * U(rng);
          const double ang = 3.2 * U(rng);
          p = centre + Eigen::Vector2d(std::cos(ang) * t - std::sin(ang) * w,
                                       std::sin(ang) * t + std::cos(ang) * w);
        } else if (kind == 1) {  // large
          p = centre + Eigen::Vector2d(60 * (U(rng) - 0.5), 60 * (U(rng) - 0.5));
        } else if (kind == 2) {  // tiny
          p = centre + Eigen::Vector2d(3 * U(rng), 3 * U(rng));
        } else {  // integer pixel coordinates: edges through pixel centres
          p = Eigen::Vector2d(std::round(centre.x() + 20 * (U(rng) - 0.5)),
                              std::round(centre.y() + 20 * (U(rng) - 0.5)));
        }
      }
      for (int k = 0; k < 3; ++k) {
        const double zk = kind == 3 ? z : z * (1.0 + 0.2 * (U(rng) - 0.5));
        mesh.vertices.col(3 * f + k) << (px[k].x() - K.cx) / K.fx * zk,
            (px[k].y() - K.cy) / K.fy * zk, zk;
        mesh.triangles(k, f) = static_cast<std::uint32_t>(3 * f + k);
      }
    }
    const Reference ref = brute_force_render(mesh, K);
    cadfit::DepthRenderer r(K);
    r.draw(mesh, cadfit::Similarity3d{});
    std::size_t drawn = 0, same_depth = 0, same_triangle = 0;
    for (std::size_t i = 0; i < ref.depth.size(); ++i) {
      drawn += ref.triangle[i] >= 0;
      same_depth += r.depth().data[i] == ref.depth[i];
      same_triangle += r.triangles().data[i] == ref.triangle[i];
    }
    CHECK(drawn > ref.depth.size() / 2);
    CHECK(same_depth == ref.depth.size());
    CHECK(same_triangle == ref.depth.size());
    // depth only: the same depth bits, no label or triangle buffers
    cadfit::DepthRenderer d(K, 1e-3, true);
    d.draw(mesh, cadfit::Similarity3d{});
    CHECK(d.labels().data.empty());
    CHECK(d.triangles().data.empty());
    // drawn(): the bounding box of the pixels drawn, in either mode
    int u0 = K.width, v0 = K.height, u1 = 0, v1 = 0;
    for (int v = 0; v < K.height; ++v)
      for (int u = 0; u < K.width; ++u)
        if (ref.triangle[static_cast<std::size_t>(v * K.width + u)] >= 0) {
          u0 = std::min(u0, u);
          v0 = std::min(v0, v);
          u1 = std::max(u1, u + 1);
          v1 = std::max(v1, v + 1);
        }
    for (const cadfit::PixelBounds& b : {r.drawn(), d.drawn()}) {
      CHECK(b.u0 == u0);
      CHECK(b.v0 == v0);
      CHECK(b.u1 == u1);
      CHECK(b.v1 == v1);
    }
    const cadfit::Image<float> depth = std::move(d).take_depth();
    CHECK(depth.data == r.depth().data);
    // depth only, the mesh in two draws (the second drawn over the first), after a clear: the
    // bits of the one draw (each draw writes the depth of the pixels it drew when it ends)
    auto first = mesh, second = mesh;
    const Eigen::Index half = mesh.triangles.cols() / 2;
    first.triangles = mesh.triangles.leftCols(half);
    second.triangles = mesh.triangles.rightCols(mesh.triangles.cols() - half);
    cadfit::DepthRenderer two(K, 1e-3, true);
    two.draw(second, cadfit::Similarity3d{});
    two.clear();
    CHECK(two.drawn().empty());
    two.draw(first, cadfit::Similarity3d{});
    two.draw(second, cadfit::Similarity3d{});
    CHECK(two.depth().data == r.depth().data);
    CHECK(two.drawn().u0 == u0);
    CHECK(two.drawn().v1 == v1);
    r.clear();
    CHECK(r.drawn().empty());
  }
}

TEMPLATE_TEST_CASE("rendered depth of a tilted plane equals the analytic ray-plane depth",
                   "[render]", float, double) {
  using S = TestType;
  const auto K = camera();
  // Model in millimetres, drawn in metres (scale 0.001), tilted 35° about x and 20° about y.
  cadfit::Similarity3<S> T;
  T.rotation = (Eigen::AngleAxis<S>(S(0.61), Eigen::Matrix<S, 3, 1>::UnitX()) *
                Eigen::AngleAxis<S>(S(0.35), Eigen::Matrix<S, 3, 1>::UnitY()))
                   .toRotationMatrix();
  T.translation = {S(0.05), S(-0.03), S(1.2)};
  T.scale = S(0.001);
  cadfit::DepthRenderer r(K);
  r.draw(square<S>(S(300)), T, 7);
  const Eigen::Vector3d n = T.rotation.col(2).template cast<double>();
  const double c = n.dot(T.translation.template cast<double>());
  // Corners of the drawn square in the image, for an inside test with margin.
  const auto sq = square<double>(0.3);
  const cadfit::Similarity3d Td = T.template cast<double>();
  Eigen::Matrix<double, 2, 4> corners;
  for (int i = 0; i < 4; ++i) {
    Eigen::Vector3d p = Td.rotation * sq.vertices.col(i) + Td.translation;
    corners.col(i) = K.project(p);
  }
  int inside = 0, outside = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      // Signed distances to the projected quad's edges (convex): > 0.5 px inside, < -0.5 outside.
      double dmin = 1e9;
      for (int e = 0; e < 4; ++e) {
        const Eigen::Vector2d a = corners.col(e), b = corners.col((e + 1) % 4);
        const Eigen::Vector2d t = (b - a).normalized();
        const double d = t.x() * (v - a.y()) - t.y() * (u - a.x());
        dmin = std::min(dmin, d);
      }
      const float z = r.depth()(u, v);
      if (std::abs(dmin) < 0.5) continue;
      const bool expect_inside = dmin > 0;
      if (expect_inside) {
        ++inside;
        const double z_true = c / n.dot(ray(K, u, v));
        REQUIRE(z == Approx(z_true).epsilon(std::is_same_v<S, float> ? 2e-5 : 1e-6));
        REQUIRE(r.labels()(u, v) == 7);
        REQUIRE(r.triangles()(u, v) >= 0);
      } else {
        ++outside;
        REQUIRE(z == 0.f);
        REQUIRE(r.labels()(u, v) == 0);
        REQUIRE(r.triangles()(u, v) == -1);
      }
    }
  CHECK(inside > 10000);
  CHECK(outside > 10000);
}

TEST_CASE("rendered depth of a sphere is within the tessellation error of the analytic sphere",
          "[render]") {
  const auto K = camera();
  const double radius = 0.15;
  const int seg = 128;
  const Eigen::Vector3d centre(-0.04, 0.02, 0.9);
  cadfit::DepthRenderer r(K);
  r.draw(uv_sphere(radius, seg), cadfit::Similarity3d::translation_only(centre), 3);
  // The inscribed polyhedron lies inside the sphere by at most r(1 - cos(pi/seg)) per direction
  // (twice that at a facet's centre across both angles).
  const double sagitta = 2 * radius * (1 - std::cos(std::numbers::pi / seg));
  int hits = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const Eigen::Vector3d d = ray(K, u, v);
      // Ray x = t d, |t d - c|^2 = r^2; depth z = t (d.z = 1).
      const double a = d.squaredNorm(), b = -2 * d.dot(centre),
                   cc = centre.squaredNorm() - radius * radius;
      const double disc = b * b - 4 * a * cc;
      const double dist =
          std::sqrt(std::max(0.0, (d.cross(centre)).squaredNorm() / a));  // ray-centre distance
      if (dist < radius * 0.97) {
        ++hits;
        const double t = (-b - std::sqrt(disc)) / (2 * a);
        const double z = r.depth()(u, v);
        REQUIRE(z >= t - 1e-6);  // never in front of the true sphere
        // Depth error along the ray grows as the surface tilts: bound by sagitta / cos(incidence).
        const Eigen::Vector3d p = t * d;
        const double cos_inc = std::abs((p - centre).normalized().dot(d.normalized()));
        REQUIRE(z - t <= sagitta / cos_inc * 1.05 + 1e-6);
        REQUIRE(r.labels()(u, v) == 3);
      } else if (dist > radius * 1.01) {
        REQUIRE(r.depth()(u, v) == 0.f);
      }
    }
  CHECK(hits > 10000);
}

TEST_CASE("occlusion between objects and near-plane clipping are exact", "[render]") {
  const auto K = camera();
  cadfit::DepthRenderer r(K);
  // A wall at z = 2 (label 1), then a sphere in front (label 2), then a plane behind the wall
  // (label 3, fully hidden).
  r.draw(square<double>(5.0), cadfit::Similarity3d::translation_only({0, 0, 2}), 1);
  r.draw(uv_sphere(0.2, 64), cadfit::Similarity3d::translation_only({0, 0, 1.0}), 2);
  r.draw(square<double>(5.0), cadfit::Similarity3d::translation_only({0, 0, 3}), 3);
  int sphere = 0;
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      const int l = r.labels()(u, v);
      REQUIRE(l != 3);
      if (l == 1) REQUIRE(r.depth()(u, v) == Approx(2.0));
      if (l == 2) {
        ++sphere;
        REQUIRE(r.depth()(u, v) < 1.0);
      }
    }
  CHECK(sphere > 1000);
  CHECK(r.labels()(320, 241) == 2);

  // A floor plane that passes behind the camera is clipped at the near plane, not wrapped.
  cadfit::DepthRenderer floor(K, 0.05);
  cadfit::Similarity3d Tf;
  Tf.rotation =
      Eigen::AngleAxisd(std::numbers::pi / 2, Eigen::Vector3d::UnitX()).toRotationMatrix();
  Tf.translation = {0, 0.5, 0};  // the plane y = 0.5 (below the camera), spanning z in [-5, 5]
  floor.draw(square<double>(5.0), Tf, 1);
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; u += 7) {
      const float z = floor.depth()(u, v);
      if (v <= K.cy + 1) {
        REQUIRE(z == 0.f);  // the upper half sees no floor
      } else if (z > 0) {
        REQUIRE(z == Approx(0.5 / ((v - K.cy) / K.fy)).epsilon(1e-5));
        REQUIRE(z >= 0.05f - 1e-6f);
      }
    }
  CHECK(floor.depth()(320, 479) == Approx(0.5 / ((479 - K.cy) / K.fy)).epsilon(1e-5));
  floor.clear();
  CHECK(floor.labels()(320, 479) == 0);
  cadfit::PinholeIntrinsics dist = K;
  dist.distortion.k1 = 0.1;
  CHECK_THROWS_AS(cadfit::DepthRenderer(dist), cadfit::Error);
  CHECK_THROWS_AS(r.draw(square<double>(1.0), cadfit::Similarity3d{}, 0), cadfit::Error);
}

TEST_CASE("back-projected rendered depth lies on the rendered surface", "[render][backproject]") {
  const auto K = camera();
  const double radius = 0.1;
  const Eigen::Vector3d centre(0.03, -0.02, 0.7);
  const cadfit::Image<float> depth = cadfit::render_depth(
      uv_sphere(radius, 96), cadfit::Similarity3d::translation_only(centre), K);
  const auto cloud = cadfit::backproject(depth, K);
  REQUIRE(cloud.cloud.size() > 5000);
  const double sagitta = 2 * radius * (1 - std::cos(std::numbers::pi / 96));
  for (std::size_t i = 0; i < cloud.cloud.size(); ++i) {
    const double d = (cloud.cloud.point(i) - centre).norm();
    REQUIRE(d <= radius + 1e-5);
    REQUIRE(d >= radius - sagitta - 1e-5);
  }
}
