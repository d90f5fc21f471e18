// cadfit-demo's stages: the model library (15 cups/mugs, 15 bottles, millimetres), the
// table-top frame, per method the pipeline of cadfit-rgbd (object cloud -> fit every model of
// the detected class) scored against the ground truth, the table and the report, the picture.
#pragma once
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "app.hpp"
#include "method_flags.hpp"
#include "rgbd_common.hpp"
#include "rgbd_json.hpp"

namespace cadfit_demo {

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

inline constexpr const char* tool = "cadfit-demo";

// Accuracy bars over the objects of the frame, for each method (scale-ICP and CPD; both end
// with the visible-surface refinement of fit_detection).
inline constexpr double bar_top1 =
    1.0 / 3.0;  ///< share of objects whose best model is the true one
inline constexpr double bar_rotation_deg = 10.0;    ///< median rotation error
inline constexpr double bar_translation_m = 0.015;  ///< median translation error
inline constexpr double bar_size = 0.10;            ///< median relative size error
// CPD's E-step costs O(M·N) per iteration: smaller clouds keep it in the demo's budget.
inline constexpr int cpd_cloud_points = 100, cpd_model_points = 150;
/// Axis starts for scale-ICP by default (FitOptions::axis_turns; --axis-turns). Seeds 1-6, 1
/// thread, with the view evidence and the score search: 0 -> 6 keeps top-1 at 15/18, gross
/// misses 3 -> 2 (seed 6's mug_08 handle 42 deg -> right; seed 2's mug_06 handle 31 -> 67 deg),
/// median size error 0.92% -> 0.85%, ~+8% CPU; 4: 14/18, 1 gross, 0.92%. CPD keeps the
/// library's (off): axis starts made its median size error worse (see FitOptions::axis_turns).
inline constexpr int sicp_axis_turns = 6;
/// First-pass starts by class for bodies of revolution (FitOptions::revolution_starts;
/// --revolution-starts), per method. Seeds 1-12, 1 thread, CPD with 2 (its scale-ICP starts all
/// solved): top-1 17/18 and 17/18 either way, gross misses 2 and 2, median size error 0.60% ->
/// 0.59% and 0.40% -> 0.48%, CPU of the CPD fits side by side
/// (seeds 2, 5, 8, 11, 3, 12) 57.0 -> 47.0 s (-17.5%); scale-ICP with 2: seeds 7-12
/// top-1 17/18 -> 15/18, so off.
inline constexpr double sicp_revolution_starts = 0.0;
inline constexpr double cpd_revolution_starts = 2.0;  ///< see `sicp_revolution_starts`
/// Merging of CPD's starts by default (MultiStartOptions::merging, --merge-starts N; the turns
/// about the model's z axis on, --merge-turns, tolerance 1): every 3 iterations, starts whose
/// poses coincide up to a turn about the model's up axis (the cube group's 4 turns of each axis
/// direction on a body of revolution) are merged, the merged reporting the survivor's pose
/// turned back. Seeds 1-12, 1 thread, off -> 3: see README (issue 17). Scale-ICP merges at
/// `sicp_merge_starts` / `sicp_merge_tolerance` instead: at 3 / 1 its seeds 7-12 lost cup_05 of
/// seed 12 (upside down as cup_13).
inline constexpr int cpd_merge_starts = 3;
/// Merging of scale-ICP's starts by default, tighter (--merge-starts 10 --merge-tolerance 0.25,
/// the turns on): every 10 iterations, starts within 0.25 deg, 0.25% of the scan's extent and of
/// the scale of a lower-index start (or of its turn about the model's up axis) are merged. Seeds
/// 1-12, 1 thread, off -> on: scale-ICP top-1 18/18 and 16/18 -> 18/18 and 17/18 (seed 11's
/// mug_08, cup_01 before), gross misses 2 and 1 either way, median size error 0.52% and 0.30% ->
/// 0.38% and 0.28%. At 3 / 1.0 (CPD's) seed 12's cup_05 was lost (issue 15).
inline constexpr int sicp_merge_starts = 10;
inline constexpr double sicp_merge_tolerance = 0.25;  ///< see `sicp_merge_starts`
inline constexpr double cpd_merge_tolerance = 1.0;    ///< CPD's, see `cpd_merge_starts`
/// Pruning of CPD's lagging starts by default (StartMerging::prune_after / prune_ratio,
/// --merge-prune N, --merge-prune-ratio R): from iteration 6 on, a CPD start whose inlier rate is
/// below 0.7 of the best start's stops where it is (the scale-ICP starts beside CPD's are never
/// pruned). Seeds 1-12, CPD: top-1 17/18 and 17/18, gross misses 2 and 2 either way, median size
/// error 0.57% -> 0.60% and 0.33% -> 0.40%; CPU of the fits beside main's binary (seeds 1, 3, 8,
/// 11) 52.5 -> 37.4 s. Ratio 0.8 loses seed 11's mug_04; 9 iterations at 0.5 keep the median
/// (0.57%, 0.33%) at about half the saving.
inline constexpr int cpd_merge_prune = 6;
inline constexpr double cpd_merge_prune_ratio = 0.7;
/// Pruning of scale-ICP's lagging starts by default (with its merging every 10 iterations): from
/// iteration 10 on, a start whose inlier rate is below half the best start's stops where it is.
/// Seeds 1-12, 1 thread: every report the same as without it but for the seconds (as with 20 /
/// 0.5 and 20 / 0.7; 10 / 0.7 moved three bottles, seed 10's bottle_07 0.19% -> 0.62%); CPU of
/// the scale-ICP fits, both settings side by side seed by seed, 172.6 -> 163.4 s (-5%) (issue 17).
inline constexpr int sicp_merge_prune = 10;
inline constexpr double sicp_merge_prune_ratio = 0.5;  ///< see `sicp_merge_prune`
/// The duel's searched turns for scale-ICP by default (FitOptions::duel_search_turns;
/// --duel-search-turns). Seeds 1-12, 1 thread, 0 -> 2: scale-ICP seeds 7-12 top-1 15/18 ->
/// 16/18 (seed 11's mug_04, 7.8 mm off as cup_09 -> found, 5.3 mm, its handle in view), gross
/// misses 1 either way, median size error 0.34% -> 0.42% (seed 12's mug_06 0.03% -> 0.47%),
/// seeds 1-6 unchanged; CPD with 2 (the turned-back duel then on every searched pose): no
/// top-1, gross or median change (seed 11's mug_04 stays mug_06) at more CPU, so CPD keeps
/// the library's (off).
inline constexpr int sicp_duel_search_turns = 2;
/// The axis search for CPD by default (FitOptions::axis_search_deg; --axis-search): a
/// score-searched fit more than 15 deg from the cloud's axis is tilted onto it and searched
/// again. Seeds 1-12, 1 thread, off -> 15: CPD seeds 7-12 top-1 16/18 -> 17/18 (seed 11's
/// mug_04, 7.6 mm off as mug_06 at 8.3% -> found, 3.0 deg, 1.2 mm, 0.88%), gross misses 2
/// either way, median size error 0.43% either way; seeds 1-6 unchanged (no object moves);
/// user+sys of the 12 CPD runs, side by side, 238.2 -> 236.3 s. With 10 seed 11's true mug_08
/// (object 1) is lost to cup_01. Scale-ICP keeps the library's (off).
inline constexpr double cpd_axis_search_deg = 15.0;
/// The fine search for scale-ICP by default (FitOptions::fine_search_models; --fine-search):
/// the 2 models that score highest after the leader starts go on with the score search at 2
/// finer levels (FitOptions::fine_search_levels; --fine-search-levels). Seeds 1-12, 1 thread,
/// 0 -> 2 (3: the same objects): seeds 1-6 top-1 17/18 -> 18/18, gross misses 1 -> 2 (seed 1's
/// mug_04 found, its handle hidden 24 deg off, flagged turn_ambiguous), median size error 0.71%
/// -> 0.52%; seeds 7-12 16/18 either way (seed 8's mug_14 found; seed 11's hidden-handled
/// mug_08 lost to cup_01, which searched finer outscores mug_08 at its true pose), 1 gross,
/// 0.42% -> 0.30%; view evidence calls +4.8% (3: +7.1%). CPD keeps the library's (off).
inline constexpr std::size_t sicp_fine_search = 2;
/// Score search for scale-ICP by default: every model of the class (15; FitOptions::
/// score_search_models; --score-search). With 4, seed 2's true mug_04 was never searched: its
/// fit, 2 deg and 7.8 mm off at scale 0.956, scored 0.067 (10th of 15; the true pose 0.389),
/// and mug_14 upside down (0.267) was chosen; searched, it reaches 0.323 and is chosen (4.8 deg,
/// 4.4 mm). Seeds 1-6, 1 thread, 4 -> 15: top-1 15/18 -> 17/18, gross misses (> 10 deg or
/// > 10 mm) 2 -> 1, median size error 0.82% -> 0.76%; seeds 7-12: 12/18 either way (seed 7's
/// cup_01 found, seed 9's mug_00 lost to mug_10, which outscores the true mug_00 at its true
/// pose, 0.669 vs 0.653), gross 5 -> 4, 1.11% either way; +14-16% CPU of the scale-ICP fits.
/// CPD keeps 4: with 15 its gross misses go 1 -> 2 on seeds 1-6 (seed 1's mug_04 found, its
/// handle hidden behind the body and 26 deg off).
inline constexpr std::size_t sicp_score_search = 15;
/// Successive halving in the score search for scale-ICP by default (FitOptions::
/// score_search_prune_levels and score_search_prune_within; --score-search-prune,
/// --score-search-prune-within): every model gets the first level, then only those within 0.6
/// (relative) of the best go on with the other two and the axis search. Seeds 1-12, 1 thread,
/// off -> 1 and 0.6: every scale-ICP object's result the same (top-1 18/18 and 17/18, gross 2
/// and 1, median size error 0.38% and 0.28%), renders per detection (seeds 1-4) 3210 -> 2647
/// (score search 1619 -> 1030), CPU of the scale-ICP fits 160.4 -> 148.2 s side by side. With
/// 0.5, seed 8's true mug_12 (after the first level at 0.47 of the best, chosen after the
/// search) is pruned and mug_02 chosen. CPD keeps the library's (off): it searches 4 models,
/// its CPU the same (82.2 -> 83.2 s) and seed 2's mug_04 size error 2.75% -> 3.85%.
inline constexpr int sicp_score_search_prune = 1;
inline constexpr double sicp_score_search_prune_within = 0.6;
/// First-pass starts scored with the view evidence per model and solver by default
/// (FitOptions::evidence_starts; --evidence-starts; 0: every start): off. CPD seeds 1-12, 1
/// thread, 0 -> 8: top-1 17/18 and 17/18, gross 2 and 2 either way, median size error 0.59% ->
/// 0.50% (1-6) but 0.48% -> 0.70% (7-12: bottles' size, seed 7's bottle_07 0.05% -> 1.42% at a
/// higher score), CPU of the fits 67.1 -> 55.8 s side by side; 4: top-1 16/18 and 16/18.
/// Scale-ICP, 0 -> 8: top-1 18/18 -> 17/18 and 17/18 -> 16/18, median size error 0.38% ->
/// 0.74% (mugs: the handle's turn is the evidence's to tell), CPU 141.7 -> 150.8 s; 12: top-1
/// 16/18 and 16/18, 0.79% (1-6), 133.0 s.
inline constexpr int cpd_evidence_starts = 0;
inline constexpr int sicp_evidence_starts = 0;  ///< see `cpd_evidence_starts`
/// Models finished for scale-ICP by default (FitOptions::finish_models; --finish-models): the 6
/// whose best first-pass start scores highest go through the refinement, polish, scale search
/// and settle; the score search still moves every model (`sicp_score_search`). Seeds 1-6, 1
/// thread, 0 -> 6: top-1 16/18, 1 gross miss, median size error 0.76% either way; seeds 7-12:
/// 12/18 either way, gross misses 2 -> 1, 0.96% -> 0.93%; CPU of the 36 scale-ICP detections
/// 135.5 -> 114.7 s (-15%).
/// CPD keeps all (0): with 6 its top-1 goes 12/18 -> 10/18 and 14/18 -> 9/18.
inline constexpr std::size_t sicp_finish_models = 6;

/// What the command line asks for.
struct Config {
  std::string out = "demo-out";  ///< --out DIR
  int seed = 1;                  ///< --seed: frame and library seed
  int objects = 3;               ///< --objects on the table
  std::string methods_list = "sicp,cpd";
  std::vector<std::string> methods;            ///< --methods, split
  int cloud_points = 600, model_points = 800;  ///< scale-ICP's (CPD: the constants above)
  /// --model-cap N, --cpd-model-cap N: SamplingSpec::max_points of scale-ICP's and CPD's
  /// models (0: off, the default: the grid gives several times --model-points samples)
  int model_cap = 0, cpd_model_cap = 0;
  int threads = 0;
  std::string score = "auto";        ///< --score consistency|evidence|auto
  int refine = 3, scale_search = 2;  ///< --refine, --scale-search
  bool halving = false;              ///< --halving: the starts race (MultiStartOptions::halving)
  /// --merge-starts N, --merge-tolerance T, --merge-turns on|off: MultiStartOptions::merging
  /// (ex::merge_options); -1 (the default): `cpd_merge_starts` for CPD, `sicp_merge_starts`
  /// for scale-ICP (off with --halving).
  int merge_starts = -1;
  /// --merge-tolerance T; -1 (the default): `cpd_merge_tolerance` for CPD,
  /// `sicp_merge_tolerance` for scale-ICP
  double merge_tolerance = -1.0;
  std::string merge_turns = "on";  ///< see `merge_starts`
  /// --merge-prune N, --merge-prune-ratio R: StartMerging::prune_after / prune_ratio (with the
  /// merging; 0: off); -1 (the default): `cpd_merge_prune` / `cpd_merge_prune_ratio` for CPD,
  /// `sicp_merge_prune` / `sicp_merge_prune_ratio` for scale-ICP.
  int merge_prune = -1;
  double merge_prune_ratio = -1.0;  ///< see `merge_prune`
  /// --merge-revolution T: FitOptions::merge_turns_revolution (0: off, the library's)
  double merge_revolution = 0.0;
  /// --revolution-starts T: FitOptions::revolution_starts (0: off); -1 (the default):
  /// `sicp_revolution_starts` for scale-ICP, `cpd_revolution_starts` for CPD
  double revolution_starts = -1.0;
  /// --revolution-scale-icp on|off: FitOptions::revolution_scale_icp_starts (CPD's companion
  /// scale-ICP starts by class as well; off, the library's)
  std::string revolution_scale_icp = "off";
  /// --anderson on|off: scale-ICP's starts Anderson-accelerated (RgbdSolverConfig::anderson)
  std::string anderson = "off";
  /// --sicp-metric point|plane: scale-ICP's starts point-to-point (the default) or
  /// point-to-plane (RgbdSolverConfig::sicp_metric)
  std::string sicp_metric = "point";
  /// --plane-point-weight L: with --sicp-metric plane, the point-to-point term's weight
  /// (RgbdSolverConfig::plane_point_weight; 0: none)
  double plane_point_weight = 0.0;
  /// --finish-models N: FitOptions::finish_models; unless given, `sicp_finish_models` for
  /// scale-ICP and the library default (all) for CPD.
  std::size_t finish_models = cadfit::FitOptions{}.finish_models;
  bool finish_models_given = false;  ///< whether --finish-models was given
  /// --coarse-points N, --coarse-iterations N, --fine-starts N: FitOptions::coarse_points,
  /// coarse_iterations and fine_starts (the library defaults unless given)
  std::size_t coarse_points = cadfit::FitOptions{}.coarse_points;
  int coarse_iterations = cadfit::FitOptions{}.coarse_iterations;  ///< see `coarse_points`
  int fine_starts = cadfit::FitOptions{}.fine_starts;              ///< see `coarse_points`
  /// --iterations N: the first-pass solver's iteration limit (0: 60 for scale-ICP, 30 for CPD)
  int iterations = 0;
  /// --cpd-tolerance T: CPD's stopping rule, the relative change of its negative log-likelihood
  /// (`CpdOptions::tolerance`, as cadfit-rgbd's). Seeds 1-12, 1 thread, 1e-4 -> 1e-3: 14-19%
  /// less CPU in the fits; seeds 1-6 the same (top-1 12/18, 1 gross miss, 0.87%), seeds 7-12
  /// top-1 and gross misses the same (14/18, 3) but the median size error 0.51% -> 0.67% (three
  /// objects stop early: 1.58% -> 2.63%, 0.13% -> 0.84%, 0.06% -> 0.12%), so 1e-4 stays.
  double cpd_tolerance = 1e-4;
  int settle =
      cadfit::FitOptions{}.settle_iterations;  ///< --settle N: FitOptions::settle_iterations
  /// --settle-overlap F: FitOptions::settle_overlap, the share of the scan points the settle's
  /// scale-ICP matches, (0, 1]; the library's 1 (untrimmed) here, cadfit-rgbd's 0.9 helps
  /// nowhere on the demo's exact depth. Seeds 1-12, 1 thread, against main 397620b (top-1,
  /// gross misses, median size error, seeds 1-6 | 7-12): 0.9 scale-ICP 18/18, 2, 0.38% -> 17/18,
  /// 3, 0.71% (seed 1's cup_03 -> mug_10, seed 5's mug_02 9.2 -> 10.1 deg) | 17/18, 1, 0.28% ->
  /// 17/18, 1, 0.31%; 0.95 scale-ICP 17/18, 1, 0.71% | 16/18, 1, 0.31% (seed 2's mug_06 -> cup_09,
  /// seed 11's mug_04 -> mug_06); 0.9 CPD the same objects (17/18, 2, 0.59% | 17/18, 2, 0.48%),
  /// CPU of the fits side by side 39.3 -> 39.1 s | 36.3 -> 37.1 s.
  double settle_overlap = cadfit::FitOptions{}.settle_overlap;
  /// --scale-icp-start-iterations N: FitOptions::scale_icp_start_iterations, the rounds of CPD's
  /// companion scale-ICP starts (0: the polish's, the library's default).
  int scale_icp_start_iterations = cadfit::FitOptions{}.scale_icp_start_iterations;
  /// --scale-icp-starts 0|1: FitOptions::scale_icp_starts and scale_icp_starts_with_evidence
  /// (-1: the library's defaults: on with the view evidence)
  int scale_icp_starts = -1;
  std::string write_inputs;                              ///< --write-inputs DIR
  int cross_starts = cadfit::FitOptions{}.cross_starts;  ///< --cross-starts N
  int turn_starts = cadfit::FitOptions{}.turn_starts;    ///< --turn-starts N
  /// --flip-starts N: FitOptions::flip_starts (off in the library). Seeds 1-6, 1 thread, 0 -> 1:
  /// CPD top-1 13/18 -> 14/18 (seed 4's bottle_08 no longer loses to bottle_05), 1 gross miss
  /// either way, median size error 0.87%; scale-ICP 15/18, gross 2 -> 1 (seed 2's mug_04 no
  /// longer upside down), 0.82%; seeds 7-12: CPD top-1 10/18 -> 11/18, scale-ICP 12/18, gross
  /// 8 and 5, median size 2.93% and 1.11% either way; +2-3% CPU.
  int flip_starts = 1;
  int flip_turns = cadfit::FitOptions{}.flip_turns;  ///< --flip-turns N
  /// --axis-turns N (FitOptions::axis_turns); -1 (the default): `sicp_axis_turns` for
  /// scale-ICP, the library's (off) for CPD.
  int axis_turns = -1;
  /// --score-search N: FitOptions::score_search_models (it runs with the view evidence only);
  /// unless given, `sicp_score_search` for scale-ICP and 4 for CPD.
  std::size_t score_search = 4;
  bool score_search_given = false;  ///< whether --score-search was given
  /// --score-search-prune N, --score-search-prune-within R: FitOptions::score_search_prune_levels
  /// and score_search_prune_within; -1 (the default): `sicp_score_search_prune` and
  /// `sicp_score_search_prune_within` for scale-ICP, the library's (off) for CPD.
  int score_search_prune = -1;
  double score_search_prune_within = -1.0;  ///< see `score_search_prune` (< 0: the default)
  /// --evidence-starts N: FitOptions::evidence_starts; -1 (the default): `cpd_evidence_starts`
  /// for CPD, `sicp_evidence_starts` for scale-ICP.
  int evidence_starts = -1;
  /// --duel N: FitOptions::duel_models (with the view evidence only); --duel-turns N. Seeds
  /// 1-6, 1 thread, 0 -> 4: CPD gross misses 4 -> 1 (seed 2's mug_04 and seed 4's bottle_08
  /// no longer upside down, seed 6's mug_08 handle 27 deg -> right), top-1 14/18 -> 13/18
  /// (bottle_08 upright loses to bottle_05, 9.6 mm off), median size error 0.87% either way;
  /// scale-ICP the same objects (15/18, 2 gross, 0.82%); +5% CPU over both methods.
  std::size_t duel = 4;
  int duel_turns = cadfit::FitOptions{}.duel_turns;
  /// --leader-starts N, --leader-within R: FitOptions::leader_starts (off in the library) and
  /// leader_search_within (with the view evidence only). Seeds 1-12, release, 1 thread, 0 -> 1:
  /// seeds 1-6 scale-ICP top-1 16/18 -> 17/18, gross misses 1 -> 1, median size error 0.76% ->
  /// 0.71%, CPD 12/18 -> 15/18, 1 -> 1, 0.87% -> 0.76%; seeds 7-12 scale-ICP 12/18 -> 15/18,
  /// 1 -> 1, 0.93% -> 0.34%, CPD 14/18 -> 15/18, 3 -> 2, 0.51% either way (README).
  std::size_t leader_starts = 1;
  double leader_within = cadfit::FitOptions{}.leader_search_within;  ///< see `leader_starts`
  bool leader_scale_search = false;  ///< --leader-scale-search: FitOptions::leader_scale_search
  /// --leader-presearch N: FitOptions::leader_presearch_levels (0: off, the library's). Seeds
  /// 1-12, 1 thread, 0 -> 1: CPD seeds 1-6 top-1 15/18 -> 17/18, median size error 0.76% ->
  /// 0.62%, gross misses 1 -> 2 (seed 1's mug_04 found, its handle hidden, 90 deg off, the
  /// truth in the flagged turn range); seeds 7-12 and scale-ICP unchanged: off by the landing
  /// rule (no half worse in gross misses) at first; on (1) with --duel-keep-unsettled on, for
  /// top-1 (README: a hidden handle found on the right model is flagged turn_ambiguous).
  int leader_presearch = 1;
  /// --duel-search-turns N (FitOptions::duel_search_turns); -1 (the default):
  /// `sicp_duel_search_turns` for scale-ICP, the library's (off) for CPD.
  int duel_search_turns = -1;
  /// --axis-search DEG (FitOptions::axis_search_deg); < 0 (the default): `cpd_axis_search_deg`
  /// for CPD, the library's (off) for scale-ICP.
  double axis_search = -1.0;
  /// --fine-search N (FitOptions::fine_search_models); -1 (the default): `sicp_fine_search`
  /// for scale-ICP, the library's (off) for CPD. --fine-search-levels N
  /// (FitOptions::fine_search_levels).
  int fine_search = -1;
  int fine_search_levels = cadfit::FitOptions{}.fine_search_levels;  ///< see `fine_search`
  /// --duel-keep-unsettled on|off: FitOptions::duel_keep_unsettled (off in the library). Seeds
  /// 1-12, 1 thread, with --leader-presearch 1, off -> on: CPD seeds 7-12 top-1 15/18 -> 16/18
  /// (seed 8's mug_12), median size error 0.51% -> 0.43%; the rest unchanged.
  std::string duel_keep_unsettled = "on";
  /// --duel-min-share R: FitOptions::duel_min_score_share (0, the library's: off). With 0.8 (and
  /// --leader-presearch 1): seed 8's CPD mug_12 found, seed 12's cup_05 lost by both methods.
  double duel_min_share = cadfit::FitOptions{}.duel_min_score_share;
  bool cross_starts_scale_icp = false;                               ///< --cross-starts-sicp
  double score_epsilon = cadfit::MultiStartOptions{}.score_epsilon;  ///< --score-epsilon M
  bool diagnose = false;  ///< --diagnose: search or scoring, per object (see `Diagnosis`)
  /// --support on|off: each detection's support plane (`cadfit::support_plane`, from the
  /// frame's depth around it) in the view evidence (`ViewEvidenceOptions::support_plane`);
  /// --support-sigma M, --support-tolerance M. Seeds 1-12, both methods, 1 thread, off -> on
  /// (sigma 5 mm, tolerance 5 mm): scale-ICP top-1 27/36 -> 26/36, gross misses 7 -> 4, median
  /// size error 0.87% -> 0.90%; CPD 23/36 -> 25/36, 9 -> 5, 1.62% -> 0.84%; +1.7% CPU. Without
  /// the tolerance: 32/36, 8, 0.25% and 28/36, 9, 0.19%, but the real frames of
  /// tests/pipeline_rgbd_real then shrink by 3-7% (see README).
  std::string support = "on";
  double support_sigma = cadfit::ViewEvidenceOptions{}.support_sigma;  ///< see `support`
  double support_tolerance = 0.005;                                    ///< see `support`
  double support_sink_tolerance = 0.0;  ///< --support-sink-tolerance M; see `support`
  /// --spill-depth-agree N: the contact band below the mask (`spill_depth_agree_px` of
  /// `ViewEvidenceOptions` and `ConsistencyOptions`; 0: off, the default).
  int spill_depth_agree_px = 0;
  /// --table-band M (metres; 0: off, the default): with --support on, mask pixels on the
  /// support plane are the table, not the object, in the view evidence and the rescore
  /// (`table_band` of `ViewEvidenceOptions` and `ConsistencyOptions`). Seeds 1-12, 1 thread,
  /// off -> 0.003: scale-ICP top-1 18/18 -> 17/18 | 16/18 -> 17/18, gross 2 -> 1 | 1 -> 2,
  /// median size error 0.52% -> 0.37% | 0.30% -> 0.22%; CPD 17/18 -> 16/18 | 17/18 -> 17/18,
  /// gross 2 -> 1 | 2 -> 3, 0.57% -> 0.56% | 0.33% -> 0.42%: every scoring miss of issue 15
  /// found (s9 #1, s11 #2, CPD s2 #2) but four near-ties lost; 0.0015: scale-ICP 17/18 | 17/18,
  /// 1 | 2, 0.34% | 0.44%, CPD 16/18 | 18/18, 1 | 3, 0.50% | 0.28%; so off.
  double table_band = 0.0;
  /// --turn-range, --turn-rescue, --turn-centre on|off (`ex::add_turn_flags`;
  /// FitOptions::turn_range, turn_rescue, turn_centre), with the view evidence only. Seeds
  /// 1-12, 1 thread, off -> on (rescue on, centre off): scale-ICP unchanged (28/36 top-1, 3
  /// gross, 0.82%); CPD top-1 26/36, median size error 0.69% either way, gross misses 5 -> 4
  /// (seed 11's mug_08, its handle in view but 110 deg off, rescued to 0.5 deg); +0.4% CPU.
  /// Every hidden-handle miss is flagged turn_ambiguous with the truth inside its range. Centre
  /// on as well: CPD gross 4 -> 3 (seed 8's mug_14 45 -> 7 deg) but scale-ICP 3 -> 4 (seed 5's
  /// mug_02 9.7 -> 19.7 deg, seed 9's mug_10 1.3 -> 26 deg), so off.
  ex::TurnFlags turn{};
};

/// --diagnose: whether a miss is the search's or the score's. The true model is scored at its
/// true pose with the pipeline's own score (`at_truth`), and the whole fit is run again with the
/// true pose as the only start of every model (`from_truth`: the search taken away). When the
/// chosen model outscores the true model at its true pose, the score prefers the wrong answer;
/// when the true model at its true pose (or fitted from it) scores higher than what was chosen,
/// the search did not reach it.
struct Diagnosis {
  double chosen = 0;           ///< the chosen fit's score
  double true_ranked = 0;      ///< the true model's score in the ranking (its best start)
  double at_truth = 0;         ///< the true model at the true pose, the same score
  double at_truth_inlier = 0;  ///< its scan inlier rate
  /// The view evidence's parts at the true pose (silhouette, free space, visibility; 0 without
  /// the evidence) and the score before them (inlier rate × depth consistency).
  double at_truth_silhouette = 0, at_truth_free_space = 0, at_truth_visibility = 0,
         at_truth_base = 0;
  double at_truth_support = 0;  ///< the support part at the true pose (1 without a plane)
  /// The true model's own fit in the ranking: its view evidence parts (as `at_truth_*`).
  double true_silhouette = 0, true_free_space = 0, true_visibility = 0, true_support = 0;
  double from_truth = 0;             ///< the true model fitted from the true pose
  std::string from_truth_best;       ///< the best model when every model starts from the true pose
  double from_truth_best_score = 0;  ///< its score
  /// The true model's own fit in the ranking against the truth: up-axis angle (degrees), full
  /// rotation angle (degrees), translation (metres) and scale ratio (fitted / true).
  double true_up_deg = 0, true_rot_deg = 0, true_translation_m = 0, true_scale_ratio = 0;
  /// Whether the view can tell the truth's turn (with the duel): the true model at the true
  /// pose against itself turned by the chosen fit's turn about the up axis (the turn of
  /// Rtᵀ·Re about z; a mug found for a mug only): the pixels where the two renders differ and
  /// the turned pose's extra cost on them (`ViewDuel`; ≤ the turn range's noise: the view's
  /// limit, the handle hidden), and the turn range about the true pose (`cadfit::turn_range`,
  /// degrees; it holds `turn_error_deg` when the view cannot decide). `turn_checked` when run.
  bool turn_checked = false;
  double turn_error_deg = 0, turn_differing = 0, turn_extra_cost = 0;
  double truth_turn_lo_deg = 0, truth_turn_hi_deg = 0;
};

/// One object's result for one method, against its ground truth.
struct ObjectReport {
  int index = 0;
  std::string cls, truth, best;
  bool revolution = true;
  std::size_t points = 0;
  double score = 0, rotation_deg = 0, translation_m = 0, size_error = 0, seconds = 0;
  double silhouette = 0, free_space = 0, visibility = 0, margin = 0;
  double base = 0;     ///< the score without the view evidence (score / its parts)
  double support = 0;  ///< the support part of the best fit's evidence (`ModelFit::support`)
  /// With --support on: the support plane (`ex::support_plane_json`) and its error against the
  /// true table ("error_deg": the normals' angle; "offset_error_m"); null with --support off.
  ex::JsonValue support_plane;
  bool ambiguous = false;
  /// The best fit's duel (`duel_json`: null when it won none).
  ex::JsonValue duel;
  /// The best fit's turn range (`ex::add_turn_json`; empty without --turn-range on), and, for a
  /// mug found for a mug, the rotation error of the nearest pose in that range (degrees: 0 when
  /// the truth's turn lies in it; < 0 when the range did not run).
  ex::JsonValue turn = ex::JsonValue::object();
  double rotation_in_range_deg = -1;
  Diagnosis diagnosis;  ///< with --diagnose
  std::string error;
};

/// The median of `v` (0 for none).
inline double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

/// The extent of `m` along z, model units.
inline double model_height(const cadfit::TriangleMeshD& m) {
  const auto box = m.bounding_box();
  return box.max().z() - box.min().z();
}

// A star-shaped outline of a mask (rays from the centroid, the farthest set pixel per ray), in
// normalised image coordinates: the YOLO segmentation polygon a detector would write.
inline std::vector<Eigen::Vector2d> mask_polygon(const cadfit::Mask& m, int rays = 72) {
  double cu = 0, cv = 0, n = 0;
  for (int v = 0; v < m.height; ++v)
    for (int u = 0; u < m.width; ++u)
      if (m.at(u, v)) cu += u + 0.5, cv += v + 0.5, n += 1;
  std::vector<Eigen::Vector2d> poly;
  if (n == 0) return poly;
  cu /= n, cv /= n;
  for (int k = 0; k < rays; ++k) {
    const double a = 2 * std::numbers::pi * k / rays;
    double far = 0.5;
    for (double r = 0; r < m.width + m.height; r += 0.5) {
      const int u = static_cast<int>(std::floor(cu + r * std::cos(a))),
                v = static_cast<int>(std::floor(cv + r * std::sin(a)));
      if (u < 0 || v < 0 || u >= m.width || v >= m.height) break;
      if (m.at(u, v)) far = r + 0.7;
    }
    poly.emplace_back(std::clamp((cu + far * std::cos(a)) / m.width, 0.0, 1.0),
                      std::clamp((cv + far * std::sin(a)) / m.height, 0.0, 1.0));
  }
  return poly;
}

/// --write-inputs: the frame as cadfit-rgbd inputs (see --help).
inline void write_inputs(const fs::path& dir, const cadfit::TabletopFrame& frame,
                         const std::vector<cadfit::NamedMesh>& all) {
  fs::create_directories(dir / "masks");
  cadfit::write_png((dir / "depth.png").string(), frame.depth_mm);
  cadfit::write_png((dir / "color.png").string(), frame.color);
  std::ofstream names(dir / "names.txt");
  names << "cup\nbottle\n";
  for (const auto& m : all) {
    fs::create_directories(dir / "models" / m.category);
    cadfit::write_mesh(dir / "models" / m.category / (m.name + ".off"), m.mesh);
  }
  std::ofstream det(dir / "detections.txt"), truth(dir / "truth.txt");
  for (std::size_t i = 0; i < frame.objects.size(); ++i) {
    const auto& o = frame.objects[i];
    const auto& m = all[o.model_index];
    const int cls = m.category == "cup" ? 0 : 1;
    det << cls;
    for (const auto& p : mask_polygon(o.detection)) det << ' ' << p.x() << ' ' << p.y();
    det << '\n';
    truth << i << ' ' << m.category << ' ' << m.name << '\n';
    cadfit::Image<std::uint8_t> mask(o.detection.width, o.detection.height, 1, 0);
    for (std::size_t k = 0; k < o.detection.data.size(); ++k)
      mask.data[k] = o.detection.data[k] ? 255 : 0;
    cadfit::write_png(
        (dir / "masks" / (std::to_string(i) + "_" + std::to_string(cls) + ".png")).string(), mask);
  }
  const auto& K = frame.intrinsics;
  std::ofstream(dir / "intrinsics.txt")
      << K.fx << ',' << K.fy << ',' << K.cx << ',' << K.cy << '\n';
}

/// The model library: every mesh, and per class ("cup", "bottle") the indices into it.
struct Library {
  std::vector<cadfit::NamedMesh> all;
  std::vector<cadfit::TriangleMeshD> meshes;
  std::vector<std::string> classes{"cup", "bottle"};
  std::vector<std::vector<std::size_t>> class_to_all;

