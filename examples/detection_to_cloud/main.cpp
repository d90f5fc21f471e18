// cadfit-rgbd: detections in an RGB-D frame -> best CAD model and its pose per detection.
//   cadfit-rgbd --depth D.png [--color C.png] --detections DET --names NAMES.txt
//               --intrinsics fx,fy,cx,cy --depth-scale S --models DIR [--method sicp|cpd]
//               [--init cube24|so3-N] [--score-search N] [--axis-turns N] [--support on|off]
//               [--json OUT.json] [--scene OUT.ply] [--picture OUT.png]
// The picture labels each placed model "#index name s=score x=scale", "AMBIGUOUS" when the two
// best models score within the ambiguity margin, "TURN lo..hi" when the frame cannot decide its
// turn about its up axis (a hidden handle; --turn-range).
// Per detection: object cloud (eroded mask, outlier removal, voxel down-sampling), 24-start
// alignment against every model of the detection's class (DIR/<class>/), re-scored against the
// depth image, ranked. JSON: {"detections": [{"index", "class", "points", "best_model",
// "transform" (4x4, model -> camera), "scale", "score", "ranking": [{"model", "score",
// "scale"}, ...]} or {"index", "class", "points", "error"}, ...], "method", "score_search",
// "duel", "leader_starts", "settle_overlap", "scale_icp_start_iterations", "spill_depth_agree_px",
// "grazing_deg", "axis_turns", "support", "turn_range", "seconds", "cpu_seconds"}; with
// --turn-range on each detection also has "turn_range_deg" [lo, hi], "turn_ambiguous",
// "turn_shift_deg", ... With --manifest FRAMES --output OUT.jsonl [--shard i/n]: every frame of the
// manifest in the shard, one line {"frame", "line", "result": <the JSON above>} (or "error") per
// frame.
//
// Stages (stages.hpp): flags -> read the frame -> per detection: object cloud, fit every model
// of its class -> outputs.
#include <cmath>
#include <string>

#include "app.hpp"
#include "method_flags.hpp"
#include "methods.hpp"
#include "stages.hpp"

namespace ex = cadfit_examples;
namespace rg = cadfit_rgbd;

