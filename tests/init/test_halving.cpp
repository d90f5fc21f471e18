// The successive-halving schedule of multi_start (MultiStartOptions::halving) against two
// independent truths: the known transform of each problem, and the brute-force oracle that runs
// every start to the end on all points (the driver without a schedule).
#include <numbers>

#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>
#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

namespace {
using cadfit::Similarity3d;
constexpr double degree = std::numbers::pi / 180.0;

using cadfit_test::apply;

/// A problem with a known answer: an asymmetric "CAD model" and a scan of it sampled
/// independently and posed by truth⁻¹ (so T_model_scan = truth).
struct Problem {
  Eigen::Matrix3Xd model, scan;
  Similarity3d truth;
};
Problem make_problem(std::mt19937_64& rng, int model_points, int scan_points, bool scaled) {
  Problem p;
  p.model = cadfit_test::asymmetric_surface(rng, model_points);
  p.truth = {cadfit_test::uniform_rotation(rng), cadfit_test::random_cloud(rng, 1).col(0),
             scaled ? cadfit_test::uniform(rng, 0.3, 3.0) : 1.0};
  p.scan = apply(p.truth.inverse(), cadfit_test::asymmetric_surface(rng, scan_points));
  return p;
}

bool same_pose(const Similarity3d& a, const Similarity3d& b, double degrees, double scale_rel) {
  return cadfit::rotation_distance(a.rotation, b.rotation) < degrees * degree &&
         std::abs(a.scale / b.scale - 1.0) < scale_rel;
}

long total_iterations(const cadfit::MultiStartResult& r) {
  long n = 0;
  for (const auto& s : r.starts) n += s.result.iterations;
  return n;
}

/// Every property of a halving result that does not depend on the solver.
void check_shape(const cadfit::MultiStartResult& r, std::size_t starts,
                 const cadfit::HalvingSchedule& h) {
  REQUIRE(r.starts.size() == starts);
  std::size_t finished = 0;
  for (std::size_t k = 0; k < r.starts.size(); ++k) {
    const auto& s = r.starts[k];
    finished += s.finished;
    if (k > 0) {
      const auto& p = r.starts[k - 1];
      // finished starts first, each group ranked by score
      CHECK((p.finished > s.finished || (p.finished == s.finished && p.score >= s.score)));
    }
    CHECK(s.rounds >= 1);
    CHECK(s.rounds <= h.rounds);
    CHECK(s.score >= 0.0);
    CHECK(s.score <= 1.0);
  }
  CHECK(r.best().finished);
  CHECK(finished >= 1);
  CHECK(finished <= std::max<std::size_t>(h.min_survivors, 2));
}
}  // namespace

// [heavy]: every start is also solved to the end (the oracle); the release build runs these,
// the sanitizer build the thread-count and schedule cases below.
TEST_CASE("halving finds the pose of the run-every-start oracle (scale-ICP, 24 starts)",
          "[init][halving][heavy]") {
  std::mt19937_64 rng(1717);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  sicp.options.max_iterations = 80;
  const int cases = 12;
  int oracle_ok = 0, halving_ok = 0, agree = 0;
  long oracle_work = 0, halving_work = 0;
  for (int c = 0; c < cases; ++c) {
    const Problem p = make_problem(rng, 1500, 600, true);
    const auto prepared = sicp.prepare(p.model);
    cadfit::MultiStartOptions all;
    all.score_epsilon = 0.06 / p.truth.scale;  // about the model's point spacing, scan units
    all.threads = 1;
    cadfit::MultiStartOptions race = all;
    race.halving = cadfit::HalvingSchedule{};
    const auto oracle = cadfit::multi_start(sicp, p.scan, prepared, all);
    const auto fast = cadfit::multi_start(sicp, p.scan, prepared, race);
    check_shape(fast, 24, *race.halving);
    oracle_ok += same_pose(oracle.best().result.transform, p.truth, 10.0, 0.02);
    halving_ok += same_pose(fast.best().result.transform, p.truth, 10.0, 0.02);
    // The oracle's basin (the sparse scan leaves a valley of a few degrees around the optimum,
    // where starts of the oracle and of the race settle apart), at about its score.
    agree += same_pose(fast.best().result.transform, oracle.best().result.transform, 10.0, 0.02) &&
             fast.best().score >= oracle.best().score - 0.02;
    oracle_work += total_iterations(oracle);
    halving_work += total_iterations(fast);
  }
  INFO("oracle " << oracle_ok << "/" << cases << ", halving " << halving_ok << "/" << cases
                 << ", same pose " << agree << "; iterations " << halving_work << " vs "
                 << oracle_work);
  CHECK(oracle_ok >= cases * 9 / 10);
  CHECK(halving_ok >= oracle_ok - 1);
  CHECK(agree >= cases - 1);
  // Iterations are counted, not timed: the full solves run for 2 starts instead of 24.
  CHECK(halving_work * 3 < oracle_work);
}

