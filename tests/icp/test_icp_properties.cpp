// Property tests of ICP over every model of its policy roles and every cloud adaptor, and the
// SearchIndex role: a user's own index serves ICP, normals and the multi-start driver.
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>
#include <cadfit/search/index.hpp>

#include <algorithm>
#include <cstdint>
#include <type_traits>
#include <vector>

#include "support/adaptors.hpp"
#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

namespace {

using cadfit::Similarity3d;

using cadfit_test::apply;

/// A user's index: exhaustive search over its own copy of the points (the truth a kd-tree must
/// equal), adapted through `search_index_traits` below. Ties keep the lower index, like KdTree.
struct ScanIndex {
  std::vector<Eigen::Vector3d> points;
  explicit ScanIndex(const Eigen::Matrix3Xd& m) {
    for (Eigen::Index i = 0; i < m.cols(); ++i) points.emplace_back(m.col(i));
  }
  [[nodiscard]] std::vector<cadfit::Neighbor<double>> sorted(const Eigen::Vector3d& q) const {
    std::vector<cadfit::Neighbor<double>> all;
    for (std::size_t j = 0; j < points.size(); ++j)
      all.push_back({static_cast<std::uint32_t>(j), (points[j] - q).squaredNorm()});
    std::stable_sort(all.begin(), all.end(), [](const auto& a, const auto& b) {
      return a.squared_distance < b.squared_distance;
    });
    return all;
  }
};

/// A type that answers nearest queries but has no radius query: not a SearchIndex.
struct NearestOnly {};

}  // namespace

template <>
struct cadfit::search_index_traits<ScanIndex> {
  using scalar_type = double;
  static std::size_t size(const ScanIndex& s) { return s.points.size(); }
  static Eigen::Vector3d point(const ScanIndex& s, std::size_t i) { return s.points[i]; }
  static Neighbor<double> nearest(const ScanIndex& s, const Eigen::Vector3d& q) {
    Neighbor<double> best;
    for (std::size_t j = 0; j < s.points.size(); ++j) {
      const double d = (s.points[j] - q).squaredNorm();
      if (d < best.squared_distance) best = {static_cast<std::uint32_t>(j), d};
    }
    return best;
  }
  static std::size_t knn(const ScanIndex& s, const Eigen::Vector3d& q, std::size_t k,
                         Neighbor<double>* out) {
    const auto all = s.sorted(q);
    const std::size_t count = std::min(k, all.size());
    std::copy_n(all.begin(), count, out);
    return count;
  }
  static void radius(const ScanIndex& s, const Eigen::Vector3d& q, double r,
                     std::vector<Neighbor<double>>& out) {
    out.clear();
    for (const auto& n : s.sorted(q))
      if (n.squared_distance < r * r) out.push_back(n);
  }
};

template <>
struct cadfit::search_index_traits<NearestOnly> {
  using scalar_type = double;
  static std::size_t size(const NearestOnly&) { return 0; }
  static Eigen::Vector3d point(const NearestOnly&, std::size_t) { return {}; }
  static Neighbor<double> nearest(const NearestOnly&, const Eigen::Vector3d&) { return {}; }
  static std::size_t knn(const NearestOnly&, const Eigen::Vector3d&, std::size_t,
                         Neighbor<double>*) {
    return 0;
  }
};

static_assert(cadfit::SearchIndex<cadfit::KdTree<double>>);
static_assert(cadfit::SearchIndex<cadfit::KdTree<float>>);
static_assert(cadfit::SearchIndex<const cadfit::KdTree<double>&>);
static_assert(cadfit::SearchIndex<ScanIndex>);
static_assert(!cadfit::SearchIndex<NearestOnly>);       // no radius query
static_assert(!cadfit::SearchIndex<Eigen::Matrix3Xd>);  // a cloud is not an index
static_assert(!cadfit::SearchIndex<int>);
static_assert(cadfit::IcpMatcher<cadfit::KdTreeMatcher, ScanIndex>);
static_assert(cadfit::IcpMatcher<cadfit::ReciprocalMatcher, ScanIndex>);
static_assert(!cadfit::IcpMatcher<cadfit::KdTreeMatcher, NearestOnly>);
static_assert(cadfit::IndexedTarget<cadfit::IcpTarget>);
static_assert(!cadfit::IndexedTarget<Eigen::Matrix3Xd>);
static_assert(cadfit::Registration<cadfit::Icp<cadfit::PointToPlane, cadfit::KdTreeMatcher,
                                               cadfit::MaxDistance, cadfit::Serial, ScanIndex>>);

