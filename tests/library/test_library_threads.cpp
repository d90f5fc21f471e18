// fit_detection over a library with its models in parallel (FitOptions::parallel_models): the
// same bits as one thread for any thread count, every stage on (cross and turn starts, axis
// starts, refinement, polish, scale search, settle, score search, view evidence), and an error
// of a scoring callable reaches the caller as the one-thread run throws it.
#include <cadfit/icp/icp.hpp>
#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include <algorithm>
#include <atomic>
#include <functional>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "support/catch.hpp"
#include "support/rgbd_solvers.hpp"

namespace {

struct ThreadsScene {
  std::vector<cadfit::NamedMesh> cups;
  cadfit::TabletopFrame frame;
  cadfit::ModelLibrary library;
  cadfit::CloudD cloud;
};

const ThreadsScene& threads_scene() {
  static const ThreadsScene s = [] {
    ThreadsScene sc;
    sc.cups = cadfit::make_cup_family(11, 5);
    std::vector<cadfit::TriangleMeshD> meshes;
    for (const auto& m : sc.cups) meshes.push_back(m.mesh);
    cadfit::TabletopOptions o;
    o.object_count = 1;
    sc.frame = cadfit::make_tabletop_frame(meshes, 7, o);
    cadfit::SamplingSpec spec;
    spec.target_points = 200;
    for (const auto& m : sc.cups) sc.library.add(m.name, m.mesh, spec);
    cadfit::ObjectCloudOptions copt;
    copt.depth.depth_scale = 0.001;
    copt.target_points = 120;
    const auto oc = cadfit::object_cloud(sc.frame.depth_mm, sc.frame.objects[0].detection,
                                         sc.frame.intrinsics, copt);
    if (oc.status != cadfit::Status::ok) throw std::runtime_error("object cloud: " + oc.message);
    sc.cloud = oc.cloud;
    return sc;
  }();
  return s;
}

using ThreadsIcp = cadfit_test::RgbdScaleIcp;

ThreadsIcp threads_sicp() {
  return cadfit_test::rgbd_scale_icp(30);
}

/// Every stage on, small budgets: 8 cube starts + 4 axis starts, cross and turn starts for
/// scale-ICP, view evidence and depth consistency, score search of the 2 best models.
cadfit::FitOptions all_stages(const ThreadsScene& sc, int threads, bool parallel_models) {
  cadfit::FitOptions fo;
  fo.multi_start.rotations.resize(8);
  fo.multi_start.threads = threads;
  fo.parallel_models = parallel_models;
  fo.axis_turns = 2;
  fo.cross_starts = 1;
  fo.cross_starts_scale_icp = true;
  fo.turn_starts = 2;
  fo.polish_iterations = 15;
  fo.scale_search_iterations = 8;
  fo.settle_iterations = 20;
  fo.score_search_models = 2;
  fo.score_search_levels = 2;
  fo.score_search_sweeps = 2;
  const auto& f = sc.frame;
  const cadfit::Mask& mask = f.objects[0].detection;
  cadfit::ConsistencyOptions co;
  co.depth_scale = 0.001;
  fo.rescore = [&f, &mask, co](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T,
                               double inlier) {
    return inlier * cadfit::depth_consistency(f.depth_mm, mask, f.intrinsics, m.mesh, T, co).score;
  };
  cadfit::ViewEvidenceOptions vo;
  vo.depth_scale = 0.001;
  fo.evidence = cadfit::view_evidence_scorer(f.depth_mm, mask, f.intrinsics, vo);
  return fo;
}

/// Whether two fits are the same bits, field by field.
void require_same_fits(const cadfit::DetectionFit& a, const cadfit::DetectionFit& b) {
  REQUIRE(a.ranking.size() == b.ranking.size());
  CHECK(a.margin == b.margin);
  CHECK(a.ambiguous == b.ambiguous);
  for (std::size_t r = 0; r < a.ranking.size(); ++r) {
    const cadfit::ModelFit &x = a.ranking[r], &y = b.ranking[r];
    INFO("rank " << r << ": " << x.model << " / " << y.model);
    CHECK(x.model_index == y.model_index);
    CHECK(x.score == y.score);
    CHECK(x.inlier_rate == y.inlier_rate);
    CHECK(x.rmse == y.rmse);
    CHECK(x.T_model_scan.matrix() == y.T_model_scan.matrix());
    CHECK(x.T_camera_model.matrix() == y.T_camera_model.matrix());
    CHECK(x.status == y.status);
    CHECK(x.refined == y.refined);
    CHECK(x.polished == y.polished);
    CHECK(x.scale_searched == y.scale_searched);
    CHECK(x.settled == y.settled);
    CHECK(x.cross_started == y.cross_started);
    CHECK(x.score_searched == y.score_searched);
    CHECK(x.silhouette == y.silhouette);
    CHECK(x.free_space == y.free_space);
    CHECK(x.visibility == y.visibility);
  }
}

}  // namespace

