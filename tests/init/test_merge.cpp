// Solves in steps (`Icp::begin`, `Cpd::begin`) against the uninterrupted solve, and the merging
// of starts that coincide (MultiStartOptions::merging) against the driver without it: a survivor's
// result is the unmerged solve's, bit for bit.
#include <cmath>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include <cadfit/cpd/cpd.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/multistart.hpp>
#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

namespace {
using cadfit::Similarity3d;
constexpr double merge_degree = std::numbers::pi / 180.0;

/// An asymmetric "CAD model" and a scan of it sampled independently, posed by truth⁻¹ (so
/// T_model_scan = truth).
struct MergeProblem {
  Eigen::Matrix3Xd model, scan;
  Similarity3d truth;
};
MergeProblem make_merge_problem(std::uint64_t seed, int model_points, int scan_points) {
  std::mt19937_64 rng(seed);
  MergeProblem p;
  p.model = cadfit_test::asymmetric_surface(rng, model_points);
  p.truth = {cadfit_test::uniform_rotation(rng), cadfit_test::random_cloud(rng, 1).col(0),
             cadfit_test::uniform(rng, 0.5, 2.0)};
  p.scan = cadfit_test::apply(p.truth.inverse(), cadfit_test::asymmetric_surface(rng, scan_points));
  return p;
}

/// `T` turned by `angle` about `axis` (model frame, about the model origin).
Similarity3d turned(const Similarity3d& T, double angle, const Eigen::Vector3d& axis) {
  Similarity3d out = T;
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle, axis.normalized()).toRotationMatrix();
  out.rotation = R * T.rotation;
  out.translation = R * T.translation;
  return out;
}

void check_same_bits(const cadfit::Result& a, const cadfit::Result& b) {
  CHECK(a.transform.matrix() == b.transform.matrix());
  CHECK(a.iterations == b.iterations);
  CHECK(a.converged == b.converged);
  CHECK(a.status == b.status);
  CHECK(a.rmse == b.rmse);
  CHECK(a.fitness == b.fitness);
}

template <class Solver>
void check_stepped(const Solver& solver, const MergeProblem& p, const Similarity3d& from, int k) {
  const auto target = solver.prepare(p.model);
  const cadfit::Result whole = solver.solve(p.scan, target, from);
  const auto run = solver.begin(p.scan, target, from);
  const bool stopped = run->advance(k);
  CHECK(run->iterations() == std::min(k, whole.iterations));
  CHECK(stopped == (k >= whole.iterations));
  run->advance(1000000);
  CHECK(run->stopped());
  check_same_bits(run->finish(), whole);
}

cadfit::StartMerging loose_merging(int every) {
  cadfit::StartMerging m;
  m.every = every;
  m.rotation_deg = 2.0;
  m.translation = m.scale = 0.02;
  m.spread = 0.1;
  return m;
}
}  // namespace

TEST_CASE("a solve advanced in steps is the uninterrupted solve, bit for bit", "[init][merge]") {
  const MergeProblem p = make_merge_problem(31, 800, 300);
  const Similarity3d from = turned(p.truth, 20.0 * merge_degree, {1.0, 2.0, 0.5});
  SECTION("scale-ICP") {
    cadfit::ScaleIcp sicp;
    sicp.estimator.bounds = {0.05, 20.0};
    for (const int k : {1, 3, 7}) check_stepped(sicp, p, from, k);
  }
  SECTION("scale-ICP with Anderson acceleration") {
    cadfit::ScaleIcp sicp;
    sicp.estimator.bounds = {0.05, 20.0};
    sicp.options.anderson.enabled = true;
    for (const int k : {1, 4, 9}) check_stepped(sicp, p, from, k);
  }
  SECTION("an iteration budget smaller than the first step") {
    cadfit::PointToPointIcp icp;
    icp.options.max_iterations = 2;
    check_stepped(icp, p, from, 5);
  }
  SECTION("rigid CPD with scale") {
    cadfit::RigidCpd cpd;
    cpd.options.max_iterations = 60;
    for (const int k : {1, 5, 12}) check_stepped(cpd, p, from, k);
  }
}

