#include <cadfit/cloud/cloud.hpp>
#include <cadfit/cloud/eigen.hpp>
#include <cadfit/cloud/similarity.hpp>
#include <cadfit/cloud/traits.hpp>

#include <array>
#include <limits>
#include <vector>

#include "support/adaptors.hpp"
#include "support/catch.hpp"
#include "support/random.hpp"

// A user's own struct, adapted without copying.
struct UserPoint {
  float x, y, z, intensity;
};
// A structure-of-arrays layout, adapted without copying.
struct SoaCloud {
  std::vector<double> xs, ys, zs;
};

template <>
struct cadfit::cloud_traits<std::vector<UserPoint>> {
  using scalar_type = float;
  static std::size_t size(const std::vector<UserPoint>& c) { return c.size(); }
  static Eigen::Map<const Eigen::Vector3f> point(const std::vector<UserPoint>& c, std::size_t i) {
    return Eigen::Map<const Eigen::Vector3f>(&c[i].x);
  }
};
template <>
struct cadfit::cloud_traits<SoaCloud> {
  using scalar_type = double;
  static std::size_t size(const SoaCloud& c) { return c.xs.size(); }
  static Eigen::Vector3d point(const SoaCloud& c, std::size_t i) {
    return {c.xs[i], c.ys[i], c.zs[i]};
  }
};

static_assert(cadfit::PointCloud<Eigen::Matrix3Xf>);
static_assert(cadfit::PointCloud<Eigen::Matrix3Xd>);
static_assert(cadfit::PointCloud<Eigen::MatrixX3d>);
static_assert(cadfit::PointCloud<const Eigen::MatrixX3f&>);
static_assert(cadfit::PointCloud<std::vector<Eigen::Vector3d>>);
static_assert(
    cadfit::PointCloud<std::vector<Eigen::Vector3f, Eigen::aligned_allocator<Eigen::Vector3f>>>);
static_assert(cadfit::PointCloud<std::vector<UserPoint>>);
static_assert(cadfit::PointCloud<SoaCloud>);
static_assert(cadfit::NormalCloud<cadfit::CloudF>);
static_assert(!cadfit::NormalCloud<Eigen::Matrix3Xd>);
// What the concepts must reject:
static_assert(!cadfit::PointCloud<int>);
static_assert(!cadfit::PointCloud<std::vector<int>>);
static_assert(!cadfit::PointCloud<Eigen::Matrix4Xd>);
static_assert(!cadfit::PointCloud<std::vector<Eigen::Vector2d>>);
struct NotACloud {};
template <>
struct cadfit::cloud_traits<NotACloud> {
  using scalar_type = int;  // not floating point
  static std::size_t size(const NotACloud&) { return 0; }
};
static_assert(!cadfit::PointCloud<NotACloud>);

TEMPLATE_TEST_CASE("every adaptor exposes the same points", "[cloud]", float, double) {
  using S = TestType;
  std::mt19937_64 rng(7);
  const Eigen::Matrix<S, 3, Eigen::Dynamic> cols = cadfit_test::random_cloud(rng, 50).cast<S>();
  const Eigen::Matrix<S, Eigen::Dynamic, 3> rows = cols.transpose();
  std::vector<Eigen::Matrix<S, 3, 1>> vec;
  std::vector<Eigen::Matrix<S, 3, 1>, Eigen::aligned_allocator<Eigen::Matrix<S, 3, 1>>> avec;
  for (Eigen::Index i = 0; i < cols.cols(); ++i) {
    vec.push_back(cols.col(i));
    avec.push_back(cols.col(i));
  }
  const cadfit::Cloud<S> owned(cols);
  REQUIRE(cadfit::point_count(cols) == 50);
  REQUIRE(cadfit::point_count(rows) == 50);
  REQUIRE(cadfit::point_count(vec) == 50);
  REQUIRE(cadfit::point_count(owned) == 50);
  for (std::size_t i = 0; i < 50; ++i) {
    CHECK(cadfit::point_at(rows, i) == cols.col(static_cast<Eigen::Index>(i)));
    CHECK(cadfit::point_at(vec, i) == cols.col(static_cast<Eigen::Index>(i)));
    CHECK(cadfit::point_at(avec, i) == cols.col(static_cast<Eigen::Index>(i)));
    CHECK(cadfit::point_at(owned, i) == cols.col(static_cast<Eigen::Index>(i)));
  }
  CHECK_FALSE(cadfit::has_normals(owned));
  CHECK_FALSE(cadfit::has_normals(cols));
  const auto converted = cadfit::to_cloud<double>(rows);
  CHECK(converted.points.isApprox(cols.template cast<double>()));
}

TEST_CASE("user structs adapt without copying", "[cloud]") {
  std::vector<UserPoint> pts{{1, 2, 3, 0.5f}, {4, 5, 6, 0.1f}};
  CHECK(cadfit::point_at(pts, 1) == Eigen::Vector3f(4, 5, 6));
  // The map reads the user's memory: a change shows through.
  pts[1].y = 9;
  CHECK(cadfit::point_at(pts, 1) == Eigen::Vector3f(4, 9, 6));
  SoaCloud soa{{1, 2}, {3, 4}, {5, 6}};
  CHECK(cadfit::point_at(soa, 1) == Eigen::Vector3d(2, 4, 6));
  CHECK(cadfit::centroid(soa).isApprox(Eigen::Vector3d(1.5, 3.5, 5.5)));
}

