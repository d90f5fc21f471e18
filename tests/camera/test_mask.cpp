// Masks: boxes, binary and label images, polygon fill (against brute-force point-in-polygon),
// YOLO text parsing and erosion / dilation (against brute force).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <numbers>
#include <random>
#include <sstream>
#include <string>
#include <vector>

#include <cadfit/camera/mask.hpp>

#include "support/catch.hpp"
#include "support/status.hpp"

namespace {

using cadfit_test::contains;

using Poly = std::vector<Eigen::Vector2d>;

// Brute-force references, evaluated at the pixel centre (u + 0.5, v + 0.5).
int crossings_and_winding(const Poly& p, double x, double y, int* winding) {
  int cross = 0, wind = 0;
  for (std::size_t i = 0; i < p.size(); ++i) {
    const auto& a = p[i];
    const auto& b = p[(i + 1) % p.size()];
    const bool up = a.y() <= y && b.y() > y, down = b.y() <= y && a.y() > y;
    if (!up && !down) continue;
    const double xi = a.x() + (y - a.y()) * (b.x() - a.x()) / (b.y() - a.y());
    if (xi <= x) {  // crossing at or left of the sample: the left edge counts as inside
      ++cross;
      wind += up ? 1 : -1;
    }
  }
  *winding = wind;
  return cross;
}

Poly random_polygon(std::mt19937& rng, int n, double w, double h) {
  std::uniform_real_distribution<double> ux(-5, w + 5), uy(-5, h + 5);
  Poly p;
  for (int i = 0; i < n; ++i) p.emplace_back(ux(rng), uy(rng));
  return p;
}

bool brute_eroded(const cadfit::Mask& m, int u, int v, int r) {
  if (!m.at(u, v)) return false;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      if (dx * dx + dy * dy > r * r) continue;
      const int x = u + dx, y = v + dy;
      if (x < 0 || y < 0 || x >= m.width || y >= m.height) continue;
      if (!m.at(x, y)) return false;
    }
  return true;
}

bool brute_dilated(const cadfit::Mask& m, int u, int v, int r) {
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      if (dx * dx + dy * dy > r * r) continue;
      const int x = u + dx, y = v + dy;
      if (x < 0 || y < 0 || x >= m.width || y >= m.height) continue;
      if (m.at(x, y)) return true;
    }
  return false;
}

}  // namespace

TEST_CASE("mask_from_box selects the pixels whose centres lie in the box", "[camera][mask]") {
  const cadfit::Mask m = cadfit::mask_from_box({1.2, 0.5, 3.5, 2.4}, 6, 4);
  // Centres u + 0.5 in [1.2, 3.5): u = 1, 2; v + 0.5 in [0.5, 2.4): v = 0, 1.
  for (int v = 0; v < 4; ++v)
    for (int u = 0; u < 6; ++u) CHECK(m.at(u, v) == (u >= 1 && u <= 2 && v <= 1));
  CHECK(m.count() == 4);

  std::mt19937 rng(7);
  std::uniform_real_distribution<double> d(-3, 23);
  for (int trial = 0; trial < 200; ++trial) {
    double x1 = d(rng), x2 = d(rng), y1 = d(rng), y2 = d(rng);
    if (x2 < x1) std::swap(x1, x2);
    if (y2 < y1) std::swap(y1, y2);
    const cadfit::Mask b = cadfit::mask_from_box({x1, y1, x2, y2}, 20, 15);
    for (int v = 0; v < 15; ++v)
      for (int u = 0; u < 20; ++u)
        REQUIRE(b.at(u, v) == (u + 0.5 >= x1 && u + 0.5 < x2 && v + 0.5 >= y1 && v + 0.5 < y2));
  }
  CHECK_THROWS_AS(cadfit::mask_from_box({3, 0, 1, 2}, 6, 4), cadfit::Error);
  CHECK(cadfit::mask_bounding_box(m)->x2 == 3.0);
  CHECK_FALSE(cadfit::mask_bounding_box(cadfit::Mask(3, 3)).has_value());
}

TEST_CASE("mask_bounding_box matches brute force on sparse random masks", "[camera][mask]") {
  std::mt19937 rng(17);
  for (int trial = 0; trial < 300; ++trial) {
    // widths around the 8-byte words of the row test, sparse and single-pixel masks, set
    // values other than 1
    const int w = 1 + static_cast<int>(rng() % 37), h = 1 + static_cast<int>(rng() % 9);
    cadfit::Mask m(w, h);
    const int set = static_cast<int>(rng() % 4);
    for (int k = 0; k < set; ++k)
      m.data[rng() % m.data.size()] = static_cast<std::uint8_t>(1 + rng() % 255);
    int u0 = w, v0 = h, u1 = -1, v1 = -1;
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u)
        if (m.at(u, v))
          u0 = std::min(u0, u), u1 = std::max(u1, u), v0 = std::min(v0, v), v1 = std::max(v1, v);
    const auto box = cadfit::mask_bounding_box(m);
    REQUIRE(box.has_value() == (u1 >= 0));
    if (!box) continue;
    CHECK(box->x1 == u0);
    CHECK(box->y1 == v0);
    CHECK(box->x2 == u1 + 1);
    CHECK(box->y2 == v1 + 1);
  }
}

