// PNG round trips, real depth files (with their documented median depth) and corrupt input.
#include <algorithm>
#include <cstdint>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <cadfit/image/png.hpp>

#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/status.hpp"

namespace {
template <class T>
cadfit::Image<T> random_image(int w, int h, int c, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int> d(0, sizeof(T) == 1 ? 255 : 65535);
  cadfit::Image<T> im(w, h, c);
  for (auto& x : im.data) x = static_cast<T>(d(rng));
  return im;
}
std::string temp_path(const std::string& name) {
  return (std::filesystem::path(CADFIT_TEST_BINARY_DIR) / name).string();
}
}  // namespace

TEST_CASE("PNG round trips: 8-bit grey/grey+alpha/RGB/RGBA and 16-bit depth", "[image][png]") {
  for (int c = 1; c <= 4; ++c) {
    const auto im = random_image<std::uint8_t>(37, 23, c, 10u + unsigned(c));
    const auto bytes = cadfit::encode_png(im);
    const cadfit::DecodedPng d = cadfit::decode_png(bytes.data(), bytes.size());
    REQUIRE(d.bit_depth == 8);
    CHECK(d.u8.width == 37);
    CHECK(d.u8.height == 23);
    CHECK(d.u8.channels == c);
    CHECK(d.u8.data == im.data);
  }
  auto depth = random_image<std::uint16_t>(64, 48, 1, 3u);
  depth(0, 0) = 0x0102;  // distinct bytes: a swap would show
  const std::string path = temp_path("camera_depth16.png");
  cadfit::write_png(path, depth);
  const auto back = cadfit::read_png_u16(path);
  CHECK(back.width == 64);
  CHECK(back.channels == 1);
  CHECK(back.data == depth.data);
  CHECK(back(0, 0) == 0x0102);
  CHECK_THROWS_AS(cadfit::read_png_u8(path), cadfit::Error);
  const auto rgb16 = random_image<std::uint16_t>(5, 4, 3, 4u);
  const auto b16 = cadfit::encode_png(rgb16);
  CHECK(cadfit::decode_png(b16.data(), b16.size()).u16.data == rgb16.data);
}

TEST_CASE("real 16-bit depth PNGs decode to their documented depth", "[image][png]") {
  // SOURCES.md: YCB-Video frame 000001, uint16, factor 10000, median depth about 0.96 m.
  CADFIT_REQUIRE_DATA(ycb, "rgbd/ycb_video_posecnn_demo/000001-depth.png");
  const auto depth = cadfit::read_png_u16(ycb.string());
  CHECK(depth.width == 640);
  CHECK(depth.height == 480);
  CHECK(depth.channels == 1);
  std::vector<std::uint16_t> valid;
  for (auto d : depth.data)
    if (d != 0) valid.push_back(d);
  REQUIRE(valid.size() > depth.pixel_count() / 2);
  std::nth_element(valid.begin(), valid.begin() + static_cast<std::ptrdiff_t>(valid.size() / 2),
                   valid.end());
  const double median_m = valid[valid.size() / 2] / 10000.0;
  CHECK(median_m > 0.9);
  CHECK(median_m < 1.02);

  CADFIT_REQUIRE_DATA(tum, "rgbd/tum_open3d/TUM_color.png");
  const auto colour = cadfit::read_png_u8(tum.string());
  CHECK(colour.width == 640);
  CHECK(colour.channels >= 3);
}

TEST_CASE("corrupt PNGs give a clear Error", "[image][png]") {
  const auto im = random_image<std::uint8_t>(40, 30, 3, 1u);
  const auto bytes = cadfit::encode_png(im);
  // The status decoding `b` fails with; every error must name the file.
  auto status_of = [](const std::vector<unsigned char>& b) {
    const auto e =
        cadfit_test::error_of([&] { (void)cadfit::decode_png(b.data(), b.size(), "broken.png"); });
    if (e.status != cadfit::Status::ok) CHECK(e.message.find("broken.png") != std::string::npos);
    return e.status;
  };
  CHECK(status_of({}) == cadfit::Status::parse_error);
  std::vector<unsigned char> truncated(
      bytes.begin(), bytes.begin() + static_cast<std::ptrdiff_t>(bytes.size() / 2));
  CHECK(status_of(truncated) == cadfit::Status::parse_error);
  std::vector<unsigned char> signature = bytes;
  signature[1] = 'X';
  CHECK(status_of(signature) == cadfit::Status::parse_error);
  std::vector<unsigned char> flipped = bytes;
  flipped[bytes.size() / 2] ^= 0x5a;  // inside IDAT: CRC (or zlib) error
  CHECK(status_of(flipped) == cadfit::Status::parse_error);
  std::vector<unsigned char> header = bytes;
  header[18] ^= 0xff;  // image width in IHDR: CRC error on a critical chunk
  CHECK(status_of(header) == cadfit::Status::parse_error);
  CHECK_THROWS_AS(cadfit::read_png("/nonexistent/x.png"), cadfit::Error);
  cadfit::Image<std::uint8_t> five(2, 2, 5);
  CHECK_THROWS_AS(cadfit::encode_png(five), cadfit::Error);
}

TEST_CASE("a PNG header declaring a huge image is rejected before allocating", "[image][png]") {
  // A 57-byte file declaring 100000 x 100000 pixels made the reader try a ~20 GB allocation.
  auto with_size = [](std::uint32_t w, std::uint32_t h) {
    // 1x1 8-bit grey image, then IHDR patched and its CRC recomputed.
    cadfit::Image<std::uint8_t> one(1, 1, 1, 7);
    std::vector<unsigned char> b = cadfit::encode_png(one);
    for (int i = 0; i < 4; ++i) {
      b[16 + static_cast<std::size_t>(i)] = static_cast<unsigned char>(w >> (24 - 8 * i));
      b[20 + static_cast<std::size_t>(i)] = static_cast<unsigned char>(h >> (24 - 8 * i));
    }
    std::uint32_t crc = 0xffffffffu;  // CRC-32 of the chunk type and data (bytes 12..28)
    for (std::size_t k = 12; k < 29; ++k) {
      crc ^= b[k];
      for (int bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xedb88320u & (0u - (crc & 1u)));
    }
    crc ^= 0xffffffffu;
    for (int i = 0; i < 4; ++i)
      b[29 + static_cast<std::size_t>(i)] = static_cast<unsigned char>(crc >> (24 - 8 * i));
    return b;
  };
  auto message_of = [](const std::vector<unsigned char>& b) {
    try {
      (void)cadfit::decode_png(b.data(), b.size(), "huge.png");
    } catch (const cadfit::Error& e) {
      CHECK(e.status() == cadfit::Status::parse_error);
      return std::string(e.what());
    }
    return std::string("no error");
  };
  const auto same = with_size(1, 1);
  CHECK(cadfit::decode_png(same.data(), same.size()).u8.data.size() == 1);  // the CRC is right
  const std::string huge = message_of(with_size(100000, 100000));
  CHECK(huge.find("huge.png") != std::string::npos);
  CHECK(huge.find("100000 x 100000") != std::string::npos);
  // Under the pixel cap but more pixels than a file this small can hold (deflate <= 1032:1).
  const std::string big = message_of(with_size(8000, 8000));
  CHECK(big.find("8000 x 8000") != std::string::npos);
  CHECK(big.find("bytes can hold") != std::string::npos);
  try {
    (void)cadfit::read_png(CADFIT_TEST_BINARY_DIR);
    FAIL("no error for a directory");
  } catch (const cadfit::Error& e) {
    CHECK(std::string(e.what()).find("directory") != std::string::npos);
  }
}
