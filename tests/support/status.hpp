// The status a call fails with: tests of bad input check which `cadfit::Status` an `Error` names.
#pragma once
#include <string>

#include <cadfit/core/status.hpp>

namespace cadfit_test {

/// Whether `text` (an error message) contains `part`.
inline bool contains(const std::string& text, const std::string& part) {
  return text.find(part) != std::string::npos;
}

/// Runs `f()` and returns the status of the `cadfit::Error` it throws, or `Status::ok` when it
/// returns normally (any other exception propagates, so the test fails loudly).
template <class F>
cadfit::Status status_of(F&& f) {
  try {
    f();
  } catch (const cadfit::Error& e) {
    return e.status();
  }
  return cadfit::Status::ok;
}

/// What a `cadfit::Error` said: its status and its `what()` text.
struct ErrorReport {
  cadfit::Status status = cadfit::Status::ok;  ///< `ok` when the call returned normally
  std::string message;                         ///< `what()`; empty when nothing was thrown
};

/// Runs `f()` and returns the status and message of the `cadfit::Error` it throws (`ok` and an
/// empty message when it returns normally; any other exception propagates). For tests that
/// check an error names the bad input (a file name, a line number, a field).
template <class F>
ErrorReport error_of(F&& f) {
  try {
    f();
  } catch (const cadfit::Error& e) {
    return {e.status(), e.what()};
  }
  return {};
}

}  // namespace cadfit_test