TEST_CASE("a user's SearchIndex serves ICP, normals and multi-start like the kd-tree",
          "[icp][search]") {
  std::mt19937_64 rng(41);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 600);
  const Similarity3d truth{cadfit_test::random_rotation(rng, 0.2), Eigen::Vector3d(0.03, 0, 0.01),
                           1.0};
  const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt);
  const auto compare = [&](auto kd, auto user) {
    kd.options.max_iterations = user.options.max_iterations = 30;
    const auto a = kd.align(src, tgt);
    const auto b = user.align(src, tgt);
    CHECK(a.iterations == b.iterations);
    CHECK((a.transform.matrix() - b.transform.matrix()).norm() < 1e-10);
    CHECK(cadfit::rotation_distance(b.transform.rotation, truth.rotation) < 1e-6);
  };
  compare(cadfit::Icp<cadfit::PointToPoint>{},
          cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::MaxDistance,
                      cadfit::Serial, ScanIndex>{});
  // Point-to-plane estimates the target's normals through the index (knn over SearchIndex).
  compare(cadfit::Icp<cadfit::PointToPlane>{},
          cadfit::Icp<cadfit::PointToPlane, cadfit::KdTreeMatcher, cadfit::MaxDistance,
                      cadfit::Serial, ScanIndex>{});

  // The multi-start driver scores with the prepared target's own index.
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::MaxDistance, cadfit::Serial,
              ScanIndex>
      user;
  user.options.max_iterations = 20;
  cadfit::MultiStartOptions ms;
  ms.rotations.resize(4);
  ms.threads = 1;
  ms.score_epsilon = 1e-3;
  const auto prepared = user.prepare(tgt);
  const auto fits = cadfit::multi_start(user, src, prepared, ms);
  const auto again = cadfit::multi_start(user, src, prepared, prepared.index(), ms);
  REQUIRE(fits.starts.size() == 4);
  CHECK(fits.best().score == 1.0);
  for (std::size_t k = 0; k < 4; ++k) {
    CHECK(fits.starts[k].rotation_index == again.starts[k].rotation_index);
    CHECK(fits.starts[k].result.transform.matrix() == again.starts[k].result.transform.matrix());
  }
}

TEST_CASE("prepare from a moved-in matrix indexes it in place with the same results",
          "[icp][memory]") {
  std::mt19937_64 rng(42);
  const Eigen::Matrix3Xd tgt = cadfit_test::asymmetric_surface(rng, 800);
  const Eigen::Matrix3Xd src = apply(
      Similarity3d{cadfit_test::random_rotation(rng, 0.2), Eigen::Vector3d::Zero(), 1.0}, tgt);
  cadfit::PointToPlaneIcp icp;
  const auto copied = icp.prepare(tgt);
  Eigen::Matrix3Xd given = tgt;
  const double* storage = given.data();
  const auto moved = icp.prepare(std::move(given));
  CHECK(moved.index().points().data() == storage);  // indexed in place, not copied
  CHECK(moved.index().points() == tgt);
  CHECK(moved.normals == copied.normals);
  CHECK(moved.centroid == copied.centroid);
  const auto a = icp.solve(src, copied), b = icp.solve(src, moved);
  CHECK(a.transform.matrix() == b.transform.matrix());
  CHECK(a.iterations == b.iterations);
}

TEMPLATE_TEST_CASE("ICP gives the same fit whatever the cloud adaptor", "[icp][cloud]",
                   CADFIT_TEST_ADAPTORS) {
  using S = cadfit::cloud_scalar_t<TestType>;
  std::mt19937_64 rng(43);
  // Coordinates exact in float, so the float adaptors hold the very same points.
  const Eigen::Matrix3Xd tgt =
      cadfit_test::asymmetric_surface(rng, 700).cast<float>().cast<double>();
  const Similarity3d truth{cadfit_test::random_rotation(rng, 0.25), Eigen::Vector3d(0.05, 0, 0),
                           1.0};
  const Eigen::Matrix3Xd src = apply(truth.inverse(), tgt).cast<float>().cast<double>();
  cadfit::PointToPointIcp icp;
  icp.options.max_iterations = 100;
  const auto reference = icp.align(src, tgt);
  const TestType src_as = cadfit_test::make_cloud<TestType>(src);
  const TestType tgt_as = cadfit_test::make_cloud<TestType>(tgt);
  const auto r = icp.align(src_as, tgt_as);
  INFO("scalar " << (std::is_same_v<S, float> ? "float" : "double"));
  // Same points in double: the same bits, whichever storage they came from.
  CHECK(r.transform.matrix() == reference.transform.matrix());
  CHECK(r.iterations == reference.iterations);
  CHECK(cadfit::rotation_distance(r.transform.rotation, truth.rotation) < 1e-5);
}