namespace {

const char* summary =
    "usage: cadfit-rgbd --depth D.png [--color C.png] --detections DET --names NAMES.txt\n"
    "                   --intrinsics fx,fy,cx,cy --depth-scale S --models DIR [options]\n"
    "Fits the CAD models of each detection's class to its depth and prints (or writes) JSON.\n"
    "Progress goes to stderr. A detection that fails (no valid depth, empty class folder, ...)\n"
    "appears in the JSON with an \"error\" field; the others still run. A corrupt mesh in a\n"
    "class folder is skipped with a warning. A principal point outside the depth image is an\n"
    "error, one far from its centre a warning. Exit status 1 when some detection failed or its\n"
    "best fit is suspect (a failed solver status, not_converged included, or a score near\n"
    "0; the chosen fit is settled by scale-ICP until it converges, so a normal detection\n"
    "ends ok).";

/// Declares the flags of cadfit-rgbd on `cl`, bound to `c`.
void declare_flags(ex::CommandLine& cl, rg::Config& c) {
  rg::FrameInputs& f = c.frame;
  cl.option("--depth", f.depth, "D.png", "16-bit depth image");
  cl.option("--color", f.color, "C.png",
            "8-bit colour image (the picture's background; default: coloured depth)");
  cl.option("--detections", f.detections, "DET",
            "YOLOv8 segmentation txt ('class x1 y1 x2 y2 ...', normalised polygon; 'class cx cy "
            "w h' is a box) or a folder of mask PNGs <index>_<class>.png");
  cl.option("--names", c.names_file, "NAMES.txt", "one class name per line (line i = class id i)");
  cl.option("--intrinsics", f.intrinsics, "fx,fy,cx,cy", "pinhole intrinsics in pixels");
  cl.option("--depth-scale", f.depth_scale, "S",
            "metres per depth unit (0.001 for millimetre PNGs)")
      .require([](double s) { return s > 0 && std::isfinite(s); },
               "--depth-scale must be positive");
  cl.option("--models", c.models_dir, "DIR",
            "DIR/<class>/ holds that class's meshes (.off .ply .obj .stl)");
  cl.option("--method", c.solver.method, "sicp|cpd", "solver (default sicp)")
      .require(
          [](const std::string& m) { return m == "sicp" || m == "cpd"; },
          [](const std::string& m) { return "--method must be sicp or cpd, got '" + m + "'"; });
  cl.option("--init", c.init, "cube24|so3-N", "initial rotations (default cube24)")
      .require([](const std::string& i) { return !ex::init_rotations(i).empty(); }, "--init");
  cl.option("--json", c.json, "OUT.json", "write the JSON there (default: stdout)");
  cl.option("--scene", c.scene, "OUT.ply",
            "the scan points and the placed best models, camera frame");
  cl.option("--picture", c.picture, "OUT.png",
            "the best models drawn over the colour (or coloured depth) image");
  const std::string points_range = "--cloud-points/--model-points must be in [10, 1000000]";
  auto in_range = [](int n) { return n >= 10 && n <= 1000000; };
  cl.option("--cloud-points", c.cloud_points, "N",
            "object cloud size, 10..1e6 (default 600 for sicp, 250 for cpd)")
      .require(in_range, points_range);
  cl.option("--model-points", c.model_points, "N",
            "model samples, 10..1e6 (default 800 for sicp, 400 for cpd)")
      .require(in_range, points_range);
  cl.option("--erode", c.erode, "N", "mask border erosion in pixels, 0..1000 (default 3)")
      .require_range(0, 1000);
  cl.option("--occluder-weight", c.occluder_weight, "W",
            "weight in [0, 1] of model pixels hidden behind another detection (default 0: that "
            "object hides them; 0.5: as any nearer surface)")
      .require([](double w) { return w >= 0.0 && w <= 1.0; },
               "--occluder-weight must be in [0, 1]");
  cl.option("--polish-starts", c.fit_options.polish_starts, "N",
            "scale-ICP polish of each model's N best starts, 0..1000 (default " +
                std::to_string(c.fit_options.polish_starts) + "; 0: off)")
      .require([](int n) { return n >= 0 && n <= 1000; }, "--polish-starts must be in [0, 1000]");
  cl.option("--max-iterations", c.solver.max_iterations, "N",
            "solver iterations per start, 1..100000 (default 60)")
      .require([](int n) { return n >= 1 && n <= 100000; },
               "--max-iterations must be in [1, 100000]");
  cl.option("--settle", c.fit_options.settle_iterations, "N",
            "scale-ICP rounds that settle a best fit which did not converge, 0..100000 (default " +
                std::to_string(c.fit_options.settle_iterations) +
                "; 0: off, and such a fit makes the exit status 1)")
      .require([](int n) { return n >= 0 && n <= 100000; }, "--settle must be in [0, 100000]");
  cl.option("--settle-overlap", c.fit_options.settle_overlap, "F",
            "share of the scan points the settle's scale-ICP matches, (0, 1] "
            "(FitOptions::settle_overlap; default 0.9, the scale search's trimming; the "
            "library's: 1)")
      .require([](double v) { return v > 0.0 && v <= 1.0; }, "--settle-overlap must be in (0, 1]");
  cl.option("--score-search", c.score_search, "N",
            "pattern search of the pose on the score itself for the N best models of each "
            "detection, 0..100000 (FitOptions::score_search_models; default " +
                std::to_string(c.score_search) +
                ", the library's: off; cadfit-demo uses 4 for scale-ICP)")
      .require_range(0, 100000);
  cl.option("--duel", c.duel, "N",
            "duel of the N best models' poses of each detection against their turns about the "
            "up axis and their upside-down twins, on the pixels where the renders differ, "
            "0..100000 (FitOptions::duel_models; default " +
                std::to_string(c.duel) + ", the library's: off; cadfit-demo uses 4)")
      .require_range(0, 100000);
  cl.option("--leader-starts", c.leader_starts, "N",
            "after the score search and the duel, the final poses of the N best models start "
            "every other model of the class (scale-ICP; the view evidence only), 0..100 "
            "(FitOptions::leader_starts; default " +
                std::to_string(c.leader_starts) + ", the library's: off; cadfit-demo uses 1)")
      .require_range(0, 100);
  cl.option("--leader-presearch", c.leader_presearch, "N",
            "with --leader-starts: a leader-started model scoring below the leader window "
            "first gets N levels of the score search, 0..8 (FitOptions::leader_presearch_levels; "
            "default " +
                std::to_string(c.leader_presearch) + ", the library's: off; cadfit-demo uses 1)")
      .require_range(0, 8);
  ex::add_duel_keep_unsettled_flag(cl, c.duel_keep_unsettled);
  cl.option("--duel-search-turns", c.duel_search_turns, "N",
            "with --duel and --score-search: the duel's N turned rivals of largest gain each go "
            "through the score search, the best replacing the fit when it scores higher, 0..16 "
            "(FitOptions::duel_search_turns; default " +
                std::to_string(c.duel_search_turns) +
                ", the library's: off; cadfit-demo uses 2 for scale-ICP)")
      .require_range(0, 16);
  cl.option("--fine-search", c.fine_search, "N",
            "after the score search, the duel and the leader starts, the N models that score "
            "highest go on with the score search at finer steps, 0..100 "
            "(FitOptions::fine_search_models; default " +
                std::to_string(c.fine_search) +
                ", the library's: off; cadfit-demo uses 2 for scale-ICP)")
      .require_range(0, 100);
  cl.option("--fine-search-levels", c.fine_search_levels, "N",
            "with --fine-search: its levels, each step half the last, 1..8 "
            "(FitOptions::fine_search_levels; default " +
                std::to_string(c.fine_search_levels) + ", the library's)")
      .require_range(1, 8);
  cl.option("--axis-search", c.axis_search, "DEG",
            "with --score-search: a searched model's fit tilted more than DEG degrees from the "
            "object cloud's axis of revolution is also tried tilted onto it, scale- and "
            "score-searched again, 0..90 (FitOptions::axis_search_deg; default 0, the "
            "library's: off; cadfit-demo uses 15 for CPD)")
      .require([](double d) { return d >= 0.0 && d <= 90.0; }, "--axis-search must be in [0, 90]");
  ex::add_support_flags(cl, c.support, c.support_sigma, c.support_tolerance,
                        c.support_sink_tolerance);
  ex::add_spill_depth_agree_flag(cl, c.spill_depth_agree_px);
  cl.option("--grazing", c.grazing_deg, "DEG",
            "a model pixel inside the detection's mask whose surface is seen more than DEG from "
            "its normal, over observed depth behind it, is neither a free-space violation nor a "
            "disagreement (depth cameras read grazing surfaces late), 0..<90 (grazing_deg; "
            "default " +
                std::to_string(static_cast<int>(c.grazing_deg)) +
                "; 0: off; measured with --support on, see README)")
      .require([](double d) { return d >= 0.0 && d < 90.0; }, "--grazing must be in [0, 90)");
  ex::add_turn_flags(cl, c.turn);
  cl.option("--axis-turns", c.fit_options.axis_turns, "N",
            "also start every model with its up axis along the object cloud's axis of "
            "revolution, both ways, at N turns about it, 0..360 (FitOptions::axis_turns; "
            "default " +
                std::to_string(c.fit_options.axis_turns) +
                ", the library's: off; cadfit-demo uses 6 for scale-ICP)")
      .require_range(0, 360);
  ex::add_halving_flag(cl, c.halving);
  ex::add_merge_flags(cl, c.merge_starts, c.merge_tolerance, c.merge_turns);
  cl.option("--anderson", c.anderson, "on|off",
            "Anderson acceleration of scale-ICP's starts (IcpOptions::anderson; default " +
                c.anderson + ")")
      .require(ex::is_on_off, "--anderson must be on or off");
  cl.flag("--scale-icp-starts", c.fit_options.scale_icp_starts,
          "with --method cpd: also run scale-ICP from the same initial rotations and rank its "
          "starts with CPD's (CPD's starts can all fall into one wrong orientation); the "
          "default, as the library's with the view evidence "
          "(FitOptions::scale_icp_starts_with_evidence)");
  cl.option("--scale-icp-start-iterations", c.fit_options.scale_icp_start_iterations, "N",
            "with --method cpd: rounds of each companion scale-ICP start, 0..100000 "
            "(FitOptions::scale_icp_start_iterations; default " +
                std::to_string(c.fit_options.scale_icp_start_iterations) +
                ", where they converge; 0: the polish's 40, the library's)")
      .require([](int n) { return n >= 0 && n <= 100000; },
               "--scale-icp-start-iterations must be in [0, 100000]");
  cl.flag("--no-scale-icp-starts", c.no_scale_icp_starts,
          "with --method cpd: CPD's own starts only (YCB-Video 000001's mustard bottle then ranks "
          "3rd at scale 0.66)");
  cl.threads(c.fit_options.multi_start.threads);
  cl.option("--manifest", c.manifest, "FRAMES.txt",
            "many frames: one 'depth=... detections=... [color=...] [intrinsics=fx,fy,cx,cy] "
            "[depth_scale=S] [id=NAME]' a line (examples/common/frame_manifest.hpp); replaces "
            "--depth, --color, --detections, --json, --scene and --picture");
  cl.option("--output", c.output, "OUT.jsonl",
            "with --manifest: one JSON line a frame; frames already there are skipped (resumable)");
  cl.option("--shard", c.shard, "i/n",
            "with --manifest: only frames k with k mod n = i (default 0/1)");
}

/// The checks across flags: the per-frame flags give way to --manifest, the others are required.
void declare_checks(ex::CommandLine& cl) {
  const auto manifest = [&cl] { return cl.given("--manifest"); };
  for (const std::string f :
       {"--depth", "--color", "--detections", "--json", "--scene", "--picture"})
    cl.check([&cl, manifest, f] { return !manifest() || !cl.given(f); },
             "--manifest: " + f + " is per frame (give it in the manifest, or run one frame)");
  cl.check([&cl, manifest] { return !manifest() || cl.given("--output"); },
           "--manifest needs --output OUT.jsonl");
  for (const std::string f : {"--output", "--shard"})
    cl.check([&cl, manifest, f] { return manifest() || !cl.given(f); }, f + " needs --manifest");
  for (const std::string f :
       {"--depth", "--detections", "--names", "--intrinsics", "--depth-scale", "--models"}) {
    const bool per_frame = f != "--names" && f != "--models";
    cl.check([&cl, manifest, f, per_frame] { return (per_frame && manifest()) || cl.given(f); },
             f + " is required (see --help)");
  }
}

/// Flags into a `Config`, the class names read and the model folder checked; false when --help
/// was printed.
bool parse_flags(int argc, char** argv, rg::Config& c) {
  ex::CommandLine cl(rg::tool, summary);
  // The settle trimmed as the scale search is (FitOptions::settle_overlap): on YCB-Video 000001
  // the untrimmed settle left the mustard bottle's right fit not_converged (exit 1).
  c.fit_options.settle_overlap = 0.9;
  // CPD's companion scale-ICP starts run until they converge (FitOptions::
  // scale_icp_start_iterations): at the polish's 40 rounds YCB-Video 000002's lying can ended end
  // for end (score 0.620, margin 0.0065 over the 12 oz glass; 100 rounds: 0.686, margin 0.102).
  c.fit_options.scale_icp_start_iterations = 100;
  declare_flags(cl, c);
  declare_checks(cl);
  if (!cl.parse(argc, argv)) return false;
  if (c.fit_options.scale_icp_starts && c.no_scale_icp_starts)
    throw ex::UsageError("--scale-icp-starts and --no-scale-icp-starts exclude each other");
  c.fit_options.scale_icp_starts_with_evidence = !c.no_scale_icp_starts;
  const bool cpd = c.solver.method == "cpd";
  c.solver.anderson = c.anderson == "on";
  ex::MethodConfig starts;  // --init, --halving and --threads: the starts, as the other tools
  starts.init = c.init;
  starts.halving = c.halving;
  starts.threads = c.fit_options.multi_start.threads;
  c.fit_options.multi_start = ex::multi_start_options(starts);
  c.fit_options.multi_start.merging =
      ex::merge_options(c.merge_starts, c.merge_tolerance, c.merge_turns);
  if (c.halving && c.merge_starts > 0)
    throw ex::UsageError("--halving and --merge-starts exclude each other");
  c.fit_options.score_search_models = static_cast<std::size_t>(c.score_search);
  c.fit_options.duel_models = static_cast<std::size_t>(c.duel);
  c.fit_options.leader_starts = static_cast<std::size_t>(c.leader_starts);
  c.fit_options.leader_presearch_levels = c.leader_presearch;
  c.fit_options.duel_keep_unsettled = c.duel_keep_unsettled == "on";
  c.fit_options.duel_search_turns = c.duel_search_turns;
  c.fit_options.fine_search_models = static_cast<std::size_t>(c.fine_search);
  c.fit_options.fine_search_levels = c.fine_search_levels;
  c.fit_options.axis_search_deg = c.axis_search;
  c.turn.apply(c.fit_options);
  if (c.fit_options.multi_start.threads > 0) cadfit::set_threads(c.fit_options.multi_start.threads);
  c.names = rg::read_names(c.names_file);
  if (!std::filesystem::is_directory(c.models_dir))
    throw ex::UsageError("--models: " + c.models_dir.string() + " is not a directory");
  c.cloud_options.target_points = static_cast<std::size_t>(c.cloud_points > 0 ? c.cloud_points
                                                           : cpd              ? 250
                                                                              : 600);
  c.cloud_options.erode_px = c.erode;
  c.sampling.target_points = static_cast<std::size_t>(c.model_points > 0 ? c.model_points
                                                      : cpd              ? 400
                                                                         : 800);
  c.intrinsics_given = cl.given("--intrinsics");
  c.depth_scale_given = cl.given("--depth-scale");
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  return ex::run_tool(rg::tool, [&] {
    rg::Config config;
    if (!parse_flags(argc, argv, config)) return 0;
    if (!config.manifest.empty()) return rg::run_frames(config);
    rg::Libraries libraries;
    rg::FrameResult result = rg::fit_frame(config, config.frame, libraries);
    rg::write_outputs(config, result);
    return result.failed || result.suspect ? 1 : 0;
  });
}