  /// Each class's models sampled at the grid spacing for `points` samples, thinned to at most
  /// `cap` (0: not thinned).
  [[nodiscard]] std::vector<cadfit::ModelLibrary> sampled(int points, int cap = 0) const {
    cadfit::SamplingSpec spec;
    spec.target_points = static_cast<std::size_t>(points);
    spec.max_points = static_cast<std::size_t>(cap);
    std::vector<cadfit::ModelLibrary> libs(classes.size());
    for (std::size_t c = 0; c < classes.size(); ++c)
      for (const std::size_t i : class_to_all[c]) libs[c].add(all[i].name, all[i].mesh, spec);
    return libs;
  }
};

/// Stage 0: 15 cups/mugs and 15 bottles, millimetres, from the seed.
inline Library make_library(int seed) {
  Library lib;
  lib.all = cadfit::make_cup_family(static_cast<std::uint64_t>(seed) * 7919 + 11);
  for (auto& b : cadfit::make_bottle_family(static_cast<std::uint64_t>(seed) * 7919 + 13))
    lib.all.push_back(std::move(b));
  for (const auto& m : lib.all) lib.meshes.push_back(m.mesh);
  lib.class_to_all.resize(lib.classes.size());
  for (std::size_t i = 0; i < lib.all.size(); ++i)
    lib.class_to_all[lib.all[i].category == "cup" ? 0 : 1].push_back(i);
  return lib;
}

/// Stage 0: the table-top frame with --objects of the library's models.
inline cadfit::TabletopFrame make_frame(const Config& c, const Library& lib) {
  cadfit::TabletopOptions topt;
  topt.object_count = c.objects;
  return cadfit::make_tabletop_frame(lib.meshes, static_cast<std::uint64_t>(c.seed), topt);
}

/// One method's run over the frame.
struct MethodRun {
  std::string method;
  int cloud_points = 0, model_points = 0;
  int model_cap = 0;                  ///< SamplingSpec::max_points (0: off)
  bool anderson = false;              ///< scale-ICP's starts Anderson-accelerated (false for CPD)
  std::string sicp_metric = "point";  ///< scale-ICP's starts' metric ("point" for CPD)
  double plane_point_weight = 0.0;    ///< with "plane": the point-to-point term's weight
  std::size_t samples_min = 0, samples_max = 0;  ///< samples per model, over the library
  std::vector<ObjectReport> rows;
  std::vector<cadfit::PlacedModel> placed;
  double wall = 0, cpu = 0;  ///< seconds for the fits
};

/// The angle in degrees between the z axes (the class convention's up) of two rotations.
inline double up_axis_deg(const Eigen::Matrix3d& Rt, const Eigen::Matrix3d& Re) {
  return std::acos(std::clamp(Rt.col(2).dot(Re.col(2)), -1.0, 1.0)) * 180 / std::numbers::pi;
}

/// The angle in degrees of the rotation between two rotations.
inline double rotation_deg(const Eigen::Matrix3d& Rt, const Eigen::Matrix3d& Re) {
  return cadfit::rotation_distance(Rt, Re) * 180 / std::numbers::pi;
}

/// The errors of `best` against the truth `o` (see --help), into `r`.
inline void measure(const cadfit::TabletopObject& o, const cadfit::NamedMesh& truth,
                    const cadfit::NamedMesh& found, const cadfit::ModelFit& best, ObjectReport& r) {
  // A cup found for a mug (handle hidden) has no defined turn about its axis either.
  r.revolution = r.revolution || r.best.rfind("mug_", 0) != 0;
  const Eigen::Matrix3d& Rt = o.T_camera_model.rotation;
  const Eigen::Matrix3d& Re = best.T_camera_model.rotation;
  r.rotation_deg = r.revolution ? up_axis_deg(Rt, Re) : rotation_deg(Rt, Re);
  r.translation_m = (o.T_camera_model.translation - best.T_camera_model.translation).norm();
  const double h_true = o.T_camera_model.scale * model_height(truth.mesh);
  const double h_est = best.T_camera_model.scale * model_height(found.mesh);
  r.size_error = std::abs(h_est - h_true) / h_true;
  if (best.turn_ranged && !r.revolution) {
    // The nearest pose of the range [lo, hi] about the fit's up axis, at 0.5 deg steps.
    double nearest = 180;
    for (double a = best.turn_lo_deg; a <= best.turn_hi_deg + 1e-9; a += 0.5)
      nearest = std::min(
          nearest, rotation_deg(Rt, cadfit::turned_about_up(best.T_camera_model, a).rotation));
    r.rotation_in_range_deg = nearest;
  }
}

/// Stage 2 with the configured solver: `ex::fit_with`, or scale-ICP with the scaled
/// point-to-plane step for `sicp_metric` "plane" (--sicp-metric).
inline cadfit::DetectionFit fit_scan(const ex::RgbdSolverConfig& sc, const cadfit::CloudD& cloud,
                                     const cadfit::ModelLibrary& library,
                                     const cadfit::FitOptions& options) {
  if (sc.method == "sicp" && sc.sicp_metric == "plane")
    return cadfit::fit_detection(cloud, library, ex::make_scale_plane_icp(sc), options);
  return ex::fit_with(sc, cloud, library, options);
}

/// --diagnose for one object (see `Diagnosis`): `fit` is the pipeline's ranking of `library`
/// (class `k` of `lib`) for the object `o` with `options`.
inline Diagnosis diagnose(const ex::RgbdSolverConfig& sc, const cadfit::CloudD& cloud,
                          const cadfit::ModelLibrary& library, const Library& lib, std::size_t k,
                          const cadfit::TabletopObject& o, cadfit::FitOptions options,
                          const cadfit::DetectionFit& fit) {
  Diagnosis d;
  d.chosen = fit.best().score;
  std::size_t j = 0;
  while (j < library.size() && lib.class_to_all[k][j] != o.model_index) ++j;
  for (const auto& f : fit.ranking)
    if (f.model_index == j) {
      d.true_ranked = f.score;
      const Eigen::Matrix3d& Rt = o.T_camera_model.rotation;
      const Eigen::Matrix3d& Re = f.T_camera_model.rotation;
      d.true_up_deg = up_axis_deg(Rt, Re);
      d.true_rot_deg = rotation_deg(Rt, Re);
      d.true_translation_m = (o.T_camera_model.translation - f.T_camera_model.translation).norm();
      d.true_scale_ratio = f.T_camera_model.scale / o.T_camera_model.scale;
      d.true_silhouette = f.silhouette;
      d.true_free_space = f.free_space;
      d.true_visibility = f.visibility;
      d.true_support = f.support;
    }
  const cadfit::detail::DetectionScan scan = cadfit::detail::detection_scan(cloud, options);
  d.at_truth_inlier = cadfit::detail::scan_inlier(scan, library[j], o.T_camera_model.inverse());
  d.at_truth = cadfit::detail::pose_score(options, library[j], o.T_camera_model, d.at_truth_inlier);
  d.at_truth_base = options.rescore
                        ? options.rescore(library[j], o.T_camera_model, d.at_truth_inlier)
                        : d.at_truth_inlier;
  if (options.evidence) {
    const cadfit::ViewEvidence ev = options.evidence(library[j], o.T_camera_model);
    d.at_truth_silhouette = ev.silhouette;
    d.at_truth_free_space = ev.free_space;
    d.at_truth_visibility = ev.visibility;
    d.at_truth_support = ev.support;
  }
  const auto& best = fit.best();
  if (options.duel && best.model_index == j && lib.all[o.model_index].name.rfind("mug_", 0) == 0) {
    const Eigen::Matrix3d D = o.T_camera_model.rotation.transpose() * best.T_camera_model.rotation;
    d.turn_checked = true;
    d.turn_error_deg = std::atan2(D(1, 0), D(0, 0)) * 180 / std::numbers::pi;
    const cadfit::LibraryModel& m = library[j];
    const auto duel = [&](const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
      return options.duel(m, a, b);
    };
    const cadfit::ViewDuel q =
        duel(o.T_camera_model, cadfit::turned_about_up(o.T_camera_model, d.turn_error_deg));
    d.turn_differing = static_cast<double>(q.differing);
    d.turn_extra_cost = q.cost_b - q.cost_a;
    const cadfit::TurnRange tr = cadfit::turn_range(duel, o.T_camera_model, options.turn);
    d.truth_turn_lo_deg = tr.lo_deg;
    d.truth_turn_hi_deg = tr.hi_deg;
  }
  options.progress = {};
  options.multi_start.initial_guesses = {o.T_camera_model.inverse()};
  const cadfit::DetectionFit again = fit_scan(sc, cloud, library, options);
  for (const auto& f : again.ranking)
    if (f.model_index == j) d.from_truth = f.score;
  d.from_truth_best = lib.all[lib.class_to_all[k][again.best().model_index]].name;
  d.from_truth_best_score = again.best().score;
  return d;
}

/// Stages 1-2 with `method` for every object: its object cloud, then every model of its class
/// from every start (the other objects' detections known occluders), measured against the truth.
inline MethodRun run_method(const Config& c, const Library& lib, const cadfit::TabletopFrame& frame,
                            const std::string& method) {
  MethodRun run;
  run.method = method;
  ex::RgbdSolverConfig sc;
  sc.method = method;
  const bool cpd = method == "cpd";
  if (cpd) sc.max_iterations = 30;
  sc.anderson = !cpd && c.anderson == "on";
  run.anderson = sc.anderson;
  if (!cpd) sc.sicp_metric = c.sicp_metric, sc.plane_point_weight = c.plane_point_weight;
  run.sicp_metric = sc.sicp_metric;
  run.plane_point_weight = sc.plane_point_weight;
  if (c.iterations > 0) sc.max_iterations = c.iterations;
  sc.tolerance = c.cpd_tolerance;
  run.cloud_points = cpd ? cpd_cloud_points : c.cloud_points;
  run.model_points = cpd ? cpd_model_points : c.model_points;
  run.model_cap = cpd ? c.cpd_model_cap : c.model_cap;
  const std::vector<cadfit::ModelLibrary> libraries = lib.sampled(run.model_points, run.model_cap);
  run.samples_min = std::numeric_limits<std::size_t>::max();
  for (const auto& l : libraries)
    for (std::size_t i = 0; i < l.size(); ++i) {
      run.samples_min = std::min(run.samples_min, l[i].samples.size());
      run.samples_max = std::max(run.samples_max, l[i].samples.size());
    }
  const auto& K = frame.intrinsics;
  // Stage 1 per object.
  cadfit::ObjectCloudOptions copt;
  copt.depth.depth_scale = 0.001;
  copt.target_points = static_cast<std::size_t>(run.cloud_points);
  std::vector<cadfit::ObjectCloud<double>> clouds;
  std::vector<cadfit::Mask> masks;
  for (const auto& o : frame.objects) {
    clouds.push_back(cadfit::object_cloud(frame.depth_mm, o.detection, K, copt));
    masks.push_back(o.detection);
  }
  cadfit::FitOptions fopt;
  fopt.multi_start.threads = c.threads;
  if (c.halving) fopt.multi_start.halving = cadfit::HalvingSchedule{};
  const int merge_every = c.merge_starts >= 0 ? c.merge_starts
                          : c.halving         ? 0
                          : cpd               ? cpd_merge_starts
                                              : sicp_merge_starts;
  const double merge_tolerance = c.merge_tolerance > 0 ? c.merge_tolerance
                                 : cpd                 ? cpd_merge_tolerance
                                                       : sicp_merge_tolerance;
  fopt.multi_start.merging = ex::merge_options(merge_every, merge_tolerance, c.merge_turns);
  if (fopt.multi_start.merging) {
    fopt.multi_start.merging->prune_after = c.merge_prune >= 0 ? c.merge_prune
                                            : cpd              ? cpd_merge_prune
                                                               : sicp_merge_prune;
    fopt.multi_start.merging->prune_ratio = c.merge_prune_ratio > 0 ? c.merge_prune_ratio
                                            : cpd                   ? cpd_merge_prune_ratio
                                                                    : sicp_merge_prune_ratio;
  }
  fopt.merge_turns_revolution = c.merge_revolution;
  fopt.revolution_starts = c.revolution_starts >= 0 ? c.revolution_starts
                           : cpd                    ? cpd_revolution_starts
                                                    : sicp_revolution_starts;
  fopt.revolution_scale_icp_starts = c.revolution_scale_icp == "on";
  fopt.refine_starts = c.refine;
  fopt.evidence_starts = c.evidence_starts >= 0 ? c.evidence_starts
                         : cpd                  ? cpd_evidence_starts
                                                : sicp_evidence_starts;
  fopt.scale_search_starts = c.scale_search;
  fopt.finish_models = c.finish_models_given || cpd ? c.finish_models : sicp_finish_models;
  fopt.coarse_points = c.coarse_points;
  fopt.coarse_iterations = c.coarse_iterations;
  fopt.fine_starts = c.fine_starts;
  fopt.settle_iterations = c.settle;
  fopt.settle_overlap = c.settle_overlap;
  fopt.scale_icp_start_iterations = c.scale_icp_start_iterations;
  if (c.scale_icp_starts >= 0) {  // 0: off even with the view evidence; 1: on without it
    fopt.scale_icp_starts = c.scale_icp_starts == 1;
    fopt.scale_icp_starts_with_evidence = c.scale_icp_starts == 1;
  }
  fopt.cross_starts = c.cross_starts;
  fopt.cross_starts_scale_icp = c.cross_starts_scale_icp;
  fopt.multi_start.score_epsilon = c.score_epsilon;
  fopt.turn_starts = c.turn_starts;
  fopt.flip_starts = c.flip_starts;
  fopt.flip_turns = c.flip_turns;
  fopt.axis_turns = c.axis_turns >= 0 ? c.axis_turns
                    : cpd             ? cadfit::FitOptions{}.axis_turns
                                      : sicp_axis_turns;
  fopt.score_search_models = c.score_search_given || cpd ? c.score_search : sicp_score_search;
  fopt.duel_models = c.duel;
  fopt.duel_turns = c.duel_turns;
  fopt.leader_starts = c.leader_starts;
  fopt.leader_search_within = c.leader_within;
  fopt.leader_scale_search = c.leader_scale_search;
  fopt.leader_presearch_levels = c.leader_presearch;
  fopt.duel_search_turns = c.duel_search_turns >= 0 ? c.duel_search_turns
                           : cpd                    ? cadfit::FitOptions{}.duel_search_turns
                                                    : sicp_duel_search_turns;
  fopt.axis_search_deg = c.axis_search >= 0 ? c.axis_search
                         : cpd              ? cpd_axis_search_deg
                                            : cadfit::FitOptions{}.axis_search_deg;
  fopt.fine_search_models = c.fine_search >= 0 ? static_cast<std::size_t>(c.fine_search)
                            : cpd              ? cadfit::FitOptions{}.fine_search_models
                                               : sicp_fine_search;
  fopt.fine_search_levels = c.fine_search_levels;
  fopt.score_search_prune_levels = c.score_search_prune >= 0 ? c.score_search_prune
                                   : cpd ? cadfit::FitOptions{}.score_search_prune_levels
                                         : sicp_score_search_prune;
  fopt.score_search_prune_within = c.score_search_prune_within >= 0.0 ? c.score_search_prune_within
                                   : cpd ? cadfit::FitOptions{}.score_search_prune_within
                                         : sicp_score_search_prune_within;
  fopt.duel_min_score_share = c.duel_min_share;
  fopt.duel_keep_unsettled = c.duel_keep_unsettled == "on";
  c.turn.apply(fopt);
  const auto m0 = std::chrono::steady_clock::now();
  const std::clock_t c0 = std::clock();
  for (std::size_t i = 0; i < frame.objects.size(); ++i) {
    const auto& o = frame.objects[i];
    const auto& truth = lib.all[o.model_index];
    ObjectReport r;
    r.index = static_cast<int>(i);
    r.cls = truth.category;
    r.truth = truth.name;
    r.revolution = truth.name.rfind("mug_", 0) != 0;
    r.points = clouds[i].cloud.size();
    const std::size_t k = truth.category == "cup" ? 0 : 1;
    const auto t0 = std::chrono::steady_clock::now();
    if (clouds[i].status != cadfit::Status::ok) {
      r.error = clouds[i].message;
    } else {
      fopt.progress = [&](std::size_t done, std::size_t total, const cadfit::ModelFit& f) {
        std::fprintf(stderr, "\r  %s object %zu (%s): model %zu/%zu %-10s score %.3f   ",
                     method.c_str(), i, truth.category.c_str(), done, total, f.model.c_str(),
                     f.score);
      };
      // Stage 2: the other objects' detections are known occluders of this one.
      const cadfit::Mask occluders = cadfit::other_detections(masks, i);
      std::optional<cadfit::PlaneEquation> support;
      if (c.support == "on") {
        const cadfit::SupportPlane sp =
            ex::support_plane_of(frame.depth_mm, o.detection, occluders, K, 0.001, clouds[i].cloud);
        double angle_deg = 0, offset_m = 0;
        if (sp.found()) {
          support = sp.plane;
          // The true table top (world z = 0) in the camera frame.
          const Eigen::Vector3d n = frame.T_camera_world.rotation.col(2);
          const double d = -n.dot(frame.T_camera_world.translation);
          angle_deg =
              std::acos(std::clamp(n.dot(sp.plane.normal), -1.0, 1.0)) * 180 / std::numbers::pi;
          offset_m = sp.plane.offset - d;
        }
        r.support_plane = ex::support_plane_json(sp);
        r.support_plane["error_deg"] = angle_deg;
        r.support_plane["offset_error_m"] = offset_m;
      }
      fopt.rescore = ex::depth_rescore(frame.depth_mm, o.detection, K, 0.001, occluders, 0.0,
                                       c.spill_depth_agree_px, support, c.table_band);
      if (c.score != "consistency") {  // "auto" and "evidence" alike, for both methods
        fopt.evidence = ex::view_evidence_of(
            frame.depth_mm, o.detection, K, 0.001, occluders, 0.0, support, c.support_sigma,
            c.support_tolerance, c.support_sink_tolerance, c.spill_depth_agree_px, c.table_band);
        fopt.duel = ex::view_duel_of(frame.depth_mm, o.detection, K, 0.001, occluders);
      }
      const cadfit::DetectionFit fit = fit_scan(sc, clouds[i].cloud, libraries[k], fopt);
      const auto& best = fit.best();
      const std::size_t best_all = lib.class_to_all[k][best.model_index];
      r.best = lib.all[best_all].name;
      r.score = best.score;
      r.silhouette = best.silhouette;
      r.free_space = best.free_space;
      r.visibility = best.visibility;
      r.support = best.support;
      const double parts =
          best.silhouette * best.free_space * best.visibility * (support ? best.support : 1.0);
      r.base = fopt.evidence && parts > 0 ? best.score / parts : best.score;
      r.margin = fit.margin;
      r.ambiguous = fit.ambiguous;
      r.duel = ex::duel_json(best);
      ex::add_turn_json(best, r.turn);
      measure(o, truth, lib.all[best_all], best, r);
      if (c.diagnose)
        r.diagnosis = diagnose(sc, clouds[i].cloud, libraries[k], lib, k, o, fopt, fit);
      char label[96];
      std::snprintf(label, sizeof label, "%s s=%.2f x=%.3g%s%s", r.best.c_str(), best.score,
                    best.scale(), fit.ambiguous ? " AMBIGUOUS" : "", ex::turn_note(best).c_str());
      run.placed.push_back({&lib.all[best_all].mesh, best.T_camera_model, ex::palette(i), label});
    }
    r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::fprintf(stderr, "\r%-90s\r", "");
    run.rows.push_back(r);
  }
  run.wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - m0).count();
  run.cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
  return run;
}