TEST_CASE("starts in one basin are merged; the survivor's result is the unmerged solve's",
          "[init][merge]") {
  const MergeProblem p = make_merge_problem(77, 1200, 400);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  sicp.options.max_iterations = 80;
  const auto target = sicp.prepare(p.model);
  cadfit::MultiStartOptions plain;
  plain.score_epsilon = 0.06 / p.truth.scale;
  plain.threads = 1;
  // Starts 0 and 1: 10° off the truth and 0.3° apart (one basin); start 2: upside down
  // (another).
  plain.initial_guesses = {turned(p.truth, 10.0 * merge_degree, {0.0, 0.0, 1.0}),
                           turned(p.truth, 10.3 * merge_degree, {0.0, 0.0, 1.0}),
                           turned(p.truth, 180.0 * merge_degree, {1.0, 0.0, 0.0})};
  cadfit::MultiStartOptions merged = plain;
  merged.merging = loose_merging(2);
  const auto unmerged = cadfit::multi_start(sicp, p.scan, target, plain);
  const auto with = cadfit::multi_start(sicp, p.scan, target, merged);
  const auto find = [](const cadfit::MultiStartResult& r, std::size_t index) {
    for (const auto& s : r.starts)
      if (s.rotation_index == index) return s;
    FAIL("start " << index << " missing");
    return cadfit::Start{};
  };
  REQUIRE(with.starts.size() == 3);
  const cadfit::Start a = find(with, 0), b = find(with, 1), c = find(with, 2);
  const cadfit::Start a0 = find(unmerged, 0), c0 = find(unmerged, 2);
  // The upside-down start ends in another basin without merging (so the case means something).
  REQUIRE(cadfit::rotation_distance(c0.result.transform.rotation, a0.result.transform.rotation) >
          30.0 * merge_degree);
  CHECK_FALSE(a.merged_into.has_value());
  REQUIRE(b.merged_into.has_value());
  CHECK(*b.merged_into == 0);
  CHECK_FALSE(c.merged_into.has_value());
  check_same_bits(a.result, a0.result);
  CHECK(a.score == a0.score);
  check_same_bits(c.result, c0.result);
  CHECK(c.score == c0.score);
  // The merged start reports its survivor's result; both are at the truth.
  check_same_bits(b.result, a.result);
  CHECK(b.score == a.score);
  // (The sparse scan leaves a valley of a few degrees about the optimum: 1.9° with clang -O1,
  // 3.5° with the release g++.)
  CHECK(cadfit::rotation_distance(a.result.transform.rotation, p.truth.rotation) <
        6.0 * merge_degree);
  CHECK(a.score > c.score);
  // Thread count does not change what is merged.
  cadfit::MultiStartOptions two = merged;
  two.threads = 2;
  const auto par = cadfit::multi_start(sicp, p.scan, target, two);
  REQUIRE(par.starts.size() == with.starts.size());
  for (std::size_t k = 0; k < par.starts.size(); ++k) {
    CHECK(par.starts[k].rotation_index == with.starts[k].rotation_index);
    CHECK(par.starts[k].merged_into == with.starts[k].merged_into);
    check_same_bits(par.starts[k].result, with.starts[k].result);
  }
}

