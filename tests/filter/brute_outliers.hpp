// The statistical outlier rule evaluated by its definition, shared by the filter tests.
#pragma once
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

namespace cadfit_test {

/// Statistical outlier rule by definition (PCL's): mean of the k smallest distances per point,
/// kept when it is at most μ + ratio·σ over all points (σ the sample standard deviation).
inline std::vector<std::uint32_t> brute_statistical(const std::vector<std::vector<double>>& d,
                                                    int k, double ratio) {
  const std::size_t n = d.size();
  std::vector<double> mean(n);
  for (std::size_t i = 0; i < n; ++i) {
    double s = 0;
    for (int j = 0; j < k; ++j) s += d[i][static_cast<std::size_t>(j)];
    mean[i] = s / k;
  }
  double mu = 0, var = 0;
  for (double m : mean) mu += m;
  mu /= static_cast<double>(n);
  for (double m : mean) var += (m - mu) * (m - mu);
  const double threshold = mu + ratio * std::sqrt(var / static_cast<double>(n - 1));
  std::vector<std::uint32_t> kept;
  for (std::size_t i = 0; i < n; ++i)
    if (mean[i] <= threshold) kept.push_back(static_cast<std::uint32_t>(i));
  return kept;
}

}  // namespace cadfit_test