/// A method's summary against the bars.
struct Summary {
  int top1 = 0;
  double top1_rate = 0, rotation = 0, translation = 0, size = 0;  ///< medians
  bool pass = false;
};

/// Stage 3: the table of one method on stdout, and its summary against the bars.
inline Summary print_table(const MethodRun& run) {
  std::printf(
      "\n%s (24 starts x 15 models per object, clouds of ~%d points, models of ~%d; %.1f s "
      "wall, %.1f s CPU)\n",
      run.method.c_str(), run.cloud_points, run.model_points, run.wall, run.cpu);
  std::printf("%-3s %-7s %-10s %-10s %5s %6s %9s %8s %7s %6s %7s\n", "#", "class", "truth", "best",
              "top1", "pts", "rot[deg]", "trans[mm]", "size[%]", "time[s]", "margin");
  std::vector<double> rot, trans, size;
  Summary s;
  for (const auto& r : run.rows) {
    if (!r.error.empty()) {
      std::printf("%-3d %-7s %-10s error: %s\n", r.index, r.cls.c_str(), r.truth.c_str(),
                  r.error.c_str());
      rot.push_back(180), trans.push_back(1), size.push_back(1);
      continue;
    }
    const bool ok = r.best == r.truth;
    s.top1 += ok;
    rot.push_back(r.rotation_deg), trans.push_back(r.translation_m), size.push_back(r.size_error);
    std::printf("%-3d %-7s %-10s %-10s %5s %6zu %8.2f%s %9.1f %7.1f %6.2f %6.3f%s\n", r.index,
                r.cls.c_str(), r.truth.c_str(), r.best.c_str(), ok ? "yes" : "no", r.points,
                r.rotation_deg, r.revolution ? "a" : " ", 1000 * r.translation_m,
                100 * r.size_error, r.seconds, r.margin, r.ambiguous ? "?" : " ");
  }
  s.top1_rate = run.rows.empty() ? 0.0 : double(s.top1) / double(run.rows.size());
  s.rotation = median(rot), s.translation = median(trans), s.size = median(size);
  s.pass = s.top1_rate >= bar_top1 - 1e-9 && s.rotation <= bar_rotation_deg &&
           s.translation <= bar_translation_m && s.size <= bar_size;
  std::printf(
      "summary: top-1 %d/%zu (bar >= %.0f%%), median rotation %.2f deg (bar <= %.0f), median "
      "translation "
      "%.1f mm (bar <= %.0f), median size error %.1f%% (bar <= %.0f%%): %s\n",
      s.top1, run.rows.size(), 100 * bar_top1, s.rotation, bar_rotation_deg, 1000 * s.translation,
      1000 * bar_translation_m, 100 * s.size, 100 * bar_size, s.pass ? "PASS" : "FAIL");
  std::printf(
      "(a: up-axis angle, body of revolution; ?: ambiguous, the best two models within "
      "the margin)\n");
  bool diag = false;
  for (const auto& r : run.rows) diag = diag || r.diagnosis.chosen > 0;
  if (diag) {
    std::printf(
        "diagnosis (score of: chosen, true model as ranked, true model at true pose "
        "[its inlier rate], true model fitted from the true pose; best model from the true "
        "pose): verdict\n");
    for (const auto& r : run.rows) {
      const Diagnosis& d = r.diagnosis;
      if (!r.error.empty()) continue;
      const double truth_best = std::max(d.at_truth, d.from_truth);
      const char* verdict = r.best == r.truth       ? "hit"
                            : truth_best > d.chosen ? "SEARCH (truth scores higher)"
                                                    : "SCORING (chosen outscores truth)";
      std::printf(
          "D %-3d %-10s %-10s %.4f %.4f %.4f [%.3f] %.4f; %s %.4f: %s; true model's fit: up "
          "%.1f deg, rotation %.1f deg, %.1f mm, scale x%.3f\n"
          "  parts (base x silhouette x free space x visibility x support): chosen %.4f x %.4f x "
          "%.4f x %.4f x %.4f, true at true pose %.4f x %.4f x %.4f x %.4f x %.4f, true as "
          "ranked . x %.4f x %.4f x %.4f x %.4f\n",
          r.index, r.truth.c_str(), r.best.c_str(), d.chosen, d.true_ranked, d.at_truth,
          d.at_truth_inlier, d.from_truth, d.from_truth_best.c_str(), d.from_truth_best_score,
          verdict, d.true_up_deg, d.true_rot_deg, 1000 * d.true_translation_m, d.true_scale_ratio,
          r.base, r.silhouette, r.free_space, r.visibility, r.support, d.at_truth_base,
          d.at_truth_silhouette, d.at_truth_free_space, d.at_truth_visibility, d.at_truth_support,
          d.true_silhouette, d.true_free_space, d.true_visibility, d.true_support);
      if (d.turn_checked)
        std::printf(
            "  turn: the fit %.1f deg from the truth about the up axis; the truth turned so "
            "differs on %.0f px and costs %.1f px more (%s); the truth's turn range [%.1f, %.1f] "
            "deg\n",
            d.turn_error_deg, d.turn_differing, d.turn_extra_cost,
            d.turn_extra_cost > cadfit::TurnRangeOptions{}.noise_pixels ? "the view decides"
                                                                        : "the view's limit",
            d.truth_turn_lo_deg, d.truth_turn_hi_deg);
    }
  }
  return s;
}

