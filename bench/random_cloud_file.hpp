// The generated cloud files that bench_io, bench_pipelines and bench/peers time the readers on:
// one writer, so the three read the same bytes for the same settings.
#pragma once
#include <filesystem>
#include <random>
#include <string>

#include <Eigen/Core>

#include "cadfit/io/io.hpp"

namespace cadfit_bench {

/// Writes `n` points uniform in the cube [-half_extent, half_extent]^3 with float
/// normals of random direction (std::mt19937 from `seed`; point then normal per vertex) to the
/// temporary folder as `name` with `encoding` (the extension of `name` picks the format), and
/// returns its path. Throws the writer's `cadfit::Error` when the file cannot be written.
inline std::filesystem::path write_random_cloud(const std::string& name, Eigen::Index n,
                                                unsigned seed, float half_extent,
                                                cadfit::Encoding encoding) {
  cadfit::CloudF c;
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-half_extent, half_extent);
  c.points.resize(3, n);
  c.normals.resize(3, n);
  for (Eigen::Index i = 0; i < n; ++i) {
    c.points.col(i) = Eigen::Vector3f(u(rng), u(rng), u(rng));
    c.normals.col(i) = Eigen::Vector3f(u(rng), u(rng), u(rng)).normalized();
  }
  const std::filesystem::path path = std::filesystem::temp_directory_path() / name;
  cadfit::write_cloud(path, c, cadfit::WriteOptions{encoding});
  return path;
}

}  // namespace cadfit_bench
