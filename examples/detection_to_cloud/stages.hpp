// cadfit-rgbd's stages for one frame, in the order of the pipeline's figure: read the frame
// (depth, colour, intrinsics, detections), then per detection the object cloud (stage 1) and
// every model of its class from every start, re-scored against the depth image (stage 2), then
// the outputs (stage 3: JSON, scene, picture). `run_frames` runs them for every frame of a
// manifest.
#pragma once
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/rgbd.hpp>

#include "app.hpp"
#include "frame.hpp"
#include "frame_manifest.hpp"
#include "inputs.hpp"
#include "method_flags.hpp"
#include "rgbd_common.hpp"
#include "rgbd_json.hpp"

namespace cadfit_rgbd {

inline constexpr const char* tool = "cadfit-rgbd";

/// One frame's inputs: from the flags, or from a manifest line.
struct FrameInputs {
  fs::path depth, color, detections;
  std::string intrinsics;      ///< "fx,fy,cx,cy", checked against the depth image when read
  double depth_scale = 0.001;  ///< metres per depth unit (millimetre PNGs)
};

/// What the command line asks for (what holds for every frame, and the single frame's inputs).
struct Config {
  ex::RgbdSolverConfig solver;
  cadfit::FitOptions fit_options;
  std::string init = "cube24";  ///< --init: the starts' rotations
  std::vector<std::string> names;
  fs::path names_file, models_dir;
  cadfit::ObjectCloudOptions cloud_options;  ///< depth_scale is set per frame
  cadfit::SamplingSpec sampling;
  double occluder_weight = 0.0;
  int cloud_points = 0, model_points = 0;  ///< 0: the method's default (600/800 sicp, 250/400 cpd)
  int erode = 3;
  int score_search = 0;   ///< --score-search N: FitOptions::score_search_models (library's: 0)
  int duel = 0;           ///< --duel N: FitOptions::duel_models (library's: 0)
  int leader_starts = 0;  ///< --leader-starts N: FitOptions::leader_starts (library's: 0)
  /// --leader-presearch N: FitOptions::leader_presearch_levels (library's: 0)
  int leader_presearch = 0;
  /// --duel-keep-unsettled on|off: FitOptions::duel_keep_unsettled (library's: off)
  std::string duel_keep_unsettled = "off";
  /// --duel-search-turns N: FitOptions::duel_search_turns (library's: 0)
  int duel_search_turns = 0;
  /// --fine-search N: FitOptions::fine_search_models (library's: 0)
  int fine_search = 0;
  /// --fine-search-levels N: FitOptions::fine_search_levels (the library's default)
  int fine_search_levels = cadfit::FitOptions{}.fine_search_levels;
  /// --axis-search DEG: FitOptions::axis_search_deg (library's: 0, off)
  double axis_search = 0.0;
  /// --support on|off: each detection's support plane (`cadfit::support_plane`) in the view
  /// evidence (`ViewEvidenceOptions::support_plane`); --support-sigma M, --support-tolerance M.
  /// On by default (5 mm tolerance), with --grazing 60: cadfit-rgbd on YCB-Video 000001 and
  /// 000002 with the full class folders (9 bottles, 8 cans and cups), scale-ICP / CPD: mustard
  /// 1.012 / 0.988 -> 0.989 / 0.993, occluded can 0.942 / 0.951 -> 0.998 / 0.975, lying can
  /// 1.021 / plasticCup (the YCB mesh not first) -> 1.023 / 1.020 (see README). Alone, without
  /// the grazing rule, it leaves the fits as they are at a 5 mm tolerance and shrinks them by
  /// 3-6% without one.
  std::string support = "on";
  double support_sigma = cadfit::ViewEvidenceOptions{}.support_sigma;  ///< see `support`
  double support_tolerance = 0.005;                                    ///< see `support`
  double support_sink_tolerance = 0.0;  ///< --support-sink-tolerance M; see `support`
  /// --spill-depth-agree N: the contact band below the mask (`spill_depth_agree_px` of
  /// `ViewEvidenceOptions` and `ConsistencyOptions`; 0: off, the library's). 8 px here: masks of
  /// real frames (hand-drawn or a detector's) stop a pixel or two above the contact line. On the
  /// real frames of tests/pipeline_rgbd_real (support off, as here), 0 -> 8: scale-ICP mustard
  /// 0.982 -> 1.012, lying can 1.021 either way, occluded can 0.929 -> 0.964; CPD 0.988, 1.026
  /// either way, 0.940 -> 0.958.
  int spill_depth_agree_px = 8;
  /// --grazing DEG: model pixels inside the mask seen more than DEG from their normal over
  /// observed depth behind them violate nothing (`grazing_deg` of `ViewEvidenceOptions` and
  /// `ConsistencyOptions`; 0: off, the library's). 60 by default, with --support on (see
  /// `support`): on the real frames of tests/pipeline_rgbd_real (contact band 8) it brings the
  /// occluded can of 000001 from 0.964 to 0.978 (CPD 0.958 -> 0.974); 55-65 give the same
  /// scales. Without the support plane scale-ICP's lying can of 000002 grows from 1.021 to 1.043,
  /// so --support off wants --grazing 0.
  double grazing_deg = 60.0;
  /// --turn-range, --turn-rescue, --turn-centre on|off (`ex::add_turn_flags`;
  /// FitOptions::turn_range, turn_rescue, turn_centre). On by default: on the real frames of
  /// tests/pipeline_rgbd_real and _real_cpd (YCB-Video 000001, 000002) with it every fit keeps
  /// its model, scale and score (no turn rescued), the mustard bottle's turn is pinned ([0, 0])
  /// and the cans' are ambiguous; with the rescue alone (centre off) the stage never changes
  /// the chosen model (a rescued pose scores higher).
  ex::TurnFlags turn{};
  bool halving = false;  ///< --halving: MultiStartOptions::halving at its defaults
  /// --merge-starts N, --merge-tolerance T, --merge-turns on|off: MultiStartOptions::merging
  /// (ex::merge_options; off by default, the library's)
  int merge_starts = 0;
  double merge_tolerance = 1.0;     ///< see `merge_starts`
  std::string merge_turns = "off";  ///< see `merge_starts`
  /// --anderson on|off: scale-ICP's starts Anderson-accelerated (RgbdSolverConfig::anderson)
  std::string anderson = "off";
  /// --no-scale-icp-starts: CPD without the scale-ICP starts the library runs beside its own
  /// when the view evidence is set (`FitOptions::scale_icp_starts_with_evidence`).
  bool no_scale_icp_starts = false;
  FrameInputs frame;                    ///< --depth, --color, --detections, --intrinsics, ...
  std::string json, scene, picture;     ///< outputs of a single frame ("": not written)
  std::string manifest, output, shard;  ///< --manifest mode
  bool intrinsics_given = false, depth_scale_given = false;
};

/// The class libraries, loaded on first use and shared by every frame.
struct Libraries {
  std::map<std::string, cadfit::ModelLibrary> loaded;
  std::map<std::string, std::string> errors;

