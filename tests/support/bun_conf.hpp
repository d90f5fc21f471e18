// The Stanford bunny scans' registration file (bun.conf): the pose of one scan, shared by the ICP
// oracle tests and bench_icp. No Catch2 here, so bench/ can include it too.
#pragma once
#include <cadfit/core/similarity.hpp>

#include <Eigen/Geometry>
#include <filesystem>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>

namespace cadfit_test {

/// The pose of `file` in `conf` as scan → world (ORACLES.md J: world = Rᵀ·p + t with R = R(q),
/// q given as x y z w); std::nullopt when the file names no such scan.
inline std::optional<cadfit::Similarity3d> bun_conf_pose(const std::filesystem::path& conf,
                                                         const std::string& file) {
  std::ifstream in(conf);
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string kind, name;
    double tx, ty, tz, qx, qy, qz, qw;
    if (ls >> kind >> name >> tx >> ty >> tz >> qx >> qy >> qz >> qw && kind == "bmesh" &&
        name == file) {
      const Eigen::Matrix3d R = Eigen::Quaterniond(qw, qx, qy, qz).normalized().toRotationMatrix();
      return cadfit::Similarity3d::rigid(R.transpose(), Eigen::Vector3d(tx, ty, tz));
    }
  }
  return std::nullopt;
}

}  // namespace cadfit_test
