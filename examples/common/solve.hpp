// Compiled entry points over every solver of --method, so that each example program does not
// instantiate all of cadfit's solver templates again (they live in solve.cpp, built once).
#pragma once
#include <vector>

#include <Eigen/Core>

#include <cadfit/init/multistart.hpp>
#include <cadfit/init/retrieval.hpp>

#include "methods.hpp"

namespace cadfit_examples {

/// Aligns `source` onto `target` from every rotation of `options` (one start for a single
/// rotation) with the solver `config` names. When `moved` is given it receives the best start's
/// moved source (the deformed points for affine and non-rigid CPD).
cadfit::MultiStartResult align_multi_start(const MethodConfig& config,
                                           const Eigen::Matrix3Xd& source,
                                           const Eigen::Matrix3Xd& target,
                                           const cadfit::MultiStartOptions& options,
                                           Eigen::Matrix3Xd* moved = nullptr);

/// Ranks the models of `library` for `scan` (the source) with the solver `config` names.
std::vector<cadfit::RetrievalEntry> retrieve_models(const MethodConfig& config,
                                                    const Eigen::Matrix3Xd& scan,
                                                    const cadfit::ModelLibrary& library,
                                                    const cadfit::MultiStartOptions& options);

}  // namespace cadfit_examples
