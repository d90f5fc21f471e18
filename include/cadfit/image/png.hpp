#pragma once
/// \file
/// PNG reading and writing through libpng. **Opt-in header**: including it requires linking
/// libpng (CMake: `find_package(PNG REQUIRED)` and `target_link_libraries(t PRIVATE PNG::PNG)`);
/// nothing else in cadfit includes it.
///
/// Supported: 8-bit grey, grey+alpha, RGB, RGBA (palette and 1/2/4-bit grey images are expanded
/// to 8 bits on reading) and 16-bit grey (depth images: RealSense / Kinect / TUM / YCB store
/// uint16 depth), grey+alpha, RGB and RGBA. Interlaced files are read.
///
/// libpng reports errors by `longjmp`. The decoder keeps every C++ object that owns memory
/// outside the `setjmp` region (constructed before it, never destroyed by the jump), and turns
/// the jump into `cadfit::Error(parse_error)` carrying libpng's message and the file name. No
/// libpng warning is printed. Thread safety: every call uses its own libpng state; concurrent
/// calls are safe.

#include <png.h>

#include <bit>
#include <csetjmp>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <new>
#include <string>
#include <system_error>
#include <vector>

#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// A decoded PNG: exactly one of `u8` / `u16` holds the pixels, chosen by `bit_depth`.
struct DecodedPng {
  int bit_depth = 8;         ///< 8 or 16 (after expansion of palette / low-bit grey)
  Image<std::uint8_t> u8;    ///< filled when bit_depth == 8
  Image<std::uint16_t> u16;  ///< filled when bit_depth == 16 (host byte order)
};

/// The most pixels (width × height) `decode_png` accepts: 2^28 (e.g. 16384 × 16384), 2 GiB for
/// 16-bit RGBA. A header that declares more is rejected before anything is allocated.
inline constexpr std::uint64_t png_max_pixels = std::uint64_t{1} << 28;

namespace detail {

/// State shared with libpng's C callbacks. Plain data only.
struct PngIo {
  const unsigned char* data = nullptr;
  std::size_t size = 0;
  std::size_t pos = 0;
  std::vector<unsigned char>* sink = nullptr;
  char message[256] = {};
};

extern "C" {
inline void cadfit_png_error(png_structp png, png_const_charp msg) {
  auto* io = static_cast<PngIo*>(png_get_error_ptr(png));
  std::strncpy(io->message, msg ? msg : "libpng error", sizeof(io->message) - 1);
  png_longjmp(png, 1);
}
inline void cadfit_png_warning(png_structp, png_const_charp) {}
inline void cadfit_png_read(png_structp png, png_bytep out, png_size_t n) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  if (io->size - io->pos < n) png_error(png, "unexpected end of file (truncated PNG)");
  std::memcpy(out, io->data + io->pos, n);
  io->pos += n;
}
inline void cadfit_png_write(png_structp png, png_bytep in, png_size_t n) {
  auto* io = static_cast<PngIo*>(png_get_io_ptr(png));
  bool ok = true;
  try {
    io->sink->insert(io->sink->end(), in, in + n);
  } catch (...) {
    ok = false;
  }
  if (!ok) png_error(png, "out of memory while encoding");
}
inline void cadfit_png_flush(png_structp) {}
}

/// Owns the libpng read structs; destroyed normally (never jumped over).
struct PngReadHandle {
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngReadHandle() {
    if (png) png_destroy_read_struct(&png, info ? &info : nullptr, nullptr);
  }
};
struct PngWriteHandle {
  png_structp png = nullptr;
  png_infop info = nullptr;
  ~PngWriteHandle() {
    if (png) png_destroy_write_struct(&png, info ? &info : nullptr);
  }
};

