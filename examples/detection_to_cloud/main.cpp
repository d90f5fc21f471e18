// cadfit-rgbd: detections in an RGB-D frame -> best CAD model and its pose per detection.
//   cadfit-rgbd --depth D.png [--color C.png] --detections DET --names NAMES.txt
//               --intrinsics fx,fy,cx,cy --depth-scale S --models DIR [--method sicp|cpd]
//               [--init cube24|so3-N] [--json OUT.json] [--scene OUT.ply] [--picture OUT.png]
// The picture labels each placed model "#index name s=score x=scale", "AMBIGUOUS" when the two
// best models score within the ambiguity margin.
// Per detection: object cloud (eroded mask, outlier removal, voxel down-sampling), 24-start
// alignment against every model of the detection's class (DIR/<class>/), re-scored against the
// depth image, ranked. JSON: {"detections": [{"index", "class", "points", "best_model",
// "transform" (4x4, model -> camera), "scale", "score", "ranking": [{"model", "score",
// "scale"}, ...]} or {"index", "class", "points", "error"}, ...]}.
// With --manifest FRAMES --output OUT.jsonl [--shard i/n]: every frame of the manifest in the
// shard, one line {"frame", "line", "result": <the JSON above>} (or "error") per frame.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/rgbd.hpp>

#include "cli.hpp"
#include "frame_manifest.hpp"
#include "inputs.hpp"
#include "json.hpp"
#include "methods.hpp"
#include "rgbd_common.hpp"

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

