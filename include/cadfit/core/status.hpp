#pragma once
/// \file
/// The one error scheme of cadfit.
///
/// * Bad input that makes a computation meaningless (empty or non-finite clouds, impossible
///   parameters, malformed files) throws `cadfit::Error`, whose `status()` names the kind of
///   problem and whose `what()` names the offending input.
/// * Iterative solvers that were given valid input but could not finish well (every
///   correspondence rejected, a degenerate step, a NaN in the middle of a run) do not throw:
///   their `Result::status` names what happened and their transform is the last good one.

#include <stdexcept>
#include <string>
#include <string_view>

namespace cadfit {

/// Outcome codes shared by every fallible step of the library.
enum class Status {
  ok,                  ///< success
  not_converged,       ///< the iteration budget ran out before the convergence tests passed
  empty_input,         ///< a cloud, mesh or file holds no points
  non_finite_input,    ///< NaN or Inf among the inputs
  too_few_points,      ///< fewer points than the computation needs
  degenerate_input,    ///< collinear, coincident or otherwise rank-deficient geometry
  invalid_argument,    ///< a parameter outside its documented range
  no_correspondences,  ///< every correspondence was rejected (nothing within max distance)
  numerical_failure,   ///< a NaN/Inf appeared during a solve, or a step was degenerate
  parse_error,         ///< a file's content does not follow its format
  io_error,            ///< a file could not be opened, read or written
  unsupported,         ///< a valid but unsupported variant of a format or option
};

/// Stable lower-case name of a status (`"no_correspondences"`), for logs and JSON.
constexpr std::string_view to_string(Status s) noexcept {
  switch (s) {
    case Status::ok:
      return "ok";
    case Status::not_converged:
      return "not_converged";
    case Status::empty_input:
      return "empty_input";
    case Status::non_finite_input:
      return "non_finite_input";
    case Status::too_few_points:
      return "too_few_points";
    case Status::degenerate_input:
      return "degenerate_input";
    case Status::invalid_argument:
      return "invalid_argument";
    case Status::no_correspondences:
      return "no_correspondences";
    case Status::numerical_failure:
      return "numerical_failure";
    case Status::parse_error:
      return "parse_error";
    case Status::io_error:
      return "io_error";
    case Status::unsupported:
      return "unsupported";
  }
  return "unknown";
}

/// The exception cadfit throws on bad input. `what()` names the input and the problem,
/// e.g. `"kabsch: source has 2 points, at least 3 are needed"`.
class Error : public std::runtime_error {
 public:
  /// An error of kind `status`; `message` names the input and the problem.
  Error(Status status, const std::string& message) : std::runtime_error(message), status_(status) {}
  /// The kind of problem.
  [[nodiscard]] Status status() const noexcept { return status_; }

 private:
  Status status_;
};

namespace detail {
/// Throws `Error(status, message)` when `condition` is false.
inline void require(bool condition, Status status, const std::string& message) {
  if (!condition) throw Error(status, message);
}
}  // namespace detail

}  // namespace cadfit
