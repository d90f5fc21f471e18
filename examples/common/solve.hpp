// Compiled entry points over every solver of --method, so that each example program does not
// instantiate all of cadfit's solver templates again (they live in solve.cpp, built once).
#pragma once
#include <optional>
#include <vector>

#include <Eigen/Core>

#include <cadfit/init/multistart.hpp>
#include <cadfit/init/retrieval.hpp>

#include "methods.hpp"

namespace cadfit_examples {

/// A second phase of `align_multi_start` (ICP methods only; CPD ignores it): the first phase
/// runs every start on `coarse_source` (when set; else on the source), then the best `count`
/// results are solved again on the whole source with the correspondence gate `gate`.
struct Refinement {
  const Eigen::Matrix3Xd* coarse_source = nullptr;
  /// Target units. When `gate_per_spacing` > 0 it is derived instead (and written here):
  /// `gate_per_spacing` × `scan_spacing` of the target, from the index already built for it.
  double gate = 0.0;
  double gate_per_spacing = 0.0;
  std::size_t count = 3;                              ///< how many first-phase results are refined
  std::vector<cadfit::Start>* first_phase = nullptr;  ///< receives the first phase's starts
};

/// Aligns `source` onto `target` from every rotation of `options` (one start for a single
/// rotation) with the solver `config` names, optionally with a `refine` phase. The target is
/// prepared and indexed once (the solver's own kd-tree scores the starts); `target` is handed
/// over (ICP indexes that matrix in place, so no copy of it is held). When `moved` is
/// given it receives the best start's moved source (the deformed points for affine and
/// non-rigid CPD).
cadfit::MultiStartResult align_multi_start(const MethodConfig& config,
                                           const Eigen::Matrix3Xd& source,
                                           Eigen::Matrix3Xd&& target,
                                           const cadfit::MultiStartOptions& options,
                                           Eigen::Matrix3Xd* moved = nullptr,
                                           Refinement* refine = nullptr);

/// Ranks the models of `library` for `scan` (the source) with the solver `config` names; with
/// `race`, the models race first (RetrievalOptions::race) and only the best go on.
std::vector<cadfit::RetrievalEntry> retrieve_models(
    const MethodConfig& config, const Eigen::Matrix3Xd& scan, const cadfit::ModelLibrary& library,
    const cadfit::MultiStartOptions& options,
    const std::optional<cadfit::ModelRace>& race = std::nullopt);

}  // namespace cadfit_examples