/// The report's entry of one method: {"objects": [...], "top1_rate", the medians, "seconds",
/// "cpu_seconds", "pass"}.
inline ex::JsonValue method_json(const MethodRun& run, const Summary& s) {
  ex::JsonValue objects = ex::JsonValue::array();
  for (const auto& r : run.rows) {
    ex::JsonValue o = {
        {"index", r.index}, {"class", r.cls}, {"truth", r.truth}, {"points", r.points}};
    if (!r.error.empty()) {
      o["error"] = r.error;
    } else {
      o["best_model"] = r.best;
      o["top1"] = r.best == r.truth;
      o["score"] = r.score;
      o["silhouette"] = r.silhouette;
      o["free_space"] = r.free_space;
      o["visibility"] = r.visibility;
      o["support"] = r.support;
      if (!r.support_plane.is_null()) o["support_plane"] = r.support_plane;
      o["margin"] = r.margin;
      o["ambiguous"] = r.ambiguous;
      o["rotation_error_deg"] = r.rotation_deg;
      o["rotation_error_kind"] = r.revolution ? "up_axis" : "full";
      o["translation_error_m"] = r.translation_m;
      o["size_error"] = r.size_error;
      if (!r.duel.is_null()) o["duel"] = r.duel;
      for (const auto& [key, value] : r.turn.items()) o[key] = value;
      if (r.rotation_in_range_deg >= 0)
        o["rotation_error_in_turn_range_deg"] = r.rotation_in_range_deg;
      if (r.diagnosis.chosen > 0)
        o["diagnosis"] = {{"chosen", r.diagnosis.chosen},
                          {"true_ranked", r.diagnosis.true_ranked},
                          {"true_at_true_pose", r.diagnosis.at_truth},
                          {"true_at_true_pose_base", r.diagnosis.at_truth_base},
                          {"true_at_true_pose_silhouette", r.diagnosis.at_truth_silhouette},
                          {"true_at_true_pose_free_space", r.diagnosis.at_truth_free_space},
                          {"true_at_true_pose_visibility", r.diagnosis.at_truth_visibility},
                          {"true_at_true_pose_support", r.diagnosis.at_truth_support},
                          {"true_fit_parts",
                           {r.diagnosis.true_silhouette, r.diagnosis.true_free_space,
                            r.diagnosis.true_visibility, r.diagnosis.true_support}},
                          {"true_from_true_pose", r.diagnosis.from_truth},
                          {"best_from_true_pose", r.diagnosis.from_truth_best},
                          {"true_fit_up_deg", r.diagnosis.true_up_deg},
                          {"true_fit_rotation_deg", r.diagnosis.true_rot_deg},
                          {"true_fit_translation_m", r.diagnosis.true_translation_m},
                          {"true_fit_scale_ratio", r.diagnosis.true_scale_ratio}};
      if (r.diagnosis.turn_checked) {
        o["diagnosis"]["turn_error_deg"] = r.diagnosis.turn_error_deg;
        o["diagnosis"]["turn_differing_pixels"] = r.diagnosis.turn_differing;
        o["diagnosis"]["turn_extra_cost"] = r.diagnosis.turn_extra_cost;
        o["diagnosis"]["truth_turn_range_deg"] = {r.diagnosis.truth_turn_lo_deg,
                                                  r.diagnosis.truth_turn_hi_deg};
      }
    }
    o["seconds"] = r.seconds;
    objects.push_back(std::move(o));
  }
  ex::JsonValue out = {{"objects", std::move(objects)},
                       {"top1_rate", s.top1_rate},
                       {"median_rotation_error_deg", s.rotation},
                       {"median_translation_error_m", s.translation},
                       {"median_size_error", s.size},
                       {"seconds", run.wall},
                       {"cpu_seconds", run.cpu},
                       {"model_cap", run.model_cap},
                       {"anderson", run.anderson},
                       {"model_samples", {run.samples_min, run.samples_max}},
                       {"pass", s.pass}};
  if (run.sicp_metric != "point") {  // the report of the default keeps its fields
    out["sicp_metric"] = run.sicp_metric;
    out["plane_point_weight"] = run.plane_point_weight;
  }
  return out;
}

