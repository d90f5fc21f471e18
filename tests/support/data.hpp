// Access to ../shared/data for tests: a test that needs a file calls CADFIT_REQUIRE_DATA, which
// reports the missing path and leaves the test (passing, with a warning) when the data is absent.
#pragma once
#include <filesystem>
#include <string>

#include "catch.hpp"

namespace cadfit_test {

/// Absolute path of a file under the shared data folder.
inline std::filesystem::path data_path(const std::string& relative) {
  return std::filesystem::path(CADFIT_DATA_DIR) / relative;
}

}  // namespace cadfit_test

#define CADFIT_REQUIRE_DATA(var, relative)                              \
  const std::filesystem::path var = ::cadfit_test::data_path(relative); \
  if (!std::filesystem::exists(var)) {                                  \
    WARN("shared data absent, test skipped: " << var.string());         \
    return;                                                             \
  }
