#include "solve.hpp"

namespace cadfit_examples {

cadfit::MultiStartResult align_multi_start(const MethodConfig& config,
                                           const Eigen::Matrix3Xd& source,
                                           const Eigen::Matrix3Xd& target,
                                           const cadfit::MultiStartOptions& options,
                                           Eigen::Matrix3Xd* moved) {
  return with_solver(config, [&](const auto& solver) {
    const auto prepared = solver.prepare(target);
    const cadfit::KdTree<double> tree(target);
    cadfit::MultiStartResult fits = cadfit::multi_start(solver, source, prepared, tree, options);
    if (moved) {
      const auto& best = fits.best();
      if constexpr (requires { solver.solve_detailed(source, prepared, best.initial); }) {
        *moved = solver.solve_detailed(source, prepared, best.initial).moved;
      } else {
        const auto& T = best.result.transform;
        *moved = ((T.scale * T.rotation) * source).colwise() + T.translation;
      }
    }
    return fits;
  });
}

std::vector<cadfit::RetrievalEntry> retrieve_models(const MethodConfig& config,
                                                    const Eigen::Matrix3Xd& scan,
                                                    const cadfit::ModelLibrary& library,
                                                    const cadfit::MultiStartOptions& options) {
  return with_solver(
      config, [&](const auto& solver) { return cadfit::retrieve(scan, library, solver, options); });
}

}  // namespace cadfit_examples
