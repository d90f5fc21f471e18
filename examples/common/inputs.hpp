// What every example program does with the files on its command line and with its best fit, so
// that no tool answers a bad input silently:
//   * `read_input_cloud` reads a cloud (any format, by content or known extension; an unknown
//     extension without a signature is an error naming the file), notes on stderr how many
//     non-finite points it dropped, and rejects a cloud with fewer than 3 distinct points.
//   * `judge_fit` turns the best fit of a tool into its exit code: 0 when its status is `ok`
//     and nothing is odd, else 1 with one stderr line naming what (a failed status, a score
//     near 0, a scale pinned at a bound of its window). Exit 2 stays for bad flags and files.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <filesystem>
#include <string>
#include <utility>

#include <Eigen/Core>

#include <cadfit/cloud/cloud.hpp>
#include <cadfit/core/result.hpp>
#include <cadfit/core/status.hpp>
#include <cadfit/io/io.hpp>

namespace cadfit_examples {

/// Whether `points` holds at least 3 pairwise different points. O(N).
inline bool has_three_distinct(const Eigen::Matrix3Xd& points) {
  const Eigen::Index n = points.cols();
  if (n < 3) return false;
  Eigen::Index second = -1;
  for (Eigen::Index i = 1; i < n; ++i) {
    if (second < 0) {
      if (points.col(i) != points.col(0)) second = i;
    } else if (points.col(i) != points.col(0) && points.col(i) != points.col(second)) {
      return true;
    }
  }
  return false;
}

/// Reads the cloud `path` given as the tool's `role` ("source", "scan", ...). Throws
/// `cadfit::Error` naming the file when it cannot be read, is a directory, has an unknown
/// extension and no format signature, or has fewer than 3 distinct finite points. Points with a
/// non-finite coordinate are dropped with a note on stderr ("tool: path: dropped 5 of 458
/// points with a NaN or infinite coordinate").
inline cadfit::CloudD read_input_cloud(const std::string& tool, const std::filesystem::path& path,
                                       const std::string& role) {
  cadfit::ReadOptions options;
  options.keep_non_finite = true;
  options.known_format_only = true;
  cadfit::CloudD cloud = cadfit::read_cloud<double>(path, options);
  const Eigen::Index n = cloud.points.cols();
  const bool normals = cloud.normals.cols() == n && n > 0;
  Eigen::Index kept = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    if (!cloud.points.col(i).allFinite()) continue;
    if (kept != i) {
      cloud.points.col(kept) = cloud.points.col(i);
      if (normals) cloud.normals.col(kept) = cloud.normals.col(i);
    }
    ++kept;
  }
  const std::string dropped = kept == n ? std::string()
                                        : ", after dropping " + std::to_string(n - kept) +
                                              " non-finite of " + std::to_string(n);
  if (kept == 0)
    throw cadfit::Error(cadfit::Status::empty_input,
                        "the " + role + " " + path.string() + " holds no finite point" +
                            (n > 0 ? " (" + std::to_string(n) + " points read)" : ""));
  if (kept != n) {
    cloud.points.conservativeResize(3, kept);
    if (normals) cloud.normals.conservativeResize(3, kept);
  }
  if (!has_three_distinct(cloud.points))
    throw cadfit::Error(cadfit::Status::too_few_points, "the " + role + " " + path.string() +
                                                            " has fewer than 3 distinct points (" +
                                                            std::to_string(kept) + " points" +
                                                            dropped + ")");
  if (kept != n)  // a note only once the cloud is usable: an error stays one line
    std::fprintf(stderr, "%s: %s: dropped %lld of %lld points with a NaN or infinite coordinate\n",
                 tool.c_str(), path.string().c_str(), static_cast<long long>(n - kept),
                 static_cast<long long>(n));
  return cloud;
}

/// A score (inlier rate) below this is "near 0": the fit explains almost nothing.
inline constexpr double near_zero_score = 0.01;

/// The message a solver left in its result, when `Result` carries one.
template <class R>
std::string result_message(const R& r) {
  if constexpr (requires { r.message; }) {
    return std::string(r.message);
  } else {
    return {};
  }
}

/// What a tool concludes from its best fit.
struct FitVerdict {
  int exit_code = 0;    ///< 0: fine; 1: a failed status or a suspicious answer
  std::string message;  ///< empty when fine, else the one line printed on stderr (no tool name)
};

/// Judges a best fit: its solver `status` (and `message`), its `score` in [0, 1], and, when
/// `scale_lo < scale_hi` is given (a solver that estimates scale), whether its `scale` sits
/// on a bound of that window (relative 1e-6), which means the true scale is outside it.
/// `what` names the fit in the message ("best fit", "best model chair/a.off"). A pipeline
/// that budgets its iterations on purpose passes `not_converged_fails = false`: that status is
/// then reported (the message) without failing (exit code 0).
inline FitVerdict judge_fit(const std::string& what, cadfit::Status status,
                            const std::string& message, double score, double scale = 1.0,
                            double scale_lo = 0.0, double scale_hi = 0.0,
                            bool not_converged_fails = true) {
  FitVerdict v;
  auto add = [&](const std::string& s, bool fails = true) {
    if (fails) v.exit_code = 1;
    v.message += (v.message.empty() ? what + ": " : "; ") + s;
  };
  if (status != cadfit::Status::ok)
    add("status " + std::string(cadfit::to_string(status)) +
            (message.empty() ? std::string() : " (" + message + ")"),
        status != cadfit::Status::not_converged || not_converged_fails);
  if (!(score >= near_zero_score)) {
    char buf[96];
    std::snprintf(buf, sizeof buf, "score %.3g is near 0 (below %.2g): the fit explains nothing",
                  score, near_zero_score);
    add(buf);
  }
  if (scale_lo > 0.0 && scale_lo < scale_hi) {
    const double tol = 1e-6;
    char buf[160];
    if (std::abs(scale - scale_lo) <= tol * scale_lo) {
      std::snprintf(buf, sizeof buf,
                    "scale %.6g is pinned at the lower bound %.6g (units differ? widen "
                    "--scale-min)",
                    scale, scale_lo);
      add(buf);
    } else if (std::abs(scale - scale_hi) <= tol * scale_hi) {
      std::snprintf(buf, sizeof buf,
                    "scale %.6g is pinned at the upper bound %.6g (units differ? widen "
                    "--scale-max)",
                    scale, scale_hi);
      add(buf);
    }
  }
  return v;
}

/// `judge_fit` for a solver `Result`.
inline FitVerdict judge_result(const std::string& what, const cadfit::Result& r, double score,
                               double scale_lo = 0.0, double scale_hi = 0.0) {
  return judge_fit(what, r.status, result_message(r), score, r.transform.scale, scale_lo, scale_hi);
}

/// The scale window a multi-start run bounded its scale by, {lo, hi}: the run's own when it
/// reports one (`scale_bounds`), else the solver's absolute bounds {`lo`, `hi`}.
template <class Fits>
std::pair<double, double> scale_window_of(const Fits& fits, double lo, double hi) {
  if constexpr (requires { fits.scale_bounds.lo; }) {
    if (fits.scale_bounds.lo > 0.0) return {fits.scale_bounds.lo, fits.scale_bounds.hi};
  }
  return {lo, hi};
}

/// Prints a verdict's line on stderr ("tool: message") when it has one; returns its exit code.
inline int report_verdict(const std::string& tool, const FitVerdict& v) {
  if (!v.message.empty()) std::fprintf(stderr, "%s: %s\n", tool.c_str(), v.message.c_str());
  return v.exit_code;
}

}  // namespace cadfit_examples