  const cadfit::ModelLibrary& of(const std::string& cls, const Config& c) {
    if (!loaded.count(cls) && !errors.count(cls)) {
      try {
        std::vector<std::string> skipped;
        loaded.emplace(
            cls, cadfit::ModelLibrary::load_directory(c.models_dir / cls, c.sampling, &skipped));
        for (const auto& why : skipped)
          std::fprintf(stderr, "%s: warning: class %s: skipped a model: %s\n", tool, cls.c_str(),
                       why.c_str());
      } catch (const std::exception& e) {
        errors[cls] = e.what();
      }
    }
    if (errors.count(cls)) throw cadfit::Error(cadfit::Status::empty_input, errors[cls]);
    return loaded.at(cls);
  }
};

/// What one frame gave: its JSON, its counts, and what the picture and scene need.
struct FrameResult {
  ex::JsonValue json;
  int failed = 0;   ///< detections that could not be fitted
  int suspect = 0;  ///< fitted, but the best fit failed or explains nothing
  std::vector<cadfit::PlacedModel> placed;
  std::vector<cadfit::CloudD> scans;
  cadfit::Image<std::uint16_t> depth;
  cadfit::Image<std::uint8_t> picture;  ///< the colour image, when given
  cadfit::PinholeIntrinsics K;
};

/// Stage 0: the frame's images, intrinsics and detections.
inline std::vector<Detection> read_frame(const FrameInputs& in, FrameResult& out) {
  try {
    out.depth = cadfit::read_png_u16(in.depth.string());
  } catch (const std::exception& e) {
    throw ex::UsageError(std::string("--depth: ") + e.what());
  }
  if (in.intrinsics.empty()) throw ex::UsageError("--intrinsics is required (see --help)");
  out.K = parse_intrinsics(in.intrinsics, out.depth.width, out.depth.height);
  warn_depth_range(out.depth, in.depth_scale);
  if (!in.color.empty()) {
    try {
      out.picture = cadfit::read_png_u8(in.color.string());
    } catch (const std::exception& e) {
      throw ex::UsageError(std::string("--color: ") + e.what());
    }
    if (out.picture.width != out.depth.width || out.picture.height != out.depth.height)
      throw ex::UsageError("--color: image is " + std::to_string(out.picture.width) + "x" +
                           std::to_string(out.picture.height) + " but the depth image is " +
                           std::to_string(out.depth.width) + "x" +
                           std::to_string(out.depth.height));
  }
  try {
    return read_detections(in.detections, out.depth.width, out.depth.height);
  } catch (const cadfit::Error& e) {
    throw ex::UsageError(std::string("--detections: ") + e.what());
  }
}

/// Every detection's mask at the depth image's size (an empty one where a mask PNG had another
/// size), for the known occluders of each.
inline std::vector<cadfit::Mask> frame_masks(const std::vector<Detection>& detections,
                                             const cadfit::Image<std::uint16_t>& depth) {
  std::vector<cadfit::Mask> masks;
  for (const Detection& d : detections)
    masks.push_back(d.mask.width == depth.width && d.mask.height == depth.height &&
                            d.mask.data.size() == static_cast<std::size_t>(depth.width) *
                                                      static_cast<std::size_t>(depth.height)
                        ? d.mask
                        : cadfit::Mask(depth.width, depth.height));
  return masks;
}

/// Stages 1-2 for one detection `d` (of `detections`): its object cloud, then every model of
/// its class from every start, re-scored against the depth image and ranked. Adds its JSON to
/// `list` and its placed model to `out`; a detection that cannot be fitted gets an "error".
inline void fit_detection(const Config& c, const FrameInputs& in, Libraries& libraries,
                          const std::vector<Detection>& detections, std::size_t k,
                          const std::vector<cadfit::Mask>& masks, FrameResult& out,
                          ex::JsonValue& list) {
  const Detection& d = detections[k];
  const std::string cls = d.class_id >= 0 && static_cast<std::size_t>(d.class_id) < c.names.size()
                              ? c.names[static_cast<std::size_t>(d.class_id)]
                              : "class_" + std::to_string(d.class_id);
  std::size_t points = 0;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    if (!d.error.empty()) throw cadfit::Error(cadfit::Status::parse_error, d.error);
    if (static_cast<std::size_t>(d.class_id) >= c.names.size())
      throw cadfit::Error(
          cadfit::Status::invalid_argument,
          "class id " + std::to_string(d.class_id) + " has no line in " + c.names_file.string());
    // Stage 1: the object cloud.
    cadfit::ObjectCloudOptions cloud_options = c.cloud_options;
    cloud_options.depth.depth_scale = in.depth_scale;
    const cadfit::ObjectCloud<double> object =
        cadfit::object_cloud(out.depth, d.mask, out.K, cloud_options);
    points = object.cloud.size();
    if (object.status != cadfit::Status::ok) throw cadfit::Error(object.status, object.message);
    const cadfit::ModelLibrary& library = libraries.of(cls, c);
    // Stage 2: every model of the class from every start, re-scored against the depth image.
    const cadfit::Mask occluders = cadfit::other_detections(masks, k);
    cadfit::FitOptions fit_options = c.fit_options;
    std::optional<cadfit::SupportPlane> support;
    if (c.support == "on")
      support =
          ex::support_plane_of(out.depth, d.mask, occluders, out.K, in.depth_scale, object.cloud);
    fit_options.rescore =
        ex::depth_rescore(out.depth, d.mask, out.K, in.depth_scale, occluders, c.occluder_weight,
                          c.spill_depth_agree_px, std::nullopt, 0.0, c.grazing_deg);
    fit_options.evidence = ex::view_evidence_of(
        out.depth, d.mask, out.K, in.depth_scale, occluders, c.occluder_weight,
        support && support->found() ? std::optional<cadfit::PlaneEquation>(support->plane)
                                    : std::nullopt,
        c.support_sigma, c.support_tolerance, c.support_sink_tolerance, c.spill_depth_agree_px, 0.0,
        c.grazing_deg);
    fit_options.duel =
        ex::view_duel_of(out.depth, d.mask, out.K, in.depth_scale, occluders, c.occluder_weight);
    fit_options.progress = [&](std::size_t done, std::size_t total, const cadfit::ModelFit& f) {
      std::fprintf(stderr, "detection %d (%s): model %zu/%zu %s score %.3f scale %.4g\n", d.index,
                   cls.c_str(), done, total, f.model.c_str(), f.score, f.scale());
    };
    const cadfit::DetectionFit fit = ex::fit_with(c.solver, object.cloud, library, fit_options);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::fprintf(stderr, "detection %d (%s): best %s, score %.3f (%zu points, %.2f s)\n", d.index,
                 cls.c_str(), fit.best().model.c_str(), fit.best().score, points, seconds);
    // A chosen fit still not_converged fails (exit 1, a stderr line): fit_detection's settle
    // solve (FitOptions::settle_iterations) brings a sensible fit to ok.
    const ex::FitVerdict verdict = ex::judge_fit(
        "detection " + std::to_string(d.index) + " (" + cls + "): best model " + fit.best().model,
        fit.best().status, "", fit.best().score, 1.0, 0.0, 0.0, /*not_converged_fails=*/true);
    if (ex::report_verdict(tool, verdict) != 0) ++out.suspect;
    list.push_back(ex::detection_json(d.index, cls, points, fit, library, verdict.message));
    if (support) list.back()["support_plane"] = ex::support_plane_json(*support);
    out.placed.push_back({&library[fit.best().model_index].mesh, fit.best().T_camera_model,
                          ex::palette(out.placed.size()), ex::fit_label(d.index, fit, library)});
    out.scans.push_back(object.cloud);
  } catch (const cadfit::Error& e) {
    ++out.failed;
    std::fprintf(stderr, "detection %d (%s): error: %s\n", d.index, cls.c_str(), e.what());
    list.push_back(ex::failed_detection_json(d.index, cls, points, e.what()));
  }
}