TEST_CASE("CPD starts in one basin are merged, their survivor unchanged", "[init][merge]") {
  const MergeProblem p = make_merge_problem(5, 300, 200);
  cadfit::RigidCpd cpd;
  cpd.options.max_iterations = 80;
  const auto target = cpd.prepare(p.model);
  const cadfit::KdTree<double> tree(p.model);
  cadfit::MultiStartOptions plain;
  plain.score_epsilon = 0.1 / p.truth.scale;
  plain.threads = 1;
  plain.initial_guesses = {turned(p.truth, 5.0 * merge_degree, {0.0, 1.0, 0.0}),
                           turned(p.truth, -5.0 * merge_degree, {0.0, 1.0, 0.0})};
  cadfit::MultiStartOptions merged = plain;
  merged.merging = loose_merging(5);
  const auto unmerged = cadfit::multi_start(cpd, p.scan, target, tree, plain);
  const auto with = cadfit::multi_start(cpd, p.scan, target, tree, merged);
  REQUIRE(with.starts.size() == 2);
  const cadfit::Start& first = with.starts[0].rotation_index == 0 ? with.starts[0] : with.starts[1];
  const cadfit::Start& second =
      with.starts[0].rotation_index == 0 ? with.starts[1] : with.starts[0];
  const cadfit::Start& first0 =
      unmerged.starts[0].rotation_index == 0 ? unmerged.starts[0] : unmerged.starts[1];
  CHECK_FALSE(first.merged_into.has_value());
  REQUIRE(second.merged_into.has_value());
  CHECK(*second.merged_into == 0);
  check_same_bits(first.result, first0.result);
  check_same_bits(second.result, first.result);
}

TEST_CASE("merging: bad settings and combinations throw", "[init][merge]") {
  const MergeProblem p = make_merge_problem(9, 300, 100);
  cadfit::PointToPointIcp icp;
  const auto target = icp.prepare(p.model);
  cadfit::MultiStartOptions o;
  o.score_epsilon = 0.06;
  const auto refused = [&](const cadfit::MultiStartOptions& bad) {
    CHECK_THROWS_AS((void)cadfit::multi_start(icp, p.scan, target, bad), cadfit::Error);
  };
  cadfit::StartMerging m;
  m.every = 0;
  o.merging = m;
  refused(o);
  m = {};
  m.rotation_deg = 0.0;
  o.merging = m;
  refused(o);
  m = {};
  m.translation = -1.0;
  o.merging = m;
  refused(o);
  m = {};
  m.spread = std::numeric_limits<double>::quiet_NaN();
  o.merging = m;
  refused(o);
  o.merging = cadfit::StartMerging{};
  o.halving = cadfit::HalvingSchedule{};
  refused(o);
  o.halving.reset();
  o.stop_at_score = 0.5;
  refused(o);
  o.stop_at_score.reset();
  CHECK_NOTHROW((void)cadfit::multi_start(icp, p.scan, target, o));
}

