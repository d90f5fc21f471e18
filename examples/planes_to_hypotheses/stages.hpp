// cadfit-planes' stages around the pipeline of "Matching CAD Object Models in Semantic Mapping"
// (pipeline/planes.hpp: planes -> hypotheses -> fits -> hybrid map): the models and the scan
// read (levelled with --level), the report, the hybrid map and the top view written, the
// accepted objects judged; and --demo, the simulated office checked against its ground truth.
#pragma once
#include <array>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <optional>
#include <string>
#include <vector>

#include <cadfit/io/io.hpp>
#include <cadfit/mesh/prepare.hpp>
#include <cadfit/pipeline/planes.hpp>
#include <cadfit/scene/level.hpp>
#include <cadfit/scene/rules.hpp>
#include <cadfit/sim/office.hpp>
#if defined(CADFIT_PLANES_PNG)
#include <cadfit/image/png.hpp>
#include <cadfit/viz/draw.hpp>

#include "label_font.hpp"
#endif

#include "app.hpp"
#include "inputs.hpp"

namespace cadfit_planes {

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

inline constexpr const char* tool = "cadfit-planes";

// Accuracy bars of --demo.
inline constexpr double bar_yaw_deg = 1.0;
inline constexpr double bar_position_m = 0.03;

/// The yaw of `R` about z, degrees.
inline double yaw_deg(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0)) * 180.0 / std::numbers::pi;
}

/// Runs `stage` and returns its wall-clock seconds (the JSON `timing` of each stage).
template <class Stage>
double timed(Stage&& stage) {
  const auto t0 = std::chrono::steady_clock::now();
  stage();
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

/// |a - b| modulo `period`, degrees.
inline double angle_diff_deg(double a, double b, double period) {
  double d = std::fmod(std::abs(a - b), period);
  return std::min(d, period - d);
}

/// The class a plane was given by the hypotheses (anchor, seed or support), or "none".
inline std::vector<std::string> plane_labels(const cadfit::PlanesPipelineResult& r) {
  std::vector<std::string> label(r.segmentation.planes.size(), "none");
  for (const auto& h : r.hypotheses) {
    label[h.anchor_plane] = h.class_name;
    label[h.seed_plane] = h.class_name;
    for (const auto j : h.support_planes) label[j] = h.class_name;
  }
  return label;
}

/// The report: {"points", "planes": [...], "hypotheses": [...], "objects": [...],
/// "residual_points", "timing": {...}}.
inline ex::JsonValue report_json(const cadfit::PlanesPipelineResult& r,
                                 const std::vector<cadfit::FurnitureModel>& models,
                                 std::size_t points, double seconds_models) {
  const auto labels = plane_labels(r);
  ex::JsonValue planes = ex::JsonValue::array();
  for (std::size_t i = 0; i < r.segmentation.planes.size(); ++i) {
    const cadfit::Plane& p = r.segmentation.planes[i];
    planes.push_back({{"normal", ex::json_array(p.normal)},
                      {"centroid", ex::json_array(p.centroid)},
                      {"area", p.area},
                      {"height", p.height},
                      {"label", labels[i]},
                      {"orientation", std::string(cadfit::to_string(p.orientation))},
                      {"inliers", p.inliers.size()},
                      {"extents", ex::json_array(p.rectangle.extents)},
                      {"ground", r.segmentation.ground && *r.segmentation.ground == i}});
  }
  ex::JsonValue hypotheses = ex::JsonValue::array();
  for (const auto& h : r.hypotheses)
    hypotheses.push_back(
        {{"class", h.class_name},
         {"anchor_plane", h.anchor_plane},
         {"initial_poses", h.initial_poses.size()},
         {"initial_yaw_deg", yaw_deg(h.initial_poses.front().rotation)},
         {"initial_position", ex::json_array(h.initial_poses.front().translation)}});
  ex::JsonValue objects = ex::JsonValue::array();
  for (std::size_t k = 0; k < r.fits.size(); ++k) {
    const cadfit::FurnitureFit& f = r.fits[k];
    objects.push_back({{"class", r.hypotheses[f.hypothesis].class_name},
                       {"model", models[f.model].name},
                       {"transform", ex::json_rows(f.T_scene_model.matrix())},
                       {"rmse", f.rmse},
                       {"coverage", f.coverage.coverage},
                       {"accepted", f.accepted},
                       {"score", f.score()},
                       {"yaw_deg", yaw_deg(f.T_scene_model.rotation)},
                       {"position", ex::json_array(f.T_scene_model.translation)},
                       {"hypothesis", f.hypothesis},
                       {"candidate", f.candidate},
                       {"iterations", f.iterations},
                       {"status", std::string(cadfit::to_string(f.status))},
                       {"crop_points", f.crop_points},
                       {"explained_points", r.map.explained[k]},
                       {"message", f.message}});
  }
  return {{"points", points},
          {"planes", std::move(planes)},
          {"hypotheses", std::move(hypotheses)},
          {"objects", std::move(objects)},
          {"residual_points", r.map.residual.size()},
          {"timing",
           {{"models_s", seconds_models},
            {"planes_s", r.seconds_planes},
            {"hypotheses_s", r.seconds_hypotheses},
            {"fits_s", r.seconds_fits},
            {"map_s", r.seconds_map}}}};
}

/// Writes `text` to `path`; throws `cadfit::Error(io_error)` when it cannot.
inline void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw cadfit::Error(cadfit::Status::io_error, "cannot write " + path);
}

