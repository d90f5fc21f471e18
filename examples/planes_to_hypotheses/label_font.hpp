// A 5×7 pixel font for the labels and legend of cadfit-planes' top view: upper-case letters
// (lower case is drawn as upper case), digits and . , / _ - : % ( ) = + and space; any other
// character is drawn as a box. Scaled by an integer factor.
#pragma once
#include <cctype>
#include <cstdint>
#include <string_view>

#include <cadfit/image/image.hpp>
#include <cadfit/viz/draw.hpp>

namespace cadfit_examples {

/// Seven rows of five bits (bit 4 = the leftmost column) of character `c`.
inline const std::uint8_t* glyph(char c) {
  struct G {
    char c;
    std::uint8_t rows[7];
  };
  static const G font[] = {
      {'A', {14, 17, 17, 31, 17, 17, 17}}, {'B', {30, 17, 17, 30, 17, 17, 30}},
      {'C', {14, 17, 16, 16, 16, 17, 14}}, {'D', {30, 17, 17, 17, 17, 17, 30}},
      {'E', {31, 16, 16, 30, 16, 16, 31}}, {'F', {31, 16, 16, 30, 16, 16, 16}},
      {'G', {14, 17, 16, 23, 17, 17, 15}}, {'H', {17, 17, 17, 31, 17, 17, 17}},
      {'I', {14, 4, 4, 4, 4, 4, 14}},      {'J', {7, 2, 2, 2, 2, 18, 12}},
      {'K', {17, 18, 20, 24, 20, 18, 17}}, {'L', {16, 16, 16, 16, 16, 16, 31}},
      {'M', {17, 27, 21, 21, 17, 17, 17}}, {'N', {17, 17, 25, 21, 19, 17, 17}},
      {'O', {14, 17, 17, 17, 17, 17, 14}}, {'P', {30, 17, 17, 30, 16, 16, 16}},
      {'Q', {14, 17, 17, 17, 21, 18, 13}}, {'R', {30, 17, 17, 30, 20, 18, 17}},
      {'S', {15, 16, 16, 14, 1, 1, 30}},   {'T', {31, 4, 4, 4, 4, 4, 4}},
      {'U', {17, 17, 17, 17, 17, 17, 14}}, {'V', {17, 17, 17, 17, 17, 10, 4}},
      {'W', {17, 17, 17, 21, 21, 21, 10}}, {'X', {17, 17, 10, 4, 10, 17, 17}},
      {'Y', {17, 17, 10, 4, 4, 4, 4}},     {'Z', {31, 1, 2, 4, 8, 16, 31}},
      {'0', {14, 17, 19, 21, 25, 17, 14}}, {'1', {4, 12, 4, 4, 4, 4, 14}},
      {'2', {14, 17, 1, 2, 4, 8, 31}},     {'3', {31, 2, 4, 2, 1, 17, 14}},
      {'4', {2, 6, 10, 18, 31, 2, 2}},     {'5', {31, 16, 30, 1, 1, 17, 14}},
      {'6', {6, 8, 16, 30, 17, 17, 14}},   {'7', {31, 1, 2, 4, 8, 8, 8}},
      {'8', {14, 17, 17, 14, 17, 17, 14}}, {'9', {14, 17, 17, 15, 1, 2, 12}},
      {'.', {0, 0, 0, 0, 0, 12, 12}},      {',', {0, 0, 0, 0, 12, 4, 8}},
      {'/', {0, 1, 2, 4, 8, 16, 0}},       {'_', {0, 0, 0, 0, 0, 0, 31}},
      {'-', {0, 0, 0, 31, 0, 0, 0}},       {':', {0, 12, 12, 0, 12, 12, 0}},
      {'%', {24, 25, 2, 4, 8, 19, 3}},     {'(', {2, 4, 8, 8, 8, 4, 2}},
      {')', {8, 4, 2, 2, 2, 4, 8}},        {'=', {0, 0, 31, 0, 31, 0, 0}},
      {'+', {0, 4, 4, 31, 4, 4, 0}},       {' ', {0, 0, 0, 0, 0, 0, 0}},
  };
  static const std::uint8_t box[7] = {31, 17, 17, 17, 17, 17, 31};
  const char u = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
  for (const G& g : font)
    if (g.c == u) return g.rows;
  return box;
}

/// Width in pixels of `text` drawn at `scale` (6 columns a character, the last one blank).
inline int text_width(std::string_view text, int scale) {
  return static_cast<int>(text.size()) * 6 * scale;
}

/// Draws `text` with its top-left corner at (x, y); pixels outside the image are skipped.
inline void draw_text(cadfit::Image<std::uint8_t>& im, int x, int y, std::string_view text,
                      const cadfit::Rgb& colour, int scale = 1) {
  for (const char c : text) {
    const std::uint8_t* rows = glyph(c);
    for (int r = 0; r < 7; ++r)
      for (int col = 0; col < 5; ++col)
        if (rows[r] & (16 >> col))
          for (int dy = 0; dy < scale; ++dy)
            for (int dx = 0; dx < scale; ++dx)
              cadfit::draw_dot(im, x + col * scale + dx, y + r * scale + dy, colour);
    x += 6 * scale;
  }
}

}  // namespace cadfit_examples
