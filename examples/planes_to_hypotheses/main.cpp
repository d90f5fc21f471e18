// cadfit-planes SCAN MODEL_DIR [options]: the semantic-mapping pipeline of "Matching CAD Object
// Models in Semantic Mapping" on a laser scan: planes -> rule-based furniture hypotheses ->
// ICP fit of each class's CAD models -> cube-coverage check -> hybrid map.
//
// MODEL_DIR/<class>/ holds each class's meshes (.ply .off .obj .stl) in the canonical frames of
// cadfit/sim/office.hpp (z up, x along the long side, origin at the top's / seat's centre or on
// the floor for shelves). Writes JSON {"planes": [...], "hypotheses": [...], "objects": [...],
// "timing": {...}} to --json or stdout, the hybrid map (placed meshes + unexplained points) to
// --map, and a top view to --picture.
//
// --demo makes its own office (sim::make_office, three scan stations, 5 mm range noise,
// occlusion), fits the procedural models, prints an accuracy table against the ground truth and
// exits 1 when below the bars (every desk, conference table, chair and shelf found, nothing
// else accepted, yaw within 1 degree, position within 3 cm).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>
#include <numbers>
#include <string>
#include <vector>

#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/planes.hpp>
#include <cadfit/scene/level.hpp>
#include <cadfit/scene/rules.hpp>
#include <cadfit/sim/office.hpp>
#if defined(CADFIT_PLANES_PNG)
#include <cadfit/image/png.hpp>
#include <cadfit/viz/draw.hpp>

#include "label_font.hpp"
#endif

#include "cli.hpp"
#include "inputs.hpp"
#include "json.hpp"

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