TEST_CASE("masks from binary and instance-id images", "[camera][mask]") {
  cadfit::Image<std::uint8_t> bin(5, 4, 1, 0);
  bin(1, 1) = 255;
  bin(2, 1) = 1;
  bin(4, 3) = 128;
  const cadfit::Mask m = cadfit::mask_from_image(bin);
  CHECK(m.count() == 3);
  CHECK(m.at(4, 3));
  CHECK(cadfit::mask_from_image(bin, std::uint8_t{127}).count() == 2);

  cadfit::Image<std::uint16_t> ids(4, 3, 1, 0);
  ids(0, 0) = 7;
  ids(1, 0) = 7;
  ids(3, 2) = 2;
  ids(2, 1) = 300;
  const auto masks = cadfit::instance_masks(ids);
  REQUIRE(masks.size() == 3);
  CHECK(masks[0].first == 2);
  CHECK(masks[1].first == 7);
  CHECK(masks[2].first == 300);
  CHECK(masks[1].second.count() == 2);
  CHECK(masks[1].second.at(1, 0));
  CHECK(cadfit::mask_from_label(ids, std::uint16_t{7}).data == masks[1].second.data);
  cadfit::Image<std::uint8_t> broken(2, 2);
  broken.data.pop_back();
  CHECK_THROWS_AS(cadfit::mask_from_image(broken), cadfit::Error);
}

TEST_CASE("polygon fill matches brute-force even-odd and nonzero tests at pixel centres",
          "[camera][mask]") {
  std::mt19937 rng(11);
  const int w = 40, h = 30;
  for (int trial = 0; trial < 150; ++trial) {
    const Poly p = random_polygon(rng, 3 + trial % 8, w, h);  // often self-intersecting
    const cadfit::Mask eo = cadfit::mask_from_polygon(p, w, h, cadfit::FillRule::even_odd);
    const cadfit::Mask nz = cadfit::mask_from_polygon(p, w, h, cadfit::FillRule::nonzero);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        int wind = 0;
        const int c = crossings_and_winding(p, u + 0.5, v + 0.5, &wind);
        // Total winding from the right-hand side count: crossings left of the sample.
        REQUIRE(eo.at(u, v) == (c % 2 == 1));
        REQUIRE(nz.at(u, v) == (wind != 0));
      }
  }
}

TEST_CASE("a pentagram separates the fill rules; a circle's area is pi r^2", "[camera][mask]") {
  Poly star;
  for (int i = 0; i < 5; ++i) {
    const double a = -std::numbers::pi / 2 + i * 4 * std::numbers::pi / 5;
    star.emplace_back(50 + 40 * std::cos(a), 50 + 40 * std::sin(a));
  }
  const cadfit::Mask eo = cadfit::mask_from_polygon(star, 100, 100, cadfit::FillRule::even_odd);
  const cadfit::Mask nz = cadfit::mask_from_polygon(star, 100, 100, cadfit::FillRule::nonzero);
  CHECK_FALSE(eo.at(50, 50));  // the pentagon in the middle has winding 2
  CHECK(nz.at(50, 50));
  CHECK(eo.at(50, 15));  // a point of the star
  CHECK(nz.at(50, 15));

  Poly circle;
  const double r = 30;
  for (int i = 0; i < 720; ++i)
    circle.emplace_back(50 + r * std::cos(i * std::numbers::pi / 360),
                        50 + r * std::sin(i * std::numbers::pi / 360));
  const double area = static_cast<double>(cadfit::mask_from_polygon(circle, 100, 100).count());
  CHECK(std::abs(area - std::numbers::pi * r * r) <
        2 * std::numbers::pi * r * 0.5);  // within half a pixel of perimeter
}