/// One frame: its inputs read, every detection fitted (stages 1-2). JSON: {"detections",
/// "method", "score_search" (FitOptions::score_search_models), "duel"
/// (FitOptions::duel_models), "leader_starts" (FitOptions::leader_starts), "spill_depth_agree_px"
/// (`--spill-depth-agree`), "axis_turns"
/// (FitOptions::axis_turns), "fine_search" (FitOptions::fine_search_models),
/// "fine_search_levels" (FitOptions::fine_search_levels), "axis_search"
/// (FitOptions::axis_search_deg), "merge_starts", "merge_tolerance", "merge_turns"
/// (MultiStartOptions::merging: `--merge-starts`, 0 off), "support" ("on" | "off"; with "on" each
/// detection has a "support_plane": {"found", "message", "occluded", "inliers", "object_gap_m",
/// "normal", "offset_m"}), "turn_range" ("on" | "off"; with "on" each detection has the turn
/// range's fields, `ex::add_turn_json`), "scale_icp_starts" (CPD also ran scale-ICP's starts; false
/// for scale-ICP), "seconds", "cpu_seconds"}.
inline FrameResult fit_frame(const Config& c, const FrameInputs& in, Libraries& libraries) {
  FrameResult out;
  const std::vector<Detection> detections = read_frame(in, out);
  const std::vector<cadfit::Mask> masks = frame_masks(detections, out.depth);
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  ex::JsonValue list = ex::JsonValue::array();
  for (std::size_t k = 0; k < detections.size(); ++k)
    fit_detection(c, in, libraries, detections, k, masks, out, list);
  out.json = {
      {"detections", std::move(list)},
      {"method", c.solver.method},
      {"anderson", c.solver.method == "sicp" && c.solver.anderson},
      {"score_search", c.fit_options.score_search_models},
      {"duel", c.fit_options.duel_models},
      {"leader_starts", c.fit_options.leader_starts},
      {"settle_overlap", c.fit_options.settle_overlap},
      {"scale_icp_start_iterations", c.fit_options.scale_icp_start_iterations},
      {"leader_presearch", c.fit_options.leader_presearch_levels},
      {"duel_keep_unsettled", c.fit_options.duel_keep_unsettled ? "on" : "off"},
      {"duel_search_turns", c.fit_options.duel_search_turns},
      {"fine_search", c.fit_options.fine_search_models},
      {"fine_search_levels", c.fit_options.fine_search_levels},
      {"axis_search", c.fit_options.axis_search_deg},
      {"merge_starts", c.merge_starts},
      {"merge_tolerance", c.merge_tolerance},
      {"merge_turns", c.merge_turns},
      {"spill_depth_agree_px", c.spill_depth_agree_px},
      {"grazing_deg", c.grazing_deg},
      {"axis_turns", c.fit_options.axis_turns},
      {"support", c.support},
      {"turn_range", c.turn.range},
      {"scale_icp_starts",
       c.solver.method == "cpd" &&
           (c.fit_options.scale_icp_starts || c.fit_options.scale_icp_starts_with_evidence)},
      {"seconds", std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count()},
      {"cpu_seconds", double(std::clock() - cpu0) / CLOCKS_PER_SEC}};
  return out;
}

