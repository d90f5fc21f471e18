// The skeleton every example program shares (issue 12): flags into a config struct with CLI11
// (`CommandLine`), JSON output through nlohmann-json (`JsonValue`, `print_json`), and one
// wrapper for main (`run_tool`) that turns an exception into one stderr line and an exit code.
//
// Exit codes, every tool: 0 fine; 1 the fit failed or is suspect (inputs.hpp's `judge_fit`);
// 2 a bad flag or input file, with exactly one line "tool: what is wrong" on stderr.
//
// The flag rules `CommandLine` gives every tool:
//   * `-h` / `--help` prints the help (CLI11's, from the declarations) and the tool exits 0;
//   * a flag that takes a value never takes the next flag as its value: `--max-distance
//     --threads 1` is "--max-distance needs a value, got the option '--threads'"; a negative
//     number is a value (`--scale-min -1`);
//   * `--flag=value` works; a switch given a value (`--no-scale=1`) is "--no-scale takes no value";
//   * any other word starting with '-' is "unknown option -x (see --help)"; a stray word is
//     "expected SOURCE and TARGET (see --help)" (or "unexpected argument 'w'" without positionals);
//   * a number must parse whole ("--trim: 'abc' is not a number", "--threads: '1.5' is not an
//     integer"); a repeated flag keeps its last value;
//   * `--threads N` is capped at `thread_cap()` (4x the hardware threads), stated in --help.
#pragma once
#include <CLI/CLI.hpp>
#include <nlohmann/json.hpp>

#include <algorithm>
#include <charconv>
#include <concepts>
#include <cstdio>
#include <exception>
#include <filesystem>
#include <functional>
#include <iostream>
#include <memory>
#include <new>
#include <string>
#include <system_error>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "usage_error.hpp"

namespace cadfit_examples {

namespace detail {

/// Converts one flag value: a whole number for arithmetic types, the text itself for strings and
/// paths. Throws `UsageError` naming `flag` when `text` does not parse.
template <class T>
T parse_flag_value(const std::string& flag, const std::string& text) {
  if constexpr (std::is_same_v<T, std::string> || std::is_same_v<T, std::filesystem::path>) {
    return T(text);
  } else if constexpr (std::is_floating_point_v<T>) {
    char* end = nullptr;
    const double v = std::strtod(text.c_str(), &end);
    if (text.empty() || end != text.c_str() + text.size())
      throw UsageError(flag + ": '" + text + "' is not a number");
    return static_cast<T>(v);
  } else if constexpr (std::is_integral_v<T> && !std::is_same_v<T, bool>) {
    T v{};
    const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), v);
    if (ec != std::errc() || p != text.data() + text.size())
      throw UsageError(flag + ": '" + text + "' is not an integer");
    return v;
  } else {
    static_assert(sizeof(T) == 0, "CommandLine::option: give a parser for this type");
  }
}

}  // namespace detail

/// A tool's command line: each flag declared once, with its value name, help and checks, bound
/// to a field of the tool's config struct (the field's initial value is the default). CLI11
/// parses and writes the help; this class adds the rules above and the one-line messages.
/// Not copyable (CLI11's options point into it).
class CommandLine {
 public:
  /// One value flag bound to a `T`: converted and checked after the whole line is parsed.
  template <class T>
  class Value;

  /// `tool` is the program's name ("cadfit-align"); `summary` the first lines of its help.
  CommandLine(std::string tool, const std::string& summary) : tool_(std::move(tool)) {
    app_.name(tool_);
    app_.description(summary);
    app_.get_formatter()->column_width(help_column);
    app_.footer(
        "Exit codes: 0 fine; 1 the fit failed or is suspect (one stderr line says why);\n"
        "2 a bad flag or input file (one stderr line).");
  }
  CommandLine(const CommandLine&) = delete;
  CommandLine& operator=(const CommandLine&) = delete;