/// The report's head: {"seed", "bars": {...}}; "methods" and "pass" follow.
inline ex::JsonValue report_head(const Config& c) {
  return {{"seed", c.seed},
          {"bars",
           {{"top1", bar_top1},
            {"rotation_deg", bar_rotation_deg},
            {"translation_m", bar_translation_m},
            {"size", bar_size}}},
          {"methods", ex::JsonValue::object()}};
}

/// One panel of the picture: the frame's colour image with `placed` drawn and a title.
inline cadfit::Image<std::uint8_t> panel(const cadfit::TabletopFrame& frame,
                                         const std::vector<cadfit::PlacedModel>& placed,
                                         const std::string& title) {
  const cadfit::Rgb white{255, 255, 255}, black{0, 0, 0};
  cadfit::Image<std::uint8_t> p = frame.color;
  cadfit::draw_models(p, frame.intrinsics, placed);
  cadfit::draw_text(p, 4, 4, title, white, 1, &black);
  return p;
}

/// The truth panel: every object's true model at its true pose.
inline cadfit::Image<std::uint8_t> truth_panel(const cadfit::TabletopFrame& frame,
                                               const Library& lib) {
  std::vector<cadfit::PlacedModel> truth;
  for (std::size_t i = 0; i < frame.objects.size(); ++i) {
    const auto& o = frame.objects[i];
    char label[96];
    std::snprintf(label, sizeof label, "%s x=%.3g", lib.all[o.model_index].name.c_str(),
                  o.T_camera_model.scale);
    truth.push_back({&lib.all[o.model_index].mesh, o.T_camera_model, ex::palette(i), label});
  }
  return panel(frame, truth, "truth (model scale)");
}

/// The picture: the panels side by side (one per method, then the truth), written as PNG.
inline void write_picture(const fs::path& path, const cadfit::TabletopFrame& frame,
                          const std::vector<cadfit::Image<std::uint8_t>>& panels) {
  const auto& K = frame.intrinsics;
  cadfit::Image<std::uint8_t> picture(
      K.width * static_cast<int>(std::max<std::size_t>(panels.size(), 1)), K.height, 3, 0);
  for (std::size_t p = 0; p < panels.size(); ++p)
    for (int y = 0; y < K.height; ++y)
      for (int x = 0; x < K.width; ++x)
        for (int ch = 0; ch < 3; ++ch)
          picture(static_cast<int>(p) * K.width + x, y, ch) = panels[p](x, y, ch);
  cadfit::write_png(path.string(), picture);
}

}  // namespace cadfit_demo
