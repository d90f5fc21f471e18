#pragma once
/// \file
/// `Image<T>`: a plain row-major, interleaved image buffer (no I/O, no libpng). Depth images
/// are `Image<std::uint16_t>` (raw sensor units) or `Image<float>` (metres); colour images are
/// `Image<std::uint8_t>` with 3 or 4 channels.

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// A `width × height` image with `channels` interleaved samples per pixel, stored row-major:
/// sample `(x, y, c)` is `data[(y·width + x)·channels + c]`. Pixel `(x, y)` is column x, row y,
/// with y growing downwards (the camera convention of `PinholeIntrinsics`).
/// Invariant (checked by `validate`): `data.size() == width·height·channels`.
/// Thread safety: a plain value; concurrent reads are safe.
template <class T>
struct Image {
  /// The sample type (`std::uint8_t` colour, `std::uint16_t` raw depth, `float` metric depth).
  using value_type = T;

  int width = 0;        ///< columns
  int height = 0;       ///< rows
  int channels = 1;     ///< interleaved samples per pixel
  std::vector<T> data;  ///< width·height·channels samples

  /// The empty 0 × 0 image with one channel.
  Image() = default;
  /// A `w × h × c` image filled with `fill`. Throws `Error(invalid_argument)` for a negative
  /// size or `c < 1`.
  Image(int w, int h, int c = 1, T fill = T{}) : width(w), height(h), channels(c) {
    if (w < 0 || h < 0 || c < 1)
      throw Error(Status::invalid_argument, "Image: invalid size " + std::to_string(w) + "x" +
                                                std::to_string(h) + "x" + std::to_string(c));
    data.assign(
        static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * static_cast<std::size_t>(c),
        fill);
  }

  /// Number of pixels, width·height.
  [[nodiscard]] std::size_t pixel_count() const noexcept {
    return static_cast<std::size_t>(width) * static_cast<std::size_t>(height);
  }
  /// True when the image has no pixels.
  [[nodiscard]] bool empty() const noexcept { return width <= 0 || height <= 0; }
  /// True when `(x, y)` is inside the image.
  [[nodiscard]] bool contains(int x, int y) const noexcept {
    return x >= 0 && y >= 0 && x < width && y < height;
  }
  /// Index into `data` of sample `(x, y, c)` (no bounds check).
  [[nodiscard]] std::size_t index(int x, int y, int c = 0) const noexcept {
    return (static_cast<std::size_t>(y) * static_cast<std::size_t>(width) +
            static_cast<std::size_t>(x)) *
               static_cast<std::size_t>(channels) +
           static_cast<std::size_t>(c);
  }
  /// Sample `(x, y, c)` (precondition: `contains(x, y)` and `0 ≤ c < channels`).
  [[nodiscard]] T& operator()(int x, int y, int c = 0) noexcept { return data[index(x, y, c)]; }
  /// Sample `(x, y, c)` (precondition: `contains(x, y)` and `0 ≤ c < channels`).
  [[nodiscard]] const T& operator()(int x, int y, int c = 0) const noexcept {
    return data[index(x, y, c)];
  }

  /// Throws `Error(invalid_argument)` naming `what` when the sizes and the buffer disagree.
  void validate(const std::string& what = "image") const {
    if (width < 0 || height < 0 || channels < 1 ||
        data.size() != pixel_count() * static_cast<std::size_t>(channels))
      throw Error(Status::invalid_argument, what + ": buffer of " + std::to_string(data.size()) +
                                                " samples does not match " + std::to_string(width) +
                                                "x" + std::to_string(height) + "x" +
                                                std::to_string(channels));
  }
};

using ImageU8 = Image<std::uint8_t>;    ///< 8-bit grey / RGB / RGBA
using ImageU16 = Image<std::uint16_t>;  ///< 16-bit depth (raw units, e.g. millimetres)
using ImageF = Image<float>;            ///< floating-point depth (metres)

}  // namespace cadfit