TEST_CASE("fit_detection with models in parallel: the one-thread bits", "[library][threads]") {
  const ThreadsScene& sc = threads_scene();
  const ThreadsIcp solver = threads_sicp();
  std::vector<std::size_t> progress_order;
  cadfit::FitOptions one = all_stages(sc, 1, true);
  one.progress = [&](std::size_t done, std::size_t total, const cadfit::ModelFit& f) {
    CHECK(total == sc.library.size());
    CHECK(f.model_index == done - 1);
    progress_order.push_back(done);
  };
  const cadfit::DetectionFit ref = cadfit::fit_detection(sc.cloud, sc.library, solver, one);
  REQUIRE(progress_order.size() == sc.library.size());
  for (std::size_t i = 0; i < progress_order.size(); ++i) CHECK(progress_order[i] == i + 1);
  // the stages ran: some fit came from them (else the comparison below proves little)
  bool staged = false, searched = false;
  for (const auto& f : ref.ranking) {
    staged = staged || f.refined || f.polished || f.scale_searched || f.cross_started;
    searched = searched || f.score_searched;
    CHECK(f.silhouette > 0.0);
  }
  CHECK(staged);
  CHECK(searched);
  for (const int threads : {2, 3}) {
    INFO(threads << " threads");
    require_same_fits(
        ref, cadfit::fit_detection(sc.cloud, sc.library, solver, all_stages(sc, threads, true)));
  }
  INFO("starts in parallel, one model at a time");
  require_same_fits(ref,
                    cadfit::fit_detection(sc.cloud, sc.library, solver, all_stages(sc, 2, false)));
}

TEST_CASE("fit_detection with models in parallel: a scoring error reaches the caller",
          "[library][threads]") {
  const ThreadsScene& sc = threads_scene();
  const ThreadsIcp solver = threads_sicp();
  for (const int threads : {1, 3}) {
    INFO(threads << " threads");
    cadfit::FitOptions fo = all_stages(sc, threads, true);
    fo.score_search_models = 0;
    std::atomic<int> calls{0};
    const auto evidence = fo.evidence;
    // models 1 and 3 fail; the error of model 1 (the first a serial run meets) is the one seen
    fo.evidence = [&, evidence](const cadfit::LibraryModel& m, const cadfit::Similarity3d& T) {
      ++calls;
      if (m.name == sc.library[1].name)
        throw cadfit::Error(cadfit::Status::invalid_argument, "evidence of model 1");
      if (m.name == sc.library[3].name)
        throw cadfit::Error(cadfit::Status::degenerate_input, "evidence of model 3");
      return evidence(m, T);
    };
    try {
      (void)cadfit::fit_detection(sc.cloud, sc.library, solver, fo);
      FAIL("fit_detection did not throw");
    } catch (const cadfit::Error& e) {
      CHECK(e.status() == cadfit::Status::invalid_argument);
      CHECK(std::string(e.what()).find("evidence of model 1") != std::string::npos);
    }
    CHECK(calls.load() > 0);
  }
}

