// Reading speed of cadfit's PLY reader: a 1M-vertex cloud with normals written to /tmp as
// binary little-endian and ascii PLY (and binary PCD), then read back with cadfit::read_cloud.
#include <benchmark/benchmark.h>

#include <filesystem>
#include <string>

#include "cadfit/io/io.hpp"
#include "random_cloud_file.hpp"

namespace {

const std::filesystem::path& bench_file(cadfit::Encoding e, const char* ext) {
  static std::filesystem::path paths[4][2];
  const int fi = ext[1] == 'p' && ext[2] == 'l' ? 0 : 1;
  std::filesystem::path& p = paths[static_cast<int>(e)][fi];
  if (p.empty())
    p = cadfit_bench::write_random_cloud(
        "cadfit_bench_1M_" + std::to_string(static_cast<int>(e)) + std::string(ext), 1000000, 3,
        1.f, e);
  return p;
}

void read_file(benchmark::State& state, cadfit::Encoding e, const char* ext) {
  const auto& path = bench_file(e, ext);
  for (auto _ : state) {
    auto c = cadfit::read_cloud<float>(path);
    benchmark::DoNotOptimize(c.points.data());
  }
  state.counters["bytes"] = static_cast<double>(std::filesystem::file_size(path));
  state.counters["vertices"] = 1e6;
}

void BM_read_ply_binary_1M(benchmark::State& s) {
  read_file(s, cadfit::Encoding::binary, ".ply");
}
void BM_read_ply_ascii_1M(benchmark::State& s) {
  read_file(s, cadfit::Encoding::ascii, ".ply");
}
void BM_read_pcd_binary_1M(benchmark::State& s) {
  read_file(s, cadfit::Encoding::binary, ".pcd");
}
void BM_read_pcd_compressed_1M(benchmark::State& s) {
  read_file(s, cadfit::Encoding::binary_compressed, ".pcd");
}

}  // namespace

BENCHMARK(BM_read_ply_binary_1M)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_read_ply_ascii_1M)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_read_pcd_binary_1M)->Unit(benchmark::kMillisecond);
BENCHMARK(BM_read_pcd_compressed_1M)->Unit(benchmark::kMillisecond);
BENCHMARK_MAIN();
