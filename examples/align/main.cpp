// cadfit-align SOURCE TARGET [options]: aligns SOURCE onto TARGET with any cadfit solver and
// prints one JSON object: {"method", "transform" (4x4 rows, source -> target), "scale",
// "fitness", "rmse", "iterations", "converged", "seconds", ...}; with a multi-start --init, also
// "starts" ranked best first (the top-level fields are the best start's).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>
#include <string>
#include <vector>

#include <cadfit/io/io.hpp>
#include <cadfit/mesh/sample.hpp>

#include "cli.hpp"
#include "inputs.hpp"
#include "json.hpp"
#include "methods.hpp"
#include "solve.hpp"

namespace ex = cadfit_examples;

namespace {

const char* usage =
    "usage: cadfit-align SOURCE TARGET [options]\n"
    "Aligns SOURCE onto TARGET (any of .ply .pcd .off .obj .stl .xyz .csv .vtk) and prints JSON.\n"
    "options:\n";

const char* own_flags =
    "  --coarse-points N       multi-start ICP: every start on N source points (a stride\n"
    "                          subsample), the best 3 again on all (default 2000; 0: all)\n"
    "  --output aligned.ply    write the aligned source\n"
    "  --help                  this text\n";

/// Every k-th column, k chosen so that at most `n` remain (all of them when n is 0 or enough).
Eigen::Matrix3Xd stride_subsample(const Eigen::Matrix3Xd& points, long n) {
  if (n <= 0 || points.cols() <= n) return points;
  const Eigen::Index step = (points.cols() + n - 1) / n;
  Eigen::Matrix3Xd out(3, (points.cols() + step - 1) / step);
  for (Eigen::Index i = 0; i < out.cols(); ++i) out.col(i) = points.col(i * step);
  return out;
}

int run(const ex::MethodConfig& config, const cadfit::CloudD& source, const cadfit::CloudD& target,
        const std::string& output, long coarse_points) {
  const auto t0 = std::chrono::steady_clock::now();
  cadfit::MultiStartOptions ms = ex::multi_start_options(config);
  ms.score_epsilon =
      config.score_epsilon > 0.0 ? config.score_epsilon : 2.0 * cadfit::scan_spacing(source.points);
  const bool multi = config.init != "identity";
  Eigen::Matrix3Xd moved;
  Eigen::Matrix3Xd* want_moved = output.empty() ? nullptr : &moved;
  // ICP methods in two phases. The correspondence gate is --max-distance when given; otherwise
  // it is derived from the data: every start ungated (the wide basin), then the best 3 fits
  // again with the gate at 10 x the target's point spacing (target units), so that a partial
  // overlap no longer pulls the fit and `fitness` means the share within the gate. With several
  // starts, the first phase runs on at most --coarse-points source points and the second on all.
  const bool icp =
      config.method == "icp" || config.method == "icp-plane" || config.method == "sicp";
  const bool derive_gate = icp && !std::isfinite(config.max_distance);
  const bool coarse = icp && multi && coarse_points > 0 && source.points.cols() > coarse_points;
  double gate = config.max_distance;
  std::string gate_rule = icp ? "--max-distance" : "none (CPD has no gate)";
  const bool refine_phase = derive_gate || coarse;
  if (derive_gate) gate_rule = "10 x target point spacing, refining the best 3 ungated starts";
  std::vector<cadfit::Start> first_phase;
  const Eigen::Matrix3Xd coarse_source =
      coarse ? stride_subsample(source.points, coarse_points) : Eigen::Matrix3Xd();
  ex::Refinement refine;
  refine.coarse_source = coarse ? &coarse_source : nullptr;
  refine.gate = gate;
  refine.gate_per_spacing = derive_gate ? 10.0 : 0.0;  // from the target's kd-tree, built once
  refine.first_phase = &first_phase;
  cadfit::MultiStartResult fits = ex::align_multi_start(
      config, source.points, target.points, ms, want_moved, refine_phase ? &refine : nullptr);
  if (refine_phase)
    gate = refine.gate;
  else
    first_phase = fits.starts;
  const auto& best = fits.best();
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (!output.empty()) cadfit::write_cloud(output, cadfit::CloudD(moved));
  ex::Json j;
  j.begin_object();
  j.key("method").value(config.method);
  j.key("transform").matrix(best.result.transform.matrix());
  j.key("scale").value(best.result.transform.scale);
  j.key("fitness").value(best.result.fitness);
  j.key("rmse").value(best.result.rmse);
  j.key("iterations").value(best.result.iterations);
  j.key("converged").value(best.result.converged);
  j.key("status").value(cadfit::to_string(best.result.status));
  const bool scaled = config.method == "sicp" || (config.method == "cpd-rigid" && !config.no_scale);
  const auto [scale_lo, scale_hi] =
      scaled ? ex::scale_window_of(fits, config.scale_min, config.scale_max) : std::pair{0.0, 0.0};
  const ex::FitVerdict verdict =
      ex::judge_result("best fit", best.result, best.score, scale_lo, scale_hi);
  j.key("message").value(verdict.message);
  j.key("score").value(best.score);
  j.key("score_epsilon").value(ms.score_epsilon);
  j.key("max_distance").value(gate);
  j.key("max_distance_rule").value(gate_rule);
  j.key("coarse_points").value(static_cast<long>(coarse_source.cols()));
  j.key("scale_window")
      .begin_array()
      .value(fits.scale_bounds.lo)
      .value(fits.scale_bounds.hi)
      .end_array();
  j.key("source_points").value(source.size());
  j.key("target_points").value(target.size());
  j.key("seconds").value(seconds);
  if (multi) {
    j.key("starts").begin_array();
    for (const auto& s : first_phase) {
      j.begin_object();
      j.key("rotation_index").value(s.rotation_index);
      j.key("score").value(s.score);
      j.key("transform").matrix(s.result.transform.matrix());
      j.key("scale").value(s.result.transform.scale);
      j.key("rmse").value(s.result.rmse);
      j.end_object();
    }
    j.end_array();
  }
  j.end_object();
  std::cout << j.str() << "\n";
  return ex::report_verdict("cadfit-align", verdict);
}

}  // namespace

int main(int argc, char** argv) {
  try {
    std::set<std::string> value_flags{"--output", "--coarse-points"};
    for (const auto& f : ex::method_value_flags()) value_flags.insert(f);
    const ex::Args args(argc, argv, value_flags, {"--help", "--no-scale", "--anderson"});
    if (args.has("--help")) {
      std::cout << usage << ex::method_flags_help() << own_flags;
      return 0;
    }
    if (args.positional().size() != 2)
      throw ex::UsageError("expected SOURCE and TARGET (see --help)");
    const ex::MethodConfig config = ex::parse_method(args);
    const int coarse_points = args.integer("--coarse-points", 2000);
    if (coarse_points < 0 || (coarse_points > 0 && coarse_points < 100))
      throw ex::UsageError("--coarse-points must be 0 (off) or at least 100");
    if (config.threads > 0) cadfit::set_threads(config.threads);
    const auto source = ex::read_input_cloud("cadfit-align", args.positional()[0], "source");
    const auto target = ex::read_input_cloud("cadfit-align", args.positional()[1], "target");
    return run(config, source, target, args.text("--output"), coarse_points);
  } catch (const ex::UsageError& e) {
    std::cerr << "cadfit-align: " << e.what() << "\n";
    return 2;
  } catch (const cadfit::Error& e) {
    std::cerr << "cadfit-align: " << e.what() << "\n";
    return 2;
  } catch (const std::exception& e) {
    std::cerr << "cadfit-align: " << e.what() << "\n";
    return 2;
  }
}
