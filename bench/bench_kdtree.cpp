// Kd-tree build and single-nearest queries (issue #2): cadfit::KdTree<S> against raw nanoflann
// (a KDTreeSingleIndexAdaptor over a plain array-of-structs cloud, leaf size 10, KNNResultSet(1)),
// on the same random points and the same query points; warm-started `nearest_within` queries
// (the ICP matcher's call); Umeyama on 100k pairs (cadfit vs Eigen::umeyama).
//
// Points: N uniform in the unit cube (seeded). Queries: 100k points, each a data point plus a
// small offset (a tenth of the mean spacing; an ICP-like query near the surface) for the "near"
// set, or uniform in the cube for the "uniform" set. Every query benchmark reports ns per query.
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include <benchmark/benchmark.h>
#include <Eigen/Core>
#include <Eigen/Geometry>
#include <nanoflann.hpp>

#include "cadfit/cloud/eigen.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/search/kdtree.hpp"

namespace {

constexpr std::size_t query_count = 100'000;
constexpr int leaf_size = 10;

template <class S>
using Matrix3X = Eigen::Matrix<S, 3, Eigen::Dynamic>;

template <class S>
Matrix3X<S> uniform_points(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Matrix3X<S> p(3, static_cast<Eigen::Index>(n));
  for (Eigen::Index i = 0; i < p.cols(); ++i)
    for (int d = 0; d < 3; ++d) p(d, i) = static_cast<S>(u(rng));
  return p;
}

/// Raw nanoflann: the plain struct of points a user would write.
template <class S>
struct RawCloud {
  std::vector<std::array<S, 3>> pts;
  [[nodiscard]] std::size_t kdtree_get_point_count() const { return pts.size(); }
  [[nodiscard]] S kdtree_get_pt(std::size_t idx, std::size_t dim) const { return pts[idx][dim]; }
  template <class BBox>
  bool kdtree_get_bbox(BBox&) const {
    return false;
  }
};

template <class S>
using RawIndex = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<S, RawCloud<S>>,
                                                     RawCloud<S>, 3>;

template <class S>
RawCloud<S> to_raw(const Matrix3X<S>& m) {
  RawCloud<S> c;
  c.pts.resize(static_cast<std::size_t>(m.cols()));
  for (Eigen::Index i = 0; i < m.cols(); ++i)
    c.pts[static_cast<std::size_t>(i)] = {m(0, i), m(1, i), m(2, i)};
  return c;
}

/// Everything one (S, N) needs, built once per process.
template <class S>
struct Fixture {
  Matrix3X<S> points;
  Matrix3X<S> near_queries;
  Matrix3X<S> uniform_queries;
  std::vector<std::uint32_t> previous;  ///< nearest of a slightly shifted query (the warm start)
  RawCloud<S> raw_cloud;
  std::unique_ptr<cadfit::KdTree<S>> tree;
  std::unique_ptr<RawIndex<S>> raw;

  explicit Fixture(std::size_t n) {
    points = uniform_points<S>(n, 1);
    const double spacing = std::cbrt(1.0 / static_cast<double>(n));
    std::mt19937_64 rng(2);
    std::uniform_int_distribution<std::size_t> pick(0, n - 1);
    std::normal_distribution<double> g(0.0, 0.1 * spacing);
    near_queries.resize(3, static_cast<Eigen::Index>(query_count));
    for (Eigen::Index q = 0; q < near_queries.cols(); ++q) {
      const auto i = static_cast<Eigen::Index>(pick(rng));
      for (int d = 0; d < 3; ++d) near_queries(d, q) = points(d, i) + static_cast<S>(g(rng));
    }
    uniform_queries = uniform_points<S>(query_count, 3);
    raw_cloud = to_raw(points);
    tree = std::make_unique<cadfit::KdTree<S>>(points, leaf_size);
    raw = std::make_unique<RawIndex<S>>(3, raw_cloud,
                                        nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
    raw->buildIndex();
    // ICP warm start: the previous iteration's match is the nearest point of a query moved by
    // about half a spacing (the source moved a little since the last iteration).
    std::normal_distribution<double> step(0.0, 0.3 * spacing);
    previous.resize(query_count);
    for (Eigen::Index q = 0; q < near_queries.cols(); ++q) {
      Eigen::Matrix<S, 3, 1> moved = near_queries.col(q);
      for (int d = 0; d < 3; ++d) moved(d) += static_cast<S>(step(rng));
      previous[static_cast<std::size_t>(q)] = tree->nearest(moved).index;
    }
  }
};

template <class S>
const Fixture<S>& fixture(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<Fixture<S>>> cache;
  auto& slot = cache[n];
  if (!slot) slot = std::make_unique<Fixture<S>>(n);
  return *slot;
}

template <class S>
const Matrix3X<S>& queries_of(const Fixture<S>& f, int set) {
  return set == 0 ? f.near_queries : f.uniform_queries;
}

/// Items = queries, so items_per_second gives the per-query time (1e9 / items_per_second ns).
void per_query(benchmark::State& state, std::size_t q) {
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) *
                          static_cast<std::int64_t>(q));
}