#if defined(CADFIT_PLANES_PNG)
/// Top view: the scan in grey, every accepted model's samples in its class colour.
inline void write_picture(const std::string& path, const Eigen::Matrix3Xd& scan,
                          const cadfit::PlanesPipelineResult& r,
                          const std::vector<cadfit::FurnitureModel>& models, cadfit::Axis up) {
  const int a = up == cadfit::Axis::z ? 0 : up == cadfit::Axis::x ? 1 : 2;  // picture x
  const int b = up == cadfit::Axis::z ? 1 : up == cadfit::Axis::x ? 2 : 0;  // picture y (upwards)
  const double lo_a = scan.row(a).minCoeff(), hi_a = scan.row(a).maxCoeff();
  const double lo_b = scan.row(b).minCoeff(), hi_b = scan.row(b).maxCoeff();
  const double extent = std::max(hi_a - lo_a, hi_b - lo_b);
  const double px = std::max(extent / 1000.0, 1e-9);  // at most ~1000 pixels across
  const int margin = 10;
  const int w = static_cast<int>((hi_a - lo_a) / px) + 2 * margin,
            h = static_cast<int>((hi_b - lo_b) / px) + 2 * margin;
  cadfit::Image<std::uint8_t> im(w, h, 3, 255);
  auto to_px = [&](const Eigen::Vector3d& p) {
    return std::pair<int, int>{margin + static_cast<int>((p(a) - lo_a) / px),
                               h - 1 - margin - static_cast<int>((p(b) - lo_b) / px)};
  };
  for (Eigen::Index i = 0; i < scan.cols(); ++i) {
    const auto [x, y] = to_px(scan.col(i));
    cadfit::draw_dot(im, x, y, {150, 150, 150});
  }
  const std::map<std::string, cadfit::Rgb> palette{{"desk", {30, 110, 220}},
                                                   {"conference_table", {20, 160, 60}},
                                                   {"chair", {220, 60, 40}},
                                                   {"shelf", {170, 60, 200}}};
  const cadfit::Rgb other{230, 150, 20}, rejected{110, 110, 110}, ink{0, 0, 0};
  auto colour_of = [&](const std::string& cls) {
    const auto it = palette.find(cls);
    return it != palette.end() ? it->second : other;
  };
  for (const auto& f : r.fits) {
    if (!f.accepted) continue;
    const cadfit::Rgb colour = colour_of(models[f.model].class_name);
    const auto& s = models[f.model].samples.points;
    for (Eigen::Index i = 0; i < s.cols(); ++i) {
      const auto [x, y] = to_px(f.T_scene_model * Eigen::Vector3d(s.col(i)));
      cadfit::draw_dot(im, x, y, colour);
    }
  }
  // Every object labelled at its origin: "k class model coverage", rejected ones in grey. The
  // model is named by its file stem; a label that would leave the picture goes to the left of
  // its dot, and one that would cover an earlier label moves down a line until it does not.
  const int scale = w >= 600 ? 2 : 1;
  const int text_h = 10 * scale;
  std::vector<std::array<int, 4>> placed;  // x0, y0, x1, y1 of the labels drawn so far
  for (std::size_t k = 0; k < r.fits.size(); ++k) {
    const cadfit::FurnitureFit& f = r.fits[k];
    const auto [x, y] = to_px(f.T_scene_model.translation);
    const std::string stem = std::filesystem::path(models[f.model].name).stem().string();
    char text[160];
    std::snprintf(text, sizeof text, "%zu %s %s %.2f%s", k, models[f.model].class_name.c_str(),
                  stem.c_str(), f.coverage.coverage, f.accepted ? "" : " (rej)");
    const cadfit::Rgb c = f.accepted ? colour_of(models[f.model].class_name) : rejected;
    cadfit::draw_dot(im, x, y, c, 2 * scale);
    const int tw = ex::text_width(text, scale);
    int tx = x + 4 * scale;
    if (tx + tw > w) tx = std::max(0, x - 4 * scale - tw);
    int ty = y - 3 * scale;
    for (int tries = 0; tries < 20; ++tries) {
      bool clear = true;
      for (const auto& p : placed)
        if (tx < p[2] && p[0] < tx + tw && ty < p[3] && p[1] < ty + text_h) clear = false;
      if (clear) break;
      ty += text_h;
    }
    placed.push_back({tx, ty, tx + tw, ty + text_h});
    ex::draw_text(im, tx, ty, text, f.accepted ? ink : rejected, scale);
  }
  // Legend, top left: the class colours, the scan and the rejected fits.
  std::vector<std::pair<std::string, cadfit::Rgb>> legend;
  for (const auto& [cls, c] : palette) legend.emplace_back(cls, c);
  legend.emplace_back("other class", other);
  legend.emplace_back("rejected fit (label only)", rejected);
  legend.emplace_back("scan points", cadfit::Rgb{150, 150, 150});
  const int line = 10 * scale;
  int lw = 0;
  for (const auto& [t, c] : legend) lw = std::max(lw, ex::text_width(t, scale));
  for (int yy = 2; yy < 6 + line * static_cast<int>(legend.size()); ++yy)
    for (int xx = 2; xx < 20 * scale + lw; ++xx) cadfit::draw_dot(im, xx, yy, {255, 255, 255});
  for (std::size_t i = 0; i < legend.size(); ++i) {
    const int y0 = 4 + line * static_cast<int>(i);
    for (int yy = 0; yy < 7 * scale; ++yy)
      for (int xx = 0; xx < 7 * scale; ++xx)
        cadfit::draw_dot(im, 4 + xx, y0 + yy, legend[i].second);
    ex::draw_text(im, 4 + 10 * scale, y0, legend[i].first, ink, scale);
  }
  cadfit::write_png(path, im);
}
#endif