TEST_CASE("with a turn axis, starts a turn apart on a body of revolution are merged, turned",
          "[init][merge]") {
  // A vase about the model's z axis (radius varying with height, and a base), and a partial scan
  // of it (the half facing +x, resampled), posed by truth⁻¹.
  std::mt19937_64 rng(4);
  const auto vase = [&](int n, bool half) {
    Eigen::Matrix3Xd out(3, n);
    for (int k = 0; k < n;) {
      const double phi = cadfit_test::uniform(rng, 0.0, 2.0 * std::numbers::pi);
      const double z = cadfit_test::uniform(rng, 0.0, 1.0);
      const bool base = k % 6 == 0;
      const double r =
          base ? 0.6 * std::sqrt(cadfit_test::uniform(rng, 0.0, 1.0)) : 0.4 + 0.3 * z - 0.2 * z * z;
      const Eigen::Vector3d p(r * std::cos(phi), r * std::sin(phi), base ? 0.0 : z);
      if (half && p.x() < 0.0) continue;
      out.col(k++) = p;
    }
    return out;
  };
  const Eigen::Matrix3Xd model = vase(3000, false);
  const Similarity3d truth{
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 1.0, 0.0).normalized()).toRotationMatrix(),
      Eigen::Vector3d(0.1, -0.2, 0.3), 1.3};
  const Eigen::Matrix3Xd scan = cadfit_test::apply(truth.inverse(), vase(500, true));
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  const auto target = sicp.prepare(model);
  const Eigen::Matrix3d quarter =
      Eigen::AngleAxisd(0.5 * std::numbers::pi, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  const Similarity3d from = turned(truth, 6.0 * merge_degree, {1.0, 0.0, 0.0});
  Similarity3d from_turned = from;
  from_turned.rotation = quarter * from.rotation;
  from_turned.translation = quarter * from.translation;
  cadfit::MultiStartOptions o;
  o.score_epsilon = 0.03;
  o.threads = 1;
  o.initial_guesses = {from, from_turned};
  o.merging = loose_merging(3);
  const auto without_turns = cadfit::multi_start(sicp, scan, target, o);
  for (const auto& s : without_turns.starts) CHECK_FALSE(s.merged_into.has_value());
  o.merging->turn_axis = Eigen::Vector3d::UnitZ();
  const auto with = cadfit::multi_start(sicp, scan, target, o);
  REQUIRE(with.starts.size() == 2);
  const cadfit::Start& a = with.starts[0].rotation_index == 0 ? with.starts[0] : with.starts[1];
  const cadfit::Start& b = with.starts[0].rotation_index == 0 ? with.starts[1] : with.starts[0];
  CHECK_FALSE(a.merged_into.has_value());
  REQUIRE(b.merged_into.has_value());
  // The survivor is its unmerged solve; the merged start reports it turned by about a quarter.
  const cadfit::Start& a0 = without_turns.starts[0].rotation_index == 0 ? without_turns.starts[0]
                                                                        : without_turns.starts[1];
  check_same_bits(a.result, a0.result);
  const Similarity3d& Ta = a.result.transform;
  const Similarity3d& Tb = b.result.transform;
  CHECK(cadfit::rotation_distance(Tb.rotation, quarter * Ta.rotation) < 2.0 * merge_degree);
  CHECK((Tb.translation - quarter * Ta.translation).norm() < 0.02);
  CHECK(Tb.scale == Ta.scale);
  CHECK(b.score == cadfit::detail::source_inlier_rate(scan, target.index(), Tb, o.score_epsilon));
  // Both are the truth up to the turn: the axis is where the truth puts it.
  const Eigen::Vector3d axis_truth = truth.rotation.transpose() * Eigen::Vector3d::UnitZ();
  CHECK((Tb.rotation.transpose() * Eigen::Vector3d::UnitZ()).dot(axis_truth) >
        std::cos(2.0 * merge_degree));
}