/// A grey (or grey+alpha) image as RGB: the picture's background must take coloured models.
inline cadfit::Image<std::uint8_t> grey_to_rgb(const cadfit::Image<std::uint8_t>& grey) {
  cadfit::Image<std::uint8_t> rgb(grey.width, grey.height, 3);
  for (int y = 0; y < grey.height; ++y)
    for (int x = 0; x < grey.width; ++x)
      for (int ch = 0; ch < 3; ++ch) rgb(x, y, ch) = grey(x, y, 0);
  return rgb;
}

/// Stage 3 for one frame: the JSON (--json, else stdout), the scene and the picture.
inline void write_outputs(const Config& c, FrameResult& r) {
  if (!c.json.empty()) {
    std::ofstream f(c.json);
    if (!(f << ex::json_text(r.json) << "\n"))
      throw ex::UsageError("--json: cannot write " + c.json);
  } else {
    ex::print_json(r.json);
  }
  if (!c.scene.empty()) cadfit::write_mesh(c.scene, cadfit::scene_mesh(r.placed, r.scans));
  if (c.picture.empty()) return;
  cadfit::Image<std::uint8_t>& picture = r.picture;
  if (picture.empty())
    picture = cadfit::colorize_depth(r.depth, 0.2 / c.frame.depth_scale, 2.0 / c.frame.depth_scale);
  if (picture.channels < 3) picture = grey_to_rgb(picture);
  cadfit::draw_models(picture, r.K, r.placed);
  const cadfit::Rgb white{255, 255, 255}, black{0, 0, 0};
  cadfit::draw_text(
      picture, 4, 4,
      "cadfit-rgbd " + c.solver.method + ": best model per detection (index name score scale)",
      white, 1, &black);
  cadfit::write_png(c.picture, picture);
}

