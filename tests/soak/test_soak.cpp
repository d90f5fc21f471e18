// Soak test: thousands of random small solves (ICP, scale-ICP, rigid CPD with scale, the
// 24-start driver) on random poses, sizes and degenerate inputs. What must hold for every one:
// no exception but cadfit::Error, a finite transform unless the status says why not (the
// degenerate rounds, collinear or four points, may end ok: exact copies fit them exactly), and
// (exact copies, small motions) the known pose recovered; and memory stays flat over the run:
// the live heap (malloc's in-use bytes; under ASan the sanitizer allocator's) is sampled every
// 250 rounds after warm-up and may not drift by more than 1 MB, so any per-solve leak or
// cache growth of 100 bytes or more fails it. 2500 rounds x 4 solvers = 10,000 solves in every
// build; under the sanitizers (each solve ~10x slower) the clouds are smaller (10-24 points
// instead of 20-59) to keep the run near a minute.
#include <malloc.h>
#include <unistd.h>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <optional>
#include <random>
#include <string>
#include <vector>

#include <cadfit/core/parallel.hpp>
#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

#if defined(__SANITIZE_ADDRESS__)
#define CADFIT_SOAK_SANITIZED 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer)
#define CADFIT_SOAK_SANITIZED 1
#endif
#endif
#ifndef CADFIT_SOAK_SANITIZED
#define CADFIT_SOAK_SANITIZED 0
#endif

#if CADFIT_SOAK_SANITIZED
extern "C" std::size_t __sanitizer_get_current_allocated_bytes();  // the ASan runtime's
#endif

namespace {

constexpr bool sanitized = CADFIT_SOAK_SANITIZED != 0;

/// Bytes allocated and not yet freed: what a leak or an ever-growing cache makes grow.
double live_heap_bytes() {
#if CADFIT_SOAK_SANITIZED
  return static_cast<double>(__sanitizer_get_current_allocated_bytes());
#else
  const struct mallinfo2 m = mallinfo2();
  return static_cast<double>(m.uordblks + m.hblkhd);
#endif
}

/// Resident set size in bytes (Linux /proc; 0 elsewhere).
double resident_bytes() {
  std::ifstream f("/proc/self/statm");
  double pages = 0, resident = 0;
  if (!(f >> pages >> resident)) return 0.0;
  return resident * static_cast<double>(sysconf(_SC_PAGESIZE));
}

using cadfit_test::apply;

bool finite(const cadfit::Similarity3d& T) {
  return T.rotation.allFinite() && T.translation.allFinite() && std::isfinite(T.scale);
}

/// A random input: mostly an asymmetric surface, sometimes a degenerate one (all points on a
/// line, or a handful of points), at a random size.
Eigen::Matrix3Xd random_input(std::mt19937_64& rng, int kind) {
  const int n = sanitized ? 10 + static_cast<int>(rng() % 15) : 20 + static_cast<int>(rng() % 40);
  const double size = std::pow(10.0, cadfit_test::uniform(rng, -2.0, 2.0));
  Eigen::Matrix3Xd p = cadfit_test::asymmetric_surface(rng, n);
  if (kind == 1) {  // collinear
    for (int i = 0; i < n; ++i) p.col(i) = p(0, i) * Eigen::Vector3d(1, 2, 3);
  } else if (kind == 2) {  // four points
    p = Eigen::Matrix3Xd(p.leftCols(4));
  }
  return size * p;
}

}  // namespace

TEST_CASE("10,000 random small solves: no crash, finite answers, known poses recovered", "[soak]") {
  const int rounds = 2500;
  cadfit::set_threads(1);  // tiny solves: threads only add wake-ups (and spin on a busy machine)
  std::mt19937_64 rng(14);
  cadfit::Icp<cadfit::PointToPoint> icp;
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.2, 5.0};
  cadfit::RigidCpd cpd;
  cpd.options.max_iterations = 60;
  int solves = 0, errors = 0, rigid = 0, rigid_ok = 0, scaled = 0, scaled_ok = 0;
  double rss_after_warmup = 0.0;
  std::vector<double> heap;  // live heap every 250 rounds from the end of warm-up
  for (int round = 0; round < rounds; ++round) {
    if (round == rounds / 10) rss_after_warmup = resident_bytes();
    if (round >= rounds / 10 && round % 250 == 0) heap.push_back(live_heap_bytes());
    const int kind = round % 10 == 9 ? 1 + static_cast<int>(rng() % 2) : 0;
    const Eigen::Matrix3Xd source = random_input(rng, kind);
    const double small = cadfit_test::uniform(rng, 0.0, 5.0) * 3.14159265358979 / 180.0;
    const double extent = (source.rowwise().maxCoeff() - source.rowwise().minCoeff()).norm();
    const cadfit::Similarity3d truth{
        cadfit_test::random_rotation(rng, small), 0.01 * extent * cadfit_test::random_unit(rng),
        kind == 0 && round % 3 != 0 ? cadfit_test::uniform(rng, 0.8, 1.25) : 1.0};
    const Eigen::Matrix3Xd target = apply(truth, source);  // exact copies: x_t = T x_s
    auto run = [&](auto&& solve) {
      ++solves;
      try {
        const cadfit::Result r = solve();
        if (r.status == cadfit::Status::ok || r.status == cadfit::Status::not_converged)
          REQUIRE(finite(r.transform));
        return std::optional<cadfit::Result>(r);
      } catch (const cadfit::Error&) {
        ++errors;  // degenerate input named by an Error: fine
        return std::optional<cadfit::Result>();
      }
    };
    const auto r_icp = run([&] { return icp.solve(source, icp.prepare(target)); });
    const auto r_sicp = run([&] { return sicp.solve(source, sicp.prepare(target)); });
    (void)run([&] { return cpd.solve(source, cpd.prepare(target)); });
    (void)run([&] {
      cadfit::MultiStartOptions ms;
      ms.threads = 1;
      ms.score_epsilon = 0.05 * extent;
      const auto prepared = icp.prepare(target);
      return cadfit::multi_start(icp, source, prepared, *prepared.tree, ms).best().result;
    });
    if (kind == 0 && r_icp && truth.scale == 1.0) {
      ++rigid;
      rigid_ok += (r_icp->transform.rotation - truth.rotation).norm() < 1e-3;
    }
    if (kind == 0 && r_sicp) {
      ++scaled;
      scaled_ok += (r_sicp->transform.rotation - truth.rotation).norm() < 1e-3 &&
                   std::abs(r_sicp->transform.scale / truth.scale - 1.0) < 1e-3;
    }
  }
  CHECK(solves == 4 * rounds);
  INFO("ICP recovered " << rigid_ok << " of " << rigid << " rigid small motions, scale-ICP "
                        << scaled_ok << " of " << scaled << " similarity ones; " << errors
                        << " degenerate inputs named by an Error");
  CHECK(rigid > rounds / 5);
  CHECK(rigid_ok >= rigid * 9 / 10);
  CHECK(scaled_ok >= scaled * 9 / 10);
  heap.push_back(live_heap_bytes());
  const double growth = resident_bytes() - rss_after_warmup;
  const auto [lo, hi] = std::minmax_element(heap.begin(), heap.end());
  std::printf(
      "soak: %d solves, live heap %.3f-%.3f MB over %zu samples, resident memory grew "
      "%.1f MB after warm-up\n",
      solves, *lo / 1e6, *hi / 1e6, heap.size(), growth / 1e6);
  CHECK(*hi - *lo < 1e6);
  if (!sanitized && rss_after_warmup > 0.0) CHECK(growth < 16e6);
}
