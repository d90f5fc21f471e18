#pragma once
/// \file
/// Detection masks: the `Mask` type, and masks from a box, a binary mask image, an
/// instance-id (label) image and YOLOv8 segmentation text; scan-line polygon fill; erosion and
/// dilation of a mask border.
///
/// Coordinates: a box or polygon is given in continuous image coordinates in which pixel
/// `(u, v)` covers `[u, u+1) × [v, v+1)`; a pixel belongs to the region when its centre
/// `(u + 0.5, v + 0.5)` does (the convention of detectors such as YOLO and of COCO polygons).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <istream>
#include <map>
#include <optional>
#include <sstream>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"

namespace cadfit {

/// A binary mask over a `width × height` image: `data[v·width + u]` is non-zero inside.
/// Invariant: `data.size() == width·height`. Thread safety: a plain value.
struct Mask {
  int width = 0;                   ///< columns
  int height = 0;                  ///< rows
  std::vector<std::uint8_t> data;  ///< row-major, 0 = outside, non-zero = inside

  /// The empty 0 × 0 mask.
  Mask() = default;
  /// A `w × h` mask, every pixel set to `value`. Throws for a negative size.
  Mask(int w, int h, bool value = false) : width(w), height(h) {
    if (w < 0 || h < 0)
      throw Error(Status::invalid_argument,
                  "Mask: invalid size " + std::to_string(w) + "x" + std::to_string(h));
    data.assign(static_cast<std::size_t>(w) * static_cast<std::size_t>(h), value ? 1 : 0);
  }
  /// Whether pixel `(u, v)` is inside (precondition: in range).
  [[nodiscard]] bool at(int u, int v) const noexcept {
    return data[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) +
                static_cast<std::size_t>(u)] != 0;
  }
  /// Sets pixel `(u, v)` (precondition: in range).
  void set(int u, int v, bool inside = true) noexcept {
    data[static_cast<std::size_t>(v) * static_cast<std::size_t>(width) +
         static_cast<std::size_t>(u)] = inside ? 1 : 0;
  }
  /// Number of pixels inside. O(width·height).
  [[nodiscard]] std::size_t count() const noexcept {
    return static_cast<std::size_t>(
        std::count_if(data.begin(), data.end(), [](std::uint8_t x) { return x != 0; }));
  }
  /// Throws `Error(invalid_argument)` naming `what` when the buffer does not match the size.
  void validate(const std::string& what = "mask") const {
    if (width < 0 || height < 0 ||
        data.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height))
      throw Error(Status::invalid_argument, what + ": buffer of " + std::to_string(data.size()) +
                                                " entries does not match " + std::to_string(width) +
                                                "x" + std::to_string(height));
  }
};

/// An axis-aligned box in continuous pixel coordinates (`x1 ≤ x2`, `y1 ≤ y2`), e.g. a detector's
/// `xyxy` output. Pixel `(u, v)` is inside when `x1 ≤ u + 0.5 < x2` and `y1 ≤ v + 0.5 < y2`.
struct PixelBox {
  /// Left, top, right, bottom edges in pixels (x right, y down, origin at the top-left corner of
  /// pixel (0, 0)); the all-zero default is the empty box.
  double x1 = 0, y1 = 0, x2 = 0, y2 = 0;
};

/// The mask of the pixels whose centres lie in `box`, clipped to the image. Throws
/// `Error(invalid_argument)` for a non-finite box, `x2 < x1` / `y2 < y1`, or a negative size.
/// O(width·height).
[[nodiscard]] inline Mask mask_from_box(const PixelBox& box, int width, int height) {
  if (!(std::isfinite(box.x1) && std::isfinite(box.y1) && std::isfinite(box.x2) &&
        std::isfinite(box.y2)))
    throw Error(Status::invalid_argument, "mask_from_box: box has a non-finite coordinate");
  if (box.x2 < box.x1 || box.y2 < box.y1)
    throw Error(Status::invalid_argument,
                "mask_from_box: box corners are swapped (need x1 <= x2, y1 <= y2)");
  Mask m(width, height);
  // u + 0.5 >= x1  <=>  u >= ceil(x1 - 0.5);  u + 0.5 < x2  <=>  u < ceil(x2 - 0.5).
  const auto lo = [](double a, int n) {
    return static_cast<int>(std::clamp(std::ceil(a - 0.5), 0.0, double(n)));
  };
  const int u0 = lo(box.x1, width), u1 = lo(box.x2, width);
  const int v0 = lo(box.y1, height), v1 = lo(box.y2, height);
  for (int v = v0; v < v1; ++v)
    for (int u = u0; u < u1; ++u) m.set(u, v);
  return m;
}