namespace {

/// The fit of model `index` in `fit`'s ranking.
const cadfit::ModelFit& fit_of(const cadfit::DetectionFit& fit, std::size_t index) {
  for (const cadfit::ModelFit& f : fit.ranking)
    if (f.model_index == index) return f;
  throw std::runtime_error("no fit of model " + std::to_string(index));
}

}  // namespace

TEST_CASE("score search halving: pruned models keep their first levels' fit, the rest go on",
          "[library][threads]") {
  const ThreadsScene& sc = threads_scene();
  const ThreadsIcp solver = threads_sicp();
  const auto options = [&](int levels, int prune, double within) {
    cadfit::FitOptions fo = all_stages(sc, 1, true);
    fo.score_search_models = sc.library.size();
    fo.score_search_levels = levels;
    fo.score_search_prune_levels = prune;
    fo.score_search_prune_within = within;
    return fo;
  };
  const cadfit::DetectionFit full =
      cadfit::fit_detection(sc.cloud, sc.library, solver, options(2, 0, 0.5));
  const cadfit::DetectionFit first =
      cadfit::fit_detection(sc.cloud, sc.library, solver, options(1, 0, 0.5));
  // Every model goes on (within 1): the bits of the search without the halving, its two levels
  // run as one level and then the second.
  require_same_fits(full, cadfit::fit_detection(sc.cloud, sc.library, solver, options(2, 1, 1.0)));
  // A margin between the second and the third best score after the first level: the two best go
  // on (the fits of the full search), the others keep the first level's fit.
  std::vector<double> scores;
  for (const cadfit::ModelFit& f : first.ranking) scores.push_back(f.score);
  std::sort(scores.begin(), scores.end(), std::greater<>());
  REQUIRE(scores.size() >= 3);
  REQUIRE(scores[1] > scores[2]);
  const double within = 1.0 - 0.5 * (scores[1] + scores[2]) / scores[0];
  const cadfit::DetectionFit halved =
      cadfit::fit_detection(sc.cloud, sc.library, solver, options(2, 1, within));
  std::size_t went_on = 0;
  for (std::size_t i = 0; i < sc.library.size(); ++i) {
    INFO("model " << i);
    const bool on = fit_of(first, i).score >= (1.0 - within) * scores[0];
    went_on += on ? 1 : 0;
    const cadfit::ModelFit &got = fit_of(halved, i),
                           &want = on ? fit_of(full, i) : fit_of(first, i);
    CHECK(got.score == want.score);
    CHECK(got.T_camera_model.matrix() == want.T_camera_model.matrix());
    CHECK(got.score_searched == want.score_searched);
  }
  CHECK(went_on == 2);
  // The survivors by hand: scores 0.8, 0.5, 0.39 and 0.7 (not searched) within 0.5 of the best.
  std::vector<cadfit::detail::ModelStarts> models(4);
  const std::vector<double> given{0.5, 0.8, 0.39, 0.7};
  for (std::size_t i = 0; i < given.size(); ++i) models[i].fit.score = given[i];
  const std::vector<char> keep =
      cadfit::detail::score_search_survivors(models, {1, 0, 2, 3}, 3, 0.5);
  CHECK(keep == std::vector<char>{1, 1, 0, 0});
  CHECK(cadfit::detail::score_search_survivors(models, {1, 0, 2, 3}, 3, 0.0) ==
        std::vector<char>{0, 1, 0, 0});
  // Bad values are refused.
  cadfit::FitOptions bad;
  for (const int levels : {-1, bad.score_search_levels, bad.score_search_levels + 1}) {
    bad.score_search_prune_levels = levels;
    CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  }
  bad.score_search_prune_levels = bad.score_search_levels - 1;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
  for (const double w : {-0.01, 1.01, std::numeric_limits<double>::quiet_NaN()}) {
    bad.score_search_prune_within = w;
    CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  }
  for (const double w : {0.0, 1.0}) {
    bad.score_search_prune_within = w;
    CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
  }
}

