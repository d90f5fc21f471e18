// Drawing helpers: lines, mask blending, projected points, depth colouring.
#include <vector>

#include <cadfit/cloud/eigen.hpp>
#include <cadfit/viz/draw.hpp>

#include "support/catch.hpp"

TEST_CASE("draw_line, blend_mask, draw_points and colorize_depth", "[image][draw]") {
  cadfit::Image<std::uint8_t> im(20, 10, 3, 0);
  const cadfit::Rgb red{255, 0, 0};
  cadfit::draw_line(im, 2, 3, 12, 8, red);
  int lit = 0;
  for (int y = 0; y < 10; ++y)
    for (int x = 0; x < 20; ++x) lit += im(x, y, 0) == 255 ? 1 : 0;
  CHECK(lit == 11);  // max(|dx|, |dy|) + 1 pixels
  CHECK(im(2, 3, 0) == 255);
  CHECK(im(12, 8, 0) == 255);
  cadfit::draw_line(im, -5, 0, 30, 0, red);  // clipped, no crash
  CHECK(im(19, 0, 0) == 255);

  cadfit::Mask m(20, 10);
  m.set(5, 5);
  cadfit::blend_mask(im, m, {0, 200, 100}, 0.5);
  CHECK(im(5, 5, 1) == 100);
  CHECK(im(5, 5, 2) == 50);
  CHECK_THROWS_AS(cadfit::blend_mask(im, cadfit::Mask(3, 3), red), cadfit::Error);

  const cadfit::PinholeIntrinsics K{10, 10, 9.5, 4.5, 20, 10, {}};
  std::vector<Eigen::Vector3d> pts = {{0, 0, 1}, {0.25, 0.15, 1}, {0, 0, -1}};
  cadfit::Image<std::uint8_t> canvas(20, 10, 3, 0);
  const auto drawn =
      cadfit::draw_points(canvas, K, pts, cadfit::Similarity3d::identity(), {0, 0, 255});
  CHECK(drawn == 2);
  CHECK(canvas(10, 5, 2) == 255);  // round(9.5) = 10, round(4.5) = 5
  CHECK(canvas(12, 6, 2) == 255);  // (12, 6)

  cadfit::Image<float> depth(3, 1, 1, 0.f);
  depth(1, 0) = 0.5f;
  depth(2, 0) = 2.0f;
  const auto c = cadfit::colorize_depth(depth, 0.5, 2.0);
  CHECK(c(0, 0, 0) + c(0, 0, 1) + c(0, 0, 2) == 0);
  CHECK(c(1, 0, 2) == 255);  // near: blue
  CHECK(c(2, 0, 0) == 255);  // far: red
  cadfit::Image<std::uint8_t> grey(2, 2, 1);
  CHECK_THROWS_AS(cadfit::draw_dot(grey, 0, 0, red), cadfit::Error);
}