namespace {
/// A rigid problem every estimator, matcher and rejector must solve: a noiseless copy of an
/// asymmetric surface moved by 0.2 rad and a few per cent of its size.
struct SmallCase {
  Eigen::Matrix3Xd tgt, src;
  Similarity3d truth;
  SmallCase() {
    std::mt19937_64 rng(44);
    tgt = cadfit_test::asymmetric_surface(rng, 800);
    truth = {cadfit_test::random_rotation(rng, 0.2), Eigen::Vector3d(0.04, -0.02, 0.01), 1.0};
    src = apply(truth.inverse(), tgt);
  }
};

template <class Icp>
void check_recovers(Icp icp, double tol) {
  static const SmallCase c;
  icp.options.max_iterations = 300;
  const auto r = icp.align(c.src, c.tgt);
  INFO(cadfit::to_string(r.status) << " after " << r.iterations << ": " << r.message);
  CHECK(r.status == cadfit::Status::ok);
  CHECK(cadfit::rotation_distance(r.transform.rotation, c.truth.rotation) < tol);
  CHECK((r.transform.translation - c.truth.translation).norm() < tol);
  CHECK(std::abs(r.transform.scale - c.truth.scale) < tol);
}
}  // namespace

TEMPLATE_TEST_CASE("every Estimator recovers a known transform", "[icp][estimator]",
                   cadfit::PointToPoint, cadfit::PointToPlane, cadfit::ScaledPointToPoint) {
  static_assert(cadfit::IcpEstimator<TestType>);
  check_recovers(cadfit::Icp<TestType>{}, 1e-6);
}

TEMPLATE_TEST_CASE("every Matcher recovers a known transform", "[icp][matcher]",
                   cadfit::KdTreeMatcher, cadfit::BruteForceMatcher, cadfit::ReciprocalMatcher) {
  static_assert(cadfit::IcpMatcher<TestType>);
  check_recovers(cadfit::Icp<cadfit::PointToPoint, TestType>{}, 1e-6);
}

TEMPLATE_TEST_CASE("every Rejector recovers a known transform", "[icp][rejector]",
                   cadfit::NoRejection, cadfit::MaxDistance, cadfit::Trimmed,
                   cadfit::Robust<cadfit::Huber>, cadfit::Robust<cadfit::Tukey>,
                   cadfit::Robust<cadfit::GemanMcClure>) {
  static_assert(cadfit::IcpRejector<TestType>);
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, TestType> icp;
  // Tukey's weight is zero beyond c, so with its 3 cm default most of this 2-unit surface's
  // first matches (0.2 rad off) weigh nothing and the fixed point reached hangs on round-off
  // (Clang 14 ended 0.20 rad off where GCC 12 converged). A c above the start's residuals
  // makes the case what it means to test: the kernel's weights lead to the truth.
  if constexpr (std::is_same_v<TestType, cadfit::Robust<cadfit::Tukey>>)
    icp.rejector.kernel.scale = 0.5;
  // Trimming a full overlap keeps the closest 80%, which converges more slowly: the bound of
  // the result is the same.
  check_recovers(icp, 1e-6);
}

TEMPLATE_TEST_CASE("every Parallel policy gives the same bits", "[icp][parallel]", cadfit::Serial,
                   cadfit::OpenMP) {
  static_assert(cadfit::ParallelPolicy<TestType>);
  static const SmallCase c;
  cadfit::Icp<cadfit::PointToPoint, cadfit::KdTreeMatcher, cadfit::MaxDistance, TestType> icp;
  const auto r = icp.align(c.src, c.tgt);
  const auto serial = cadfit::PointToPointIcp{}.align(c.src, c.tgt);
  CHECK(r.transform.matrix() == serial.transform.matrix());
}

struct NotAKernel {};
static_assert(!cadfit::RobustKernel<NotAKernel>);
static_assert(cadfit::RobustKernel<cadfit::Huber>);
static_assert(!cadfit::IcpRejector<cadfit::Huber>);  // a kernel is not a rejector until wrapped