namespace {

const char* usage =
    "usage: cadfit-rgbd --depth D.png [--color C.png] --detections DET --names NAMES.txt\n"
    "                   --intrinsics fx,fy,cx,cy --depth-scale S --models DIR [options]\n"
    "Fits the CAD models of each detection's class to its depth and prints (or writes) JSON.\n"
    "  --depth D.png           16-bit depth image\n"
    "  --color C.png           8-bit colour image (the picture's background; default: coloured "
    "depth)\n"
    "  --detections DET        YOLOv8 segmentation txt ('class x1 y1 x2 y2 ...', normalised "
    "polygon;\n"
    "                          'class cx cy w h' is a box) or a folder of mask PNGs "
    "<index>_<class>.png\n"
    "  --names NAMES.txt       one class name per line (line i = class id i)\n"
    "  --intrinsics fx,fy,cx,cy   pinhole intrinsics in pixels\n"
    "  --depth-scale S         metres per depth unit (0.001 for millimetre PNGs)\n"
    "  --models DIR            DIR/<class>/ holds that class's meshes (.off .ply .obj .stl)\n"
    "  --method sicp|cpd       solver (default sicp)\n"
    "  --init cube24|so3-N     initial rotations (default cube24)\n"
    "  --json OUT.json         write the JSON there (default: stdout)\n"
    "  --scene OUT.ply         the scan points and the placed best models, camera frame\n"
    "  --picture OUT.png       the best models drawn over the colour (or coloured depth) image\n"
    "  --cloud-points N        object cloud size, 10..1e6 (default 600 for sicp, 250 for cpd)\n"
    "  --model-points N        model samples, 10..1e6 (default 800 for sicp, 400 for cpd)\n"
    "  --erode N               mask border erosion in pixels, 0..1000 (default 3)\n"
    "  --occluder-weight W     weight in [0, 1] of model pixels hidden behind another detection\n"
    "                          (default 0: that object hides them; 0.5: as any nearer surface)\n"
    "  --polish-starts N       scale-ICP polish of each model's N best starts, 0..1000\n"
    "                          (default 3; 0: off)\n"
    "  --threads N             threads over starts (default: the machine's; at most 4x its\n"
    "                          hardware threads)\n"
    "  --manifest FRAMES.txt   many frames: one 'depth=... detections=... [color=...]\n"
    "                          [intrinsics=fx,fy,cx,cy] [depth_scale=S] [id=NAME]' a line\n"
    "                          (examples/common/frame_manifest.hpp); replaces --depth, --color,\n"
    "                          --detections, --json, --scene and --picture\n"
    "  --output OUT.jsonl      with --manifest: one JSON line a frame; frames already there are\n"
    "                          skipped (resumable)\n"
    "  --shard i/n             with --manifest: only frames k with k mod n = i (default 0/1)\n"
    "  --help, -h              this text\n"
    "Progress goes to stderr. A detection that fails (no valid depth, empty class folder, ...)\n"
    "appears in the JSON with an \"error\" field; the others still run. A corrupt mesh in a\n"
    "class folder is skipped with a warning. A principal point outside the depth image is an\n"
    "error, one far from its centre a warning. Exit status: 0 when every detection was fitted\n"
    "well, 1 when some failed or their best fit is suspect (a failed solver status, a score\n"
    "near 0; not_converged is only reported: the solver's iterations are budgeted),\n"
    "2 for bad flags or files.\n";

struct Detection {
  int index = 0;
  int class_id = 0;
  cadfit::Mask mask;
  std::string error;  // a detection-level input problem (e.g. its mask PNG is corrupt)
};

cadfit::PinholeIntrinsics parse_intrinsics(const std::string& s, int width, int height) {
  std::vector<double> v;
  std::stringstream in(s);
  std::string tok;
  while (std::getline(in, tok, ',')) v.push_back(ex::Args::parse_number("--intrinsics", tok));
  if (v.size() != 4)
    throw ex::UsageError("--intrinsics needs fx,fy,cx,cy (4 numbers), got '" + s + "'");
  cadfit::PinholeIntrinsics K{v[0], v[1], v[2], v[3], width, height, {}};
  if (!(v[0] > 0) || !(v[1] > 0))
    throw ex::UsageError("--intrinsics: fx and fy must be positive, got '" + s + "'");
  K.validate("--intrinsics");
  const std::string size = std::to_string(width) + "x" + std::to_string(height);
  char pp[64];
  std::snprintf(pp, sizeof pp, "(%g, %g)", K.cx, K.cy);
  if (!(K.cx >= 0 && K.cx <= width && K.cy >= 0 && K.cy <= height))
    throw ex::UsageError("--intrinsics: the principal point " + std::string(pp) +
                         " lies outside the " + size +
                         " depth image (intrinsics for another image size?)");
  if (std::abs(K.cx - 0.5 * width) > 0.25 * width || std::abs(K.cy - 0.5 * height) > 0.25 * height)
    std::fprintf(stderr,
                 "cadfit-rgbd: warning: --intrinsics: the principal point %s is far from the "
                 "centre of the %s depth image (intrinsics for another image size?)\n",
                 pp, size.c_str());
  return K;
}

// A warning when the median valid depth, in metres, is outside what RGB-D cameras see
// (5 cm .. 50 m): a wrong --depth-scale makes every fit score 0.
void warn_depth_range(const cadfit::Image<std::uint16_t>& depth, double depth_scale) {
  std::vector<std::uint16_t> valid;
  for (const std::uint16_t v : depth.data)
    if (v > 0) valid.push_back(v);
  if (valid.empty()) {
    std::fprintf(stderr, "cadfit-rgbd: warning: --depth: every pixel is 0 (no valid depth)\n");
    return;
  }
  const auto mid = valid.begin() + static_cast<std::ptrdiff_t>(valid.size() / 2);
  std::nth_element(valid.begin(), mid, valid.end());
  const double median_m = *mid * depth_scale;
  if (median_m < 0.05 || median_m > 50.0)
    std::fprintf(stderr,
                 "cadfit-rgbd: warning: --depth-scale %g makes the median depth %g m, outside "
                 "0.05..50 m (0.001 is millimetres)\n",
                 depth_scale, median_m);
}

std::vector<std::string> read_names(const fs::path& path) {
  if (fs::is_directory(path))
    throw ex::UsageError("--names: " + path.string() + " is a directory, not a file");
  std::ifstream in(path);
  if (!in) throw ex::UsageError("--names: cannot open " + path.string());
  std::vector<std::string> names;
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
      line.pop_back();
    names.push_back(line);
  }
  while (!names.empty() && names.back().empty()) names.pop_back();
  if (names.empty()) throw ex::UsageError("--names: " + path.string() + " holds no class name");
  return names;
}

