#include "solve.hpp"

#include <algorithm>
#include <optional>
#include <utility>

#include <cadfit/mesh/sample.hpp>

namespace cadfit_examples {

cadfit::MultiStartResult align_multi_start(const MethodConfig& config,
                                           const Eigen::Matrix3Xd& source,
                                           Eigen::Matrix3Xd&& target,
                                           const cadfit::MultiStartOptions& options,
                                           Eigen::Matrix3Xd* moved, Refinement* refine) {
  return with_solver(config, [&](const auto& solver) {
    using Prepared = decltype(solver.prepare(target));
    // ICP's prepared target holds a kd-tree of the target already: score with it (one index).
    // It takes the matrix over and indexes it in place (no second copy of the target); the
    // other solvers get their own scoring tree, built before the target is handed on.
    constexpr bool indexed = requires(const Prepared& p) {
      p.tree->nearest(Eigen::Vector3d::Zero());
    };
    std::optional<cadfit::KdTree<double>> own_tree;
    if constexpr (!indexed) own_tree.emplace(target);
    const Prepared prepared = solver.prepare(std::move(target));
    const cadfit::KdTree<double>* tree = nullptr;
    if constexpr (indexed) {
      tree = prepared.tree.get();
    } else {
      tree = &*own_tree;
    }
    const bool coarse = refine != nullptr && refine->coarse_source != nullptr;
    cadfit::MultiStartResult fits = cadfit::multi_start(
        solver, coarse ? *refine->coarse_source : source, prepared, *tree, options);
    if (refine != nullptr) {
      if (refine->first_phase != nullptr) *refine->first_phase = fits.starts;
      if constexpr (requires { solver.options.max_correspondence_distance; }) {
        if (refine->gate_per_spacing > 0.0)
          refine->gate = refine->gate_per_spacing * cadfit::scan_spacing(*tree);
        auto gated = solver;
        gated.options.max_correspondence_distance = refine->gate;
        cadfit::MultiStartOptions again = options;
        again.initial_guesses.clear();
        for (std::size_t k = 0; k < std::min(refine->count, fits.starts.size()); ++k)
          again.initial_guesses.push_back(fits.starts[k].result.transform);
        fits = cadfit::multi_start(gated, source, prepared, *tree, again);
      }
    }
    if (moved) {
      const auto& best = fits.best();
      const auto applied = [&] {
        const auto& T = best.result.transform;
        return Eigen::Matrix3Xd(((T.scale * T.rotation) * source).colwise() + T.translation);
      };
      // With halving the best start's last solve began from its last round's pose, so a solve
      // from `best.initial` would not reproduce it; halving is for rigid and similarity
      // methods only (method_flags.hpp), whose moved source is the transform applied.
      if constexpr (requires { solver.solve_detailed(source, prepared, best.initial); })
        *moved = options.halving ? applied()
                                 : solver.solve_detailed(source, prepared, best.initial).moved;
      else
        *moved = applied();
    }
    return fits;
  });
}

std::vector<cadfit::RetrievalEntry> retrieve_models(const MethodConfig& config,
                                                    const Eigen::Matrix3Xd& scan,
                                                    const cadfit::ModelLibrary& library,
                                                    const cadfit::MultiStartOptions& options,
                                                    const std::optional<cadfit::ModelRace>& race) {
  cadfit::RetrievalOptions all;
  all.starts = options;
  all.race = race;
  return with_solver(
      config, [&](const auto& solver) { return cadfit::retrieve(scan, library, solver, all); });
}

}  // namespace cadfit_examples