TEST_CASE("a start that lags is pruned where it is; the others' results are unchanged",
          "[init][merge]") {
  const MergeProblem p = make_merge_problem(5, 300, 200);
  cadfit::RigidCpd cpd;
  cpd.options.max_iterations = 80;
  const auto target = cpd.prepare(p.model);
  const cadfit::KdTree<double> tree(p.model);
  cadfit::MultiStartOptions plain;
  plain.score_epsilon = 0.1 / p.truth.scale;
  plain.threads = 1;
  plain.relative_scale_window = std::nullopt;  // the driver's solver is `cpd` itself
  // Start 0 near the truth, start 1 upside down and far off (it closes in slowly: inlier rate
  // 0.34 after 10 iterations against start 0's 0.69).
  Similarity3d far = turned(p.truth, 180.0 * merge_degree, {1.0, 0.0, 0.0});
  far.translation += Eigen::Vector3d(1.5, 0.0, 0.0);
  plain.initial_guesses = {turned(p.truth, 5.0 * merge_degree, {0.0, 1.0, 0.0}), far};
  plain.merging = loose_merging(5);
  cadfit::MultiStartOptions pruning = plain;
  pruning.merging->prune_after = 10;
  pruning.merging->prune_ratio = 0.9;
  // Independent truth: each start advanced 10 iterations by hand.
  const auto good = cpd.begin(p.scan, target, plain.initial_guesses[0]);
  const auto bad = cpd.begin(p.scan, target, plain.initial_guesses[1]);
  good->advance(10);
  bad->advance(10);
  const double good_rate =
      cadfit::detail::source_inlier_rate(p.scan, tree, good->transform(), plain.score_epsilon);
  const double bad_rate =
      cadfit::detail::source_inlier_rate(p.scan, tree, bad->transform(), plain.score_epsilon);
  REQUIRE_FALSE(bad->stopped());
  REQUIRE(bad_rate < 0.9 * good_rate);  // so the case means something
  const cadfit::Result bad_at_10 = bad->finish();
  const auto find = [](const cadfit::MultiStartResult& r, std::size_t index) {
    for (const auto& s : r.starts)
      if (s.rotation_index == index) return s;
    FAIL("start " << index << " missing");
    return cadfit::Start{};
  };
  const auto unpruned = cadfit::multi_start(cpd, p.scan, target, tree, plain);
  const auto with = cadfit::multi_start(cpd, p.scan, target, tree, pruning);
  REQUIRE(with.starts.size() == 2);
  const cadfit::Start a = find(with, 0), b = find(with, 1), a0 = find(unpruned, 0),
                      b0 = find(unpruned, 1);
  CHECK_FALSE(a.merged_into.has_value());
  CHECK_FALSE(b.merged_into.has_value());
  check_same_bits(a.result, a0.result);
  CHECK(a.score == a0.score);
  CHECK(b0.result.iterations > 10);
  // The pruned start reports its solve's pose after the 10 iterations, not converged.
  CHECK(b.result.iterations == 10);
  CHECK(b.result.status == cadfit::Status::not_converged);
  CHECK(b.result.message.find("pruned") != std::string::npos);
  CHECK(b.result.transform.matrix() == bad_at_10.transform.matrix());
  CHECK(b.score ==
        cadfit::detail::source_inlier_rate(p.scan, tree, b.result.transform, plain.score_epsilon));
  // Pruning from past the iteration budget on prunes nothing: the bits of the plain merging.
  pruning.merging->prune_after = 1000;
  const auto late = cadfit::multi_start(cpd, p.scan, target, tree, pruning);
  check_same_bits(find(late, 1).result, b0.result);
  CHECK(find(late, 1).score == b0.score);
  pruning.merging->prune_after = 10;
  // Thread count does not change what is pruned.
  pruning.merging->prune_ratio = 0.9;
  pruning.threads = 2;
  const auto par = cadfit::multi_start(cpd, p.scan, target, tree, pruning);
  check_same_bits(find(par, 0).result, a.result);
  check_same_bits(find(par, 1).result, b.result);
}

TEST_CASE("merging: bad pruning settings throw", "[init][merge]") {
  const MergeProblem p = make_merge_problem(9, 300, 100);
  cadfit::PointToPointIcp icp;
  const auto target = icp.prepare(p.model);
  cadfit::MultiStartOptions o;
  o.score_epsilon = 0.06;
  for (const auto& [after, ratio] : {std::pair{-1, 0.5}, std::pair{5, 0.0}, std::pair{5, 1.5},
                                     std::pair{5, std::numeric_limits<double>::quiet_NaN()}}) {
    cadfit::StartMerging m;
    m.prune_after = after;
    m.prune_ratio = ratio;
    o.merging = m;
    CHECK_THROWS_AS((void)cadfit::multi_start(icp, p.scan, target, o), cadfit::Error);
  }
  cadfit::StartMerging m;
  m.prune_after = 5;
  m.prune_ratio = 1.0;
  o.merging = m;
  CHECK_NOTHROW((void)cadfit::multi_start(icp, p.scan, target, o));
}