/// The mask of a binary mask image: pixel inside when channel 0 is greater than `threshold`
/// (default 0: any non-zero value). Multi-channel images use their first channel.
/// O(width·height).
template <class T>
[[nodiscard]] Mask mask_from_image(const Image<T>& image, T threshold = T{}) {
  image.validate("mask_from_image: image");
  Mask m(image.width, image.height);
  for (int v = 0; v < image.height; ++v)
    for (int u = 0; u < image.width; ++u) m.set(u, v, image(u, v, 0) > threshold);
  return m;
}

/// The mask of the pixels of an instance-id (label) image equal to `id` (channel 0).
/// O(width·height).
template <class T>
[[nodiscard]] Mask mask_from_label(const Image<T>& labels, T id) {
  labels.validate("mask_from_label: labels");
  Mask m(labels.width, labels.height);
  for (int v = 0; v < labels.height; ++v)
    for (int u = 0; u < labels.width; ++u) m.set(u, v, labels(u, v, 0) == id);
  return m;
}

/// One mask per distinct id of an instance-id image other than `background`, in increasing id
/// order. O(width·height·log(ids)) plus one mask per id.
template <class T>
[[nodiscard]] std::vector<std::pair<T, Mask>> instance_masks(const Image<T>& labels,
                                                             T background = T{}) {
  labels.validate("instance_masks: labels");
  std::map<T, Mask> by_id;
  for (int v = 0; v < labels.height; ++v)
    for (int u = 0; u < labels.width; ++u) {
      const T id = labels(u, v, 0);
      if (id == background) continue;
      auto it = by_id.find(id);
      if (it == by_id.end()) it = by_id.emplace(id, Mask(labels.width, labels.height)).first;
      it->second.set(u, v);
    }
  return {std::make_move_iterator(by_id.begin()), std::make_move_iterator(by_id.end())};
}

/// Polygon fill rule.
enum class FillRule {
  even_odd,  ///< inside when a ray crosses the outline an odd number of times
  nonzero,   ///< inside when the outline's winding number is not zero
};