TEST_CASE("YOLO segmentation text: polygons, boxes, confidences, errors naming the line",
          "[camera][mask][yolo]") {
  std::istringstream in(
      "# comment\n"
      "0 0.1 0.1 0.5 0.1 0.5 0.5 0.1 0.5\n"
      "\n"
      "3 0.2 0.2 0.8 0.2 0.5 0.9 0.87\n"
      "41 0.5 0.5 0.2 0.4\n");
  const auto dets = cadfit::parse_yolo(in, "labels.txt");
  REQUIRE(dets.size() == 3);
  CHECK(dets[0].class_id == 0);
  CHECK(dets[0].polygon.size() == 4);
  CHECK_FALSE(dets[0].confidence.has_value());
  CHECK(dets[0].line == 2);
  CHECK(dets[1].class_id == 3);
  CHECK(dets[1].polygon.size() == 3);
  REQUIRE(dets[1].confidence.has_value());
  CHECK(*dets[1].confidence == Approx(0.87));
  CHECK(dets[2].class_id == 41);
  CHECK(dets[2].line == 5);

  // A 4-point axis-aligned polygon is a box: same mask as mask_from_box on the pixel box.
  const int w = 64, h = 48;
  CHECK(dets[0].mask(w, h).data ==
        cadfit::mask_from_box({0.1 * w, 0.1 * h, 0.5 * w, 0.5 * h}, w, h).data);
  // The detection form cx cy w h is the box [cx - w/2, cx + w/2] x [cy - h/2, cy + h/2].
  CHECK(dets[2].mask(w, h).data ==
        cadfit::mask_from_box({0.4 * w, 0.3 * h, 0.6 * w, 0.7 * h}, w, h).data);

  auto error_of = [](const std::string& text) {
    std::istringstream s(text);
    const auto e = cadfit_test::error_of([&] { (void)cadfit::parse_yolo(s, "det.txt"); });
    CHECK(e.status == cadfit::Status::parse_error);
    return e.message;
  };
  CHECK(contains(error_of("0 0.1 0.1 0.2 0.2 0.3 0.1\n1 0.1 abc 0.2 0.2 0.3 0.3\n"), "det.txt:2"));
  CHECK(contains(error_of("0 0.1 0.1 0.2 0.2 0.3 0.1\n1 0.1 abc 0.2 0.2 0.3 0.3\n"), "abc"));
  CHECK(contains(error_of("\n\nx 0.1 0.1 0.2 0.2 0.3 0.1\n"), "det.txt:3"));
  CHECK(contains(error_of("0 0.1 0.1\n"), "det.txt:1"));
  CHECK(contains(error_of("0 10 10 200 10 200 200\n"), "normalised"));
  CHECK(contains(error_of("0 0.1 0.1 0.2 nan 0.3 0.1\n"), "det.txt:1"));
  CHECK_THROWS_AS(cadfit::read_yolo("/nonexistent/labels.txt"), cadfit::Error);
}

TEST_CASE("erosion and dilation by a disc match brute force", "[camera][mask]") {
  std::mt19937 rng(5);
  const int w = 37, h = 29;
  for (int trial = 0; trial < 12; ++trial) {
    cadfit::Mask m(w, h);
    // Union of random blobs (polygons) so that there are interiors and borders.
    for (int k = 0; k < 3; ++k) cadfit::fill_polygon(m, random_polygon(rng, 5, w, h));
    for (int r : {1, 2, 3, 5}) {
      const cadfit::Mask e = cadfit::erode_mask(m, r);
      const cadfit::Mask d = cadfit::dilate_mask(m, r);
      for (int v = 0; v < h; ++v)
        for (int u = 0; u < w; ++u) {
          REQUIRE(e.at(u, v) == brute_eroded(m, u, v, r));
          REQUIRE(d.at(u, v) == brute_dilated(m, u, v, r));
        }
    }
  }
  cadfit::Mask m(5, 5, true);
  CHECK(cadfit::erode_mask(m, 0).data == m.data);
  CHECK(cadfit::erode_mask(m, 2).count() == 25);  // the image border does not erode
  CHECK_THROWS_AS(cadfit::erode_mask(m, -1), cadfit::Error);
}

TEST_CASE("erosion by a radius past the image size: no overflow, the same as brute force",
          "[camera][mask]") {
  // r * r overflowed an int from r = 46341 (UBSan), and r = 100000 crashed erode_mask.
  std::mt19937 rng(9);
  const int w = 23, h = 17;
  cadfit::Mask m(w, h);
  cadfit::fill_polygon(m, random_polygon(rng, 6, w, h));
  REQUIRE(m.count() > 0);
  REQUIRE(m.count() < static_cast<std::size_t>(w * h));
  for (int r : {30, 45}) {  // past w + h = 40 and below it: brute force is exact
    const cadfit::Mask e = cadfit::erode_mask(m, r);
    const cadfit::Mask d = cadfit::dilate_mask(m, r);
    for (int v = 0; v < h; ++v)
      for (int u = 0; u < w; ++u) {
        REQUIRE(e.at(u, v) == brute_eroded(m, u, v, r));
        REQUIRE(d.at(u, v) == brute_dilated(m, u, v, r));
      }
  }
  // A disc this wide reaches the whole image from every pixel: a mask with a hole erodes to
  // nothing and dilates to everything; a full mask stays full (the border does not erode).
  for (int r : {46341, 100000, std::numeric_limits<int>::max()}) {
    CHECK(cadfit::erode_mask(m, r).count() == 0);
    CHECK(cadfit::dilate_mask(m, r).count() == static_cast<std::size_t>(w * h));
    CHECK(cadfit::erode_mask(cadfit::Mask(w, h, true), r).count() ==
          static_cast<std::size_t>(w * h));
  }
}

TEST_CASE("YOLO: a directory is not a detections file; class ids are bounded", "[camera][mask]") {
  try {
    (void)cadfit::read_yolo(CADFIT_TEST_BINARY_DIR);
    FAIL("no error for a directory");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::io_error);
    CHECK(std::string(e.what()).find("directory") != std::string::npos);
  }
  std::istringstream in("99999999999 0.1 0.1 0.2 0.2\n");
  CHECK_THROWS_AS(cadfit::parse_yolo(in, "det.txt"), cadfit::Error);
}
