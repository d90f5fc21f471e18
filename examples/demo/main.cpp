// cadfit-demo [--out DIR] [--seed N]: the RGB-D pipeline on a generated table-top frame, checked
// against its ground truth. Makes 15 cup/mug and 15 bottle meshes in millimetres, renders a
// frame with several of them at random poses and scales (sensor noise, holes, mixed pixels,
// occlusion, dilated detector masks), runs object_cloud -> fit_detection with scale-ICP and with
// CPD, and prints retrieval top-1, rotation, translation and size errors per object. Writes
// DIR/report.json and DIR/demo.png; exits 1 when accuracy falls below the bars in --help.
//
// Stages (stages.hpp): flags -> library -> frame -> per method: object clouds, fits, errors
// against the truth -> table, report, picture.
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "app.hpp"
#include "method_flags.hpp"
#include "stages.hpp"

namespace ex = cadfit_examples;
namespace dm = cadfit_demo;

namespace {

const char* summary =
    "usage: cadfit-demo [--out DIR] [--seed N] [options]\n"
    "Generates 15 cup/mug and 15 bottle CAD models (millimetres) and a table-top RGB-D frame with\n"
    "several of them, runs the detection-to-cloud pipeline (object cloud -> 24-start alignment\n"
    "against every model of the detected class) with scale-ICP and with CPD, and checks the\n"
    "result against the ground truth. Writes DIR/report.json and DIR/demo.png.\n"
    "\n"
    "Errors per object: retrieval top-1 (best model == true model); rotation error, the angle\n"
    "between the true and estimated model up-axes when either model is a body of revolution\n"
    "(bottles, cups without a handle: the turn about the axis is undefined) and the full rotation\n"
    "angle when both are mugs with a handle; translation error of the model\n"
    "origin (metres); size error |s_est h_est - s_true h_true| / (s_true h_true) with h the model\n"
    "height (the scale error when the right model is found).\n"
    "\n"
    "Bars, for scale-ICP and for CPD alike (exit status 1 when one is missed):\n"
    "  retrieval top-1 >= 1/3 of objects, median rotation error <= 10 deg,\n"
    "  median translation error <= 1.5 cm, median size error <= 10%.";

/// --methods "sicp,cpd" split; throws `UsageError` for an unknown item (an empty one too).
std::vector<std::string> split_methods(const std::string& list) {
  std::vector<std::string> methods;
  std::size_t start = 0;
  while (start <= list.size()) {
    const auto comma = list.find(',', start);
    const std::string m =
        list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
    if (m != "sicp" && m != "cpd") throw ex::UsageError("--methods: unknown method '" + m + "'");
    methods.push_back(m);
    if (comma == std::string::npos) break;
    start = comma + 1;
  }
  return methods;
}

/// Flags into a `Config`; false when --help was printed.
bool parse_flags(int argc, char** argv, dm::Config& c) {
  ex::CommandLine cl(dm::tool, summary);
  cl.option("--out", c.out, "DIR", "output folder (default demo-out)");
  cl.option("--seed", c.seed, "N", "frame and library seed (default 1)")
      .require([](int s) { return s >= 0; }, "--seed must be >= 0");
  cl.option("--objects", c.objects, "N", "objects on the table (default 3)")
      .require([](int n) { return n >= 1 && n <= 8; }, "--objects must be in 1..8");
  cl.option("--methods", c.methods_list, "LIST", "sicp,cpd (default both)");
  const std::string points_bar = "--cloud-points/--model-points must be >= 50";
  cl.option("--cloud-points", c.cloud_points, "N",
            "object cloud size for scale-ICP (default 600; CPD: 100)")
      .require([](int n) { return n >= 50; }, points_bar);
  cl.option("--model-points", c.model_points, "N",
            "model samples for scale-ICP (default 800; CPD: 150)")
      .require([](int n) { return n >= 50; }, points_bar);
  const std::string cap_bar = "--model-cap/--cpd-model-cap must be 0 (off) or >= 3";
  cl.option("--model-cap", c.model_cap, "N",
            "at most N samples per scale-ICP model (SamplingSpec::max_points; 0: off, default: "
            "the grid spacing for 800 gives 1,800-4,700 on seeds 1-12)")
      .require([](int n) { return n == 0 || n >= 3; }, cap_bar);
  cl.option("--cpd-model-cap", c.cpd_model_cap, "N",
            "at most N samples per CPD model (0: off, default: its grid for 150 gives 930-"
            "2,000)")
      .require([](int n) { return n == 0 || n >= 3; }, cap_bar);
  cl.threads(c.threads);
  cl.option("--score", c.score, "consistency|evidence|auto",
            "how starts and models are scored: inlier rate x depth consistency ('consistency'), "
            "times the view evidence (silhouette x free space x visibility) with 'evidence' (as "
            "cadfit-rgbd; it also turns on the scale search and the score search; and CPD's "
            "scale-ICP starts), auto (default): evidence, for both methods. Seeds 1-6, scale-ICP: "
            "consistency top-1 11/18, median size error 2.7%; evidence 12/18, 1.2% without the "
            "score search, 15/18, 0.9% with it. CPD: consistency 7/18, 2.9%; evidence 14/18, "
            "0.87%")
      .require(
          [](const std::string& s) { return s == "auto" || s == "evidence" || s == "consistency"; },
          [](const std::string& s) {
            return "--score must be auto, evidence or consistency, got '" + s + "'";
          });
  const std::string starts_bar = "--refine and --scale-search must be >= 0";
  cl.option("--refine", c.refine, "N",
            "visible-surface refinement of each model's N best starts (default 3)")
      .require([](int n) { return n >= 0; }, starts_bar);
  cl.option("--scale-search", c.scale_search, "N",
            "view-evidence scale search from each model's N best poses (default 2; not with "
            "consistency scoring)")
      .require([](int n) { return n >= 0; }, starts_bar);
  cl.option("--evidence-starts", c.evidence_starts, "N",
            "score only each model's N first-pass starts of highest inlier rate with the view "
            "evidence, the others rank last (FitOptions::evidence_starts; 0: every start; at "
            "least --refine; default " +
                std::to_string(dm::cpd_evidence_starts) + " for CPD, " +
                std::to_string(dm::sicp_evidence_starts) + " for scale-ICP)")
      .require([](int n) { return n >= 0 && n <= 1000; }, "--evidence-starts must be in 0..1000");
  ex::add_halving_flag(cl, c.halving);
  ex::add_merge_flags(cl, c.merge_starts, c.merge_tolerance, c.merge_turns,
                      std::to_string(dm::cpd_merge_starts) + " for CPD, " +
                          std::to_string(dm::sicp_merge_starts) +
                          " for scale-ICP; off with --halving",
                      "1 for CPD, 0.25 for scale-ICP");
  cl.option("--merge-prune", c.merge_prune, "N",
            "with the merging: from iteration N on, a running start whose inlier rate is below "
            "--merge-prune-ratio times the best start's stops where it is (StartMerging::"
            "prune_after; 0: off; default " +
                std::to_string(dm::cpd_merge_prune) + " for CPD, " +
                std::to_string(dm::sicp_merge_prune) + " for scale-ICP)")
      .require([](int n) { return n >= 0 && n <= 1000; }, "--merge-prune must be in 0..1000");
  cl.option("--merge-prune-ratio", c.merge_prune_ratio, "R",
            "with --merge-prune: the share of the best start's inlier rate below which a start "
            "stops (StartMerging::prune_ratio; default 0.7 for CPD, 0.5 for scale-ICP)")
      .require([](double r) { return r > 0 && r <= 1; }, "--merge-prune-ratio must be in (0, 1]");
  cl.option("--merge-revolution", c.merge_revolution, "T",
            "with --merge-starts and --merge-turns on: the turn merging only for models whose "
            "samples turned about their z axis by 45, 90 and 180 deg lie within T sampling "
            "spacings of a sample, bodies of revolution (FitOptions::merge_turns_revolution; 0: "
            "off, every model; default " +
                std::to_string(c.merge_revolution) + ")")
      .require([](double t) { return t >= 0 && t <= 100; },
               "--merge-revolution must be in [0, 100]");
  cl.option("--revolution-starts", c.revolution_starts, "T",
            "first-pass starts by class for models whose samples turned about their z axis by "
            "45, 90 and 180 deg lie within T sampling spacings of a sample: one start per turn "
            "class solved, the others its turned copies (FitOptions::revolution_starts; 0: off; "
            "default -1: " +
                std::to_string(dm::sicp_revolution_starts) + " for scale-ICP, " +
                std::to_string(dm::cpd_revolution_starts) + " for CPD)")
      .require([](double t) { return t == -1 || (t >= 0 && t <= 100); },
               "--revolution-starts must be -1 or in [0, 100]");
  cl.option("--revolution-scale-icp", c.revolution_scale_icp, "on|off",
            "with --revolution-starts: CPD's scale-ICP starts by the same classes "
            "(FitOptions::revolution_scale_icp_starts; default " +
                c.revolution_scale_icp + ")")
      .require(ex::is_on_off, "--revolution-scale-icp must be on or off");
  cl.check([&c] { return !(c.halving && c.merge_starts > 0); },
           "--halving and --merge-starts exclude each other");
  cl.option("--anderson", c.anderson, "on|off",
            "Anderson acceleration of scale-ICP's starts (IcpOptions::anderson; default " +
                c.anderson + ")")
      .require(ex::is_on_off, "--anderson must be on or off");
  cl.option("--sicp-metric", c.sicp_metric, "point|plane",
            "scale-ICP's starts point-to-point (Umeyama) or point-to-plane along the model's "
            "face normals (ScaledPointToPlane; default " +
                c.sicp_metric + ")")
      .require([](const std::string& m) { return m == "point" || m == "plane"; },
               "--sicp-metric must be point or plane");
  cl.option("--plane-point-weight", c.plane_point_weight, "L",
            "with --sicp-metric plane: weight of a point-to-point term "
            "(ScaledPointToPlane::point_weight; default "
            "0)")
      .require([](double l) { return l >= 0 && l <= 1e6; },
               "--plane-point-weight must be in [0, 1e6]");
  cl.option("--finish-models", c.finish_models, "N",
            "refine, polish and scale-search only the N models whose best start scores highest "
            "(0: all; default " +
                std::to_string(dm::sicp_finish_models) + " for scale-ICP, " +
                std::to_string(c.finish_models) + " for CPD)");
  cl.option("--coarse-points", c.coarse_points, "N",
            "coarse to fine: every start first on N strided cloud points for --coarse-iterations "
            "rounds, the --fine-starts best of each model on all points (0: off; default " +
                std::to_string(c.coarse_points) + ")");
  cl.option("--coarse-iterations", c.coarse_iterations, "N",
            "rounds of a coarse solve (default " + std::to_string(c.coarse_iterations) + ")")
      .require([](int n) { return n >= 1; }, "--coarse-iterations must be >= 1");
  cl.option("--fine-starts", c.fine_starts, "N",
            "starts per model solved on all points after the coarse pass (default " +
                std::to_string(c.fine_starts) + ")")
      .require([](int n) { return n >= 0; }, "--fine-starts must be >= 0");
  cl.option("--iterations", c.iterations, "N",
            "iterations of each start's solve at most (0: the method's default, 60 for "
            "scale-ICP and 30 for CPD)")
      .require([](int n) { return n >= 0; }, "--iterations must be >= 0");
  cl.option("--cpd-tolerance", c.cpd_tolerance, "T",
            "CPD stops when its negative log-likelihood changes by at most T relatively "
            "(default 1e-4, as cadfit-rgbd; 1e-3: 14-19% less CPU, median size error 0.51% -> "
            "0.67% on seeds 7-12)")
      .require([](double t) { return t > 0.0 && t < 1.0; }, "--cpd-tolerance must be in (0, 1)");
  cl.option("--settle", c.settle, "N",
            "settle solve of an unconverged fit, at most N scale-ICP rounds (0: off; default " +
                std::to_string(c.settle) + ")")
      .require([](int n) { return n >= 0; }, "--settle must be >= 0");
  cl.option("--settle-overlap", c.settle_overlap, "F",
            "share of the scan points the settle's scale-ICP matches, (0, 1] "
            "(FitOptions::settle_overlap; default 1, the library's: untrimmed)")
      .require([](double v) { return v > 0.0 && v <= 1.0; }, "--settle-overlap must be in (0, 1]");
  cl.option("--scale-icp-start-iterations", c.scale_icp_start_iterations, "N",
            "rounds of CPD's companion scale-ICP starts, 0..100000 "
            "(FitOptions::scale_icp_start_iterations; default 0, the library's: the polish's)")
      .require([](int n) { return n >= 0 && n <= 100000; },
               "--scale-icp-start-iterations must be in [0, 100000]");
  cl.option("--scale-icp-starts", c.scale_icp_starts, "0|1",
            "CPD: 1 also runs scale-ICP from the same initial rotations and ranks its starts "
            "with CPD's, 0 never (FitOptions::scale_icp_starts, scale_icp_starts_with_evidence; "
            "default: the library's, on with the view evidence)")
      .require([](int n) { return n == 0 || n == 1; }, "--scale-icp-starts must be 0 or 1");
  cl.option("--write-inputs", c.write_inputs, "DIR",
            "also write the frame as cadfit-rgbd inputs: depth.png (16-bit mm), color.png, "
            "detections.txt (YOLO polygons), masks/<i>_<class>.png, names.txt, "
            "models/<class>/<name>.off, intrinsics.txt, truth.txt");
  cl.option("--cross-starts", c.cross_starts, "N",
            "start every model from the best poses of the N best other models too "
            "(FitOptions::cross_starts; default " +
                std::to_string(c.cross_starts) + ")")
      .require([](int n) { return n >= 0; }, "--cross-starts must be >= 0");
  cl.flag("--cross-starts-sicp", c.cross_starts_scale_icp,
          "cross starts with scale-ICP too (FitOptions::cross_starts_scale_icp; off by default)");
  cl.option("--turn-starts", c.turn_starts, "N",
            "start every model from its best pose turned about its up axis by k*360/N too "
            "(FitOptions::turn_starts; default " +
                std::to_string(c.turn_starts) + ")")
      .require([](int n) { return n >= 0; }, "--turn-starts must be >= 0");
  cl.option("--flip-starts", c.flip_starts, "N",
            "also start every model from its N best starts turned upside down, re-solved by "
            "scale-ICP, before the refinement (FitOptions::flip_starts, off in the library; 0: "
            "off; default " +
                std::to_string(c.flip_starts) +
                "; seeds 1-6: CPD top-1 13/18 -> 14/18, scale-ICP gross misses 2 -> 1)")
      .require([](int n) { return n >= 0; }, "--flip-starts must be >= 0");
  cl.option("--flip-turns", c.flip_turns, "N",
            "each flip start also turned about the up axis every 360/N deg "
            "(FitOptions::flip_turns; default " +
                std::to_string(c.flip_turns) + ")")
      .require([](int n) { return n >= 1; }, "--flip-turns must be >= 1");
  cl.option("--axis-turns", c.axis_turns, "N",
            "also start every model with its up axis along the object cloud's axis of "
            "revolution, both ways, at N turns about it (FitOptions::axis_turns; 0: off; "
            "default " +
                std::to_string(dm::sicp_axis_turns) +
                " for scale-ICP, off for CPD; seeds 1-6, scale-ICP: gross misses 3 -> 2, "
                "median size error 0.92% -> 0.85%, top-1 15/18 either way)")
      .require([](int n) { return n >= 0; }, "--axis-turns must be >= 0");
  cl.option("--score-search", c.score_search, "N",
            "pattern search of the pose on the score itself for the N best models, with the "
            "view evidence only (FitOptions::score_search_models, off in the library; 0: off; "
            "default " +
                std::to_string(dm::sicp_score_search) + " for scale-ICP, every model, and " +
                std::to_string(c.score_search) +
                " for CPD; seeds 1-6, scale-ICP, 4 -> 15: top-1 15/18 -> 17/18, gross misses 2 "
                "-> 1)");
  cl.option("--score-search-prune", c.score_search_prune, "N",
            "successive halving in the score search: every searched model gets its first N "
            "levels, then only those within --score-search-prune-within of the best go on "
            "(FitOptions::score_search_prune_levels; 0: off; default " +
                std::to_string(dm::sicp_score_search_prune) +
                " for scale-ICP, off for CPD; seeds 1-12, scale-ICP: the same objects, "
                "renders per detection 3210 -> 2647)")
      .require([](int n) { return n >= 0 && n < cadfit::FitOptions{}.score_search_levels; },
               "--score-search-prune must be in 0.." +
                   std::to_string(cadfit::FitOptions{}.score_search_levels - 1));
  cl.option("--score-search-prune-within", c.score_search_prune_within, "R",
            "see --score-search-prune: a model goes on when it scores at least (1 - R) x the "
            "best (FitOptions::score_search_prune_within; default " +
                std::to_string(dm::sicp_score_search_prune_within) + " for scale-ICP, " +
                std::to_string(cadfit::FitOptions{}.score_search_prune_within) + " for CPD)")
      .require([](double r) { return r >= 0 && r <= 1; },
               "--score-search-prune-within must be in 0..1");
  cl.option("--duel", c.duel, "N",
            "duel of the N best models' poses against their turns about the up axis and their "
            "upside-down twins on the pixels where the renders differ, with the view evidence "
            "only (FitOptions::duel_models, off in the library; 0: off; default " +
                std::to_string(c.duel) +
                "; seeds 1-6, CPD: gross misses 4 -> 1, top-1 14/18 -> 13/18; scale-ICP "
                "unchanged)");
  cl.option("--duel-turns", c.duel_turns, "N",
            "the duel's turns about the up axis, every 360/N deg (FitOptions::duel_turns; "
            "default " +
                std::to_string(c.duel_turns) + ")")
      .require([](int n) { return n >= 1; }, "--duel-turns must be >= 1");
  cl.option("--leader-starts", c.leader_starts, "N",
            "after the duel, the final poses of the N best models start every other model "
            "(as they are and rescaled to each model's height, by scale-ICP), then the score "
            "search and the duel for those that come within --leader-within of the best, with "
            "the view evidence only (FitOptions::leader_starts, off in the library; 0: off; "
            "default " +
                std::to_string(c.leader_starts) +
                "; seeds 1-6: scale-ICP top-1 16/18 -> 17/18, CPD 12/18 -> 15/18; seeds 7-12: "
                "12/18 -> 15/18 and 14/18 -> 15/18)");
  cl.option("--leader-within", c.leader_within, "R",
            "relative score below the best within which a leader-started model is searched "
            "(FitOptions::leader_search_within; default " +
                std::to_string(c.leader_within) + ")")
      .require([](double r) { return r >= 0 && r <= 1; }, "--leader-within must be in [0, 1]");
  cl.option("--leader-presearch", c.leader_presearch, "N",
            "a leader-started model below --leader-within first goes through N levels of the "
            "score search, and the window test follows it (FitOptions::leader_presearch_levels; "
            "0: off; default " +
                std::to_string(c.leader_presearch) + ")")
      .require([](int n) { return n >= 0 && n <= 8; }, "--leader-presearch must be in 0..8");
  cl.option("--duel-search-turns", c.duel_search_turns, "N",
            "with the duel: the N turned rivals of largest gain each go through the score "
            "search, the best replacing the fit when it scores higher "
            "(FitOptions::duel_search_turns; 0: off; default " +
                std::to_string(dm::sicp_duel_search_turns) +
                " for scale-ICP, off for CPD; seeds 7-12, scale-ICP: top-1 15/18 -> 16/18)")
      .require([](int n) { return n >= 0 && n <= 16; }, "--duel-search-turns must be in 0..16");
  cl.option("--axis-search", c.axis_search, "DEG",
            "after the score search, a searched model's fit tilted more than DEG degrees from "
            "the object cloud's axis of revolution is also tried tilted onto it, scale- and "
            "score-searched again (FitOptions::axis_search_deg; 0: off; default " +
                std::to_string(dm::cpd_axis_search_deg) +
                " for CPD, off for scale-ICP; seeds 7-12, CPD: top-1 16/18 -> 17/18)")
      .require([](double d) { return d >= 0 && d <= 90; }, "--axis-search must be in 0..90");
  cl.option("--fine-search", c.fine_search, "N",
            "after the leader starts, the N best models go on with the score search at finer "
            "steps (FitOptions::fine_search_models; 0: off; default " +
                std::to_string(dm::sicp_fine_search) +
                " for scale-ICP, off for CPD; seeds 1-12, scale-ICP: top-1 33/36 -> 34/36, "
                "median size error 0.71%/0.42% -> 0.52%/0.30%)")
      .require([](int n) { return n >= 0 && n <= 100; }, "--fine-search must be in 0..100");
  cl.option("--fine-search-levels", c.fine_search_levels, "N",
            "levels of the fine search, each step half the last (FitOptions::fine_search_levels; "
            "default " +
                std::to_string(c.fine_search_levels) + ")")
      .require([](int n) { return n >= 1 && n <= 8; }, "--fine-search-levels must be in 1..8");
  cl.option("--duel-min-share", c.duel_min_share, "R",
            "a rival that wins the duel replaces the fit only when it scores at least R times "
            "the fit's score (FitOptions::duel_min_score_share; 0: always; default " +
                std::to_string(c.duel_min_share) + ")")
      .require([](double r) { return r >= 0 && r <= 1; }, "--duel-min-share must be in [0, 1]");
  ex::add_duel_keep_unsettled_flag(cl, c.duel_keep_unsettled);
  cl.flag("--leader-scale-search", c.leader_scale_search,
          "a leader-started model within --leader-within of the best also goes through the "
          "scale search first (FitOptions::leader_scale_search; off by default)");
  cl.option("--score-epsilon", c.score_epsilon, "M",
            "inlier distance of the score in metres (0: twice the cloud's point spacing; "
            "default " +
                std::to_string(c.score_epsilon) + ")")
      .require([](double e) { return e >= 0; }, "--score-epsilon must be >= 0");
  ex::add_support_flags(cl, c.support, c.support_sigma, c.support_tolerance,
                        c.support_sink_tolerance);
  ex::add_spill_depth_agree_flag(cl, c.spill_depth_agree_px);
  ex::add_table_band_flag(cl, c.table_band);
  ex::add_turn_flags(cl, c.turn);
  cl.flag("--diagnose", c.diagnose,
          "per object, whether a miss is the search's or the score's: the true model scored at "
          "its true pose, and every model fitted from the true pose (slower)");
  if (!cl.parse(argc, argv)) return false;
  c.score_search_given = cl.given("--score-search");
  c.finish_models_given = cl.given("--finish-models");
  c.methods = split_methods(c.methods_list);
  if (c.threads > 0) cadfit::set_threads(c.threads);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  return ex::run_tool(dm::tool, [&] {
    dm::Config c;
    if (!parse_flags(argc, argv, c)) return 0;
    const auto wall0 = std::chrono::steady_clock::now();
    const std::clock_t cpu0 = std::clock();
    const dm::Library lib = dm::make_library(c.seed);
    const cadfit::TabletopFrame frame = dm::make_frame(c, lib);
    const std::filesystem::path out = c.out;
    std::filesystem::create_directories(out);
    if (!c.write_inputs.empty()) dm::write_inputs(c.write_inputs, frame, lib.all);
    std::fprintf(stderr, "cadfit-demo: %zu objects, 15 + 15 models\n", frame.objects.size());
    ex::JsonValue report = dm::report_head(c);
    bool pass = true;
    std::vector<cadfit::Image<std::uint8_t>> panels;
    for (const auto& method : c.methods) {
      const dm::MethodRun run = dm::run_method(c, lib, frame, method);
      const dm::Summary s = dm::print_table(run);
      pass = pass && s.pass;
      report["methods"][method] = dm::method_json(run, s);
      panels.push_back(dm::panel(frame, run.placed, method + ": result (model score scale)"));
    }
    panels.push_back(dm::truth_panel(frame, lib));
    report["pass"] = pass;
    std::ofstream(out / "report.json") << ex::json_text(report) << "\n";
    dm::write_picture(out / "demo.png", frame, panels);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    const double cpu = double(std::clock() - cpu0) / CLOCKS_PER_SEC;
    std::printf("\nwrote %s and %s (%.1f s wall, %.1f s CPU): %s\n",
                (out / "report.json").string().c_str(), (out / "demo.png").string().c_str(), wall,
                cpu, pass ? "PASS" : "FAIL");
    return pass ? 0 : 1;
  });
}