// ---------------------------------------------------------------------------------------------
// Build

template <class S>
void BM_BuildCadfit(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    cadfit::KdTree<S> t(f.points, leaf_size);
    benchmark::DoNotOptimize(t.size());
  }
}

template <class S>
void BM_BuildRaw(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    RawIndex<S> idx(3, f.raw_cloud, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
    idx.buildIndex();
    benchmark::DoNotOptimize(idx.root_node);
  }
}

/// Raw nanoflann including the copy of an Eigen 3×N matrix into its struct of points (what
/// cadfit's build does too: it copies the cloud into its own 3×N storage).
template <class S>
void BM_BuildRawWithCopy(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  for (auto _ : state) {
    RawCloud<S> c = to_raw(f.points);
    RawIndex<S> idx(3, c, nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
    idx.buildIndex();
    benchmark::DoNotOptimize(idx.root_node);
  }
}

// ---------------------------------------------------------------------------------------------
// Single-nearest queries. Args: N, query set (0 near, 1 uniform).

template <class S>
void BM_NearestCadfit(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  const Matrix3X<S>& q = queries_of(f, static_cast<int>(state.range(1)));
  for (auto _ : state) {
    std::uint64_t sum = 0;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      const Eigen::Matrix<S, 3, 1> p = q.col(i);
      sum += f.tree->nearest(p).index;
    }
    benchmark::DoNotOptimize(sum);
  }
  per_query(state, static_cast<std::size_t>(q.cols()));
}

template <class S>
void BM_NearestRaw(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  const Matrix3X<S>& q = queries_of(f, static_cast<int>(state.range(1)));
  const nanoflann::SearchParams params(32, 0.0f, false);
  for (auto _ : state) {
    std::uint64_t sum = 0;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      std::uint32_t index = 0;
      S d2 = 0;
      nanoflann::KNNResultSet<S, std::uint32_t, std::size_t> rs(1);
      rs.init(&index, &d2);
      f.raw->findNeighbors(rs, q.col(i).data(), params);
      sum += index;
    }
    benchmark::DoNotOptimize(sum);
  }
  per_query(state, static_cast<std::size_t>(q.cols()));
}

/// Raw nanoflann through its convenience `knnSearch(p, 1, ...)`.
template <class S>
void BM_NearestRawKnnSearch(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  const Matrix3X<S>& q = queries_of(f, static_cast<int>(state.range(1)));
  for (auto _ : state) {
    std::uint64_t sum = 0;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      std::uint32_t index = 0;
      S d2 = 0;
      f.raw->knnSearch(q.col(i).data(), 1, &index, &d2);
      sum += index;
    }
    benchmark::DoNotOptimize(sum);
  }
  per_query(state, static_cast<std::size_t>(q.cols()));
}

/// Warm-started exact nearest (ICP matcher): bound = distance to the previous match.
template <class S>
void BM_NearestWithinCadfit(benchmark::State& state) {
  const auto& f = fixture<S>(static_cast<std::size_t>(state.range(0)));
  const Matrix3X<S>& q = f.near_queries;
  for (auto _ : state) {
    std::uint64_t sum = 0;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      const Eigen::Matrix<S, 3, 1> p = q.col(i);
      const std::uint32_t prev = f.previous[static_cast<std::size_t>(i)];
      const S bound = (f.tree->point(prev) - p).squaredNorm();
      sum += f.tree->nearest_within(p, prev, bound).index;
    }
    benchmark::DoNotOptimize(sum);
  }
  per_query(state, static_cast<std::size_t>(q.cols()));
}

// ---------------------------------------------------------------------------------------------
// Prototype of a proposed change to KdTree (not library code): store the point copy in the
// tree's leaf order (nanoflann's vAcc after a first build), so that a leaf's points are adjacent
// in memory, and map results back through a permutation. Same points, same splits; the answer
// is the same nearest point (counter `mismatches` counts queries whose index differs after
// mapping back, 0 expected barring exact distance ties).

template <class S>
struct Reordered {
  RawCloud<S> cloud;
  std::vector<std::uint32_t> original;  ///< original index of reordered point k
  std::unique_ptr<RawIndex<S>> index;
  explicit Reordered(const Fixture<S>& f) {
    const auto& order = f.raw->vAcc;
    cloud.pts.resize(order.size());
    original.resize(order.size());
    for (std::size_t k = 0; k < order.size(); ++k) {
      cloud.pts[k] = f.raw_cloud.pts[order[k]];
      original[k] = order[k];
    }
    index = std::make_unique<RawIndex<S>>(3, cloud,
                                          nanoflann::KDTreeSingleIndexAdaptorParams(leaf_size));
    index->buildIndex();
  }
};

template <class S>
const Reordered<S>& reordered(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<Reordered<S>>> cache;
  auto& slot = cache[n];
  if (!slot) slot = std::make_unique<Reordered<S>>(fixture<S>(n));
  return *slot;
}