namespace {
/// A vase about the model's z axis sampled on rings of 40 points each (a turn by 90° about z maps
/// the samples onto themselves up to rounding): radius varying with height, and a base.
Eigen::Matrix3Xd ring_vase() {
  constexpr int per_ring = 40, rings = 30, base_rings = 8;
  Eigen::Matrix3Xd out(3, per_ring * (rings + base_rings));
  int c = 0;
  for (int r = 0; r < rings + base_rings; ++r) {
    const bool base = r >= rings;
    const double z = base ? 0.0 : (r + 0.5) / rings;
    const double radius = base ? 0.4 * (r - rings + 0.5) / base_rings : 0.4 + 0.3 * z - 0.2 * z * z;
    for (int k = 0; k < per_ring; ++k) {
      const double phi = 2.0 * std::numbers::pi * (k + 0.5 * (r % 2)) / per_ring;
      out.col(c++) = Eigen::Vector3d(radius * std::cos(phi), radius * std::sin(phi), z);
    }
  }
  return out;
}

/// The cube starts' classes under turns about z: start j copies the first start i with
/// R_iᵀz = R_jᵀz (computed here from the signed permutations, not by the library).
std::vector<std::optional<cadfit::StartCopy>> cube_classes(
    const std::vector<Eigen::Matrix3d>& rotations) {
  std::vector<std::optional<cadfit::StartCopy>> out(rotations.size());
  for (std::size_t j = 0; j < rotations.size(); ++j)
    for (std::size_t i = 0; i < j; ++i)
      if (!out[i] && rotations[i].row(2) == rotations[j].row(2)) {
        out[j] = cadfit::StartCopy{i, rotations[j] * rotations[i].transpose()};
        break;
      }
  return out;
}
}  // namespace

