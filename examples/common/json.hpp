// A small JSON writer for the example programs (objects, arrays, numbers, strings, booleans).
#pragma once
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Core>

namespace cadfit_examples {

/// Builds one JSON document in a string. Keys and values are appended in call order; the
/// writer inserts commas. Non-finite numbers are written as null.
class Json {
 public:
  Json& begin_object() { return open('{'); }
  Json& end_object() { return close('}'); }
  Json& begin_array() { return open('['); }
  Json& end_array() { return close(']'); }
  Json& key(std::string_view k) {
    comma();
    string_literal(k);
    out_ += ": ";
    after_key_ = true;
    return *this;
  }
  Json& value(double v) {
    comma();
    if (!std::isfinite(v)) {
      out_ += "null";
    } else {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.10g", v);
      out_ += buf;
    }
    return *this;
  }
  Json& value(int v) { return integer(static_cast<long long>(v)); }
  Json& value(long v) { return integer(static_cast<long long>(v)); }
  Json& value(long long v) { return integer(v); }
  Json& value(unsigned long v) { return integer(static_cast<long long>(v)); }
  Json& value(unsigned long long v) { return integer(static_cast<long long>(v)); }
  Json& value(unsigned v) { return integer(static_cast<long long>(v)); }
  Json& value(bool v) {
    comma();
    out_ += v ? "true" : "false";
    return *this;
  }
  Json& value(std::string_view s) {
    comma();
    string_literal(s);
    return *this;
  }
  Json& value(const char* s) { return value(std::string_view(s)); }
  Json& null() {
    comma();
    out_ += "null";
    return *this;
  }
  /// A matrix as an array of rows.
  template <class Derived>
  Json& matrix(const Eigen::MatrixBase<Derived>& m) {
    begin_array();
    for (Eigen::Index r = 0; r < m.rows(); ++r) {
      begin_array();
      for (Eigen::Index c = 0; c < m.cols(); ++c) value(static_cast<double>(m(r, c)));
      end_array();
    }
    return end_array();
  }
  /// A vector as a flat array.
  template <class Derived>
  Json& vector(const Eigen::MatrixBase<Derived>& v) {
    begin_array();
    for (Eigen::Index i = 0; i < v.size(); ++i) value(static_cast<double>(v(i)));
    return end_array();
  }
  [[nodiscard]] const std::string& str() const { return out_; }

 private:
  Json& integer(long long v) {
    comma();
    out_ += std::to_string(v);
    return *this;
  }
  Json& open(char c) {
    comma();
    out_ += c;
    first_.push_back(true);
    return *this;
  }
  Json& close(char c) {
    first_.pop_back();
    out_ += c;
    return *this;
  }
  void comma() {
    if (after_key_) {
      after_key_ = false;
      return;
    }
    if (!first_.empty()) {
      if (!first_.back()) out_ += ", ";
      first_.back() = false;
    }
  }
  void string_literal(std::string_view s) {
    out_ += '"';
    for (const char ch : s) {
      const auto c = static_cast<unsigned char>(ch);
      if (c == '"' || c == '\\') {
        out_ += '\\';
        out_ += ch;
      } else if (c < 0x20) {
        char buf[8];
        std::snprintf(buf, sizeof buf, "\\u%04x", c);
        out_ += buf;
      } else {
        out_ += ch;
      }
    }
    out_ += '"';
  }
  std::string out_;
  std::vector<bool> first_;
  bool after_key_ = false;
};

}  // namespace cadfit_examples
