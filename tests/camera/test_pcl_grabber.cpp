// ORACLES.md D4: PCL's ImageGrabber turned this depth TIFF (fx = fy = 525, cx = 320, cy = 240,
// 0.001 m per unit) into the organised PCD next to it. Our float back-projection must give the
// same points (bit for bit in float) and the same NaN pattern. The TIFF (16-bit grey, PackBits
// strips) is decoded here, the PCD by cadfit/io/pcd.hpp.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <cadfit/camera/backproject.hpp>
#include <cadfit/io/pcd.hpp>

#include "support/catch.hpp"
#include "support/data.hpp"

namespace {

std::vector<unsigned char> slurp(const std::filesystem::path& p) {
  std::ifstream f(p, std::ios::binary);
  return {std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
}

std::uint32_t le(const std::vector<unsigned char>& b, std::size_t at, int bytes) {
  std::uint32_t v = 0;
  for (int k = bytes - 1; k >= 0; --k) v = (v << 8) | b.at(at + static_cast<std::size_t>(k));
  return v;
}

// Minimal baseline-TIFF reader for a little-endian, 16-bit, single-channel, PackBits- or
// un-compressed strip image (what PCL's grabber test data is).
cadfit::Image<std::uint16_t> read_tiff16(const std::vector<unsigned char>& b) {
  REQUIRE(b.size() > 8);
  REQUIRE(b[0] == 'I');
  const std::uint32_t ifd = le(b, 4, 4);
  const std::uint32_t entries = le(b, ifd, 2);
  std::uint32_t width = 0, height = 0, bits = 0, compression = 1, strips = 0, strip_offsets = 0,
                strip_counts = 0;
  for (std::uint32_t i = 0; i < entries; ++i) {
    const std::size_t e = ifd + 2 + 12 * i;
    const std::uint32_t tag = le(b, e, 2), type = le(b, e + 2, 2), count = le(b, e + 4, 4);
    const std::uint32_t value = type == 3 && count == 1 ? le(b, e + 8, 2) : le(b, e + 8, 4);
    if (tag == 256) width = value;
    if (tag == 257) height = value;
    if (tag == 258) bits = value;
    if (tag == 259) compression = value;
    if (tag == 273) strips = count, strip_offsets = value;
    if (tag == 279) strip_counts = value;
  }
  REQUIRE(bits == 16);
  REQUIRE((compression == 1 || compression == 32773));
  std::vector<unsigned char> raw;
  for (std::uint32_t s = 0; s < strips; ++s) {
    const std::uint32_t off = strips == 1 ? strip_offsets : le(b, strip_offsets + 4 * s, 4);
    const std::uint32_t len = strips == 1 ? strip_counts : le(b, strip_counts + 4 * s, 4);
    if (compression == 1) {
      raw.insert(raw.end(), b.begin() + off, b.begin() + off + len);
      continue;
    }
    for (std::size_t p = off; p < off + len;) {  // PackBits
      const auto n = static_cast<std::int8_t>(b.at(p++));
      if (n >= 0) {
        raw.insert(raw.end(), b.begin() + static_cast<std::ptrdiff_t>(p),
                   b.begin() + static_cast<std::ptrdiff_t>(p) + n + 1);
        p += static_cast<std::size_t>(n) + 1;
      } else if (n != -128) {
        raw.insert(raw.end(), static_cast<std::size_t>(1 - n), b.at(p++));
      }
    }
  }
  REQUIRE(raw.size() == std::size_t(width) * height * 2);
  cadfit::Image<std::uint16_t> im(static_cast<int>(width), static_cast<int>(height));
  for (std::size_t i = 0; i < im.data.size(); ++i)
    im.data[i] = static_cast<std::uint16_t>(raw[2 * i] | (raw[2 * i + 1] << 8));
  return im;
}

}  // namespace

TEST_CASE("D4: back-projection reproduces PCL's ImageGrabber cloud",
          "[camera][backproject][oracle]") {
  CADFIT_REQUIRE_DATA(tiff, "pcl/grabber_frame/frame_20121214T142255.814212_depth.tiff");
  CADFIT_REQUIRE_DATA(pcd, "pcl/grabber_frame/frame_20121214T142255.814212.pcd");
  const cadfit::Image<std::uint16_t> depth = read_tiff16(slurp(tiff));
  REQUIRE(depth.width == 640);
  REQUIRE(depth.height == 480);
  const auto bytes = slurp(pcd);
  cadfit::ReadOptions ro;
  ro.keep_non_finite = true;
  const auto expected = cadfit::parse_pcd<float>(
      std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()), pcd.string(),
      ro);
  REQUIRE(expected.width == 640);
  REQUIRE(expected.cloud.size() == 640u * 480u);

  const cadfit::PinholeIntrinsics K{525, 525, 320, 240, 640, 480, {}};
  const auto ours = cadfit::backproject<float>(depth, K, cadfit::DepthOptions{0.001, 0, 1e9});
  // Same NaN pattern: the PCD has a point exactly where the depth is non-zero.
  std::size_t finite = 0;
  for (std::size_t i = 0; i < expected.cloud.size(); ++i)
    finite += expected.cloud.points.col(static_cast<Eigen::Index>(i)).allFinite() ? 1 : 0;
  REQUIRE(ours.cloud.size() == finite);
  REQUIRE(finite > 100000);
  std::size_t exact = 0;
  for (std::size_t k = 0; k < ours.cloud.size(); ++k) {
    const Eigen::Vector3f e = expected.cloud.points.col(static_cast<Eigen::Index>(ours.pixels[k]));
    const Eigen::Vector3f o = ours.cloud.points.col(static_cast<Eigen::Index>(k));
    REQUIRE(e.allFinite());
    for (int a = 0; a < 3; ++a)
      REQUIRE(std::abs(o[a] - e[a]) <= 1.2e-7f + 1.2e-7f * std::abs(e[a]));
    exact += o == e ? 1 : 0;
  }
  // The float evaluation order ((u - cx) * z) * (1/fx) is PCL's: every point is bit-identical.
  CHECK(exact == ours.cloud.size());
}