namespace {

// Accuracy bars of --demo.
constexpr double bar_yaw_deg = 1.0;
constexpr double bar_position_m = 0.03;

const char* usage =
    "usage: cadfit-planes SCAN MODEL_DIR [options]\n"
    "       cadfit-planes --demo [options]\n"
    "Finds furniture in a laser scan: planes -> hypotheses -> CAD model fits -> hybrid map.\n"
    "MODEL_DIR/<class>/ holds each class's meshes (.ply .off .obj .stl), canonical frames as in\n"
    "cadfit/sim/office.hpp. Classes: those of the rules (default: desk, conference_table, chair, "
    "shelf).\n"
    "options:\n"
    "  --rules RULES.txt     class rules (text format of cadfit/scene/rules.hpp; default: office "
    "rules)\n"
    "  --up x|y|z            the scan's up axis (default z)\n"
    "  --json OUT.json       write the report there (default: stdout; --demo: no JSON unless "
    "asked)\n"
    "  --map OUT.ply         write the hybrid map: placed models + unexplained scan points\n"
    "  --picture OUT.png     write a top view: scan grey, accepted models in colour, every object\n"
    "                        labelled (index, class, model, coverage), a legend\n"
    "  --spacing M           model sampling grid spacing in metres (default 0.02)\n"
    "  --accept C            coverage threshold for accepting a fit (default 0.35)\n"
    "  --full-dof            fit full 6-DoF ICP instead of yaw + translation\n"
    "  --model-to-scan       move the model onto the scan (trimmed) instead of the scan onto the "
    "model\n"
    "models as users have them (defaults: canonical z-up, front -y, metres, origin kept; a\n"
    "cadfit-models.txt in any folder of MODEL_DIR overrides per folder or file, see\n"
    "cadfit/mesh/prepare.hpp; Sweet Home 3D: --model-up y --model-front z --model-unit cm\n"
    "--model-origin surface):\n"
    "  --model-up AXIS       the files' up axis: x, y, z, -x, -y, -z\n"
    "  --model-front AXIS    the axis the models' fronts face (chairs: away from the back)\n"
    "  --model-unit U        m, cm, mm, in, ft or metres per unit\n"
    "  --model-origin O      keep | surface (top / seat centre, found) | floor\n"
    "  --model-manifest F    a manifest outside MODEL_DIR (paths relative to MODEL_DIR)\n"
    "sensor (RGB-D frames):\n"
    "  --range-noise K       depth noise sigma = K*r^2 (Kinect v1: 0.0015); default 0 (laser)\n"
    "  --sensor X,Y,Z        sensor position in the scan frame (default 0,0,0); with it (or\n"
    "                        --level) fits are refined on the model parts the sensor should\n"
    "                        see and penalised for parts in space it saw as free\n"
    "  --no-free-space       do not use the sensor's free space\n"
    "  --level               turn the scan z-up with the floor at z=0 first (camera frame: y\n"
    "                        down); outputs are in the levelled frame\n"
    "  --threads N           OpenMP threads (default: all; at most 4x the hardware threads)\n"
    "  --demo                simulated office with ground truth; exits 1 below the bars\n"
    "                        (all furniture found, yaw within 1 deg, position within 3 cm)\n"
    "  --write-inputs DIR    with --demo: also write DIR/scan.ply and "
    "DIR/models/<class>/<class>.ply\n"
    "  --help, -h            this text\n";

double yaw_deg(const Eigen::Matrix3d& R) {
  return std::atan2(R(1, 0), R(0, 0)) * 180.0 / std::numbers::pi;
}

double angle_diff_deg(double a, double b, double period) {
  double d = std::fmod(std::abs(a - b), period);
  return std::min(d, period - d);
}

cadfit::Axis parse_up(const std::string& s) {
  if (s == "x") return cadfit::Axis::x;
  if (s == "y") return cadfit::Axis::y;
  if (s == "z") return cadfit::Axis::z;
  throw ex::UsageError("--up: '" + s + "' is not x, y or z");
}

/// The class a plane was given by the hypotheses (anchor, seed or support), or "none".
std::vector<std::string> plane_labels(const cadfit::PlanesPipelineResult& r) {
  std::vector<std::string> label(r.segmentation.planes.size(), "none");
  for (const auto& h : r.hypotheses) {
    label[h.anchor_plane] = h.class_name;
    label[h.seed_plane] = h.class_name;
    for (const auto j : h.support_planes) label[j] = h.class_name;
  }
  return label;
}

std::string report_json(const cadfit::PlanesPipelineResult& r,
                        const std::vector<cadfit::FurnitureModel>& models, std::size_t points,
                        double seconds_models) {
  ex::Json j;
  j.begin_object();
  j.key("points").value(points);
  const auto labels = plane_labels(r);
  j.key("planes").begin_array();
  for (std::size_t i = 0; i < r.segmentation.planes.size(); ++i) {
    const cadfit::Plane& p = r.segmentation.planes[i];
    j.begin_object();
    j.key("normal").vector(p.normal);
    j.key("centroid").vector(p.centroid);
    j.key("area").value(p.area);
    j.key("height").value(p.height);
    j.key("label").value(labels[i]);
    j.key("orientation").value(cadfit::to_string(p.orientation));
    j.key("inliers").value(p.inliers.size());
    j.key("extents").vector(p.rectangle.extents);
    j.key("ground").value(r.segmentation.ground && *r.segmentation.ground == i);
    j.end_object();
  }
  j.end_array();
  j.key("hypotheses").begin_array();
  for (const auto& h : r.hypotheses) {
    j.begin_object();
    j.key("class").value(h.class_name);
    j.key("anchor_plane").value(h.anchor_plane);
    j.key("initial_poses").value(h.initial_poses.size());
    j.key("initial_yaw_deg").value(yaw_deg(h.initial_poses.front().rotation));
    j.key("initial_position").vector(h.initial_poses.front().translation);
    j.end_object();
  }
  j.end_array();
  j.key("objects").begin_array();
  for (std::size_t k = 0; k < r.fits.size(); ++k) {
    const cadfit::FurnitureFit& f = r.fits[k];
    j.begin_object();
    j.key("class").value(r.hypotheses[f.hypothesis].class_name);
    j.key("model").value(models[f.model].name);
    j.key("transform").matrix(f.T_scene_model.matrix());
    j.key("rmse").value(f.rmse);
    j.key("coverage").value(f.coverage.coverage);
    j.key("accepted").value(f.accepted);
    j.key("score").value(f.score());
    j.key("yaw_deg").value(yaw_deg(f.T_scene_model.rotation));
    j.key("position").vector(f.T_scene_model.translation);
    j.key("hypothesis").value(f.hypothesis);
    j.key("candidate").value(f.candidate);
    j.key("iterations").value(f.iterations);
    j.key("status").value(cadfit::to_string(f.status));
    j.key("crop_points").value(f.crop_points);
    j.key("explained_points").value(r.map.explained[k]);
    j.key("message").value(f.message);
    j.end_object();
  }
  j.end_array();
  j.key("residual_points").value(r.map.residual.size());
  j.key("timing").begin_object();
  j.key("models_s").value(seconds_models);
  j.key("planes_s").value(r.seconds_planes);
  j.key("hypotheses_s").value(r.seconds_hypotheses);
  j.key("fits_s").value(r.seconds_fits);
  j.key("map_s").value(r.seconds_map);
  j.end_object();
  j.end_object();
  return j.str() + "\n";
}

void write_text(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  if (!out) throw cadfit::Error(cadfit::Status::io_error, "cannot write " + path);
}

#if defined(CADFIT_PLANES_PNG)
/// Top view: the scan in grey, every accepted model's samples in its class colour.
void write_picture(const std::string& path, const Eigen::Matrix3Xd& scan,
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
  // Every object labelled at its origin: "k class model coverage", rejected ones in grey.
  const int scale = w >= 600 ? 2 : 1;
  for (std::size_t k = 0; k < r.fits.size(); ++k) {
    const cadfit::FurnitureFit& f = r.fits[k];
    const auto [x, y] = to_px(f.T_scene_model.translation);
    char text[160];
    std::snprintf(text, sizeof text, "%zu %s %s %.2f%s", k, models[f.model].class_name.c_str(),
                  models[f.model].name.c_str(), f.coverage.coverage, f.accepted ? "" : " (rej)");
    const cadfit::Rgb c = f.accepted ? colour_of(models[f.model].class_name) : rejected;
    cadfit::draw_dot(im, x, y, c, 2 * scale);
    ex::draw_text(im, x + 4 * scale, y - 3 * scale, text, f.accepted ? ink : rejected, scale);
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

struct Outputs {
  std::string json, map, picture;
};

void write_outputs(const Outputs& out, const Eigen::Matrix3Xd& scan,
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
int run_demo(const cadfit::PlanesPipelineOptions& options, double spacing, const Outputs& out,
             const std::string& write_inputs) {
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
                report_json(r, models, scan.cloud.size(), seconds_models));
  std::printf("wrote %s%s%s%s\n", o.map.c_str(), o.picture.empty() ? "" : ", ", o.picture.c_str(),
              o.json.empty() ? "" : (", " + o.json).c_str());
  return ok ? 0 : 1;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    const ex::Args args(
        argc, argv,
        {"--rules", "--up", "--json", "--map", "--picture", "--spacing", "--accept", "--threads",
         "--write-inputs", "--model-up", "--model-front", "--model-unit", "--model-origin",
         "--model-manifest", "--range-noise", "--sensor"},
        {"--help", "--demo", "--full-dof", "--model-to-scan", "--level", "--no-free-space"});
    if (args.has("--help")) {
      std::cout << usage;
      return 0;
    }
    const bool demo = args.has("--demo");
    if (demo ? !args.positional().empty() : args.positional().size() != 2)
      throw ex::UsageError(demo ? "--demo takes no SCAN or MODEL_DIR"
                                : "expected SCAN and MODEL_DIR (see --help)");
    if (!demo && args.has("--write-inputs")) throw ex::UsageError("--write-inputs needs --demo");
    const int threads = args.integer("--threads", 0);
    if (threads < 0) throw ex::UsageError("--threads: must be positive");
    if (threads > 0) cadfit::set_threads(threads);
    const double spacing = args.number("--spacing", 0.02);
    if (!(spacing > 0.0)) throw ex::UsageError("--spacing: must be positive");
    cadfit::PlanesPipelineOptions options;
    options.planes.up = parse_up(args.text("--up", "z"));
    options.fit.coverage.accept_threshold =
        args.number("--accept", options.fit.coverage.accept_threshold);
    if (!(options.fit.coverage.accept_threshold >= 0.0 &&
          options.fit.coverage.accept_threshold <= 1.0))
      throw ex::UsageError("--accept: must lie in [0, 1]");
    if (args.has("--full-dof")) options.fit.dof = cadfit::FitDof::full;
    if (args.has("--model-to-scan")) options.fit.direction = cadfit::FitDirection::model_to_scan;
    if (args.has("--no-free-space")) options.free_space = false;
    cadfit::ModelConvention convention;
    try {
      if (args.has("--model-up"))
        convention.up = cadfit::parse_signed_axis(args.text("--model-up"), "--model-up");
      if (args.has("--model-front"))
        convention.front = cadfit::parse_signed_axis(args.text("--model-front"), "--model-front");
      if (args.has("--model-unit"))
        convention.metres_per_unit = cadfit::parse_unit(args.text("--model-unit"), "--model-unit");
      if (args.has("--model-origin"))
        convention.origin =
            cadfit::parse_model_origin(args.text("--model-origin"), "--model-origin");
    } catch (const cadfit::Error& e) {
      throw ex::UsageError(e.what());
    }
    options.planes.range_noise_per_m2 = args.number("--range-noise", 0.0);
    if (!(options.planes.range_noise_per_m2 >= 0.0))
      throw ex::UsageError("--range-noise: must be non-negative");
    if (args.has("--sensor")) {
      Eigen::Vector3d c;
      const std::string t = args.text("--sensor");
      if (std::sscanf(t.c_str(), "%lf,%lf,%lf", &c.x(), &c.y(), &c.z()) != 3 || !c.allFinite())
        throw ex::UsageError("--sensor: '" + t + "' is not X,Y,Z");
      options.planes.sensor = c;
    }
    Outputs out{args.text("--json"), args.text("--map"), args.text("--picture")};
#if !defined(CADFIT_PLANES_PNG)
    if (!out.picture.empty()) throw ex::UsageError("--picture: built without libpng");
#endif
    const cadfit::RuleSet rules =
        args.has("--rules") ? cadfit::load_rules(args.text("--rules")) : cadfit::default_rules();
    if (rules.classes.empty())
      throw ex::UsageError("--rules: " + args.text("--rules") + " holds no class rule");
    if (demo) {
      if (args.has("--rules"))
        throw ex::UsageError("--demo uses the default office rules; drop --rules");
      return run_demo(options, spacing, out, args.text("--write-inputs"));
    }
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<cadfit::FurnitureModel> models = cadfit::load_furniture_models(
        args.positional()[1], spacing, convention, args.text("--model-manifest"));
    const double seconds_models =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    cadfit::CloudD scan = ex::read_input_cloud("cadfit-planes", args.positional()[0], "scan");
    if (scan.empty())
      throw cadfit::Error(cadfit::Status::empty_input,
                          "scan " + args.positional()[0] + " holds no points");
    if (args.has("--level")) {
      if (options.planes.up != cadfit::Axis::z)
        throw ex::UsageError("--level makes z up; drop --up");
      cadfit::LevelOptions lo;
      lo.planes.range_noise_per_m2 = options.planes.range_noise_per_m2;
      lo.planes.sensor = options.planes.sensor;
      const cadfit::LevelResult level = cadfit::level_scan(scan.points, lo);
      scan.points =
          (level.T_level_scan.rotation * scan.points).colwise() + level.T_level_scan.translation;
      options.planes.sensor =
          level.T_level_scan * options.planes.sensor.value_or(Eigen::Vector3d::Zero());
    }
    const cadfit::PlanesPipelineResult r =
        cadfit::run_planes_pipeline(scan.points, models, rules, options);
    const std::string json = report_json(r, models, scan.size(), seconds_models);
    write_outputs(out, scan.points, r, models, options.planes.up, json);
    if (out.json.empty()) std::cout << json;
    // No silent failure: an accepted object whose fit did not end `ok` is reported (exit 1).
    int suspect = 0, accepted = 0;
    for (std::size_t k = 0; k < r.fits.size(); ++k) {
      const cadfit::FurnitureFit& f = r.fits[k];
      if (!f.accepted) continue;
      ++accepted;
      if (f.status == cadfit::Status::ok) continue;
      ++suspect;
      std::fprintf(stderr, "cadfit-planes: object %zu (%s, %s): accepted, but its fit ended %s\n",
                   k, r.hypotheses[f.hypothesis].class_name.c_str(), models[f.model].name.c_str(),
                   std::string(cadfit::to_string(f.status)).c_str());
    }
    if (accepted == 0)
      std::fprintf(stderr, "cadfit-planes: note: no object accepted (%zu planes, %zu hypotheses)\n",
                   r.segmentation.planes.size(), r.hypotheses.size());
    return suspect ? 1 : 0;
  } catch (const ex::UsageError& e) {
    std::cerr << "cadfit-planes: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "cadfit-planes: " << e.what() << "\n";
    return 2;
  }
}