/// Fills the polygon `vertices` (continuous pixel coordinates, closed implicitly, either
/// orientation) into `mask`, setting every pixel whose centre is inside (scan-line fill
/// sampled at pixel centres; a centre exactly on a left edge is inside, on a right edge
/// outside). Fewer than 3 vertices fill nothing. Throws for a non-finite vertex.
/// O(rows·edges + filled pixels).
inline void fill_polygon(Mask& mask, const std::vector<Eigen::Vector2d>& vertices,
                         FillRule rule = FillRule::even_odd) {
  const std::size_t n = vertices.size();
  for (const auto& p : vertices)
    if (!p.allFinite()) throw Error(Status::invalid_argument, "fill_polygon: non-finite vertex");
  if (n < 3 || mask.width == 0 || mask.height == 0) return;
  double ymin = vertices[0].y(), ymax = ymin;
  for (const auto& p : vertices) ymin = std::min(ymin, p.y()), ymax = std::max(ymax, p.y());
  const int v0 = std::max(0, static_cast<int>(std::ceil(ymin - 0.5)));
  const int v1 = std::min(mask.height - 1, static_cast<int>(std::floor(ymax - 0.5)));
  std::vector<std::pair<double, int>> crossings;  // (x, winding direction)
  crossings.reserve(n);
  for (int v = v0; v <= v1; ++v) {
    const double y = v + 0.5;
    crossings.clear();
    for (std::size_t i = 0; i < n; ++i) {
      const Eigen::Vector2d& a = vertices[i];
      const Eigen::Vector2d& b = vertices[(i + 1) % n];
      // Half-open rule in y: an edge covers [min y, max y), so shared vertices count once.
      if ((a.y() <= y && b.y() > y) || (b.y() <= y && a.y() > y)) {
        const double x = a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
        crossings.emplace_back(x, b.y() > a.y() ? 1 : -1);
      }
    }
    std::sort(crossings.begin(), crossings.end());
    int winding = 0;
    for (std::size_t k = 0; k + 1 <= crossings.size(); ++k) {
      winding += rule == FillRule::even_odd ? 1 : crossings[k].second;
      const bool inside = rule == FillRule::even_odd ? (winding % 2) != 0 : winding != 0;
      if (!inside || k + 1 == crossings.size()) continue;
      // Pixels with centre in [x_k, x_{k+1}).
      const double xa = crossings[k].first, xb = crossings[k + 1].first;
      const int ua = std::max(0, static_cast<int>(std::ceil(xa - 0.5)));
      const int ub = std::min(mask.width, static_cast<int>(std::ceil(xb - 0.5)));
      for (int u = ua; u < ub; ++u) mask.set(u, v);
    }
  }
}

/// A new `width × height` mask holding the filled polygon (see `fill_polygon`).
[[nodiscard]] inline Mask mask_from_polygon(const std::vector<Eigen::Vector2d>& vertices, int width,
                                            int height, FillRule rule = FillRule::even_odd) {
  Mask m(width, height);
  fill_polygon(m, vertices, rule);
  return m;
}

/// One object of a YOLO text label/prediction file.
struct YoloDetection {
  int class_id = 0;                      ///< the class index (first token)
  std::vector<Eigen::Vector2d> polygon;  ///< outline, normalised coordinates in [0, 1]
  std::optional<double> confidence;      ///< present when the line carried a trailing score
  int line = 0;                          ///< 1-based line number in the source

  /// The polygon in pixel coordinates of a `width × height` image.
  [[nodiscard]] std::vector<Eigen::Vector2d> pixel_polygon(int width, int height) const {
    std::vector<Eigen::Vector2d> p(polygon.size());
    for (std::size_t i = 0; i < p.size(); ++i)
      p[i] = polygon[i].cwiseProduct(Eigen::Vector2d(width, height));
    return p;
  }
  /// The rasterised mask in a `width × height` image.
  [[nodiscard]] Mask mask(int width, int height, FillRule rule = FillRule::even_odd) const {
    return mask_from_polygon(pixel_polygon(width, height), width, height, rule);
  }
};