/// The output files of --json, --map and --picture ("": not written).
struct Outputs {
  std::string json, map, picture;
};

/// Stage 5: the report, the hybrid map and the top view.
inline void write_outputs(const Outputs& out, const Eigen::Matrix3Xd& scan,
                          const cadfit::PlanesPipelineResult& r,
                          const std::vector<cadfit::FurnitureModel>& models, cadfit::Axis up,
                          const std::string& json) {
  if (!out.json.empty()) write_text(out.json, json);
  if (!out.map.empty()) cadfit::write_mesh(out.map, cadfit::hybrid_map_mesh(r.map));
#if defined(CADFIT_PLANES_PNG)
  if (!out.picture.empty()) write_picture(out.picture, scan, r, models, up);
#else
  (void)scan;
  (void)models;
  (void)up;
#endif
}

/// --demo: the simulated office, checked against its ground truth. Returns the exit status.
inline int run_demo(const cadfit::PlanesPipelineOptions& options, double spacing,
                    const Outputs& out, const std::string& write_inputs) {
  using clock = std::chrono::steady_clock;
  auto t0 = clock::now();
  const cadfit::sim::OfficeOptions office;
  const cadfit::sim::OfficeScene scene = cadfit::sim::make_office(office);
  const cadfit::sim::Scan scan = cadfit::sim::scan_scene(scene);  // 3 stations, 0.5 deg, 5 mm noise
  const double seconds_scan = std::chrono::duration<double>(clock::now() - t0).count();
  t0 = clock::now();
  std::vector<cadfit::FurnitureModel> models;
  models.push_back(cadfit::make_furniture_model("desk", "desk/desk.ply",
                                                cadfit::sim::make_table(office.desk), spacing));
  models.push_back(
      cadfit::make_furniture_model("conference_table", "conference_table/conference_table.ply",
                                   cadfit::sim::make_table(office.conference_table), spacing));
  models.push_back(cadfit::make_furniture_model("chair", "chair/chair.ply",
                                                cadfit::sim::make_chair(office.chair), spacing));
  models.push_back(cadfit::make_furniture_model("shelf", "shelf/shelf.ply",
                                                cadfit::sim::make_shelf(office.shelf), spacing));
  const double seconds_models = std::chrono::duration<double>(clock::now() - t0).count();
  if (!write_inputs.empty()) {
    fs::create_directories(fs::path(write_inputs) / "models");
    cadfit::write_cloud(fs::path(write_inputs) / "scan.ply", cadfit::CloudD(scan.cloud.points));
    for (const auto& m : models) {
      const fs::path p = fs::path(write_inputs) / "models" / m.name;
      fs::create_directories(p.parent_path());
      cadfit::write_mesh(p, m.mesh);
    }
  }
  const cadfit::PlanesPipelineResult r =
      cadfit::run_planes_pipeline(scan.cloud, models, cadfit::default_rules(), options);

  // Ground truth: each accepted fit is matched to the nearest true object of its class.
  struct Row {
    int total = 0, found = 0, false_accepts = 0;
    double max_yaw = 0.0, max_pos = 0.0, sum_yaw = 0.0, sum_pos = 0.0;
  };
  std::map<std::string, Row> rows;
  std::map<std::size_t, int> matched;
  const std::vector<std::string> classes{"desk", "conference_table", "chair", "shelf"};
  for (const auto& c : classes) rows[c].total = static_cast<int>(scene.objects_of(c).size());
  for (const auto& f : r.fits) {
    if (!f.accepted) continue;
    const std::string& cls = models[f.model].class_name;
    Row& row = rows[cls];
    std::size_t best = 0;
    double best_d = std::numeric_limits<double>::infinity();
    for (const auto k : scene.objects_of(cls)) {
      const double d = (scene.objects[k].pose.translation - f.T_scene_model.translation).norm();
      if (d < best_d) best_d = d, best = k;
    }
    if (!(best_d < 0.3) || matched[best]++ > 0) {
      ++row.false_accepts;
      continue;
    }
    const double period = cls == "desk" || cls == "conference_table" ? 180.0 : 360.0;
    const double yaw = angle_diff_deg(yaw_deg(f.T_scene_model.rotation),
                                      yaw_deg(scene.objects[best].pose.rotation), period);
    ++row.found;
    row.max_yaw = std::max(row.max_yaw, yaw);
    row.max_pos = std::max(row.max_pos, best_d);
    row.sum_yaw += yaw;
    row.sum_pos += best_d;
  }
  std::printf(
      "cadfit-planes --demo: simulated office, %zu scan points from 3 stations (scan %.2f s)\n",
      scan.cloud.size(), seconds_scan);
  std::printf(
      "stages: models %.2f s (%zu models), planes %.2f s (%zu planes), hypotheses %.4f s (%zu), "
      "fits %.2f s (%zu), "
      "hybrid map %.2f s (%zu residual points)\n",
      seconds_models, models.size(), r.seconds_planes, r.segmentation.planes.size(),
      r.seconds_hypotheses, r.hypotheses.size(), r.seconds_fits, r.fits.size(), r.seconds_map,
      r.map.residual.size());
  std::printf("%-18s %7s %8s %13s %13s %13s %13s\n", "class", "found", "false+", "mean yaw deg",
              "max yaw deg", "mean pos m", "max pos m");
  bool ok = true;
  for (const auto& c : classes) {
    const Row& row = rows[c];
    const double n = std::max(1, row.found);
    std::printf("%-18s %3d/%-3d %8d %13.3f %13.3f %13.4f %13.4f\n", c.c_str(), row.found, row.total,
                row.false_accepts, row.sum_yaw / n, row.max_yaw, row.sum_pos / n, row.max_pos);
    ok = ok && row.found == row.total && row.false_accepts == 0 && row.max_yaw <= bar_yaw_deg &&
         row.max_pos <= bar_position_m;
  }
  std::printf(
      "bars: every object found, no false accept, yaw <= %.1f deg, position <= %.2f m: %s\n",
      bar_yaw_deg, bar_position_m, ok ? "PASS" : "FAIL");
  Outputs o = out;
  if (o.map.empty()) o.map = "cadfit-planes-demo.ply";
#if defined(CADFIT_PLANES_PNG)
  if (o.picture.empty()) o.picture = "cadfit-planes-demo.png";
#endif
  write_outputs(o, scan.cloud.points, r, models, options.planes.up,
                ex::json_text(report_json(r, models, scan.cloud.size(), seconds_models)) + "\n");
  std::printf("wrote %s%s%s%s\n", o.map.c_str(), o.picture.empty() ? "" : ", ", o.picture.c_str(),
              o.json.empty() ? "" : (", " + o.json).c_str());
  return ok ? 0 : 1;
}

