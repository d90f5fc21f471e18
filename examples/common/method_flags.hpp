// The solver flags (--method, --max-distance, ..., --threads) declared on a `CommandLine`, bound
// to a `MethodConfig` (methods.hpp), with their checks and one-line messages.
#pragma once
#include <algorithm>
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include "app.hpp"
#include "methods.hpp"

namespace cadfit_examples {

/// Whether `s` is a value of an on|off flag.
inline bool is_on_off(const std::string& s) {
  return s == "on" || s == "off";
}

/// Declares --duel-keep-unsettled on|off on `cl`, bound to `keep` (its value is the default):
/// `FitOptions::duel_keep_unsettled`. One declaration for cadfit-rgbd and cadfit-demo, whose
/// defaults differ.
inline void add_duel_keep_unsettled_flag(CommandLine& cl, std::string& keep) {
  cl.option("--duel-keep-unsettled", keep, "on|off",
            "with the duel: flipped rivals meet the fit itself when its scale-ICP re-settled "
            "twin scores lower (FitOptions::duel_keep_unsettled; default " +
                keep + ")")
      .require(is_on_off, "--duel-keep-unsettled must be on or off");
}

/// Declares --halving on `cl`, bound to `halving` (set: the tool turns on
/// `MultiStartOptions::halving` at its defaults, successive halving of the starts). One
/// declaration for every tool whose starts race (cadfit-align, -retrieve, -rgbd, -demo).
inline void add_halving_flag(CommandLine& cl, bool& halving) {
  cl.flag("--halving", halving,
          "race the starts by successive halving: all run a few iterations on a subsample, the "
          "best fraction goes on, the survivors finish on all points (much less work for "
          "--init cube24 or so3-N; rigid and similarity methods)");
}

/// Declares --merge-starts N, --merge-tolerance T and --merge-turns on|off on `cl`, bound to
/// `every`, `tolerance` and `turns` (their values are the defaults): `MultiStartOptions::merging`
/// (`merge_options`); `every_default` and `tolerance_default` describe --merge-starts' and
/// --merge-tolerance's defaults in the help (empty: their values). One declaration for
/// cadfit-rgbd and cadfit-demo, whose defaults differ.
inline void add_merge_flags(CommandLine& cl, int& every, double& tolerance, std::string& turns,
                            const std::string& every_default = "",
                            const std::string& tolerance_default = "") {
  cl.option("--merge-starts", every, "N",
            "every N iterations, starts whose poses coincide are merged: one runs on, the others "
            "report its result (MultiStartOptions::merging; 0: off; default " +
                (every_default.empty() ? std::to_string(every) : every_default) + ")")
      .require([](int n) { return n >= 0 && n <= 1000; }, "--merge-starts must be in 0..1000");
  cl.option("--merge-tolerance", tolerance, "T",
            "with --merge-starts: poses coincide within T degrees, T/100 of the scan's extent and "
            "of the scale, 5T/100 of CPD's sigma^2 (default " +
                (tolerance_default.empty() ? std::to_string(tolerance) : tolerance_default) + ")")
      .require([](double t) { return t > 0 && t <= 10; }, "--merge-tolerance must be in (0, 10]");
  cl.option("--merge-turns", turns, "on|off",
            "with --merge-starts: poses that differ by a turn about the model's z axis coincide "
            "too, a merged start reporting its survivor's pose turned back (StartMerging::"
            "turn_axis; default " +
                turns + ")")
      .require(is_on_off, "--merge-turns must be on or off");
}

/// The `MultiStartOptions::merging` of --merge-starts `every` (0: none), --merge-tolerance
/// `tolerance` and --merge-turns `turns` (see `add_merge_flags`).
inline std::optional<cadfit::StartMerging> merge_options(int every, double tolerance,
                                                         const std::string& turns) {
  if (every <= 0) return std::nullopt;
  cadfit::StartMerging m;
  m.every = every;
  m.rotation_deg = tolerance;
  m.translation = m.scale = tolerance / 100.0;
  m.spread = 5.0 * tolerance / 100.0;
  if (turns == "on") m.turn_axis = Eigen::Vector3d::UnitZ();
  return m;
}

/// Declares --support on|off, --support-sigma M, --support-tolerance M and
/// --support-sink-tolerance M on `cl`, bound to `support`, `sigma`, `tolerance` and
/// `sink_tolerance` (their values are the defaults): the support plane in the view evidence
/// (`cadfit::support_plane`, `ViewEvidenceOptions::support_plane`). One declaration for
/// cadfit-rgbd and cadfit-demo, whose defaults differ.
inline void add_support_flags(CommandLine& cl, std::string& support, double& sigma,
                              double& tolerance, double& sink_tolerance) {
  cl.option("--support", support, "on|off",
            "the plane each object rests on, estimated from the frame around its detection, in "
            "the view evidence: a model floating above it or sunk into it costs "
            "(ViewEvidenceOptions::support_plane; default " +
                support + ")")
      .require(is_on_off, "--support must be on or off");
  cl.option("--support-sigma", sigma, "M",
            "the support's width in metres (ViewEvidenceOptions::support_sigma; default " +
                std::to_string(sigma) + ")")
      .require([](double s) { return s > 0; }, "--support-sigma must be > 0");
  cl.option("--support-tolerance", tolerance, "M",
            "a gap to the support plane of at most this (metres) costs nothing "
            "(ViewEvidenceOptions::support_tolerance; default " +
                std::to_string(tolerance) + ")")
      .require([](double s) { return s >= 0; }, "--support-tolerance must be >= 0");
  cl.option("--support-sink-tolerance", sink_tolerance, "M",
            "a model sunk into the support plane by at most this (metres; the larger of it and "
            "--support-tolerance) costs nothing, one floating above it only up to "
            "--support-tolerance (ViewEvidenceOptions::support_sink_tolerance; default " +
                std::to_string(sink_tolerance) + ")")
      .require([](double s) { return s >= 0; }, "--support-sink-tolerance must be >= 0");
}

/// Declares --spill-depth-agree N on `cl`, bound to `px` (its value is the default): the
/// contact band below each detection's mask, `spill_depth_agree_px` of `ViewEvidenceOptions`
/// and `ConsistencyOptions` (0: off).
inline void add_spill_depth_agree_flag(CommandLine& cl, int& px) {
  cl.option("--spill-depth-agree", px, "N",
            "a model pixel at most N px below the detection's mask, over observed depth at the "
            "model's own, is not spill in the view evidence nor a disagreement in the rescore "
            "(the contact line with the support), 0..256 (spill_depth_agree_px; 0: off; "
            "default " +
                std::to_string(px) + ")")
      .require_range(0, 256);
}

/// Declares --table-band M on `cl`, bound to `band` (its value is the default): mask pixels
/// whose observed point lies within M metres of the support plane are the table, not the object,
/// in the view evidence and the rescore (`table_band` of `ViewEvidenceOptions` and
/// `ConsistencyOptions`; acts only with --support on; 0: off).
inline void add_table_band_flag(CommandLine& cl, double& band) {
  cl.option("--table-band", band, "M",
            "with --support on: a detection's mask pixels whose observed point lies within M "
            "metres of the support plane are the table seen through the mask's border, not the "
            "object, in the view evidence and the rescore (table_band; 0: off, at most 0.05; "
            "default " +
                std::to_string(band) + ")")
      .require([](double m) { return m >= 0 && m <= 0.05; }, "--table-band must be in [0, 0.05]");
}

/// The values of --turn-range, --turn-rescue and --turn-centre (on|off; `add_turn_flags`), one
/// for cadfit-demo and cadfit-rgbd: `FitOptions::turn_range`, `turn_rescue` and `turn_centre`.
struct TurnFlags {
  std::string range = "on";    ///< --turn-range
  std::string rescue = "on";   ///< --turn-rescue
  std::string centre = "off";  ///< --turn-centre
  /// Sets `o.turn_range`, `o.turn_rescue` and `o.turn_centre` (a `cadfit::FitOptions`) from the
  /// flags.
  template <class FitOptions>
  void apply(FitOptions& o) const {
    o.turn_range = range == "on";
    o.turn_rescue = rescue == "on";
    o.turn_centre = centre == "on";
  }
};

/// Declares --turn-range on|off (`FitOptions::turn_range`: the best model's range of turns about
/// its up axis that the frame cannot tell apart from its pose, in the JSON), --turn-rescue
/// on|off (`FitOptions::turn_rescue`) and --turn-centre on|off (`FitOptions::turn_centre`) on
/// `cl`, bound to `t` (whose values are the defaults).
inline void add_turn_flags(CommandLine& cl, TurnFlags& t) {
  cl.option("--turn-range", t.range, "on|off",
            "the best model's range of turns about its up axis that the frame cannot tell apart "
            "from its pose (a mug's handle hidden behind its body), as turn_range_deg and "
            "turn_ambiguous in the JSON (FitOptions::turn_range; default " +
                t.range + ")")
      .require(is_on_off, "--turn-range must be on or off");
  cl.option("--turn-rescue", t.rescue, "on|off",
            "with --turn-range on: move the pose to a turn that explains the frame clearly "
            "better (FitOptions::turn_rescue; default " +
                t.rescue + ")")
      .require(is_on_off, "--turn-rescue must be on or off");
  cl.option("--turn-centre", t.centre, "on|off",
            "with --turn-range on: move the pose to the middle of an ambiguous range "
            "(FitOptions::turn_centre; default " +
                t.centre + ")")
      .require(is_on_off, "--turn-centre must be on or off");
}

/// Declares the method flags on `cl`, writing into `c` (whose values are the defaults: set
/// `c.method` or `c.init` first for a tool whose defaults differ). After `cl.parse`, `c` holds
/// checked values and `c.scale_given` says whether --scale-min or --scale-max was given.
inline void add_method_flags(CommandLine& cl, MethodConfig& c) {
  static const std::vector<std::string> methods{"icp",       "icp-plane",  "sicp",
                                                "cpd-rigid", "cpd-affine", "cpd-nonrigid"};
  cl.option("--method", c.method, "icp|icp-plane|sicp|cpd-rigid|cpd-affine|cpd-nonrigid",
            "solver (default " + c.method + ")")
      .require([](const std::string& m) { return std::ranges::count(methods, m) > 0; },
               [](const std::string& m) { return "--method: unknown method '" + m + "'"; });
  cl.option("--max-distance", c.max_distance, "D",
            "reject correspondences farther than D, target units (ICP; default: none)")
      .require([](double d) { return d > 0.0; }, "--max-distance must be positive");
  cl.option("--max-iterations", c.max_iterations, "N",
            "iteration budget (default 50 for ICP, 150 for CPD)")
      .require([](int n) { return n >= 1; }, "--max-iterations must be at least 1");
  auto positive_finite = [](double s) { return s > 0.0 && std::isfinite(s); };
  cl.option("--scale-min", c.scale_min, "A",
            "absolute lower scale bound for sicp and cpd-rigid (default: a window of x/÷ 4 "
            "around the ratio of the clouds' sizes)")
      .require(positive_finite, "--scale-min must be positive and finite");
  cl.option("--scale-max", c.scale_max, "B", "absolute upper scale bound (see --scale-min)")
      .require(positive_finite, "--scale-max must be positive and finite");
  cl.option("--trim", c.trim, "F", "keep the best fraction F of correspondences (ICP; default 1)")
      .require([](double t) { return t > 0.0 && t <= 1.0; }, "--trim must be in (0, 1]");
  cl.option("--w", c.w, "W", "CPD outlier weight in [0, 1) (default 0.1)")
      .require([](double w) { return w >= 0.0 && w < 1.0; }, "--w must be in [0, 1)");
  cl.flag("--no-scale", c.no_scale, "rigid CPD without scale");
  cl.flag("--anderson", c.anderson,
          "Anderson-accelerated ICP (fewer iterations for point-to-point)");
  add_halving_flag(cl, c.halving);
  cl.option("--gauss", c.gauss, "exact|fast|auto", "CPD Gauss-transform back end (default auto)")
      .require([](const std::string& g) { return g == "exact" || g == "fast" || g == "auto"; },
               "--gauss must be exact, fast or auto");
  cl.option("--init", c.init, "identity|cube24|so3-N", "initial rotations (default " + c.init + ")")
      .require([](const std::string& i) { return !init_rotations(i).empty(); },  // throws
               "--init: no rotation");
  cl.option("--score-epsilon", c.score_epsilon, "E",
            "inlier distance of the multi-start score (default: 2x point spacing)")
      .require([](double e) { return e > 0.0; }, "--score-epsilon must be positive");
  cl.threads(c.threads);
  cl.check(
      [&cl, &c] {
        c.scale_given = cl.given("--scale-min") || cl.given("--scale-max");
        return c.scale_min <= c.scale_max;
      },
      "--scale-min/--scale-max need min <= max");
  cl.check([&c] { return !c.halving || (c.method != "cpd-affine" && c.method != "cpd-nonrigid"); },
           "--halving needs a rigid or similarity method (icp, icp-plane, sicp, cpd-rigid)");
}

}  // namespace cadfit_examples