template <class S>
void BM_NearestReordered(benchmark::State& state) {
  const auto n = static_cast<std::size_t>(state.range(0));
  const auto& f = fixture<S>(n);
  const auto& r = reordered<S>(n);
  const Matrix3X<S>& q = queries_of(f, static_cast<int>(state.range(1)));
  const nanoflann::SearchParams params(32, 0.0f, false);
  for (auto _ : state) {
    std::uint64_t sum = 0;
    for (Eigen::Index i = 0; i < q.cols(); ++i) {
      std::uint32_t index = 0;
      S d2 = 0;
      nanoflann::KNNResultSet<S, std::uint32_t, std::size_t> rs(1);
      rs.init(&index, &d2);
      r.index->findNeighbors(rs, q.col(i).data(), params);
      sum += r.original[index];
    }
    benchmark::DoNotOptimize(sum);
  }
  std::size_t mismatches = 0;
  for (Eigen::Index i = 0; i < q.cols(); ++i) {
    const Eigen::Matrix<S, 3, 1> p = q.col(i);
    std::uint32_t index = 0;
    S d2 = 0;
    nanoflann::KNNResultSet<S, std::uint32_t, std::size_t> rs(1);
    rs.init(&index, &d2);
    r.index->findNeighbors(rs, p.data(), params);
    if (r.original[index] != f.tree->nearest(p).index) ++mismatches;
  }
  state.counters["mismatches"] = static_cast<double>(mismatches);
  per_query(state, static_cast<std::size_t>(q.cols()));
}

// ---------------------------------------------------------------------------------------------
// Umeyama on 100k pairs

struct PairFixture {
  Eigen::Matrix3Xd src, dst;
  PairFixture() {
    src = uniform_points<double>(100'000, 5);
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, -2, 0.5).normalized()).toRotationMatrix();
    const Eigen::Vector3d t(0.3, -1.0, 2.0);
    std::mt19937_64 rng(6);
    std::normal_distribution<double> g(0.0, 1e-3);
    dst.resize(3, src.cols());
    for (Eigen::Index i = 0; i < src.cols(); ++i)
      dst.col(i) = 1.3 * (R * src.col(i)) + t + Eigen::Vector3d(g(rng), g(rng), g(rng));
  }
};
const PairFixture& pairs() {
  static const PairFixture f;
  return f;
}

void BM_UmeyamaCadfit(benchmark::State& state) {
  const PairFixture& f = pairs();
  for (auto _ : state) {
    const cadfit::Similarity3d T = cadfit::umeyama(f.src, f.dst);
    benchmark::DoNotOptimize(T.scale);
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * f.src.cols());
}
BENCHMARK(BM_UmeyamaCadfit)->Unit(benchmark::kMicrosecond);

void BM_UmeyamaEigen(benchmark::State& state) {
  const PairFixture& f = pairs();
  for (auto _ : state) {
    const Eigen::Matrix4d T = Eigen::umeyama(f.src, f.dst, true);
    benchmark::DoNotOptimize(T(0, 0));
  }
  state.SetItemsProcessed(static_cast<std::int64_t>(state.iterations()) * f.src.cols());
}
BENCHMARK(BM_UmeyamaEigen)->Unit(benchmark::kMicrosecond);

void sizes(benchmark::internal::Benchmark* b) {
  for (long n : {10'000L, 100'000L, 1'000'000L}) b->Arg(n);
  b->Unit(benchmark::kMillisecond);
}
void sizes_and_sets(benchmark::internal::Benchmark* b) {
  for (long n : {10'000L, 100'000L, 1'000'000L})
    for (long set : {0L, 1L}) b->Args({n, set});
  b->ArgNames({"N", "uniform"});
  b->Unit(benchmark::kMillisecond);
}

BENCHMARK_TEMPLATE(BM_BuildCadfit, float)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_BuildRaw, float)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_BuildRawWithCopy, float)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_BuildCadfit, double)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_BuildRaw, double)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_BuildRawWithCopy, double)->Apply(sizes);

BENCHMARK_TEMPLATE(BM_NearestCadfit, float)->Apply(sizes_and_sets);
BENCHMARK_TEMPLATE(BM_NearestRaw, float)->Apply(sizes_and_sets);
BENCHMARK_TEMPLATE(BM_NearestCadfit, double)->Apply(sizes_and_sets);
BENCHMARK_TEMPLATE(BM_NearestRaw, double)->Apply(sizes_and_sets);
BENCHMARK_TEMPLATE(BM_NearestRawKnnSearch, double)->Apply(sizes_and_sets);

BENCHMARK_TEMPLATE(BM_NearestReordered, float)->Apply(sizes_and_sets);
BENCHMARK_TEMPLATE(BM_NearestReordered, double)->Apply(sizes_and_sets);

BENCHMARK_TEMPLATE(BM_NearestWithinCadfit, float)->Apply(sizes);
BENCHMARK_TEMPLATE(BM_NearestWithinCadfit, double)->Apply(sizes);

}  // namespace

BENCHMARK_MAIN();
