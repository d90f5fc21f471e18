// Command-line parsing for the example programs: positional arguments, `--flag value` options,
// and one-line errors (exit code 2) for bad flags and values.
//
// Rules every tool gets from `Args`: `-h` means `--help`; a flag that takes a value never takes
// the next flag as its value (`--max-distance --threads 1` is an error, a negative number is a
// value); any other word starting with '-' is an unknown option; `--threads N` is checked
// against `thread_cap()` (exit 2 beyond it) in every tool that has the flag.
//
// Being replaced by app.hpp (CLI11): new code uses `CommandLine` there; this header stays until
// every tool's main is converted.
#pragma once
#include <algorithm>
#include <charconv>
#include <cstdlib>
#include <map>
#include <optional>
#include <set>
#include <string>
#include <vector>

#include "usage_error.hpp"

namespace cadfit_examples {

/// The `--threads` line of a tool's --help, with the cap of this machine.
inline std::string threads_help(int width = 24) {
  std::string flag = "  --threads N";
  flag.resize(static_cast<std::size_t>(std::max<int>(width, static_cast<int>(flag.size()) + 1)),
              ' ');
  return flag + "threads (default: the machine's; at most " + std::to_string(thread_cap()) +
         ", 4x its hardware threads)\n";
}

/// Parsed arguments. `options` maps a flag ("--max-distance") to its value ("" for switches).
class Args {
 public:
  /// `with_value`: the flags that take a value; `switches`: those that do not.
  Args(int argc, char** argv, const std::set<std::string>& with_value,
       const std::set<std::string>& switches) {
    for (int i = 1; i < argc; ++i) {
      const std::string a = argv[i];
      if (a == "-h" && switches.count("--help")) {
        options_["--help"] = "";
      } else if (a.size() > 2 && a.rfind("--", 0) == 0) {
        std::string flag = a, value;
        const auto eq = a.find('=');
        if (eq != std::string::npos) {
          flag = a.substr(0, eq);
          value = a.substr(eq + 1);
        }
        if (switches.count(flag)) {
          if (eq != std::string::npos) throw UsageError(flag + " takes no value");
          options_[flag] = "";
        } else if (with_value.count(flag)) {
          if (eq == std::string::npos) {
            if (i + 1 >= argc) throw UsageError(flag + " needs a value");
            value = argv[++i];
            if (value.size() > 1 && value[0] == '-' && !looks_like_number(value))
              throw UsageError(flag + " needs a value, got the option '" + value + "'");
          }
          options_[flag] = value;
        } else {
          throw UsageError("unknown option " + flag + " (see --help)");
        }
      } else if (a.size() > 1 && a[0] == '-' && !looks_like_number(a)) {
        throw UsageError("unknown option " + a + " (see --help)");
      } else {
        positional_.push_back(a);
      }
    }
    if (has("--threads")) {
      const int n = integer("--threads", 0);
      if (n < 0) throw UsageError("--threads must be >= 0, got " + std::to_string(n));
      if (n > thread_cap())
        throw UsageError("--threads " + std::to_string(n) + " is more than the cap of " +
                         std::to_string(thread_cap()) + " (4x this machine's hardware threads)");
    }
  }
  [[nodiscard]] bool has(const std::string& flag) const { return options_.count(flag) != 0; }
  [[nodiscard]] const std::vector<std::string>& positional() const { return positional_; }
  [[nodiscard]] std::string text(const std::string& flag, const std::string& fallback = "") const {
    const auto it = options_.find(flag);
    return it == options_.end() ? fallback : it->second;
  }
  [[nodiscard]] double number(const std::string& flag, double fallback) const {
    const auto it = options_.find(flag);
    if (it == options_.end()) return fallback;
    return parse_number(flag, it->second);
  }
  [[nodiscard]] int integer(const std::string& flag, int fallback) const {
    const auto it = options_.find(flag);
    if (it == options_.end()) return fallback;
    int v = 0;
    const auto& s = it->second;
    const auto [p, ec] = std::from_chars(s.data(), s.data() + s.size(), v);
    if (ec != std::errc() || p != s.data() + s.size())
      throw UsageError(flag + ": '" + s + "' is not an integer");
    return v;
  }
  static double parse_number(const std::string& what, const std::string& s) {
    char* end = nullptr;
    const double v = std::strtod(s.c_str(), &end);
    if (s.empty() || end != s.c_str() + s.size())
      throw UsageError(what + ": '" + s + "' is not a number");
    return v;
  }

 private:
  std::map<std::string, std::string> options_;
  std::vector<std::string> positional_;
};

}  // namespace cadfit_examples