TEST_CASE("halving finds the oracle's pose with rigid point-to-point ICP and with CPD",
          "[init][halving][heavy]") {
  std::mt19937_64 rng(99);
  SECTION("point-to-point ICP") {
    cadfit::PointToPointIcp icp;
    icp.options.max_iterations = 60;
    int agree = 0, ok = 0;
    for (int c = 0; c < 8; ++c) {
      const Problem p = make_problem(rng, 1200, 500, false);
      cadfit::MultiStartOptions all;
      all.score_epsilon = 0.06;
      cadfit::MultiStartOptions race = all;
      race.halving = cadfit::HalvingSchedule{};
      const auto oracle = cadfit::multi_start_align(icp, p.scan, p.model, all);
      const auto fast = cadfit::multi_start_align(icp, p.scan, p.model, race);
      check_shape(fast, 24, *race.halving);
      agree +=
          same_pose(fast.best().result.transform, oracle.best().result.transform, 10.0, 1e-9) &&
          fast.best().score >= oracle.best().score - 0.02;
      ok += same_pose(fast.best().result.transform, p.truth, 10.0, 1e-9);
    }
    CHECK(agree >= 7);
    CHECK(ok >= 7);
  }
  SECTION("rigid CPD with scale") {
    cadfit::RigidCpd cpd;
    cpd.options.max_iterations = 60;
    int agree = 0;
    for (int c = 0; c < 4; ++c) {
      const Problem p = make_problem(rng, 300, 200, true);
      cadfit::MultiStartOptions all;
      all.score_epsilon = 0.1 / p.truth.scale;
      cadfit::MultiStartOptions race = all;
      race.halving = cadfit::HalvingSchedule{};
      race.halving->first_points = 60;
      const auto oracle = cadfit::multi_start_align(cpd, p.scan, p.model, all);
      const auto fast = cadfit::multi_start_align(cpd, p.scan, p.model, race);
      check_shape(fast, 24, *race.halving);
      agree +=
          same_pose(fast.best().result.transform, oracle.best().result.transform, 10.0, 0.02) &&
          fast.best().score >= oracle.best().score - 0.02;
    }
    CHECK(agree >= 3);
  }
}

TEST_CASE("halving is identical for any thread count", "[init][halving]") {
  std::mt19937_64 rng(5);
  const Problem p = make_problem(rng, 1000, 400, true);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  const auto prepared = sicp.prepare(p.model);
  cadfit::MultiStartOptions o1;
  o1.score_epsilon = 0.06 / p.truth.scale;
  o1.halving = cadfit::HalvingSchedule{};
  o1.halving->rounds = 3;
  o1.halving->keep_fraction = 0.5;
  cadfit::MultiStartOptions o2 = o1;
  o1.threads = 1;
  o2.threads = 2;
  const auto a = cadfit::multi_start(sicp, p.scan, prepared, o1);
  const auto b = cadfit::multi_start(sicp, p.scan, prepared, o2);
  REQUIRE(a.starts.size() == b.starts.size());
  for (std::size_t k = 0; k < a.starts.size(); ++k) {
    CHECK(a.starts[k].rotation_index == b.starts[k].rotation_index);
    CHECK(a.starts[k].finished == b.starts[k].finished);
    CHECK(a.starts[k].rounds == b.starts[k].rounds);
    CHECK(a.starts[k].score == b.starts[k].score);
    CHECK(a.starts[k].result.iterations == b.starts[k].result.iterations);
    CHECK(a.starts[k].result.transform.matrix() == b.starts[k].result.transform.matrix());
  }
}

TEST_CASE("halving: keep everything and it is the oracle's race; bad schedules throw",
          "[init][halving]") {
  std::mt19937_64 rng(8);
  const Problem p = make_problem(rng, 800, 100, false);  // fewer scan points than first_points
  cadfit::PointToPointIcp icp;
  cadfit::MultiStartOptions o;
  o.score_epsilon = 0.06;
  o.halving = cadfit::HalvingSchedule{};
  o.halving->keep_fraction = 1.0;
  o.halving->catch_up_ratio = 0.0;
  const auto r = cadfit::multi_start_align(icp, p.scan, p.model, o);
  REQUIRE(r.starts.size() == 24);
  for (const auto& s : r.starts) {
    CHECK(s.finished);  // nothing dropped
    CHECK(s.rounds == o.halving->rounds);
  }
  // A single start has nobody to race: it is solved as without a schedule.
  cadfit::MultiStartOptions one = o;
  one.rotations = {Eigen::Matrix3d::Identity()};
  one.halving->min_survivors = 1;
  cadfit::MultiStartOptions plain = one;
  plain.halving.reset();
  const auto x = cadfit::multi_start_align(icp, p.scan, p.model, one);
  const auto y = cadfit::multi_start_align(icp, p.scan, p.model, plain);
  REQUIRE(x.starts.size() == 1);
  CHECK(x.best().rounds == 0);
  CHECK(x.best().result.transform.matrix() == y.best().result.transform.matrix());

  const auto throws = [&](auto&& edit) {
    cadfit::MultiStartOptions bad = o;
    edit(*bad.halving);
    CHECK_THROWS_AS(cadfit::multi_start_align(icp, p.scan, p.model, bad), cadfit::Error);
  };
  throws([](cadfit::HalvingSchedule& h) { h.first_points = 2; });
  throws([](cadfit::HalvingSchedule& h) { h.points_growth = 0.5; });
  throws([](cadfit::HalvingSchedule& h) { h.round_iterations = 0; });
  throws([](cadfit::HalvingSchedule& h) { h.rounds = 0; });
  throws([](cadfit::HalvingSchedule& h) { h.keep_fraction = 0.0; });
  throws([](cadfit::HalvingSchedule& h) { h.keep_fraction = 1.5; });
  throws([](cadfit::HalvingSchedule& h) { h.min_survivors = 0; });
  throws([](cadfit::HalvingSchedule& h) { h.catch_up_ratio = -0.1; });
}
