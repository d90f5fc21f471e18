// Access to ../shared/data for tests: a test that needs a file calls CADFIT_REQUIRE_DATA. When
// the file is absent the test FAILS under CI (environment CI=true: a wrong data path must not
// pass every oracle test silently) and is visibly skipped elsewhere (SKIP with Catch2 3.3+, a
// warning naming the path with Catch2 2).
#pragma once
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "catch.hpp"

namespace cadfit_test {

/// Absolute path of a file under the shared data folder.
inline std::filesystem::path data_path(const std::string& relative) {
  return std::filesystem::path(CADFIT_DATA_DIR) / relative;
}

/// True under CI (the environment variable CI is "true"), where absent data is an error.
inline bool data_required() {
  const char* ci = std::getenv("CI");
  return ci != nullptr && std::strcmp(ci, "true") == 0;
}

}  // namespace cadfit_test

#if defined(CADFIT_CATCH3) && defined(SKIP)
#define CADFIT_SKIP_FOR_DATA(msg) SKIP(msg)
#else
#define CADFIT_SKIP_FOR_DATA(msg) \
  WARN(msg);                      \
  return
#endif

#define CADFIT_REQUIRE_DATA(var, relative)                                      \
  const std::filesystem::path var = ::cadfit_test::data_path(relative);         \
  if (!std::filesystem::exists(var)) {                                          \
    if (::cadfit_test::data_required())                                         \
      FAIL("shared data absent under CI (CI=true): " << var.string());          \
    CADFIT_SKIP_FOR_DATA("shared data absent, test skipped: " << var.string()); \
  }