TEST_CASE("clouds with normals and validation", "[cloud]") {
  cadfit::CloudD c(Eigen::Matrix3Xd::Zero(3, 4), Eigen::Matrix3Xd::Zero(3, 4));
  CHECK(cadfit::has_normals(c));
  c.normals.resize(3, 0);
  CHECK_FALSE(cadfit::has_normals(c));
  Eigen::Matrix3Xd m = Eigen::Matrix3Xd::Ones(3, 3);
  CHECK_NOTHROW(cadfit::require_valid_cloud(m, "scan"));
  m(1, 2) = std::numeric_limits<double>::quiet_NaN();
  try {
    cadfit::require_valid_cloud(m, "scan");
    FAIL("no throw");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::non_finite_input);
    CHECK(std::string(e.what()).find("scan") != std::string::npos);
    CHECK(std::string(e.what()).find("point 2") != std::string::npos);
  }
  CHECK_THROWS_AS(cadfit::require_valid_cloud(Eigen::Matrix3Xd(3, 0), "scan"), cadfit::Error);
  CHECK_THROWS_AS(cadfit::centroid(Eigen::Matrix3Xd(3, 0)), cadfit::Error);
}

TEMPLATE_TEST_CASE("Similarity3 algebra", "[cloud][similarity]", float, double) {
  using S = TestType;
  using Sim = cadfit::Similarity3<S>;
  const S tol = std::is_same_v<S, float> ? S(1e-5) : S(1e-12);
  std::mt19937_64 rng(3);
  for (int trial = 0; trial < 20; ++trial) {
    Sim a{cadfit_test::uniform_rotation(rng).cast<S>(),
          cadfit_test::random_cloud(rng, 1).col(0).cast<S>(),
          S(cadfit_test::uniform(rng, 0.2, 5.0))};
    Sim b{cadfit_test::uniform_rotation(rng).cast<S>(),
          cadfit_test::random_cloud(rng, 1).col(0).cast<S>(),
          S(cadfit_test::uniform(rng, 0.2, 5.0))};
    const Eigen::Matrix<S, 3, 1> x = cadfit_test::random_cloud(rng, 1).col(0).cast<S>();
    // apply matches the closed form and the 4x4 matrix
    const Eigen::Matrix<S, 3, 1> ax = a.scale * a.rotation * x + a.translation;
    CHECK((a * x - ax).norm() < tol * 10);
    CHECK(((a.matrix() * x.homogeneous()).template head<3>() - ax).norm() < tol * 10);
    // composition and inverse
    CHECK(((a * b) * x - a * (b * x)).norm() < tol * 50);
    CHECK(((a.inverse() * a) * x - x).norm() < tol * 50);
    CHECK((a.inverse().matrix() - a.matrix().inverse()).norm() < tol * 100);
    const Sim back = Sim::from_matrix(a.matrix());
    CHECK(std::abs(back.scale - a.scale) < tol * 10);
    CHECK((back.rotation - a.rotation).norm() < tol * 10);
  }
  Eigen::Matrix<S, 4, 4> bad = Eigen::Matrix<S, 4, 4>::Identity();
  bad(0, 0) = -1;  // a reflection
  CHECK_THROWS_AS(Sim::from_matrix(bad), cadfit::Error);
  bad = Eigen::Matrix<S, 4, 4>::Identity();
  bad(3, 0) = 1;
  CHECK_THROWS_AS(Sim::from_matrix(bad), cadfit::Error);
}

TEMPLATE_TEST_CASE("cloud helpers agree on every adaptor", "[cloud][adaptors]",
                   CADFIT_TEST_ADAPTORS) {
  using C = TestType;
  using S = cadfit::cloud_scalar_t<C>;
  static_assert(cadfit::PointCloud<C>);
  static_assert(cadfit::PointCloud<const C&>);
  std::mt19937_64 rng(8);
  // Coordinates exact in float, so every adaptor holds the very same points.
  const Eigen::Matrix3Xd m = cadfit_test::random_cloud(rng, 64).cast<float>().cast<double>();
  const C c = cadfit_test::make_cloud<C>(m);
  REQUIRE(cadfit::point_count(c) == 64);
  for (std::size_t i = 0; i < 64; ++i)
    CHECK(cadfit::point_at(c, i).template cast<double>() == m.col(static_cast<Eigen::Index>(i)));
  CHECK(cadfit::to_matrix<double>(c) == m);
  CHECK(cadfit::to_cloud<S>(c).points == m.cast<S>());
  CHECK_FALSE(cadfit::has_normals(c));
  // The centroid is accumulated in double whatever the storage: the same bits everywhere.
  CHECK(cadfit::centroid(c) == cadfit::centroid(m));
  CHECK_NOTHROW(cadfit::require_valid_cloud(c, "cloud"));
  Eigen::Matrix3Xd bad = m;
  bad(2, 10) = std::numeric_limits<double>::infinity();
  CHECK_THROWS_AS(cadfit::require_valid_cloud(cadfit_test::make_cloud<C>(bad), "cloud"),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::centroid(cadfit_test::make_cloud<C>(Eigen::Matrix3Xd(3, 0))),
                  cadfit::Error);
}