TEST_CASE("start copies on a body of revolution: one solve per turn class, the rest turned",
          "[init][merge]") {
  const Eigen::Matrix3Xd model = ring_vase();
  std::mt19937_64 rng(11);
  // A partial scan (the half facing +x) sampled at random, posed by truth⁻¹.
  Eigen::Matrix3Xd half(3, 500);
  for (int k = 0; k < half.cols();) {
    const double phi = cadfit_test::uniform(rng, -0.5 * std::numbers::pi, 0.5 * std::numbers::pi);
    const double z = cadfit_test::uniform(rng, 0.0, 1.0);
    const double r = 0.4 + 0.3 * z - 0.2 * z * z;
    half.col(k++) = Eigen::Vector3d(r * std::cos(phi), r * std::sin(phi), z);
  }
  const Similarity3d truth{
      Eigen::AngleAxisd(0.7, Eigen::Vector3d(1.0, 1.0, 0.0).normalized()).toRotationMatrix(),
      Eigen::Vector3d(0.1, -0.2, 0.3), 1.3};
  const Eigen::Matrix3Xd scan = cadfit_test::apply(truth.inverse(), half);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {0.05, 20.0};
  const auto target = sicp.prepare(model);
  cadfit::MultiStartOptions full;
  full.score_epsilon = 0.03;
  full.threads = 1;
  cadfit::MultiStartOptions reduced = full;
  reduced.copies = cube_classes(reduced.rotations);
  std::size_t copies = 0;
  for (const auto& c : reduced.copies) copies += c ? 1 : 0;
  REQUIRE(copies == 18);  // 6 classes of 4
  const auto find = [](const cadfit::MultiStartResult& r, std::size_t index) {
    for (const auto& s : r.starts)
      if (s.rotation_index == index) return s;
    FAIL("start " << index << " missing");
    return cadfit::Start{};
  };
  for (const bool merging : {false, true}) {
    INFO("merging " << merging);
    cadfit::MultiStartOptions f = full, r = reduced;
    if (merging) {
      f.merging = cadfit::StartMerging{};
      r.merging = cadfit::StartMerging{};
    }
    const auto a = cadfit::multi_start(sicp, scan, target, f);
    const auto b = cadfit::multi_start(sicp, scan, target, r);
    REQUIRE(b.starts.size() == 24);
    for (std::size_t j = 0; j < 24; ++j) {
      const cadfit::Start sj = find(b, j);
      if (!r.copies[j]) {
        // A start solved is the full run's, bit for bit (merging: unless the full run merged it).
        const cadfit::Start fj = find(a, j);
        if (!fj.merged_into) check_same_bits(sj.result, fj.result);
        continue;
      }
      // A copy reports its class's first start turned, scored there.
      const cadfit::StartCopy& c = *r.copies[j];
      const cadfit::Start si = find(b, c.of);
      REQUIRE(sj.merged_into.has_value());
      CHECK(*sj.merged_into == (si.merged_into ? *si.merged_into : c.of));
      if (!si.merged_into) {
        CHECK(sj.result.transform.rotation == c.turn * si.result.transform.rotation);
        CHECK(sj.result.transform.translation == c.turn * si.result.transform.translation);
        CHECK(sj.result.transform.scale == si.result.transform.scale);
      }
      CHECK(sj.score ==
            cadfit::detail::source_inlier_rate(scan, target.index(), sj.result.transform, 0.03));
    }
    // The best pose is the full run's up to a turn about the model's z axis: the same axis in
    // the scan frame, the same scale and centroid distance to the axis, the same score (the
    // model's rings make the turned solve the solve of the turned start up to rounding; 1e-6
    // leaves room for the rounding carried through the iterations).
    const Similarity3d& Ta = a.best().result.transform;
    const Similarity3d& Tb = b.best().result.transform;
    const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
    CHECK((Ta.rotation.transpose() * z).dot(Tb.rotation.transpose() * z) > 1.0 - 1e-9);
    CHECK(std::abs(Ta.scale - Tb.scale) < 1e-9 * Ta.scale);
    CHECK(std::abs(Ta.translation.z() - Tb.translation.z()) < 1e-6);
    CHECK(std::abs(Ta.translation.head<2>().norm() - Tb.translation.head<2>().norm()) < 1e-6);
    CHECK(std::abs(a.best().score - b.best().score) < 1e-9);
    // And it is the truth up to the turn: the axis where the truth puts it.
    CHECK((Tb.rotation.transpose() * z).dot(truth.rotation.transpose() * z) >
          std::cos(2.0 * merge_degree));
    CHECK(std::abs(Tb.scale - truth.scale) < 0.02 * truth.scale);
  }
}

TEST_CASE("start copies: bad lists throw", "[init][merge]") {
  const MergeProblem p = make_merge_problem(3, 200, 100);
  cadfit::ScaleIcp sicp;
  const auto target = sicp.prepare(p.model);
  cadfit::MultiStartOptions o;
  o.threads = 1;
  o.initial_guesses = {p.truth, p.truth, p.truth};
  o.copies.resize(2);  // one entry short
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies.assign(3, std::nullopt);
  o.copies[1] = cadfit::StartCopy{1, Eigen::Matrix3d::Identity()};  // itself
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies[1] = cadfit::StartCopy{3, Eigen::Matrix3d::Identity()};  // no such start
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies[1] = cadfit::StartCopy{0, Eigen::Matrix3d::Identity()};
  o.copies[2] = cadfit::StartCopy{1, Eigen::Matrix3d::Identity()};  // a copy of a copy
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies[2] = cadfit::StartCopy{0, 2.0 * Eigen::Matrix3d::Identity()};  // not a rotation
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies[2] = cadfit::StartCopy{0, -Eigen::Matrix3d::Identity()};  // a reflection
  CHECK_THROWS_AS(cadfit::multi_start(sicp, p.scan, target, o), cadfit::Error);
  o.copies[2] = cadfit::StartCopy{0, Eigen::Matrix3d::Identity()};
  CHECK_NOTHROW(cadfit::multi_start(sicp, p.scan, target, o));
}