  /// A flag `name` ("--trim") that takes one value, written into `into` when given.
  /// `value_name` is its placeholder in --help ("F"), `help` the rest of the line (say the
  /// default and its unit there). The returned handle adds checks: `.require(ok, message)`.
  template <class T>
  Value<T>& option(const std::string& name, T& into, const std::string& value_name,
                   const std::string& help) {
    return option(name, into, value_name, help, &detail::parse_flag_value<T>);
  }

  /// As above, with the tool's own `parse(flag, text) -> T` (throwing `UsageError`), for values
  /// such as "fx,fy,cx,cy".
  template <class T, class Parse>
  Value<T>& option(const std::string& name, T& into, const std::string& value_name,
                   const std::string& help, Parse parse) {
    CLI::Option* o = app_.add_option(name, CLI::callback_t{}, wrap(help));
    o->type_name(value_name)->multi_option_policy(CLI::MultiOptionPolicy::TakeLast);
    auto value = std::make_unique<Value<T>>(o, name, into, std::move(parse));
    Value<T>& handle = *value;
    bindings_.push_back(std::move(value));
    return handle;
  }

  /// A switch `name` ("--no-scale"): `into` becomes true when it is given.
  void flag(const std::string& name, bool& into, const std::string& help) {
    app_.add_flag(name, into, wrap(help))->disable_flag_override();
    switches_.push_back(name);
  }

  /// A positional argument `name` ("SOURCE"), in declaration order. All of them are required
  /// ("expected SOURCE and TARGET") unless `optional_positionals()` was called.
  void positional(const std::string& name, std::string& into, const std::string& help) {
    positional_options_.push_back(app_.add_option(name, into, wrap(help))->type_name(""));
    positionals_.push_back(name);
  }

  /// Positionals may be left out (the tool checks `positional_count()` itself).
  void optional_positionals() { positionals_required_ = false; }

  /// `--threads N` into `into` (0, the default: the machine's count), checked against
  /// `thread_cap()`; the cap of this machine is in --help.
  Value<int>& threads(int& into) {
    const std::string cap = std::to_string(thread_cap());
    return option("--threads", into, "N",
                  "threads (default: the machine's; at most " + cap + ", 4x its hardware threads)")
        .require([](int n) { return n >= 0; },
                 [](int n) { return "--threads must be >= 0, got " + std::to_string(n); })
        .require([](int n) { return n <= thread_cap(); },
                 [cap](int n) {
                   return "--threads " + std::to_string(n) + " is more than the cap of " + cap +
                          " (4x this machine's hardware threads)";
                 });
  }

  /// A check across flags, run after every flag is converted: `ok()` false -> `message`.
  void check(std::function<bool()> ok, std::string message) {
    checks_.emplace_back(std::move(ok), std::move(message));
  }

  /// Whether the flag `name` was on the command line.
  [[nodiscard]] bool given(const std::string& name) const {
    const CLI::Option* o = app_.get_option_no_throw(name);
    return o != nullptr && o->count() > 0;
  }

  /// How many positionals were given.
  [[nodiscard]] std::size_t positional_count() const {
    std::size_t n = 0;
    for (const auto& p : positionals_) n += given(p) ? 1 : 0;
    return n;
  }

  /// The tool's name, as given to the constructor.
  [[nodiscard]] const std::string& tool() const { return tool_; }

  /// The CLI11 app, for what this class does not cover (groups, footers).
  CLI::App& app() { return app_; }

  /// Parses the command line into the bound fields. Returns false when --help was printed
  /// (the tool then exits 0); throws `UsageError` with the one-line message for a bad line.
  [[nodiscard]] bool parse(int argc, const char* const* argv) {
    for (CLI::Option* p : positional_options_) p->required(positionals_required_);
    try {
      app_.parse(argc, argv);
    } catch (const CLI::CallForHelp&) {
      std::cout << app_.help();
      return false;
    } catch (const CLI::ParseError& e) {
      reject_flags_as_values();  // "--depth --names x" names --depth, not the stray word
      throw UsageError(message_for(e, argc, argv));
    }
    reject_flags_as_values();
    if (positionals_required_ && positional_count() != positionals_.size())
      throw UsageError(positional_message());
    for (const auto& b : bindings_) b->apply();
    for (const auto& [ok, message] : checks_)
      if (!ok()) throw UsageError(message);
    return true;
  }