/// Parses YOLOv8 text output, one object per line: `class x1 y1 x2 y2 ... xn yn [conf]`
/// (segmentation, n ≥ 3 normalised polygon points; `save_conf` appends a confidence, making the
/// count of numbers after the class odd) or `class cx cy w h [conf]` (detection box, normalised
/// centre and size, returned as its 4-corner polygon). Blank lines and lines starting with `#`
/// are skipped. Throws `Error(parse_error)` naming `source` and the line for a non-integer
/// class, a token that is not a number, a non-finite value, a coordinate outside [0, 1] (by more
/// than 1e-3: probably pixel coordinates), or too few coordinates. O(size of the text).
[[nodiscard]] inline std::vector<YoloDetection> parse_yolo(
    std::istream& in, const std::string& source = "yolo text") {
  std::vector<YoloDetection> out;
  std::string text;
  std::vector<double> numbers;
  int line_no = 0;
  while (std::getline(in, text)) {
    ++line_no;
    const auto first = text.find_first_not_of(" \t\r");
    if (first == std::string::npos || text[first] == '#') continue;
    const std::string where = source + ":" + std::to_string(line_no) + ": ";
    std::istringstream ls(text);
    std::string tok;
    ls >> tok;
    YoloDetection det;
    det.line = line_no;
    {
      std::size_t used = 0;
      long cls = -1;
      try {
        cls = std::stol(tok, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != tok.size() || cls < 0 || cls > 1000000)
        throw Error(Status::parse_error,
                    where + "class '" + tok + "' is not an integer in [0, 1000000]");
      det.class_id = static_cast<int>(cls);
    }
    numbers.clear();
    while (ls >> tok) {
      std::size_t used = 0;
      double x = 0;
      try {
        x = std::stod(tok, &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != tok.size())
        throw Error(Status::parse_error, where + "'" + tok + "' is not a number");
      if (!std::isfinite(x))
        throw Error(Status::parse_error, where + "non-finite value '" + tok + "'");
      numbers.push_back(x);
    }
    std::size_t m = numbers.size();
    if (m == 5 || (m >= 7 && m % 2 == 1)) {
      det.confidence = numbers.back();
      --m;
    }
    if (m != 4 && (m < 6 || m % 2 != 0))
      throw Error(Status::parse_error,
                  where + "expected 'class cx cy w h' or 'class x1 y1 x2 y2 x3 y3 ...' (got " +
                      std::to_string(numbers.size()) + " numbers after the class)");
    for (std::size_t i = 0; i < m; ++i)
      if (numbers[i] < -1e-3 || numbers[i] > 1 + 1e-3)
        throw Error(Status::parse_error,
                    where + "coordinate " + std::to_string(numbers[i]) +
                        " is outside [0, 1] (YOLO coordinates are normalised)");
    if (m == 4) {
      const double cx = numbers[0], cy = numbers[1], hw = numbers[2] / 2, hh = numbers[3] / 2;
      det.polygon = {
          {cx - hw, cy - hh}, {cx + hw, cy - hh}, {cx + hw, cy + hh}, {cx - hw, cy + hh}};
    } else {
      for (std::size_t i = 0; i < m; i += 2) det.polygon.emplace_back(numbers[i], numbers[i + 1]);
    }
    out.push_back(std::move(det));
  }
  return out;
}

/// Parses a YOLO text file (see `parse_yolo(std::istream&, ...)`); throws `Error(io_error)`
/// when the file cannot be opened.
[[nodiscard]] inline std::vector<YoloDetection> read_yolo(const std::string& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw Error(Status::io_error, "read_yolo: '" + path + "' is a directory, not a file");
  std::ifstream in(path);
  if (!in) throw Error(Status::io_error, "read_yolo: cannot open '" + path + "'");
  return parse_yolo(in, path);
}

namespace detail {
/// Erodes `inside` (1 = set) by a Euclidean disc of radius r; pixels beyond the image border
/// count as `outside_value`. Uses per-row prefix counts: O(width·height·min(r, w + h)).
inline Mask erode_disc(const Mask& mask, int r, bool outside_value) {
  const int w = mask.width, h = mask.height;
  // A disc wider than the image reaches every pixel of it from any pixel, so every radius past
  // w + h erodes alike: clamp (this also bounds the work and the disc table).
  r = static_cast<int>(std::min<long long>(r, static_cast<long long>(w) + h));
  Mask out(w, h);
  // prefix[v][u] = number of unset pixels in row v before column u.
  std::vector<int> prefix(static_cast<std::size_t>(w + 1) * static_cast<std::size_t>(h));
  for (int v = 0; v < h; ++v) {
    int* row = prefix.data() + static_cast<std::size_t>(v) * static_cast<std::size_t>(w + 1);
    row[0] = 0;
    for (int u = 0; u < w; ++u) row[u + 1] = row[u] + (mask.at(u, v) ? 0 : 1);
  }
  std::vector<int> half(static_cast<std::size_t>(r + 1));
  for (int dy = 0; dy <= r; ++dy)
    half[static_cast<std::size_t>(dy)] = static_cast<int>(std::floor(std::sqrt(
        static_cast<double>(static_cast<long long>(r) * r - static_cast<long long>(dy) * dy))));
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      if (!mask.at(u, v)) continue;
      bool keep = true;
      for (int dy = -r; dy <= r && keep; ++dy) {
        const int y = v + dy;
        const int hw = half[static_cast<std::size_t>(std::abs(dy))];
        if (y < 0 || y >= h) {
          keep = outside_value;
          continue;
        }
        if (!outside_value && (u - hw < 0 || u + hw >= w)) {
          keep = false;
          continue;
        }
        const int a = std::max(0, u - hw), b = std::min(w, u + hw + 1);
        const int* row =
            prefix.data() + static_cast<std::size_t>(y) * static_cast<std::size_t>(w + 1);
        keep = row[b] - row[a] == 0;
      }
      out.set(u, v, keep);
    }
  return out;
}
}  // namespace detail

/// Erodes a mask by a disc of `radius_px` pixels: a pixel stays when every pixel within
/// Euclidean distance `radius_px` is inside. Depth at a mask border mixes foreground and
/// background, so eroding by 2–4 pixels before back-projection removes most mixed pixels.
/// Pixels beyond the image border do not erode (an object cut by the image edge keeps its edge).
/// radius 0 returns the mask. Throws for a negative radius. O(width·height·radius).
[[nodiscard]] inline Mask erode_mask(const Mask& mask, int radius_px) {
  mask.validate("erode_mask: mask");
  if (radius_px < 0) throw Error(Status::invalid_argument, "erode_mask: radius must be >= 0");
  if (radius_px == 0) return mask;
  return detail::erode_disc(mask, radius_px, true);
}

/// Dilates a mask by a disc of `radius_px` pixels (the complement of eroding the complement).
/// Throws for a negative radius. O(width·height·radius).
[[nodiscard]] inline Mask dilate_mask(const Mask& mask, int radius_px) {
  mask.validate("dilate_mask: mask");
  if (radius_px < 0) throw Error(Status::invalid_argument, "dilate_mask: radius must be >= 0");
  if (radius_px == 0) return mask;
  Mask inv = mask;
  for (auto& x : inv.data) x = x ? 0 : 1;
  Mask e = detail::erode_disc(inv, radius_px, true);
  for (auto& x : e.data) x = x ? 0 : 1;
  return e;
}

/// The tightest box (in `PixelBox` continuous coordinates) holding every set pixel, or
/// `std::nullopt` for an empty mask.
///
/// Each row is first tested whole (its bytes OR-ed eight at a time, which the compiler
/// vectorises), and only a row with a set pixel is searched for its first set pixel left of the
/// box so far and its last one right of it: every scoring of a pose (`depth_consistency`,
/// `view_evidence`) asks for the box of a full-image mask, which the pixel-by-pixel loop made
/// two thirds of their time.
[[nodiscard]] inline std::optional<PixelBox> mask_bounding_box(const Mask& mask) {
  const auto w = static_cast<std::size_t>(std::max(mask.width, 0));
  int u0 = mask.width, v0 = mask.height, u1 = -1, v1 = -1;
  for (int v = 0; v < mask.height; ++v) {
    const std::uint8_t* row = mask.data.data() + static_cast<std::size_t>(v) * w;
    std::uint64_t any = 0;
    std::size_t i = 0;
    for (; i + 8 <= w; i += 8) {
      std::uint64_t x;
      std::memcpy(&x, row + i, 8);
      any |= x;
    }
    for (; i < w; ++i) any |= row[i];
    if (!any) continue;
    if (v0 > v) v0 = v;
    v1 = v;
    for (int u = 0; u < u0; ++u)
      if (row[u]) {
        u0 = u;
        break;
      }
    for (int u = mask.width - 1; u > u1; --u)
      if (row[u]) {
        u1 = u;
        break;
      }
  }
  if (u1 < 0) return std::nullopt;
  return PixelBox{double(u0), double(v0), double(u1 + 1), double(v1 + 1)};
}

}  // namespace cadfit