// Detections from a YOLO txt file (polygons filled at the depth image's size) or a mask folder.
std::vector<Detection> read_detections(const fs::path& path, int width, int height) {
  std::vector<Detection> out;
  if (fs::is_directory(path)) {
    const std::regex name(R"((\d+)_(\d+)\.png)", std::regex::icase);
    std::vector<std::pair<int, fs::path>> files;
    for (const auto& e : fs::directory_iterator(path)) {
      std::smatch m;
      const std::string f = e.path().filename().string();
      if (e.is_regular_file() && std::regex_match(f, m, name))
        files.emplace_back(std::stoi(m[1]), e.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw ex::UsageError("--detections: folder " + path.string() +
                           " holds no <index>_<class>.png mask");
    for (const auto& [index, file] : files) {
      Detection d;
      d.index = index;
      std::smatch m;
      const std::string f = file.filename().string();
      std::regex_match(f, m, name);
      d.class_id = std::stoi(m[2]);
      try {
        const cadfit::DecodedPng png = cadfit::read_png(file.string());
        d.mask = png.bit_depth == 16 ? cadfit::mask_from_image(png.u16)
                                     : cadfit::mask_from_image(png.u8);
      } catch (const std::exception& e) {
        d.error = std::string("mask ") + e.what();
      }
      out.push_back(std::move(d));
    }
    return out;
  }
  if (!fs::exists(path)) throw ex::UsageError("--detections: " + path.string() + " does not exist");
  const auto yolo = cadfit::read_yolo(path.string());
  for (std::size_t i = 0; i < yolo.size(); ++i) {
    Detection d;
    d.index = static_cast<int>(i);
    d.class_id = yolo[i].class_id;
    std::vector<Eigen::Vector2d> poly;
    for (const auto& p : yolo[i].polygon) poly.emplace_back(p.x() * width, p.y() * height);
    d.mask = cadfit::mask_from_polygon(poly, width, height);
    out.push_back(std::move(d));
  }
  return out;
}

/// What holds for every frame: the command line's flags.
struct Config {
  ex::RgbdSolverConfig solver;
  cadfit::FitOptions fit_options;
  std::vector<std::string> names;
  fs::path names_file, models_dir;
  cadfit::ObjectCloudOptions cloud_options;  // depth_scale is set per frame
  cadfit::SamplingSpec sampling;
  double occluder_weight = 0.0;
};

/// One frame's inputs: from the flags, or from a manifest line.
struct FrameInputs {
  fs::path depth, color, detections;
  std::string intrinsics;
  double depth_scale = 0.001;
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
          std::fprintf(stderr, "cadfit-rgbd: warning: class %s: skipped a model: %s\n", cls.c_str(),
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
  std::string json;
  int failed = 0;   ///< detections that could not be fitted
  int suspect = 0;  ///< fitted, but the best fit failed or explains nothing
  std::vector<cadfit::PlacedModel> placed;
  std::vector<cadfit::CloudD> scans;
  cadfit::Image<std::uint16_t> depth;
  cadfit::Image<std::uint8_t> picture;  ///< the colour image, when given
  cadfit::PinholeIntrinsics K;
};

/// Flags into a `Config` (and the single frame's inputs); false when --help was printed.
bool parse_flags(const ex::Args& args, Config& c, FrameInputs& frame) {
  if (args.has("--help")) {
    std::cout << usage;
    return false;
  }
  if (!args.positional().empty())
    throw ex::UsageError("unexpected argument '" + args.positional()[0] + "' (see --help)");
  const bool manifest = args.has("--manifest");
  if (manifest) {
    for (const char* f : {"--depth", "--color", "--detections", "--json", "--scene", "--picture"})
      if (args.has(f))
        throw ex::UsageError(std::string("--manifest: ") + f +
                             " is per frame (give it in the manifest, or run one frame)");
    if (!args.has("--output")) throw ex::UsageError("--manifest needs --output OUT.jsonl");
  } else {
    for (const char* f : {"--output", "--shard"})
      if (args.has(f)) throw ex::UsageError(std::string(f) + " needs --manifest");
  }
  for (const char* f :
       {"--depth", "--detections", "--names", "--intrinsics", "--depth-scale", "--models"}) {
    const bool per_frame = manifest && std::string(f) != "--names" && std::string(f) != "--models";
    if (!per_frame && !args.has(f))
      throw ex::UsageError(std::string(f) + " is required (see --help)");
  }
  c.solver.method = args.text("--method", "sicp");
  if (c.solver.method != "sicp" && c.solver.method != "cpd")
    throw ex::UsageError("--method must be sicp or cpd, got '" + c.solver.method + "'");
  const bool cpd = c.solver.method == "cpd";
  c.fit_options.multi_start.rotations = ex::init_rotations(args.text("--init", "cube24"));
  c.fit_options.multi_start.threads = args.integer("--threads", 0);
  if (c.fit_options.multi_start.threads < 0) throw ex::UsageError("--threads must be >= 0");
  if (c.fit_options.multi_start.threads > 0) cadfit::set_threads(c.fit_options.multi_start.threads);
  frame.depth_scale = args.number("--depth-scale", 0.001);
  if (!(frame.depth_scale > 0) || !std::isfinite(frame.depth_scale))
    throw ex::UsageError("--depth-scale must be positive");
  const int cloud_points = args.integer("--cloud-points", cpd ? 250 : 600);
  const int model_points = args.integer("--model-points", cpd ? 400 : 800);
  const int erode = args.integer("--erode", 3);
  if (cloud_points < 10 || model_points < 10 || cloud_points > 1000000 || model_points > 1000000)
    throw ex::UsageError("--cloud-points/--model-points must be in [10, 1000000]");
  if (erode < 0 || erode > 1000)
    throw ex::UsageError("--erode must be in [0, 1000], got " + std::to_string(erode));
  c.occluder_weight = args.number("--occluder-weight", 0.0);
  if (!(c.occluder_weight >= 0.0 && c.occluder_weight <= 1.0))
    throw ex::UsageError("--occluder-weight must be in [0, 1]");
  c.fit_options.polish_starts = args.integer("--polish-starts", c.fit_options.polish_starts);
  if (c.fit_options.polish_starts < 0 || c.fit_options.polish_starts > 1000)
    throw ex::UsageError("--polish-starts must be in [0, 1000]");
  c.names_file = args.text("--names");
  c.names = read_names(c.names_file);
  c.models_dir = args.text("--models");
  if (!fs::is_directory(c.models_dir))
    throw ex::UsageError("--models: " + c.models_dir.string() + " is not a directory");
  c.cloud_options.target_points = static_cast<std::size_t>(cloud_points);
  c.cloud_options.erode_px = erode;
  c.sampling.target_points = static_cast<std::size_t>(model_points);
  frame.depth = args.text("--depth", "");
  frame.color = args.text("--color", "");
  frame.detections = args.text("--detections", "");
  frame.intrinsics = args.text("--intrinsics", "");
  return true;
}

/// Stage 0: the frame's images, intrinsics and detections.
void read_frame(const FrameInputs& in, FrameResult& out, std::vector<Detection>& detections) {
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
    detections = read_detections(in.detections, out.depth.width, out.depth.height);
  } catch (const cadfit::Error& e) {
    throw ex::UsageError(std::string("--detections: ") + e.what());
  }
}

/// Stages 1-2 for every detection of one frame: its object cloud, then every model of its class
/// from every start, re-scored against the depth image and ranked.
FrameResult fit_frame(const Config& c, const FrameInputs& in, Libraries& libraries) {
  FrameResult out;
  std::vector<Detection> detections;
  read_frame(in, out, detections);
  const auto& depth = out.depth;
  cadfit::ObjectCloudOptions cloud_options = c.cloud_options;
  cloud_options.depth.depth_scale = in.depth_scale;
  cadfit::FitOptions fit_options = c.fit_options;
  ex::Json j;
  j.begin_object().key("detections").begin_array();
  std::vector<cadfit::Mask> masks;  // every detection's, for the known occluders of each
  for (const Detection& d : detections)
    masks.push_back(d.mask.width == depth.width && d.mask.height == depth.height &&
                            d.mask.data.size() == static_cast<std::size_t>(depth.width) *
                                                      static_cast<std::size_t>(depth.height)
                        ? d.mask
                        : cadfit::Mask(depth.width, depth.height));
  const auto wall0 = std::chrono::steady_clock::now();
  const std::clock_t cpu0 = std::clock();
  for (const Detection& d : detections) {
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
      const cadfit::ObjectCloud<double> object =
          cadfit::object_cloud(depth, d.mask, out.K, cloud_options);
      points = object.cloud.size();
      if (object.status != cadfit::Status::ok) throw cadfit::Error(object.status, object.message);
      const cadfit::ModelLibrary& library = libraries.of(cls, c);
      // Stage 2: every model of the class from every start, re-scored against the depth image.
      const cadfit::Mask occluders =
          cadfit::other_detections(masks, static_cast<std::size_t>(&d - detections.data()));
      fit_options.rescore =
          ex::depth_rescore(depth, d.mask, out.K, in.depth_scale, occluders, c.occluder_weight);
      fit_options.evidence =
          ex::view_evidence_of(depth, d.mask, out.K, in.depth_scale, occluders, c.occluder_weight);
      fit_options.progress = [&](std::size_t done, std::size_t total, const cadfit::ModelFit& f) {
        std::fprintf(stderr, "detection %d (%s): model %zu/%zu %s score %.3f scale %.4g\n", d.index,
                     cls.c_str(), done, total, f.model.c_str(), f.score, f.scale());
      };
      const cadfit::DetectionFit fit = ex::fit_with(c.solver, object.cloud, library, fit_options);
      const double seconds =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::fprintf(stderr, "detection %d (%s): best %s, score %.3f (%zu points, %.2f s)\n", d.index,
                   cls.c_str(), fit.best().model.c_str(), fit.best().score, points, seconds);
      const ex::FitVerdict verdict = ex::judge_fit(
          "detection " + std::to_string(d.index) + " (" + cls + "): best model " + fit.best().model,
          fit.best().status, "", fit.best().score, 1.0, 0.0, 0.0,
          /*not_converged_fails=*/false);
      if (ex::report_verdict("cadfit-rgbd", verdict) != 0) ++out.suspect;
      ex::write_detection(j, d.index, cls, points, fit, library, verdict.message);
      out.placed.push_back({&library[fit.best().model_index].mesh, fit.best().T_camera_model,
                            ex::palette(out.placed.size()), ex::fit_label(d.index, fit, library)});
      out.scans.push_back(object.cloud);
    } catch (const cadfit::Error& e) {
      ++out.failed;
      std::fprintf(stderr, "detection %d (%s): error: %s\n", d.index, cls.c_str(), e.what());
      ex::write_failed_detection(j, d.index, cls, points, e.what());
    }
  }
  j.end_array();
  j.key("method").value(c.solver.method);
  j.key("seconds").value(
      std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count());
  j.key("cpu_seconds").value(double(std::clock() - cpu0) / CLOCKS_PER_SEC);
  j.end_object();
  out.json = j.str();
  return out;
}

/// Stage 3 for one frame: the JSON, the scene and the picture.
void write_outputs(const ex::Args& args, const FrameInputs& in, FrameResult& r,
                   const std::string& method) {
  if (args.has("--json")) {
    std::ofstream f(args.text("--json"));
    if (!(f << r.json << "\n")) throw ex::UsageError("--json: cannot write " + args.text("--json"));
  } else {
    std::cout << r.json << "\n";
  }
  if (args.has("--scene"))
    cadfit::write_mesh(args.text("--scene"), cadfit::scene_mesh(r.placed, r.scans));
  if (!args.has("--picture")) return;
  cadfit::Image<std::uint8_t>& picture = r.picture;
  if (picture.empty())
    picture = cadfit::colorize_depth(r.depth, 0.2 / in.depth_scale, 2.0 / in.depth_scale);
  if (picture.channels < 3) {
    cadfit::Image<std::uint8_t> rgb(picture.width, picture.height, 3);
    for (int y = 0; y < picture.height; ++y)
      for (int x = 0; x < picture.width; ++x)
        for (int ch = 0; ch < 3; ++ch) rgb(x, y, ch) = picture(x, y, 0);
    picture = std::move(rgb);
  }
  cadfit::draw_models(picture, r.K, r.placed);
  const cadfit::Rgb white{255, 255, 255}, black{0, 0, 0};
  cadfit::draw_text(picture, 4, 4,
                    "cadfit-rgbd " + method + ": best model per detection (index name score scale)",
                    white, 1, &black);
  cadfit::write_png(args.text("--picture"), picture);
}

/// Every frame of --manifest in --shard, one JSON line each in --output (resumable).
int run_frames(const ex::Args& args, const Config& c, const FrameInputs& defaults) {
  const auto frames = ex::read_manifest(args.text("--manifest"));
  for (const auto& f : frames) {
    if (f.intrinsics.empty() && !args.has("--intrinsics"))
      throw ex::UsageError("--manifest: line " + std::to_string(f.line) +
                           " gives no intrinsics and --intrinsics is not given");
    if (!f.depth_scale && !args.has("--depth-scale"))
      throw ex::UsageError("--manifest: line " + std::to_string(f.line) +
                           " gives no depth_scale and --depth-scale is not given");
  }
  const ex::Shard shard = args.has("--shard") ? ex::parse_shard(args.text("--shard")) : ex::Shard{};
  Libraries libraries;
  std::size_t suspect_frames = 0;
  const ex::ManifestRunStats st =
      ex::run_manifest(frames, shard, args.text("--output"), [&](const ex::ManifestFrame& f) {
        FrameInputs in = defaults;
        in.depth = f.depth;
        in.color = f.color;
        in.detections = f.detections;
        if (!f.intrinsics.empty()) in.intrinsics = f.intrinsics;
        if (f.depth_scale) in.depth_scale = *f.depth_scale;
        std::fprintf(stderr, "cadfit-rgbd: frame %s\n", f.id.c_str());
        const FrameResult r = fit_frame(c, in, libraries);
        if (r.failed || r.suspect) ++suspect_frames;
        return r.json;
      });
  std::fprintf(stderr,
               "cadfit-rgbd: %zu frames in shard, %zu resumed, %zu run, %zu failed, %zu with a "
               "failed or suspect detection\n",
               st.in_shard, st.resumed, st.ran, st.failed, suspect_frames);
  return st.failed || suspect_frames ? 1 : 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const ex::Args args(
        argc, argv,
        {"--depth",       "--color",           "--detections",    "--names",        "--intrinsics",
         "--depth-scale", "--models",          "--method",        "--init",         "--json",
         "--scene",       "--picture",         "--cloud-points",  "--model-points", "--erode",
         "--threads",     "--occluder-weight", "--polish-starts", "--manifest",     "--output",
         "--shard"},
        {"--help"});
    Config config;
    FrameInputs frame;
    if (!parse_flags(args, config, frame)) return 0;
    if (args.has("--manifest")) return run_frames(args, config, frame);
    Libraries libraries;
    FrameResult result = fit_frame(config, frame, libraries);
    write_outputs(args, frame, result, config.solver.method);
    return result.failed || result.suspect ? 1 : 0;
  } catch (const std::exception& e) {  // UsageError, ManifestError, cadfit::Error: bad input
    std::cerr << "cadfit-rgbd: " << e.what() << "\n";
    return 2;
  }
}