/// The `setjmp` region of decoding. Every object that owns memory lives in the caller; this
/// function only resizes buffers that outlive it. Returns false after a libpng error.
inline bool png_decode_into(PngReadHandle& h, DecodedPng& out, std::vector<png_bytep>& rows) {
  if (setjmp(png_jmpbuf(h.png))) return false;
  png_set_read_fn(h.png, png_get_io_ptr(h.png), cadfit_png_read);
  png_read_info(h.png, h.info);
  const png_uint_32 w = png_get_image_width(h.png, h.info),
                    ht = png_get_image_height(h.png, h.info);
  {
    // Deflate expands at most 1032:1, so a file cannot hold more pixel bytes than ~1032 × its
    // size: a small file declaring a huge image is corrupt (reject it before allocating).
    const std::uint64_t pixels = std::uint64_t{w} * std::uint64_t{ht};
    const auto* io = static_cast<const PngIo*>(png_get_io_ptr(h.png));
    const std::uint64_t min_raw_bytes = std::uint64_t{ht} * (1 + (std::uint64_t{w} + 7) / 8);
    char why[160];
    if (pixels > png_max_pixels) {
      std::snprintf(why, sizeof why,
                    "the header declares %u x %u pixels, more than the %llu cadfit reads",
                    static_cast<unsigned>(w), static_cast<unsigned>(ht),
                    static_cast<unsigned long long>(png_max_pixels));
      png_error(h.png, why);
    }
    if (min_raw_bytes > 1032 * std::uint64_t{io->size} + 4096) {
      std::snprintf(why, sizeof why,
                    "the header declares %u x %u pixels, more than %zu bytes can hold",
                    static_cast<unsigned>(w), static_cast<unsigned>(ht), io->size);
      png_error(h.png, why);
    }
  }
  const int color = png_get_color_type(h.png, h.info);
  const int depth = png_get_bit_depth(h.png, h.info);
  if (color == PNG_COLOR_TYPE_PALETTE) png_set_palette_to_rgb(h.png);
  if (color == PNG_COLOR_TYPE_GRAY && depth < 8) png_set_expand_gray_1_2_4_to_8(h.png);
  if (depth == 16 && std::endian::native == std::endian::little) png_set_swap(h.png);
  png_set_interlace_handling(h.png);
  png_read_update_info(h.png, h.info);
  const int channels = png_get_channels(h.png, h.info);
  const int out_depth = png_get_bit_depth(h.png, h.info);
  if (w > 0x7fffffffu / 8 || ht > 0x7fffffffu / 8) png_error(h.png, "image too large");
  out.bit_depth = out_depth;
  unsigned char* base = nullptr;
  std::size_t row_bytes = 0;
  const std::size_t samples = std::size_t(w) * std::size_t(ht) * std::size_t(channels);
  if (out_depth == 16) {
    out.u16.width = static_cast<int>(w), out.u16.height = static_cast<int>(ht),
    out.u16.channels = channels;
    out.u16.data.resize(samples);
    base = reinterpret_cast<unsigned char*>(out.u16.data.data());
    row_bytes = std::size_t(w) * std::size_t(channels) * 2;
  } else {
    out.u8.width = static_cast<int>(w), out.u8.height = static_cast<int>(ht),
    out.u8.channels = channels;
    out.u8.data.resize(samples);
    base = out.u8.data.data();
    row_bytes = std::size_t(w) * std::size_t(channels);
  }
  if (png_get_rowbytes(h.png, h.info) != row_bytes)
    png_error(h.png, "unexpected row size after transforms");
  rows.resize(ht);
  for (png_uint_32 y = 0; y < ht; ++y) rows[y] = base + std::size_t(y) * row_bytes;
  png_read_image(h.png, rows.data());
  png_read_end(h.png, nullptr);
  return true;
}

/// The `setjmp` region of encoding (see `png_decode_into`).
inline bool png_encode_from(PngWriteHandle& h, const unsigned char* base, int width, int height,
                            int channels, int bit_depth, std::vector<png_bytep>& rows) {
  if (setjmp(png_jmpbuf(h.png))) return false;
  png_set_write_fn(h.png, png_get_io_ptr(h.png), cadfit_png_write, cadfit_png_flush);
  const int color = channels == 1   ? PNG_COLOR_TYPE_GRAY
                    : channels == 2 ? PNG_COLOR_TYPE_GRAY_ALPHA
                    : channels == 3 ? PNG_COLOR_TYPE_RGB
                                    : PNG_COLOR_TYPE_RGB_ALPHA;
  png_set_IHDR(h.png, h.info, static_cast<png_uint_32>(width), static_cast<png_uint_32>(height),
               bit_depth, color, PNG_INTERLACE_NONE, PNG_COMPRESSION_TYPE_DEFAULT,
               PNG_FILTER_TYPE_DEFAULT);
  png_write_info(h.png, h.info);
  if (bit_depth == 16 && std::endian::native == std::endian::little) png_set_swap(h.png);
  const std::size_t row_bytes =
      std::size_t(width) * std::size_t(channels) * std::size_t(bit_depth / 8);
  rows.resize(static_cast<std::size_t>(height));
  for (int y = 0; y < height; ++y)
    rows[static_cast<std::size_t>(y)] =
        const_cast<unsigned char*>(base) + std::size_t(y) * row_bytes;
  png_write_image(h.png, rows.data());
  png_write_end(h.png, nullptr);
  return true;
}

