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
//
// Stages (stages.hpp, pipeline/planes.hpp): flags -> models -> scan (levelled) -> planes
// (extract_planes) -> hypotheses (make_hypotheses) -> fits (fit_stage) -> hybrid map
// (make_hybrid_map) -> report, map, picture -> the accepted objects judged.
#include <chrono>
#include <cstdio>
#include <iostream>
#include <string>

#include "app.hpp"
#include "stages.hpp"

namespace ex = cadfit_examples;
namespace pl = cadfit_planes;

namespace {

const char* summary =
    "usage: cadfit-planes SCAN MODEL_DIR [options]\n"
    "       cadfit-planes --demo [options]\n"
    "Finds furniture in a laser scan: planes -> hypotheses -> CAD model fits -> hybrid map.\n"
    "MODEL_DIR/<class>/ holds each class's meshes (.ply .off .obj .stl), canonical frames as in\n"
    "cadfit/sim/office.hpp. Classes: those of the rules (default: desk, conference_table, chair, "
    "shelf).\n"
    "Models as users have them: defaults canonical z-up, front -y, metres, origin kept; a\n"
    "cadfit-models.txt in any folder of MODEL_DIR overrides per folder or file, see\n"
    "cadfit/mesh/prepare.hpp; Sweet Home 3D: --model-up y --model-front z --model-unit cm\n"
    "--model-origin surface.";

/// A flag value read by one of the library's parsers (which throw `cadfit::Error` naming it).
template <class T, class Parse>
auto library_parser(Parse parse) {
  return [parse](const std::string& flag, const std::string& text) -> T {
    try {
      return parse(text, flag);
    } catch (const cadfit::Error& e) {
      throw ex::UsageError(e.what());
    }
  };
}

/// The model-convention and sensor flags.
void declare_model_and_sensor_flags(ex::CommandLine& cl, pl::Config& c) {
  cl.option("--model-up", c.convention.up, "AXIS", "the files' up axis: x, y, z, -x, -y, -z",
            library_parser<cadfit::SignedAxis>([](const std::string& s, const std::string& f) {
              return cadfit::parse_signed_axis(s, f);
            }));
  cl.option("--model-front", c.convention.front, "AXIS",
            "the axis the models' fronts face (chairs: away from the back)",
            library_parser<cadfit::SignedAxis>([](const std::string& s, const std::string& f) {
              return cadfit::parse_signed_axis(s, f);
            }));
  cl.option("--model-unit", c.convention.metres_per_unit, "U",
            "m, cm, mm, in, ft or metres per unit",
            library_parser<double>([](const std::string& s, const std::string& f) {
              return cadfit::parse_unit(s, f);
            }));
  cl.option("--model-origin", c.convention.origin, "O",
            "keep | surface (top / seat centre, found) | floor",
            library_parser<cadfit::ModelOrigin>([](const std::string& s, const std::string& f) {
              return cadfit::parse_model_origin(s, f);
            }));
  cl.option("--model-manifest", c.model_manifest, "F",
            "a manifest outside MODEL_DIR (paths relative to MODEL_DIR)");
  cl.option("--range-noise", c.options.planes.range_noise_per_m2, "K",
            "depth noise sigma = K*r^2 (Kinect v1: 0.0015); default 0 (laser)")
      .require([](double k) { return k >= 0.0; }, "--range-noise: must be non-negative");
  cl.option(
      "--sensor", c.options.planes.sensor, "X,Y,Z",
      "sensor position in the scan frame (laser scans: give it, e.g. --sensor 0,0,0; with "
      "--level it defaults to the camera, 0,0,0 before levelling); with it fits are "
      "refined on the model parts the sensor should see and penalised for parts in space "
      "it saw as free",
      [](const std::string&, const std::string& t) -> std::optional<Eigen::Vector3d> {
        Eigen::Vector3d p;
        if (std::sscanf(t.c_str(), "%lf,%lf,%lf", &p.x(), &p.y(), &p.z()) != 3 || !p.allFinite())
          throw ex::UsageError("--sensor: '" + t + "' is not X,Y,Z");
        return p;
      });
}

/// Flags into a `Config`; false when --help was printed.
bool parse_flags(int argc, char** argv, pl::Config& c) {
  ex::CommandLine cl(pl::tool, summary);
  cl.positional("SCAN", c.scan, "the laser scan (any cloud format)");
  cl.positional("MODEL_DIR", c.model_dir, "MODEL_DIR/<class>/ holds that class's meshes");
  cl.optional_positionals();
  cl.option("--rules", c.rules, "RULES.txt",
            "class rules (text format of cadfit/scene/rules.hpp; default: office rules)");
  cl.option("--up", c.options.planes.up, "x|y|z", "the scan's up axis (default z)",
            [](const std::string&, const std::string& s) {
              if (s == "x") return cadfit::Axis::x;
              if (s == "y") return cadfit::Axis::y;
              if (s == "z") return cadfit::Axis::z;
              throw ex::UsageError("--up: '" + s + "' is not x, y or z");
            });
  cl.option("--json", c.out.json, "OUT.json",
            "write the report there (default: stdout; --demo: no JSON unless asked)");
  cl.option("--map", c.out.map, "OUT.ply",
            "write the hybrid map: placed models + unexplained scan points");
  cl.option("--picture", c.out.picture, "OUT.png",
            "write a top view: scan grey, accepted models in colour, every object labelled "
            "(index, class, model, coverage), a legend");
  cl.option("--spacing", c.spacing, "M", "model sampling grid spacing in metres (default 0.02)")
      .require([](double s) { return s > 0.0; }, "--spacing: must be positive");
  cl.option("--accept", c.options.fit.coverage.accept_threshold, "C",
            "coverage threshold for accepting a fit (default 0.35)")
      .require([](double a) { return a >= 0.0 && a <= 1.0; }, "--accept: must lie in [0, 1]");
  bool full_dof = false, model_to_scan = false, no_free_space = false, no_snap = false;
  int room_walls = 1;
  cl.option("--room-walls", room_walls, "N",
            "wall directions (largest walls first, distinct modulo 90 deg) a table's pose may be "
            "squared to (default 1; 0: none)")
      .require([](int n) { return n >= 0 && n <= 8; }, "--room-walls: must lie in [0, 8]");
  cl.flag("--no-snap", no_snap,
          "do not square tables to the room's walls (FurnitureFitOptions::snap_to_room off)");
  cl.flag("--full-dof", full_dof, "fit full 6-DoF ICP instead of yaw + translation");
  cl.flag("--model-to-scan", model_to_scan,
          "move the model onto the scan (trimmed) instead of the scan onto the model");
  declare_model_and_sensor_flags(cl, c);
  cl.flag("--no-free-space", no_free_space, "do not use the sensor's free space");
  cl.flag("--level", c.level,
          "turn the scan z-up with the floor at z=0 first (camera frame: y down); outputs are in "
          "the levelled frame");
  int threads = 0;
  cl.threads(threads);
  cl.flag("--demo", c.demo,
          "simulated office with ground truth; exits 1 below the bars (all furniture found, yaw "
          "within 1 deg, position within 3 cm)");
  cl.option("--write-inputs", c.write_inputs, "DIR",
            "with --demo: also write DIR/scan.ply and DIR/models/<class>/<class>.ply");
  cl.check([&] { return c.demo ? cl.positional_count() == 0 : true; },
           "--demo takes no SCAN or MODEL_DIR");
  cl.check([&] { return c.demo || cl.positional_count() == 2; },
           "expected SCAN and MODEL_DIR (see --help)");
  cl.check([&] { return c.demo || c.write_inputs.empty(); }, "--write-inputs needs --demo");
#if !defined(CADFIT_PLANES_PNG)
  cl.check([&] { return c.out.picture.empty(); }, "--picture: built without libpng");
#endif
  cl.check([&] { return c.demo || !c.level || c.options.planes.up == cadfit::Axis::z; },
           "--level makes z up; drop --up");
  if (!cl.parse(argc, argv)) return false;
  if (full_dof) c.options.fit.dof = cadfit::FitDof::full;
  if (model_to_scan) c.options.fit.direction = cadfit::FitDirection::model_to_scan;
  if (no_free_space) c.options.free_space = false;
  if (no_snap) c.options.fit.snap_to_room = false;
  c.options.hypotheses.room_walls = static_cast<std::size_t>(room_walls);
  if (threads > 0) cadfit::set_threads(threads);
  return true;
}

}  // namespace