/// What the command line asks for.
struct Config {
  std::string scan, model_dir;  ///< SCAN and MODEL_DIR (none with --demo)
  bool demo = false;            ///< --demo: the simulated office
  std::string write_inputs;     ///< --write-inputs DIR (with --demo)
  std::string rules;            ///< --rules FILE ("": the office rules)
  std::string model_manifest;   ///< --model-manifest FILE
  double spacing = 0.02;        ///< --spacing: model sampling grid, metres
  bool level = false;           ///< --level: the scan turned z-up, floor at z = 0, first
  cadfit::PlanesPipelineOptions options;
  cadfit::ModelConvention convention;
  Outputs out;
};

/// The class rules: --rules, or the office rules. Throws `UsageError` for a file without rules.
inline cadfit::RuleSet read_rules(const Config& c) {
  const cadfit::RuleSet rules =
      c.rules.empty() ? cadfit::default_rules() : cadfit::load_rules(c.rules);
  if (rules.classes.empty()) throw ex::UsageError("--rules: " + c.rules + " holds no class rule");
  return rules;
}

/// Stage 1: the scan, turned z-up with the floor at z = 0 when --level asks (the sensor
/// position is moved with it).
inline cadfit::CloudD read_scan(Config& c) {
  cadfit::CloudD scan = ex::read_input_cloud(tool, c.scan, "scan");
  if (scan.empty())
    throw cadfit::Error(cadfit::Status::empty_input, "scan " + c.scan + " holds no points");
  if (!c.level) return scan;
  cadfit::LevelOptions lo;
  lo.planes.range_noise_per_m2 = c.options.planes.range_noise_per_m2;
  lo.planes.sensor = c.options.planes.sensor;
  const cadfit::LevelResult level = cadfit::level_scan(scan.points, lo);
  scan.points =
      (level.T_level_scan.rotation * scan.points).colwise() + level.T_level_scan.translation;
  c.options.planes.sensor =
      level.T_level_scan * c.options.planes.sensor.value_or(Eigen::Vector3d::Zero());
  return scan;
}

/// No silent failure: an accepted object whose fit did not end `ok` is reported on stderr and
/// makes the exit code 1; no accepted object at all is a note.
inline int judge_objects(const cadfit::PlanesPipelineResult& r,
                         const std::vector<cadfit::FurnitureModel>& models) {
  int suspect = 0, accepted = 0;
  for (std::size_t k = 0; k < r.fits.size(); ++k) {
    const cadfit::FurnitureFit& f = r.fits[k];
    if (!f.accepted) continue;
    ++accepted;
    if (f.status == cadfit::Status::ok) continue;
    ++suspect;
    std::fprintf(stderr, "%s: object %zu (%s, %s): accepted, but its fit ended %s\n", tool, k,
                 r.hypotheses[f.hypothesis].class_name.c_str(), models[f.model].name.c_str(),
                 std::string(cadfit::to_string(f.status)).c_str());
  }
  if (accepted == 0)
    std::fprintf(stderr, "%s: note: no object accepted (%zu planes, %zu hypotheses)\n", tool,
                 r.segmentation.planes.size(), r.hypotheses.size());
  return suspect ? 1 : 0;
}

}  // namespace cadfit_planes
