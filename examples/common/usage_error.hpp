// The error every example program answers with exit code 2 and one stderr line: a bad flag, a
// bad value or an unusable input file (app.hpp's `run_tool` prints it).
#pragma once
#include <cstdlib>
#include <stdexcept>
#include <string>

#include <cadfit/core/parallel.hpp>

namespace cadfit_examples {

/// A bad command line: the message is printed as one line on stderr and the program exits 2.
struct UsageError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// The most threads `--threads` accepts: `cadfit::thread_cap()`, 4 × the machine's hardware
/// threads (at least 4); more only oversubscribes the cores (100000 crashed libgomp).
inline int thread_cap() {
  return cadfit::thread_cap();
}

/// Whether a word is a (possibly signed) number such as "-1", "-0.5" or "-1e-3".
inline bool looks_like_number(const std::string& s) {
  if (s.empty()) return false;
  char* end = nullptr;
  (void)std::strtod(s.c_str(), &end);
  return end == s.c_str() + s.size();
}

}  // namespace cadfit_examples