template <class T>
std::vector<unsigned char> encode_png_impl(const Image<T>& image, const std::string& name) {
  image.validate(name);
  if (image.channels < 1 || image.channels > 4)
    throw Error(Status::unsupported,
                name + ": PNG holds 1 to 4 channels, image has " + std::to_string(image.channels));
  if (image.width <= 0 || image.height <= 0)
    throw Error(Status::empty_input, name + ": image is empty");
  std::vector<unsigned char> bytes;
  std::vector<png_bytep> rows;
  PngIo io;
  io.sink = &bytes;
  PngWriteHandle h;
  h.png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &io, cadfit_png_error, cadfit_png_warning);
  if (!h.png) throw Error(Status::io_error, name + ": cannot create libpng writer");
  h.info = png_create_info_struct(h.png);
  if (!h.info) throw Error(Status::io_error, name + ": cannot create libpng info");
  png_set_write_fn(h.png, &io, cadfit_png_write, cadfit_png_flush);
  if (!png_encode_from(h, reinterpret_cast<const unsigned char*>(image.data.data()), image.width,
                       image.height, image.channels, int(sizeof(T) * 8), rows))
    throw Error(Status::io_error, name + ": " + io.message);
  return bytes;
}

inline void write_bytes(const std::string& path, const std::vector<unsigned char>& bytes) {
  std::ofstream f(path, std::ios::binary);
  if (!f) throw Error(Status::io_error, "write_png: cannot open '" + path + "' for writing");
  f.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  if (!f) throw Error(Status::io_error, "write_png: failed writing '" + path + "'");
}

}  // namespace detail

/// Decodes a PNG held in memory. Throws `Error(parse_error)` naming `name` for a bad signature,
/// a truncated file, a CRC or zlib error (libpng's message is included). O(pixels).
[[nodiscard]] inline DecodedPng decode_png(const unsigned char* data, std::size_t size,
                                           const std::string& name = "png") {
  if (size < 8 || png_sig_cmp(const_cast<png_bytep>(data), 0, 8) != 0)
    throw Error(Status::parse_error, name + ": not a PNG file (bad signature)");
  DecodedPng out;
  std::vector<png_bytep> rows;
  detail::PngIo io;
  io.data = data;
  io.size = size;
  detail::PngReadHandle h;
  h.png = png_create_read_struct(PNG_LIBPNG_VER_STRING, &io, detail::cadfit_png_error,
                                 detail::cadfit_png_warning);
  if (!h.png) throw Error(Status::io_error, name + ": cannot create libpng reader");
  h.info = png_create_info_struct(h.png);
  if (!h.info) throw Error(Status::io_error, name + ": cannot create libpng info");
  png_set_read_fn(h.png, &io, detail::cadfit_png_read);
  if (!detail::png_decode_into(h, out, rows))
    throw Error(Status::parse_error, name + ": " + io.message);
  return out;
}

/// Reads a PNG file (see `decode_png`); throws `Error(io_error)` when it cannot be opened.
[[nodiscard]] inline DecodedPng read_png(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw Error(Status::io_error, "read_png: '" + path + "' is a directory, not a file");
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(Status::io_error, "read_png: cannot open '" + path + "'");
  const std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(f)),
                                         std::istreambuf_iterator<char>());
  return decode_png(bytes.data(), bytes.size(), path);
}

/// Reads an 8-bit PNG (grey, grey+alpha, RGB, RGBA; palette expanded to RGB). Throws
/// `Error(unsupported)` for a 16-bit file.
[[nodiscard]] inline Image<std::uint8_t> read_png_u8(const std::string& path) {
  DecodedPng d = read_png(path);
  if (d.bit_depth != 8)
    throw Error(Status::unsupported, path + ": is a 16-bit PNG, expected 8-bit");
  return std::move(d.u8);
}

/// Reads a 16-bit PNG (e.g. a uint16 depth image, values as stored). An 8-bit file is
/// rejected with `Error(unsupported)` rather than silently promoted, since a depth image saved
/// as 8 bits has lost its range.
[[nodiscard]] inline Image<std::uint16_t> read_png_u16(const std::string& path) {
  DecodedPng d = read_png(path);
  if (d.bit_depth != 16)
    throw Error(Status::unsupported, path + ": is an 8-bit PNG, expected 16-bit");
  return std::move(d.u16);
}

/// Encodes an 8-bit image (1–4 channels: grey, grey+alpha, RGB, RGBA) as PNG bytes.
[[nodiscard]] inline std::vector<unsigned char> encode_png(const Image<std::uint8_t>& image) {
  return detail::encode_png_impl(image, "encode_png");
}
/// Encodes a 16-bit image (1–4 channels) as PNG bytes.
[[nodiscard]] inline std::vector<unsigned char> encode_png(const Image<std::uint16_t>& image) {
  return detail::encode_png_impl(image, "encode_png");
}
/// Writes an 8-bit image as a PNG file. Throws `Error(io_error)` on a write failure.
inline void write_png(const std::string& path, const Image<std::uint8_t>& image) {
  detail::write_bytes(path, detail::encode_png_impl(image, "write_png: " + path));
}
/// Writes a 16-bit image (e.g. depth in millimetres) as a PNG file.
inline void write_png(const std::string& path, const Image<std::uint16_t>& image) {
  detail::write_bytes(path, detail::encode_png_impl(image, "write_png: " + path));
}

}  // namespace cadfit
