// The status a call fails with: tests of bad input check which `cadfit::Status` an `Error` names.
#pragma once
#include <cadfit/core/status.hpp>

namespace cadfit_test {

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

}  // namespace cadfit_test
