// cadfit-rgbd's inputs of one frame: the detections (a YOLO segmentation txt or a folder of mask
// PNGs), the class names, the intrinsics (checked against the depth image) and the depth range.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>
#include <cadfit/io/io.hpp>
#include <cadfit/pipeline/rgbd.hpp>

#include "app.hpp"

namespace cadfit_rgbd {

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

/// One detection: its index in the file, its class id and mask.
struct Detection {
  int index = 0;
  int class_id = 0;
  cadfit::Mask mask;
  std::string error;  // a detection-level input problem (e.g. its mask PNG is corrupt)
};

/// `fx,fy,cx,cy` checked against the depth image of `width` x `height` pixels: the principal
/// point inside it (else `UsageError`), a warning when it is far from the centre.
inline cadfit::PinholeIntrinsics parse_intrinsics(const std::string& s, int width, int height) {
  std::vector<double> v;
  std::stringstream in(s);
  std::string tok;
  while (std::getline(in, tok, ','))
    v.push_back(ex::detail::parse_flag_value<double>("--intrinsics", tok));
  if (v.size() != 4)
    throw ex::UsageError("--intrinsics needs fx,fy,cx,cy (4 numbers), got '" + s + "'");
  cadfit::PinholeIntrinsics K{v[0], v[1], v[2], v[3], width, height, {}};
  if (!(v[0] > 0) || !(v[1] > 0))
    throw ex::UsageError("--intrinsics: fx and fy must be positive, got '" + s + "'");
  K.validate("--intrinsics");
  const std::string size = std::to_string(width) + "x" + std::to_string(height);
  char pp[64];
  std::snprintf(pp, sizeof pp, "(%g, %g)", K.cx, K.cy);
  if (!(K.cx >= 0 && K.cx <= width && K.cy >= 0 && K.cy <= height))
    throw ex::UsageError("--intrinsics: the principal point " + std::string(pp) +
                         " lies outside the " + size +
                         " depth image (intrinsics for another image size?)");
  if (std::abs(K.cx - 0.5 * width) > 0.25 * width || std::abs(K.cy - 0.5 * height) > 0.25 * height)
    std::fprintf(stderr,
                 "cadfit-rgbd: warning: --intrinsics: the principal point %s is far from the "
                 "centre of the %s depth image (intrinsics for another image size?)\n",
                 pp, size.c_str());
  return K;
}

// A warning when the median valid depth, in metres, is outside what RGB-D cameras see
// (5 cm .. 50 m): a wrong --depth-scale makes every fit score 0.
inline void warn_depth_range(const cadfit::Image<std::uint16_t>& depth, double depth_scale) {
  std::vector<std::uint16_t> valid;
  for (const std::uint16_t v : depth.data)
    if (v > 0) valid.push_back(v);
  if (valid.empty()) {
    std::fprintf(stderr, "cadfit-rgbd: warning: --depth: every pixel is 0 (no valid depth)\n");
    return;
  }
  const auto mid = valid.begin() + static_cast<std::ptrdiff_t>(valid.size() / 2);
  std::nth_element(valid.begin(), mid, valid.end());
  const double median_m = *mid * depth_scale;
  if (median_m < 0.05 || median_m > 50.0)
    std::fprintf(stderr,
                 "cadfit-rgbd: warning: --depth-scale %g makes the median depth %g m, outside "
                 "0.05..50 m (0.001 is millimetres)\n",
                 depth_scale, median_m);
}

/// The class names of --names, one a line (line i = class id i).
inline std::vector<std::string> read_names(const fs::path& path) {
  if (fs::is_directory(path))
    throw ex::UsageError("--names: " + path.string() + " is a directory, not a file");
  std::ifstream in(path);
  if (!in) throw ex::UsageError("--names: cannot open " + path.string());
  std::vector<std::string> names;
  std::string line;
  while (std::getline(in, line)) {
    while (!line.empty() && (line.back() == '\r' || line.back() == ' ' || line.back() == '\t'))
      line.pop_back();
    names.push_back(line);
  }
  while (!names.empty() && names.back().empty()) names.pop_back();
  if (names.empty()) throw ex::UsageError("--names: " + path.string() + " holds no class name");
  return names;
}

// Detections from a YOLO txt file (polygons filled at the depth image's size) or a mask folder.
inline std::vector<Detection> read_detections(const fs::path& path, int width, int height) {
  std::vector<Detection> out;
  if (fs::is_directory(path)) {
    const std::regex name(R"((\d+)_(\d+)\.png)", std::regex::icase);
    std::vector<std::pair<int, fs::path>> files;
    for (const auto& e : fs::directory_iterator(path)) {
      std::smatch m;
      const std::string f = e.path().filename().string();
      if (e.is_regular_file() && std::regex_match(f, m, name))
        files.emplace_back(std::stoi(m[1]), e.path());
    }
    std::sort(files.begin(), files.end());
    if (files.empty())
      throw ex::UsageError("--detections: folder " + path.string() +
                           " holds no <index>_<class>.png mask");
    for (const auto& [index, file] : files) {
      Detection d;
      d.index = index;
      std::smatch m;
      const std::string f = file.filename().string();
      std::regex_match(f, m, name);
      d.class_id = std::stoi(m[2]);
      try {
        const cadfit::DecodedPng png = cadfit::read_png(file.string());
        d.mask = png.bit_depth == 16 ? cadfit::mask_from_image(png.u16)
                                     : cadfit::mask_from_image(png.u8);
      } catch (const std::exception& e) {
        d.error = std::string("mask ") + e.what();
      }
      out.push_back(std::move(d));
    }
    return out;
  }
  if (!fs::exists(path)) throw ex::UsageError("--detections: " + path.string() + " does not exist");
  const auto yolo = cadfit::read_yolo(path.string());
  for (std::size_t i = 0; i < yolo.size(); ++i) {
    Detection d;
    d.index = static_cast<int>(i);
    d.class_id = yolo[i].class_id;
    std::vector<Eigen::Vector2d> poly;
    for (const auto& p : yolo[i].polygon) poly.emplace_back(p.x() * width, p.y() * height);
    d.mask = cadfit::mask_from_polygon(poly, width, height);
    out.push_back(std::move(d));
  }
  return out;
}

}  // namespace cadfit_rgbd