 private:
  struct Binding {
    virtual ~Binding() = default;
    virtual const CLI::Option* cli_option() const = 0;
    virtual void apply() = 0;  // converts and checks the value, when given
  };

 public:
  template <class T>
  class Value final : public Binding {
   public:
    /// Used by `CommandLine::option`.
    Value(CLI::Option* o, std::string name, T& into,
          std::function<T(const std::string&, const std::string&)> parse)
        : option_(o), name_(std::move(name)), into_(into), parse_(std::move(parse)) {}

    /// When the flag is given, `ok(value)` must hold, else the tool exits 2 with `message`.
    Value& require(std::function<bool(const T&)> ok, std::string message) {
      checks_.push_back({std::move(ok), [m = std::move(message)](const T&) { return m; }});
      return *this;
    }
    /// As above, with a message made from the value ("--erode must be in [0, 1000], got 46341").
    Value& require(std::function<bool(const T&)> ok, std::function<std::string(const T&)> message) {
      checks_.push_back({std::move(ok), std::move(message)});
      return *this;
    }
    /// An integer flag's range: `lo <= value <= hi`, else "NAME must be in [lo, hi], got v".
    Value& require_range(T lo, T hi) requires std::integral<T> {
      return require([lo, hi](const T& v) { return v >= lo && v <= hi; },
                     [name = name_, lo, hi](const T& v) {
                       return name + " must be in [" + std::to_string(lo) + ", " +
                              std::to_string(hi) + "], got " + std::to_string(v);
                     });
    }

   private:
    const CLI::Option* cli_option() const override { return option_; }
    void apply() override {
      if (option_->count() == 0) return;
      T v = parse_(name_, option_->results().back());
      for (const auto& c : checks_)
        if (!c.ok(v)) throw UsageError(c.message(v));
      into_ = std::move(v);
    }
    struct Check {
      std::function<bool(const T&)> ok;
      std::function<std::string(const T&)> message;
    };
    CLI::Option* option_;
    std::string name_;
    T& into_;
    std::function<T(const std::string&, const std::string&)> parse_;
    std::vector<Check> checks_;
  };

 private:
  /// A value that is itself a flag ("--threads" taken as --max-distance's value) is an error.
  void reject_flags_as_values() const {
    for (const auto& b : bindings_) {
      const CLI::Option* o = b->cli_option();
      for (const std::string& v : o->results())
        if (v.size() > 1 && v[0] == '-' && !looks_like_number(v))
          throw UsageError(o->get_name() + " needs a value, got the option '" + v + "'");
    }
  }

  std::string positional_message() const {
    std::string names;
    for (std::size_t i = 0; i < positionals_.size(); ++i)
      names += (i == 0 ? "" : i + 1 == positionals_.size() ? " and " : ", ") + positionals_[i];
    return "expected " + names + " (see --help)";
  }

  /// The one-line message for CLI11's parse error `e`.
  std::string message_for(const CLI::ParseError& e, int argc, const char* const* argv) const {
    auto flag_of = [](const std::string& word) { return word.substr(0, word.find('=')); };
    if (dynamic_cast<const CLI::ExtrasError*>(&e) != nullptr) {
      const std::vector<std::string> extras = app_.remaining();
      for (const auto& w : extras)
        if (w.size() > 1 && w[0] == '-' && !looks_like_number(w))
          return "unknown option " + flag_of(w) + " (see --help)";
      if (!positionals_.empty()) return positional_message();
      if (!extras.empty()) return "unexpected argument '" + extras.front() + "' (see --help)";
    }
    if (dynamic_cast<const CLI::ArgumentMismatch*>(&e) != nullptr) {
      for (int i = 1; i < argc; ++i) {  // a switch given a value
        const std::string w = argv[i];
        if (w.find('=') == std::string::npos) continue;
        for (const auto& s : switches_)
          if (flag_of(w) == s) return s + " takes no value";
      }
      if (argc > 1 && app_.get_option_no_throw(argv[argc - 1]) != nullptr)
        return std::string(argv[argc - 1]) + " needs a value";  // the line ended after a flag
    }
    if (dynamic_cast<const CLI::RequiredError*>(&e) != nullptr && positionals_required_ &&
        positional_count() != positionals_.size())
      return positional_message();
    return e.what();  // e.g. "--models is required"
  }

