// libFuzzer target: the YOLO detections text reader, then the polygon fill it feeds.
#include <cstddef>
#include <cstdint>
#include <sstream>
#include <string>
#include <vector>

#include "cadfit/camera/mask.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::istringstream in(std::string(reinterpret_cast<const char*>(data), size));
  try {
    for (const auto& d : cadfit::parse_yolo(in, "fuzz.txt")) {
      std::vector<Eigen::Vector2d> poly;
      for (const auto& p : d.polygon) poly.emplace_back(p.x() * 64, p.y() * 48);
      (void)cadfit::mask_from_polygon(poly, 64, 48);
    }
  } catch (const cadfit::Error&) {
  }
  return 0;
}