int main(int argc, char** argv) {
  return ex::run_tool(pl::tool, [&] {
    pl::Config c;
    if (!parse_flags(argc, argv, c)) return 0;
    const cadfit::RuleSet rules = pl::read_rules(c);
    if (c.demo) {
      if (!c.rules.empty())
        throw ex::UsageError("--demo uses the default office rules; drop --rules");
      return pl::run_demo(c.options, c.spacing, c.out, c.write_inputs);
    }
    const auto t0 = std::chrono::steady_clock::now();
    const std::vector<cadfit::FurnitureModel> models =
        cadfit::load_furniture_models(c.model_dir, c.spacing, c.convention, c.model_manifest);
    const double seconds_models =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    const cadfit::CloudD scan = pl::read_scan(c);
    // The paper's stages: planes -> hypotheses -> fits (ICP + coverage) -> hybrid map.
    cadfit::PlanesPipelineResult r;
    r.seconds_planes =
        pl::timed([&] { r.segmentation = cadfit::extract_planes(scan.points, c.options.planes); });
    r.seconds_hypotheses = pl::timed([&] {
      r.hypotheses = cadfit::make_hypotheses(r.segmentation, rules, c.options.hypotheses);
    });
    r.seconds_fits = pl::timed([&] {
      r.fits = cadfit::fit_stage(scan.points, r.hypotheses, models, c.options, r.segmentation.up);
    });
    r.seconds_map = pl::timed([&] {
      r.map = cadfit::make_hybrid_map(scan.points, r.fits, models, c.options.explain_distance);
    });
    const std::string json =
        ex::json_text(pl::report_json(r, models, scan.size(), seconds_models)) + "\n";
    pl::write_outputs(c.out, scan.points, r, models, c.options.planes.up, json);
    if (c.out.json.empty()) std::cout << json;
    return pl::judge_objects(r, models);
  });
}