  /// `text` broken at spaces into lines of at most `help_width` characters (CLI11 2.1 does not
  /// wrap; it indents the lines after a newline under the first).
  static std::string wrap(const std::string& text) {
    std::string out;
    std::size_t line = 0;
    for (std::size_t i = 0; i < text.size();) {
      const std::size_t end = std::min(text.find(' ', i), text.size());
      const std::size_t word = end - i;
      if (line > 0 && line + 1 + word > help_width) {
        out += '\n';
        line = 0;
      } else if (line > 0) {
        out += ' ';
        ++line;
      }
      out.append(text, i, word);
      line += word;
      i = end + 1;
    }
    return out;
  }

  static constexpr std::size_t help_column = 28;  ///< where help text starts (flag names before)
  static constexpr std::size_t help_width = 100 - help_column;  ///< help lines end at column 100

  std::string tool_;
  CLI::App app_;
  std::vector<std::unique_ptr<Binding>> bindings_;
  std::vector<std::string> switches_;
  std::vector<std::string> positionals_;
  std::vector<CLI::Option*> positional_options_;
  bool positionals_required_ = true;
  std::vector<std::pair<std::function<bool()>, std::string>> checks_;
};

/// A JSON document whose object keys keep their insertion order (the field order of a tool's
/// output is part of what users read). Non-finite numbers are written as null.
using JsonValue = nlohmann::ordered_json;

/// A matrix as a JSON array of its rows ("transform": [[r00, r01, ...], ...]).
template <class Derived>
JsonValue json_rows(const Eigen::MatrixBase<Derived>& m) {
  JsonValue rows = JsonValue::array();
  for (Eigen::Index r = 0; r < m.rows(); ++r) {
    JsonValue row = JsonValue::array();
    for (Eigen::Index c = 0; c < m.cols(); ++c) row.push_back(static_cast<double>(m(r, c)));
    rows.push_back(std::move(row));
  }
  return rows;
}

/// A vector (or any matrix, in storage order) as a flat JSON array.
template <class Derived>
JsonValue json_array(const Eigen::MatrixBase<Derived>& v) {
  JsonValue out = JsonValue::array();
  for (Eigen::Index i = 0; i < v.size(); ++i) out.push_back(static_cast<double>(v(i)));
  return out;
}

/// The document as one line of text. Numbers are the shortest text that reads back to the same
/// double; bytes of a file name that are not UTF-8 are replaced (U+FFFD) rather than throwing.
inline std::string json_text(const JsonValue& j) {
  return j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

/// Prints the document on stdout, one line.
inline void print_json(const JsonValue& j) {
  std::cout << json_text(j) << '\n';
}

/// Runs a tool's `body` (returning its exit code) and answers every exception with one stderr
/// line "tool: message" and exit code 2 (a bad flag, a bad file, memory exhausted). The message
/// is kept on one line (a newline in it becomes "; ").
template <class Body>
int run_tool(const std::string& tool, Body&& body) noexcept {
  auto fail = [&](std::string message) {
    for (std::size_t p = message.find('\n'); p != std::string::npos; p = message.find('\n', p))
      message.replace(p, 1, "; ");
    std::fprintf(stderr, "%s: %s\n", tool.c_str(), message.c_str());
    return 2;
  };
  try {
    return std::forward<Body>(body)();
  } catch (const std::bad_alloc&) {
    return fail(
        "out of memory (std::bad_alloc): an input or flag asks for more than this machine has");
  } catch (const std::exception& e) {
    return fail(e.what());
  } catch (...) {
    return fail("unknown error");
  }
}

}  // namespace cadfit_examples
