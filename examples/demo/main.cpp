// cadfit-demo [--out DIR] [--seed N]: the RGB-D pipeline on a generated table-top frame, checked
// against its ground truth. Makes 15 cup/mug and 15 bottle meshes in millimetres, renders a
// frame with several of them at random poses and scales (sensor noise, holes, mixed pixels,
// occlusion, dilated detector masks), runs object_cloud -> fit_detection with scale-ICP and with
// CPD, and prints retrieval top-1, rotation, translation and size errors per object. Writes
// DIR/report.json and DIR/demo.png; exits 1 when accuracy falls below the bars in --help.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <numbers>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "cli.hpp"
#include "json.hpp"
#include "rgbd_common.hpp"

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

namespace {

// Accuracy bars over the objects of the frame, for each method (scale-ICP and CPD; both end
// with the visible-surface refinement of fit_detection).
constexpr double bar_top1 = 1.0 / 3.0;       // share of objects whose best model is the true one
constexpr double bar_rotation_deg = 10.0;    // median rotation error
constexpr double bar_translation_m = 0.015;  // median translation error
constexpr double bar_size = 0.10;            // median relative size error

const char* usage =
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
    "  median translation error <= 1.5 cm, median size error <= 10%.\n"
    "\n"
    "options:\n"
    "  --out DIR             output folder (default demo-out)\n"
    "  --seed N              frame and library seed (default 1)\n"
    "  --objects N           objects on the table (default 3)\n"
    "  --methods LIST        sicp,cpd (default both)\n"
    "  --cloud-points N      object cloud size for scale-ICP (default 600; CPD: 100)\n"
    "  --model-points N      model samples for scale-ICP (default 800; CPD: 150)\n"
    "  --threads N           threads over starts (default: the machine's)\n"
    "  --score consistency|evidence|auto  how starts and models are scored: inlier rate x depth\n"
    "                        consistency (default), times the view evidence (silhouette x free\n"
    "                        space x visibility) with 'evidence' (as cadfit-rgbd), auto: evidence\n"
    "                        for scale-ICP only. Seeds 1-6 with evidence, scale-ICP: top-1 12/18,\n"
    "                        median size error 1.2% (consistency: 12/18, 2.1%) but seed 1 misses\n"
    "                        the size bar (10.1%); CPD with evidence: worse (its 100-point "
    "clouds)\n"
    "  --refine N            visible-surface refinement of each model's N best starts (default 3)\n"
    "  --scale-search N      view-evidence scale search from each model's N best poses (default "
    "2;\n"
    "                        not with consistency scoring)\n"
    "  --write-inputs DIR    also write the frame as cadfit-rgbd inputs: depth.png (16-bit mm),\n"
    "                        color.png, detections.txt (YOLO polygons), masks/<i>_<class>.png,\n"
    "                        names.txt, models/<class>/<name>.off, intrinsics.txt, truth.txt\n"
    "  --help                this text\n";

struct ObjectReport {
  int index = 0;
  std::string cls, truth, best;
  bool revolution = true;
  std::size_t points = 0;
  double score = 0, rotation_deg = 0, translation_m = 0, size_error = 0, seconds = 0;
  double silhouette = 0, free_space = 0, visibility = 0, margin = 0;
  bool ambiguous = false;
  std::string error;
};

double median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

double model_height(const cadfit::TriangleMeshD& m) {
  const auto box = m.bounding_box();
  return box.max().z() - box.min().z();
}

// A star-shaped outline of a mask (rays from the centroid, the farthest set pixel per ray), in
// normalised image coordinates: the YOLO segmentation polygon a detector would write.
std::vector<Eigen::Vector2d> mask_polygon(const cadfit::Mask& m, int rays = 72) {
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

void write_inputs(const fs::path& dir, const cadfit::TabletopFrame& frame,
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

}  // namespace

int main(int argc, char** argv) {
  try {
    const ex::Args args(
        argc, argv,
        {"--out", "--seed", "--objects", "--methods", "--cloud-points", "--model-points",
         "--threads", "--write-inputs", "--score", "--refine", "--scale-search"},
        {"--help"});
    if (args.has("--help")) {
      std::cout << usage;
      return 0;
    }
    if (!args.positional().empty())
      throw ex::UsageError("unexpected argument '" + args.positional()[0] + "' (see --help)");
    const fs::path out = args.text("--out", "demo-out");
    const int seed = args.integer("--seed", 1);
    const int objects = args.integer("--objects", 3);
    const int cloud_points = args.integer("--cloud-points", 600);
    const int model_points = args.integer("--model-points", 800);
    // CPD's E-step costs O(M·N) per iteration: smaller clouds keep it in the demo's budget.
    const int cpd_cloud_points = 100, cpd_model_points = 150;
    const int threads = args.integer("--threads", 0);
    if (seed < 0) throw ex::UsageError("--seed must be >= 0");
    if (objects < 1 || objects > 8) throw ex::UsageError("--objects must be in 1..8");
    if (cloud_points < 50 || model_points < 50)
      throw ex::UsageError("--cloud-points/--model-points must be >= 50");
    if (threads < 0) throw ex::UsageError("--threads must be >= 0");
    const std::string score_kind = args.text("--score", "consistency");
    if (score_kind != "auto" && score_kind != "evidence" && score_kind != "consistency")
      throw ex::UsageError("--score must be auto, evidence or consistency, got '" + score_kind +
                           "'");
    const int refine_starts = args.integer("--refine", 3);
    const int search_starts = args.integer("--scale-search", 2);
    if (refine_starts < 0 || search_starts < 0)
      throw ex::UsageError("--refine and --scale-search must be >= 0");
    std::vector<std::string> methods;
    {
      std::string list = args.text("--methods", "sicp,cpd");
      std::size_t start = 0;
      while (start <= list.size()) {
        const auto comma = list.find(',', start);
        const std::string m =
            list.substr(start, comma == std::string::npos ? std::string::npos : comma - start);
        if (m != "sicp" && m != "cpd")
          throw ex::UsageError("--methods: unknown method '" + m + "'");
        methods.push_back(m);
        if (comma == std::string::npos) break;
        start = comma + 1;
      }
    }
    if (threads > 0) cadfit::set_threads(threads);
    const auto wall0 = std::chrono::steady_clock::now();
    const std::clock_t cpu0 = std::clock();

    // The model library: 15 cups/mugs and 15 bottles, millimetres.
    std::vector<cadfit::NamedMesh> all =
        cadfit::make_cup_family(static_cast<std::uint64_t>(seed) * 7919 + 11);
    for (auto& b : cadfit::make_bottle_family(static_cast<std::uint64_t>(seed) * 7919 + 13))
      all.push_back(std::move(b));
    std::vector<cadfit::TriangleMeshD> meshes;
    for (const auto& m : all) meshes.push_back(m.mesh);
    const std::vector<std::string> classes{"cup", "bottle"};
    std::vector<std::vector<std::size_t>> library_to_all(classes.size());
    for (std::size_t i = 0; i < all.size(); ++i)
      library_to_all[all[i].category == "cup" ? 0 : 1].push_back(i);
    auto make_libraries = [&](int points) {
      cadfit::SamplingSpec spec;
      spec.target_points = static_cast<std::size_t>(points);
      std::vector<cadfit::ModelLibrary> libs(classes.size());
      for (std::size_t c = 0; c < classes.size(); ++c)
        for (const std::size_t i : library_to_all[c]) libs[c].add(all[i].name, all[i].mesh, spec);
      return libs;
    };

    // The frame.
    cadfit::TabletopOptions topt;
    topt.object_count = objects;
    const cadfit::TabletopFrame frame =
        cadfit::make_tabletop_frame(meshes, static_cast<std::uint64_t>(seed), topt);
    fs::create_directories(out);
    if (args.has("--write-inputs")) write_inputs(args.text("--write-inputs"), frame, all);
    const auto& K = frame.intrinsics;
    std::fprintf(stderr, "cadfit-demo: %zu objects, 15 + 15 models\n", frame.objects.size());

    ex::Json j;
    j.begin_object();
    j.key("seed").value(seed);
    j.key("bars").begin_object();
    j.key("top1").value(bar_top1).key("rotation_deg").value(bar_rotation_deg);
    j.key("translation_m").value(bar_translation_m).key("size").value(bar_size);
    j.end_object();
    j.key("methods").begin_object();
    bool pass = true;
    std::vector<cadfit::Image<std::uint8_t>> panels;
    const cadfit::Rgb white{255, 255, 255}, black{0, 0, 0};
    for (const auto& method : methods) {
      ex::RgbdSolverConfig sc;
      sc.method = method;
      if (method == "cpd") sc.max_iterations = 30;
      const bool cpd = method == "cpd";
      const int npoints = cpd ? cpd_cloud_points : cloud_points,
                mpoints = cpd ? cpd_model_points : model_points;
      const std::vector<cadfit::ModelLibrary> libraries = make_libraries(mpoints);
      // Stage 1 per object.
      cadfit::ObjectCloudOptions copt;
      copt.depth.depth_scale = 0.001;
      copt.target_points = static_cast<std::size_t>(npoints);
      std::vector<cadfit::ObjectCloud<double>> clouds;
      std::vector<cadfit::Mask> masks;
      for (const auto& o : frame.objects) {
        clouds.push_back(cadfit::object_cloud(frame.depth_mm, o.detection, K, copt));
        masks.push_back(o.detection);
      }
      cadfit::FitOptions fopt;
      fopt.multi_start.threads = threads;
      fopt.refine_starts = refine_starts;
      fopt.scale_search_starts = search_starts;
      std::vector<ObjectReport> rows;
      std::vector<cadfit::PlacedModel> placed;
      const auto m0 = std::chrono::steady_clock::now();
      const std::clock_t c0 = std::clock();
      for (std::size_t i = 0; i < frame.objects.size(); ++i) {
        const auto& o = frame.objects[i];
        const auto& truth = all[o.model_index];
        ObjectReport r;
        r.index = static_cast<int>(i);
        r.cls = truth.category;
        r.truth = truth.name;
        r.revolution = truth.name.rfind("mug_", 0) != 0;
        r.points = clouds[i].cloud.size();
        const std::size_t c = truth.category == "cup" ? 0 : 1;
        const auto t0 = std::chrono::steady_clock::now();
        if (clouds[i].status != cadfit::Status::ok) {
          r.error = clouds[i].message;
        } else {
          fopt.progress = [&](std::size_t done, std::size_t total, const cadfit::ModelFit& f) {
            std::fprintf(stderr, "\r  %s object %zu (%s): model %zu/%zu %-10s score %.3f   ",
                         method.c_str(), i, truth.category.c_str(), done, total, f.model.c_str(),
                         f.score);
          };
          // The other objects' detections are known occluders of this one.
          const cadfit::Mask occluders = cadfit::other_detections(masks, i);
          fopt.rescore = ex::depth_rescore(frame.depth_mm, o.detection, K, 0.001, occluders);
          if (score_kind == "evidence" || (score_kind == "auto" && !cpd))
            fopt.evidence = ex::view_evidence_of(frame.depth_mm, o.detection, K, 0.001, occluders);
          const cadfit::DetectionFit fit = ex::fit_with(sc, clouds[i].cloud, libraries[c], fopt);
          const auto& best = fit.best();
          const std::size_t best_all = library_to_all[c][best.model_index];
          r.best = all[best_all].name;
          r.score = best.score;
          r.silhouette = best.silhouette;
          r.free_space = best.free_space;
          r.visibility = best.visibility;
          r.margin = fit.margin;
          r.ambiguous = fit.ambiguous;
          // A cup found for a mug (handle hidden) has no defined turn about its axis either.
          r.revolution = r.revolution || r.best.rfind("mug_", 0) != 0;
          const Eigen::Matrix3d& Rt = o.T_camera_model.rotation;
          const Eigen::Matrix3d& Re = best.T_camera_model.rotation;
          if (r.revolution) {
            const double d = std::clamp((Rt.col(2)).dot(Re.col(2)), -1.0, 1.0);
            r.rotation_deg = std::acos(d) * 180 / std::numbers::pi;
          } else {
            r.rotation_deg = cadfit::rotation_distance(Rt, Re) * 180 / std::numbers::pi;
          }
          r.translation_m = (o.T_camera_model.translation - best.T_camera_model.translation).norm();
          const double h_true = o.T_camera_model.scale * model_height(truth.mesh);
          const double h_est = best.T_camera_model.scale * model_height(all[best_all].mesh);
          r.size_error = std::abs(h_est - h_true) / h_true;
          char label[96];
          std::snprintf(label, sizeof label, "%s s=%.2f x=%.3g%s", r.best.c_str(), best.score,
                        best.scale(), fit.ambiguous ? " AMBIGUOUS" : "");
          placed.push_back({&all[best_all].mesh, best.T_camera_model, ex::palette(i), label});
        }
        r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::fprintf(stderr, "\r%-90s\r", "");
        rows.push_back(r);
      }
      const double method_wall =
          std::chrono::duration<double>(std::chrono::steady_clock::now() - m0).count();
      const double method_cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;

      // The table.
      std::printf(
          "\n%s (24 starts x 15 models per object, clouds of ~%d points, models of ~%d; %.1f s "
          "wall, %.1f s CPU)\n",
          method.c_str(), npoints, mpoints, method_wall, method_cpu);
      std::printf("%-3s %-7s %-10s %-10s %5s %6s %9s %8s %7s %6s %7s\n", "#", "class", "truth",
                  "best", "top1", "pts", "rot[deg]", "trans[mm]", "size[%]", "time[s]", "margin");
      std::vector<double> rot, trans, size;
      int top1 = 0;
      for (const auto& r : rows) {
        if (!r.error.empty()) {
          std::printf("%-3d %-7s %-10s error: %s\n", r.index, r.cls.c_str(), r.truth.c_str(),
                      r.error.c_str());
          rot.push_back(180), trans.push_back(1), size.push_back(1);
          continue;
        }
        const bool ok = r.best == r.truth;
        top1 += ok;
        rot.push_back(r.rotation_deg), trans.push_back(r.translation_m),
            size.push_back(r.size_error);
        std::printf("%-3d %-7s %-10s %-10s %5s %6zu %8.2f%s %9.1f %7.1f %6.2f %6.3f%s\n", r.index,
                    r.cls.c_str(), r.truth.c_str(), r.best.c_str(), ok ? "yes" : "no", r.points,
                    r.rotation_deg, r.revolution ? "a" : " ", 1000 * r.translation_m,
                    100 * r.size_error, r.seconds, r.margin, r.ambiguous ? "?" : " ");
      }
      const double top1_rate = rows.empty() ? 0.0 : double(top1) / double(rows.size());
      const double mr = median(rot), mt = median(trans), msz = median(size);
      const bool ok = top1_rate >= bar_top1 - 1e-9 && mr <= bar_rotation_deg &&
                      mt <= bar_translation_m && msz <= bar_size;
      pass = pass && ok;
      std::printf(
          "summary: top-1 %d/%zu (bar >= %.0f%%), median rotation %.2f deg (bar <= %.0f), median "
          "translation "
          "%.1f mm (bar <= %.0f), median size error %.1f%% (bar <= %.0f%%): %s\n",
          top1, rows.size(), 100 * bar_top1, mr, bar_rotation_deg, 1000 * mt,
          1000 * bar_translation_m, 100 * msz, 100 * bar_size, ok ? "PASS" : "FAIL");
      std::printf(
          "(a: up-axis angle, body of revolution; ?: ambiguous, the best two models within "
          "the margin)\n");

      j.key(method).begin_object();
      j.key("objects").begin_array();
      for (const auto& r : rows) {
        j.begin_object();
        j.key("index").value(r.index).key("class").value(r.cls).key("truth").value(r.truth);
        j.key("points").value(r.points);
        if (!r.error.empty()) {
          j.key("error").value(r.error);
        } else {
          j.key("best_model")
              .value(r.best)
              .key("top1")
              .value(r.best == r.truth)
              .key("score")
              .value(r.score);
          j.key("silhouette").value(r.silhouette).key("free_space").value(r.free_space);
          j.key("visibility").value(r.visibility).key("margin").value(r.margin);
          j.key("ambiguous").value(r.ambiguous);
          j.key("rotation_error_deg")
              .value(r.rotation_deg)
              .key("rotation_error_kind")
              .value(r.revolution ? "up_axis" : "full");
          j.key("translation_error_m").value(r.translation_m).key("size_error").value(r.size_error);
        }
        j.key("seconds").value(r.seconds);
        j.end_object();
      }
      j.end_array();
      j.key("top1_rate").value(top1_rate).key("median_rotation_error_deg").value(mr);
      j.key("median_translation_error_m").value(mt).key("median_size_error").value(msz);
      j.key("seconds")
          .value(method_wall)
          .key("cpu_seconds")
          .value(method_cpu)
          .key("pass")
          .value(ok);
      j.end_object();

      cadfit::Image<std::uint8_t> panel = frame.color;
      cadfit::draw_models(panel, K, placed);
      cadfit::draw_text(panel, 4, 4, method + ": result (model score scale)", white, 1, &black);
      panels.push_back(std::move(panel));
    }
    {  // The truth beside the results, as the last panel.
      std::vector<cadfit::PlacedModel> truth;
      for (std::size_t i = 0; i < frame.objects.size(); ++i) {
        const auto& o = frame.objects[i];
        char label[96];
        std::snprintf(label, sizeof label, "%s x=%.3g", all[o.model_index].name.c_str(),
                      o.T_camera_model.scale);
        truth.push_back({&all[o.model_index].mesh, o.T_camera_model, ex::palette(i), label});
      }
      cadfit::Image<std::uint8_t> panel = frame.color;
      cadfit::draw_models(panel, K, truth);
      cadfit::draw_text(panel, 4, 4, "truth (model scale)", white, 1, &black);
      panels.push_back(std::move(panel));
    }
    j.end_object();
    j.key("pass").value(pass);
    j.end_object();
    std::ofstream(out / "report.json") << j.str() << "\n";

    // The picture: one panel per method, then the truth, side by side, each titled.
    cadfit::Image<std::uint8_t> picture(
        K.width * static_cast<int>(std::max<std::size_t>(panels.size(), 1)), K.height, 3, 0);
    for (std::size_t p = 0; p < panels.size(); ++p)
      for (int y = 0; y < K.height; ++y)
        for (int x = 0; x < K.width; ++x)
          for (int c = 0; c < 3; ++c)
            picture(static_cast<int>(p) * K.width + x, y, c) = panels[p](x, y, c);
    cadfit::write_png((out / "demo.png").string(), picture);
    const double wall =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    const double cpu = double(std::clock() - cpu0) / CLOCKS_PER_SEC;
    std::printf("\nwrote %s and %s (%.1f s wall, %.1f s CPU): %s\n",
                (out / "report.json").string().c_str(), (out / "demo.png").string().c_str(), wall,
                cpu, pass ? "PASS" : "FAIL");
    return pass ? 0 : 1;
  } catch (const ex::UsageError& e) {
    std::cerr << "cadfit-demo: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "cadfit-demo: " << e.what() << "\n";
    return 2;
  }
}
