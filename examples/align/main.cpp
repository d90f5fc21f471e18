// cadfit-align SOURCE TARGET [options]: aligns SOURCE onto TARGET with any cadfit solver and
// prints one JSON object: {"method", "transform" (4x4 rows, source -> target), "scale",
// "fitness", "rmse", "iterations", "converged", "seconds", ...}; with a multi-start --init, also
// "starts" ranked best first (the top-level fields are the best start's).
//
// Stages: flags -> read inputs -> sample (a coarse source for the first phase) -> starts (the
// rotations and the score of each) -> fit (every start, then the best 3 again, gated) -> output.
#include <chrono>
#include <cmath>
#include <string>
#include <utility>
#include <vector>

#include <cadfit/io/io.hpp>
#include <cadfit/mesh/sample.hpp>

#include "app.hpp"
#include "inputs.hpp"
#include "method_flags.hpp"
#include "solve.hpp"

namespace ex = cadfit_examples;

namespace {

constexpr const char* tool = "cadfit-align";

/// What the command line asks for.
struct Config {
  std::string source, target;  ///< SOURCE is moved onto TARGET
  ex::MethodConfig method;     ///< --method ... --threads (method_flags.hpp)
  /// --coarse-points: multi-start ICP runs every start on this many source points (0: all);
  /// 2000 keeps 24 starts cheap on any scan, and the best 3 are refined on all points.
  int coarse_points = 2000;
  std::string output;  ///< --output: where to write the aligned source ("": nowhere)
};

/// Flags into a `Config`; false when --help was printed.
bool parse_flags(int argc, char** argv, Config& c) {
  ex::CommandLine cl(tool,
                     "Aligns SOURCE onto TARGET (any of .ply .pcd .off .obj .stl .xyz .csv .vtk) "
                     "and prints JSON.");
  cl.positional("SOURCE", c.source, "the cloud (or mesh vertices) to move");
  cl.positional("TARGET", c.target, "the cloud it is aligned onto");
  ex::add_method_flags(cl, c.method);
  cl.option("--coarse-points", c.coarse_points, "N",
            "multi-start ICP: every start on N source points (a stride subsample), the best 3 "
            "again on all (default 2000; 0: all)")
      .require([](int n) { return n == 0 || n >= 100; },
               "--coarse-points must be 0 (off) or at least 100");
  cl.option("--output", c.output, "aligned.ply", "write the aligned source");
  return cl.parse(argc, argv);
}

bool is_icp(const ex::MethodConfig& m) {
  return m.method == "icp" || m.method == "icp-plane" || m.method == "sicp";
}

/// Every k-th source point, k chosen so that at most --coarse-points remain; empty (meaning the
/// whole source) unless a multi-start ICP runs on more points than that.
Eigen::Matrix3Xd coarse_sample(const Config& c, const Eigen::Matrix3Xd& points) {
  const long n = c.coarse_points;
  if (!is_icp(c.method) || c.method.init == "identity" || n <= 0 || points.cols() <= n) return {};
  const Eigen::Index step = (points.cols() + n - 1) / n;
  Eigen::Matrix3Xd out(3, (points.cols() + step - 1) / step);
  for (Eigen::Index i = 0; i < out.cols(); ++i) out.col(i) = points.col(i * step);
  return out;
}

/// The starts: the rotations of --init, and the inlier distance that scores each start
/// (--score-epsilon, else twice the source's point spacing).
cadfit::MultiStartOptions start_options(const ex::MethodConfig& m, const Eigen::Matrix3Xd& source) {
  cadfit::MultiStartOptions starts = ex::multi_start_options(m);
  starts.score_epsilon =
      m.score_epsilon > 0.0 ? m.score_epsilon : 2.0 * cadfit::scan_spacing(source);
  return starts;
}

/// The fit and how it was gated.
struct Fit {
  cadfit::MultiStartResult fits;      ///< the final phase, best first
  std::vector<cadfit::Start> starts;  ///< the first phase (every start), best first
  double gate = 0.0;                  ///< the correspondence gate of the final phase
  std::string gate_rule;              ///< where the gate came from
  Eigen::Matrix3Xd moved;             ///< the aligned source, when --output asks for it
};

/// ICP methods run in two phases. The correspondence gate is --max-distance when given;
/// otherwise it is derived from the data: every start ungated (the wide basin), then the best 3
/// fits again with the gate at 10 x the target's point spacing (target units), so that a partial
/// overlap no longer pulls the fit and `fitness` means the share within the gate. With several
/// starts, the first phase runs on the coarse sample and the second on all points.
Fit fit(const Config& c, const Eigen::Matrix3Xd& source, Eigen::Matrix3Xd&& target,
        const Eigen::Matrix3Xd& coarse, const cadfit::MultiStartOptions& starts) {
  const bool icp = is_icp(c.method);
  const bool derive_gate = icp && !std::isfinite(c.method.max_distance);
  Fit f;
  f.gate = c.method.max_distance;
  f.gate_rule = !icp          ? "none (CPD has no gate)"
                : derive_gate ? "10 x target point spacing, refining the best 3 ungated starts"
                              : "--max-distance";
  ex::Refinement refine;
  refine.coarse_source = coarse.cols() > 0 ? &coarse : nullptr;
  refine.gate = f.gate;
  refine.gate_per_spacing = derive_gate ? 10.0 : 0.0;  // from the target's kd-tree, built once
  refine.first_phase = &f.starts;
  const bool two_phases = derive_gate || refine.coarse_source != nullptr;
  f.fits =
      ex::align_multi_start(c.method, source, std::move(target), starts,
                            c.output.empty() ? nullptr : &f.moved, two_phases ? &refine : nullptr);
  if (two_phases)
    f.gate = refine.gate;
  else
    f.starts = f.fits.starts;
  return f;
}

/// The exit code and stderr line of the best fit: a failed status, a score near 0, a scale
/// pinned at a bound of its window.
ex::FitVerdict judge(const Config& c, const Fit& f) {
  const bool scaled =
      c.method.method == "sicp" || (c.method.method == "cpd-rigid" && !c.method.no_scale);
  const auto [lo, hi] = scaled ? ex::scale_window_of(f.fits, c.method.scale_min, c.method.scale_max)
                               : std::pair{0.0, 0.0};
  const auto& best = f.fits.best();
  return ex::judge_result("best fit", best.result, best.score, lo, hi);
}

ex::JsonValue to_json(const Config& c, const Fit& f, const ex::FitVerdict& verdict,
                      const cadfit::MultiStartOptions& starts, long coarse_points,
                      std::size_t source_points, std::size_t target_points, double seconds) {
  const auto& best = f.fits.best();
  const auto& r = best.result;
  ex::JsonValue j = {{"method", c.method.method},
                     {"transform", ex::json_rows(r.transform.matrix())},
                     {"scale", r.transform.scale},
                     {"fitness", r.fitness},
                     {"rmse", r.rmse},
                     {"iterations", r.iterations},
                     {"converged", r.converged},
                     {"status", cadfit::to_string(r.status)},
                     {"message", verdict.message},
                     {"score", best.score},
                     {"score_epsilon", starts.score_epsilon},
                     {"max_distance", f.gate},
                     {"max_distance_rule", f.gate_rule},
                     {"coarse_points", coarse_points},
                     {"scale_window", {f.fits.scale_bounds.lo, f.fits.scale_bounds.hi}},
                     {"source_points", source_points},
                     {"target_points", target_points},
                     {"seconds", seconds}};
  if (c.method.init == "identity") return j;
  ex::JsonValue& list = j["starts"] = ex::JsonValue::array();
  for (const auto& s : f.starts)
    list.push_back({{"rotation_index", s.rotation_index},
                    {"score", s.score},
                    {"transform", ex::json_rows(s.result.transform.matrix())},
                    {"scale", s.result.transform.scale},
                    {"rmse", s.result.rmse}});
  return j;
}

}  // namespace

int main(int argc, char** argv) {
  return ex::run_tool(tool, [&] {
    Config config;
    if (!parse_flags(argc, argv, config)) return 0;
    if (config.method.threads > 0) cadfit::set_threads(config.method.threads);
    const auto source = ex::read_input_cloud(tool, config.source, "source");
    auto target = ex::read_input_cloud(tool, config.target, "target");
    const std::size_t target_points = target.size();
    const auto t0 = std::chrono::steady_clock::now();
    const Eigen::Matrix3Xd coarse = coarse_sample(config, source.points);
    const cadfit::MultiStartOptions starts = start_options(config.method, source.points);
    // The target's points are handed to the fit (indexed in place): one copy of them is held.
    const Fit f = fit(config, source.points, std::move(target.points), coarse, starts);
    const double seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!config.output.empty()) cadfit::write_cloud(config.output, cadfit::CloudD(f.moved));
    const ex::FitVerdict verdict = judge(config, f);
    ex::print_json(
        to_json(config, f, verdict, starts, coarse.cols(), source.size(), target_points, seconds));
    return ex::report_verdict(tool, verdict);
  });
}
