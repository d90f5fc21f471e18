#pragma once
/// \file
/// Text labels on pictures: a built-in 5×7 pixel font (digits, letters drawn as capitals, and
/// the punctuation of model names and numbers), so the pictures a user looks at can say which
/// panel is which and which model sits where, with no font library.

#include <algorithm>
#include <array>
#include <cctype>
#include <cstdint>
#include <string>
#include <string_view>

#include "cadfit/core/status.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/viz/draw.hpp"

namespace cadfit {

namespace detail {
/// The glyph of `c` (7 rows of 5 columns, '#' = ink); letters map to capitals, characters
/// without a glyph to '?'.
inline const std::array<std::string_view, 7>& glyph(char c) {
  struct Entry {
    char c;
    std::array<std::string_view, 7> rows;
  };
  static const Entry font[] = {
      {' ', {".....", ".....", ".....", ".....", ".....", ".....", "....."}},
      {'0', {".###.", "#...#", "#..##", "#.#.#", "##..#", "#...#", ".###."}},
      {'1', {"..#..", ".##..", "..#..", "..#..", "..#..", "..#..", ".###."}},
      {'2', {".###.", "#...#", "....#", "...#.", "..#..", ".#...", "#####"}},
      {'3', {"#####", "...#.", "..#..", "...#.", "....#", "#...#", ".###."}},
      {'4', {"...#.", "..##.", ".#.#.", "#..#.", "#####", "...#.", "...#."}},
      {'5', {"#####", "#....", "####.", "....#", "....#", "#...#", ".###."}},
      {'6', {"..##.", ".#...", "#....", "####.", "#...#", "#...#", ".###."}},
      {'7', {"#####", "....#", "...#.", "..#..", ".#...", ".#...", ".#..."}},
      {'8', {".###.", "#...#", "#...#", ".###.", "#...#", "#...#", ".###."}},
      {'9', {".###.", "#...#", "#...#", ".####", "....#", "...#.", ".##.."}},
      {'A', {".###.", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"}},
      {'B', {"####.", "#...#", "#...#", "####.", "#...#", "#...#", "####."}},
      {'C', {".###.", "#...#", "#....", "#....", "#....", "#...#", ".###."}},
      {'D', {"###..", "#..#.", "#...#", "#...#", "#...#", "#..#.", "###.."}},
      {'E', {"#####", "#....", "#....", "####.", "#....", "#....", "#####"}},
      {'F', {"#####", "#....", "#....", "####.", "#....", "#....", "#...."}},
      {'G', {".###.", "#...#", "#....", "#.###", "#...#", "#...#", ".####"}},
      {'H', {"#...#", "#...#", "#...#", "#####", "#...#", "#...#", "#...#"}},
      {'I', {".###.", "..#..", "..#..", "..#..", "..#..", "..#..", ".###."}},
      {'J', {"..###", "...#.", "...#.", "...#.", "...#.", "#..#.", ".##.."}},
      {'K', {"#...#", "#..#.", "#.#..", "##...", "#.#..", "#..#.", "#...#"}},
      {'L', {"#....", "#....", "#....", "#....", "#....", "#....", "#####"}},
      {'M', {"#...#", "##.##", "#.#.#", "#.#.#", "#...#", "#...#", "#...#"}},
      {'N', {"#...#", "#...#", "##..#", "#.#.#", "#..##", "#...#", "#...#"}},
      {'O', {".###.", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."}},
      {'P', {"####.", "#...#", "#...#", "####.", "#....", "#....", "#...."}},
      {'Q', {".###.", "#...#", "#...#", "#...#", "#.#.#", "#..#.", ".##.#"}},
      {'R', {"####.", "#...#", "#...#", "####.", "#.#..", "#..#.", "#...#"}},
      {'S', {".####", "#....", "#....", ".###.", "....#", "....#", "####."}},
      {'T', {"#####", "..#..", "..#..", "..#..", "..#..", "..#..", "..#.."}},
      {'U', {"#...#", "#...#", "#...#", "#...#", "#...#", "#...#", ".###."}},
      {'V', {"#...#", "#...#", "#...#", "#...#", "#...#", ".#.#.", "..#.."}},
      {'W', {"#...#", "#...#", "#...#", "#.#.#", "#.#.#", "#.#.#", ".#.#."}},
      {'X', {"#...#", "#...#", ".#.#.", "..#..", ".#.#.", "#...#", "#...#"}},
      {'Y', {"#...#", "#...#", ".#.#.", "..#..", "..#..", "..#..", "..#.."}},
      {'Z', {"#####", "....#", "...#.", "..#..", ".#...", "#....", "#####"}},
      {'_', {".....", ".....", ".....", ".....", ".....", ".....", "#####"}},
      {'-', {".....", ".....", ".....", "#####", ".....", ".....", "....."}},
      {'.', {".....", ".....", ".....", ".....", ".....", ".##..", ".##.."}},
      {',', {".....", ".....", ".....", ".....", ".##..", "..#..", ".#..."}},
      {':', {".....", ".##..", ".##..", ".....", ".##..", ".##..", "....."}},
      {'=', {".....", ".....", "#####", ".....", "#####", ".....", "....."}},
      {'/', {".....", "....#", "...#.", "..#..", ".#...", "#....", "....."}},
      {'%', {"##...", "##..#", "...#.", "..#..", ".#...", "#..##", "...##"}},
      {'(', {"...#.", "..#..", ".#...", ".#...", ".#...", "..#..", "...#."}},
      {')', {".#...", "..#..", "...#.", "...#.", "...#.", "..#..", ".#..."}},
      {'+', {".....", "..#..", "..#..", "#####", "..#..", "..#..", "....."}},
      {'!', {"..#..", "..#..", "..#..", "..#..", "..#..", ".....", "..#.."}},
      {'?', {".###.", "#...#", "....#", "...#.", "..#..", ".....", "..#.."}},
      {'#', {".#.#.", ".#.#.", "#####", ".#.#.", "#####", ".#.#.", ".#.#."}},
  };
  const char u = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (const Entry& e : font)
    if (e.c == u) return e.rows;
  for (const Entry& e : font)
    if (e.c == '?') return e.rows;
  return font[0].rows;
}
}  // namespace detail

/// Width in pixels of `text` drawn by `draw_text` at `scale` (6 columns a character, the last
/// without its gap; 0 for an empty text).
[[nodiscard]] inline int text_width(std::string_view text, int scale = 1) noexcept {
  return text.empty() ? 0 : (6 * static_cast<int>(text.size()) - 1) * scale;
}

/// Draws `text` with its top-left corner at pixel (x, y) in the built-in 5×7 font, each font
/// pixel a `scale`×`scale` block in `colour`, on a filled box of `background` one font pixel
/// wider on every side (unless `background` is null), so the label reads over any image. Letters
/// come out as capitals; a character without a glyph as '?'. Pixels outside the image are
/// clipped. Throws `Error(invalid_argument)` for a picture that is not 8-bit RGB/RGBA or a
/// scale outside [1, 16]. O(text length × scale²).
inline void draw_text(Image<std::uint8_t>& image, int x, int y, std::string_view text,
                      const Rgb& colour, int scale = 1, const Rgb* background = nullptr) {
  detail::require_rgb(image, "draw_text: image");
  if (scale < 1 || scale > 16)
    throw Error(Status::invalid_argument, "draw_text: scale must be in [1, 16]");
  if (text.empty()) return;
  if (background) {
    const int x0 = x - scale, y0 = y - scale, x1 = x + text_width(text, scale) + scale,
              y1 = y + 8 * scale;
    for (int v = std::max(0, y0); v < std::min(image.height, y1); ++v)
      for (int u = std::max(0, x0); u < std::min(image.width, x1); ++u)
        detail::put(image, u, v, *background);
  }
  for (std::size_t i = 0; i < text.size(); ++i) {
    const auto& rows = detail::glyph(text[i]);
    const int gx = x + static_cast<int>(i) * 6 * scale;
    for (int r = 0; r < 7; ++r)
      for (int c = 0; c < 5; ++c) {
        if (rows[static_cast<std::size_t>(r)][static_cast<std::size_t>(c)] != '#') continue;
        for (int dy = 0; dy < scale; ++dy)
          for (int dx = 0; dx < scale; ++dx) {
            const int u = gx + c * scale + dx, v = y + r * scale + dy;
            if (u >= 0 && v >= 0 && u < image.width && v < image.height)
              detail::put(image, u, v, colour);
          }
      }
  }
}

}  // namespace cadfit