/// Every frame of --manifest in --shard, one JSON line each in --output (resumable). Exit code:
/// 1 when a frame failed or has a failed or suspect detection.
inline int run_frames(const Config& c) {
  const auto frames = ex::read_manifest(c.manifest);
  for (const auto& f : frames) {
    if (f.intrinsics.empty() && !c.intrinsics_given)
      throw ex::UsageError("--manifest: line " + std::to_string(f.line) +
                           " gives no intrinsics and --intrinsics is not given");
    if (!f.depth_scale && !c.depth_scale_given)
      throw ex::UsageError("--manifest: line " + std::to_string(f.line) +
                           " gives no depth_scale and --depth-scale is not given");
  }
  const ex::Shard shard = c.shard.empty() ? ex::Shard{} : ex::parse_shard(c.shard);
  Libraries libraries;
  std::size_t suspect_frames = 0;
  const ex::ManifestRunStats st =
      ex::run_manifest(frames, shard, c.output, [&](const ex::ManifestFrame& f) {
        FrameInputs in = c.frame;
        in.depth = f.depth;
        in.color = f.color;
        in.detections = f.detections;
        if (!f.intrinsics.empty()) in.intrinsics = f.intrinsics;
        if (f.depth_scale) in.depth_scale = *f.depth_scale;
        std::fprintf(stderr, "%s: frame %s\n", tool, f.id.c_str());
        const FrameResult r = fit_frame(c, in, libraries);
        if (r.failed || r.suspect) ++suspect_frames;
        return ex::json_text(r.json);
      });
  std::fprintf(stderr,
               "%s: %zu frames in shard, %zu resumed, %zu run, %zu failed, %zu with a failed or "
               "suspect detection\n",
               tool, st.in_shard, st.resumed, st.ran, st.failed, suspect_frames);
  return st.failed || suspect_frames ? 1 : 0;
}

}  // namespace cadfit_rgbd