TEST_CASE("evidence_starts: only the best starts by inlier rate are scored, the rest rank last",
          "[library][threads]") {
  const ThreadsScene& sc = threads_scene();
  const ThreadsIcp solver = threads_sicp();
  // 0 and a count above every model's starts score every start: the same bits.
  cadfit::FitOptions fo = all_stages(sc, 1, true);
  const cadfit::DetectionFit all = cadfit::fit_detection(sc.cloud, sc.library, solver, fo);
  fo.evidence_starts = 1000;
  require_same_fits(all, cadfit::fit_detection(sc.cloud, sc.library, solver, fo));
  // With 3: fewer evidence calls, a fit for every model.
  std::atomic<long> calls{0};
  const auto counted = [&calls, evidence = fo.evidence](const cadfit::LibraryModel& m,
                                                        const cadfit::Similarity3d& T) {
    ++calls;
    return evidence(m, T);
  };
  fo.evidence = counted;
  fo.evidence_starts = 0;
  (void)cadfit::fit_detection(sc.cloud, sc.library, solver, fo);
  const long every = calls.exchange(0);
  fo.evidence_starts = 3;
  const cadfit::DetectionFit some = cadfit::fit_detection(sc.cloud, sc.library, solver, fo);
  CHECK(calls.load() < every);
  CHECK(some.ranking.size() == sc.library.size());
  // By hand: 6 starts of inlier rates 0.5, 0.9, 0.2, 0.7, 0.9, 0.6 with the scores deferred; the
  // view evidence scores x = the pose's translation x, set to give the 0.7 start the best score.
  cadfit::detail::ModelStarts m;
  const std::vector<double> inliers{0.5, 0.9, 0.2, 0.7, 0.9, 0.6};
  const std::vector<double> xs{1.0, 0.1, 1.0, 0.9, 0.2, 1.0};
  for (std::size_t k = 0; k < inliers.size(); ++k) {
    cadfit::Start st;
    st.score = inliers[k];
    st.result.transform.translation = Eigen::Vector3d(-xs[k], 0, 0);  // T_model_scan
    m.fits.starts.push_back(st);
    m.scores.push_back(std::numeric_limits<double>::quiet_NaN());
  }
  cadfit::FitOptions hand;
  hand.evidence_starts = 3;
  int hand_calls = 0;
  hand.evidence = [&](const cadfit::LibraryModel&, const cadfit::Similarity3d& T) {
    ++hand_calls;
    cadfit::ViewEvidence ev;
    ev.score = T.translation.x();
    return ev;
  };
  cadfit::detail::score_best_starts(sc.library[0], hand, m);
  m.rank();
  CHECK(hand_calls == 3);  // starts 1, 4 and 3 (0.9, 0.9, 0.7): ties in start order
  CHECK(m.scores[1] == Approx(0.9 * 0.1));
  CHECK(m.scores[4] == Approx(0.9 * 0.2));
  CHECK(m.scores[3] == Approx(0.7 * 0.9));
  for (const std::size_t k : {0, 2, 5}) CHECK(m.scores[k] == 0.0);
  // The scored ones rank first, among themselves by their score; the unscored 0.6 start (0.6 x
  // any evidence above 0.3 would beat two of them) is never put ahead of them.
  CHECK(std::vector<std::size_t>(m.order.begin(), m.order.begin() + 3) ==
        std::vector<std::size_t>{3, 4, 1});
  // Bad values are refused: negative, or fewer than refine_starts.
  cadfit::FitOptions bad;
  for (const int k : {-1, 1, bad.refine_starts - 1}) {
    bad.evidence_starts = k;
    CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  }
  for (const int k : {0, bad.refine_starts, 24}) {
    bad.evidence_starts = k;
    CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
  }
}
