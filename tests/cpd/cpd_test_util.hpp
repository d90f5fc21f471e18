// Shared helpers of the CPD tests: a small CSV reader, synthetic asymmetric shapes, random
// similarities.
#pragma once
#include <cmath>
#include <fstream>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/cloud/similarity.hpp"

namespace cpd_test {

/// Reads a comma-separated numeric file, one point per row, into a 3×N matrix (2-D rows get
/// z = 0). Returns an empty matrix when the file cannot be read.
inline Eigen::Matrix3Xd read_csv(const std::string& path, int* dims = nullptr) {
  std::ifstream in(path);
  std::vector<Eigen::Vector3d> pts;
  std::string line;
  int d = 0;
  while (std::getline(in, line)) {
    if (line.empty()) continue;
    for (char& ch : line)
      if (ch == ',') ch = ' ';
    std::istringstream ss(line);
    Eigen::Vector3d p = Eigen::Vector3d::Zero();
    int k = 0;
    double v = 0;
    while (k < 3 && ss >> v) p(k++) = v;
    if (k == 0) continue;
    d = k;
    pts.push_back(p);
  }
  if (dims) *dims = d;
  Eigen::Matrix3Xd m(3, static_cast<Eigen::Index>(pts.size()));
  for (std::size_t i = 0; i < pts.size(); ++i) m.col(static_cast<Eigen::Index>(i)) = pts[i];
  return m;
}

/// Reads one integer per line.
inline std::vector<int> read_ints(const std::string& path) {
  std::ifstream in(path);
  std::vector<int> out;
  int v = 0;
  while (in >> v) out.push_back(v);
  return out;
}

/// `count` random points on an asymmetric curved patch z = f(x, y) over [−1, 1.4] × [−0.8, 1]
/// (no symmetry, so the registration has a unique answer).
inline Eigen::Matrix3Xd asymmetric_surface(int count, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(-1.0, 1.4), uy(-0.8, 1.0);
  Eigen::Matrix3Xd m(3, count);
  for (int i = 0; i < count; ++i) {
    const double x = ux(rng), y = uy(rng);
    m.col(i) << x, y, 0.35 * x * x + 0.25 * x * y - 0.2 * y * y * y + 0.15 * std::sin(2.5 * x);
  }
  return m;
}

/// A random rotation of angle up to `max_angle` (radians) about a random axis.
inline Eigen::Matrix3d random_rotation(std::mt19937& rng, double max_angle) {
  std::normal_distribution<double> g;
  std::uniform_real_distribution<double> ua(0.3 * max_angle, max_angle);
  Eigen::Vector3d axis(g(rng), g(rng), g(rng));
  axis.normalize();
  return Eigen::AngleAxisd(ua(rng), axis).toRotationMatrix();
}

/// Applies a similarity to every column.
inline Eigen::Matrix3Xd apply(const cadfit::Similarity3d& T, const Eigen::Matrix3Xd& p) {
  Eigen::Matrix3Xd out = (T.scale * T.rotation) * p;
  out.colwise() += T.translation;
  return out;
}

}  // namespace cpd_test
