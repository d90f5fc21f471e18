// The JSON of one detection, shared by cadfit-rgbd and cadfit-demo (nlohmann-json via app.hpp).
#pragma once
#include <cstddef>
#include <string>

#include <cadfit/pipeline/rgbd.hpp>

#include "app.hpp"
#include "rgbd_common.hpp"

namespace cadfit_examples {

/// The JSON of a fit's duel (`FitOptions::duel_models`): {"turn_deg", "flipped", "preference"}
/// of the rival that won it; null when the fit did not win a duel (`ModelFit::dueled`).
inline JsonValue duel_json(const cadfit::ModelFit& fit) {
  if (!fit.dueled) return nullptr;
  return {{"turn_deg", fit.duel_turn_deg},
          {"flipped", fit.duel_flipped},
          {"preference", fit.duel_preference}};
}

/// The turn range of a fit (`FitOptions::turn_range`) into `out`: "turn_range_deg" [lo, hi]
/// (degrees about the model's up axis, relative to the pose), "turn_ambiguous", "turn_shift_deg"
/// (the turn the stage applied), "turn_rescued", "turn_centred"; nothing when it did not run.
inline void add_turn_json(const cadfit::ModelFit& fit, JsonValue& out) {
  if (!fit.turn_ranged) return;
  out["turn_range_deg"] = {fit.turn_lo_deg, fit.turn_hi_deg};
  out["turn_ambiguous"] = fit.turn_ambiguous;
  out["turn_shift_deg"] = fit.turn_shift_deg;
  out["turn_rescued"] = fit.turn_rescued;
  out["turn_centred"] = fit.turn_centred;
}

/// The JSON of a detection's support plane (`cadfit::support_plane`): {"found", "message",
/// "occluded", "inliers", "object_gap_m", "normal", "offset_m"}.
inline JsonValue support_plane_json(const cadfit::SupportPlane& support) {
  return {
      {"found", support.found()},
      {"message", support.message},
      {"occluded", support.occluded},
      {"inliers", support.inliers},
      {"object_gap_m", support.gap},
      {"normal", {support.plane.normal.x(), support.plane.normal.y(), support.plane.normal.z()}},
      {"offset_m", support.plane.offset}};
}

/// The JSON of one fitted detection: "index", "class", "points", "best_model", "transform"
/// (4x4 rows, model -> camera), "scale" (model -> camera), "score", "silhouette", "free_space",
/// "visibility", "support" (the support plane's part; 1 without a plane), "margin", "ambiguous",
/// "inlier_rate", "rmse", "status" (the best fit's solver status), "message" (what is wrong with
/// the best fit, empty when nothing), "ranking"; "duel" (`duel_json`) when the best pose won
/// its duel; the turn range's fields (`add_turn_json`) when it ran.
inline JsonValue detection_json(int index, const std::string& cls, std::size_t points,
                                const cadfit::DetectionFit& fit,
                                const cadfit::ModelLibrary& library,
                                const std::string& message = "") {
  const auto& best = fit.best();
  JsonValue ranking = JsonValue::array();
  for (const auto& f : fit.ranking)
    ranking.push_back({{"model", model_stem(library[f.model_index].name)},
                       {"score", f.score},
                       {"silhouette", f.silhouette},
                       {"free_space", f.free_space},
                       {"visibility", f.visibility},
                       {"support", f.support},
                       {"scale", f.scale()},
                       {"rmse", f.rmse}});
  JsonValue out = {{"index", index},
                   {"class", cls},
                   {"points", points},
                   {"best_model", model_stem(library[best.model_index].name)},
                   {"transform", json_rows(best.T_camera_model.matrix())},
                   {"scale", best.scale()},
                   {"score", best.score},
                   {"silhouette", best.silhouette},
                   {"free_space", best.free_space},
                   {"visibility", best.visibility},
                   {"support", best.support},
                   {"margin", fit.margin},
                   {"ambiguous", fit.ambiguous},
                   {"inlier_rate", best.inlier_rate},
                   {"rmse", best.rmse},
                   {"status", std::string(cadfit::to_string(best.status))},
                   {"message", message},
                   {"ranking", std::move(ranking)}};
  if (best.dueled) out["duel"] = duel_json(best);
  add_turn_json(best, out);
  return out;
}

/// The JSON of a failed detection: "index", "class", "points", "error".
inline JsonValue failed_detection_json(int index, const std::string& cls, std::size_t points,
                                       const std::string& error) {
  return {{"index", index}, {"class", cls}, {"points", points}, {"error", error}};
}

}  // namespace cadfit_examples
