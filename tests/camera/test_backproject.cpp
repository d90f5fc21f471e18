// Intrinsics and depth back-projection against hand-computed pixels.
#include <cmath>
#include <limits>
#include <numbers>
#include <string>

#include <cadfit/camera/backproject.hpp>

#include "support/catch.hpp"
#include "support/status.hpp"

namespace {

using cadfit_test::contains;
cadfit::PinholeIntrinsics small_camera() {
  cadfit::PinholeIntrinsics K;
  K.fx = 2;
  K.fy = 4;
  K.cx = 1.5;
  K.cy = 1;
  K.width = 4;
  K.height = 3;
  return K;
}

std::string error_text(const auto& f) {
  return cadfit_test::error_of(f).message;
}
}  // namespace

TEST_CASE("intrinsics validation names the bad field", "[camera]") {
  cadfit::PinholeIntrinsics K = small_camera();
  CHECK_NOTHROW(K.validate());
  K.fx = 0;
  CHECK(contains(error_text([&] { K.validate(); }), "fx"));
  K = small_camera();
  K.fy = -1;
  CHECK(contains(error_text([&] { K.validate(); }), "fy"));
  K = small_camera();
  K.cx = std::numeric_limits<double>::quiet_NaN();
  CHECK(contains(error_text([&] { K.validate(); }), "cx"));
  K = small_camera();
  K.height = 0;
  CHECK(contains(error_text([&] { K.validate(); }), "size"));
}

TEST_CASE("project and unproject are inverse, with and without distortion", "[camera]") {
  cadfit::PinholeIntrinsics K{525, 530, 319.5, 239.5, 640, 480, {}};
  const Eigen::Vector3d p(0.42, -0.3, 0.9);
  Eigen::Vector2d uv = K.project(p);
  CHECK(uv.x() == Approx(525 * 0.42 / 0.9 + 319.5));
  CHECK(uv.y() == Approx(530 * -0.3 / 0.9 + 239.5));
  CHECK((K.unproject(uv.x(), uv.y(), 0.9) - p).norm() < 1e-12);
  K.distortion = {0.0411, -0.4798, 0.001, -0.002, 1.8901};
  uv = K.project(p);
  CHECK((uv - Eigen::Vector2d(525 * 0.42 / 0.9 + 319.5, 530 * -0.3 / 0.9 + 239.5)).norm() > 0.1);
  CHECK((K.unproject(uv.x(), uv.y(), 0.9) - p).norm() < 1e-9);
  const cadfit::PinholeIntrinsics half =
      cadfit::PinholeIntrinsics{525, 525, 319.5, 239.5, 640, 480, {}}.scaled(0.5);
  CHECK(half.cx == Approx(159.5));
  CHECK(half.width == 320);
}

TEMPLATE_TEST_CASE("back-projection of hand-computed pixels", "[camera][backproject]", float,
                   double) {
  using S = TestType;
  const cadfit::PinholeIntrinsics K = small_camera();
  cadfit::Image<std::uint16_t> depth(4, 3, 1, 0);
  depth(3, 2) = 1500;  // z = 1.5 m: X = (3 - 1.5)/2 * 1.5 = 1.125, Y = (2 - 1)/4 * 1.5 = 0.375
  depth(0, 0) = 800;   // X = (0 - 1.5)/2 * 0.8 = -0.6, Y = (0 - 1)/4 * 0.8 = -0.2
  depth(1, 1) = 5000;  // beyond far = 4 m
  const cadfit::DepthOptions opt{std::nullopt, 0.1, 4.0};
  const auto all = cadfit::backproject<S>(depth, K, opt);
  REQUIRE(all.cloud.size() == 2);
  CHECK(all.status == cadfit::Status::ok);
  CHECK(all.pixels[0] == 0);
  CHECK(all.pixels[1] == 2 * 4 + 3);
  CHECK(all.cloud.points(0, 0) == Approx(-0.6));
  CHECK(all.cloud.points(1, 0) == Approx(-0.2));
  CHECK(all.cloud.points(2, 0) == Approx(0.8));
  CHECK(all.cloud.points(0, 1) == Approx(1.125));
  CHECK(all.cloud.points(1, 1) == Approx(0.375));
  CHECK(all.cloud.points(2, 1) == Approx(1.5));
  CHECK(all.selected_pixels == 12);
  CHECK(all.invalid_depth == 9);
  CHECK(all.out_of_range == 1);

  // Under a mask holding only (3, 2) and (2, 2).
  cadfit::Mask m(4, 3);
  m.set(3, 2);
  m.set(2, 2);
  const auto masked = cadfit::backproject<S>(depth, K, m, opt);
  REQUIRE(masked.cloud.size() == 1);
  CHECK(masked.pixels[0] == 11);
  CHECK(masked.selected_pixels == 2);
  CHECK(masked.invalid_depth == 1);

  // A box equals its mask.
  const cadfit::PixelBox box{0.2, -1, 2.6, 2.2};
  const auto by_box = cadfit::backproject<S>(depth, K, box, opt);
  const auto by_mask = cadfit::backproject<S>(depth, K, cadfit::mask_from_box(box, 4, 3), opt);
  CHECK(by_box.pixels == by_mask.pixels);
  CHECK(by_box.cloud.points == by_mask.cloud.points);
  CHECK(by_box.selected_pixels == by_mask.selected_pixels);

  // Float depth in metres uses scale 1 by default; an explicit scale overrides.
  cadfit::Image<float> fdepth(4, 3, 1, 0.f);
  fdepth(3, 2) = 1.5f;
  fdepth(1, 0) = std::numeric_limits<float>::quiet_NaN();
  const auto f = cadfit::backproject<S>(fdepth, K);
  REQUIRE(f.cloud.size() == 1);
  CHECK(f.cloud.points(0, 0) == Approx(1.125));
  CHECK(f.invalid_depth == 11);
  const auto tum = cadfit::backproject<S>(depth, K, cadfit::DepthOptions{1.0 / 5000, 0, 10});
  CHECK(tum.cloud.points(2, 0) == Approx(800.0 / 5000));
}

TEST_CASE("back-projection reports empty detections and rejects mismatched inputs",
          "[camera][backproject]") {
  const cadfit::PinholeIntrinsics K = small_camera();
  cadfit::Image<std::uint16_t> depth(4, 3, 1, 0);
  depth(3, 2) = 1000;
  cadfit::Mask m(4, 3);
  m.set(0, 0);
  const auto empty = cadfit::backproject(depth, K, m);
  CHECK(empty.cloud.empty());
  CHECK(empty.status == cadfit::Status::empty_input);
  CHECK(empty.selected_pixels == 1);

  CHECK(contains(error_text([&] { (void)cadfit::backproject(depth, K, cadfit::Mask(5, 3)); }),
                 "mask is 5x3"));
  cadfit::PinholeIntrinsics wrong = K;
  wrong.width = 640;
  CHECK(contains(error_text([&] { (void)cadfit::backproject(depth, wrong); }), "intrinsics"));
  wrong = K;
  wrong.fx = -3;
  CHECK(contains(error_text([&] { (void)cadfit::backproject(depth, wrong); }), "fx"));
  CHECK_THROWS_AS(cadfit::backproject(depth, K, cadfit::DepthOptions{0.0, 0, 1}), cadfit::Error);
  CHECK_THROWS_AS(cadfit::backproject(depth, K, cadfit::DepthOptions{std::nullopt, 2, 1}),
                  cadfit::Error);
  CHECK_THROWS_AS(cadfit::backproject(depth, K, cadfit::PixelBox{3, 0, 1, 2}), cadfit::Error);
  cadfit::Image<std::uint16_t> rgb(4, 3, 3);
  CHECK_THROWS_AS(cadfit::backproject(rgb, K), cadfit::Error);
}

TEST_CASE("back-projection with distortion inverts the projection", "[camera][backproject]") {
  cadfit::PinholeIntrinsics K{300, 300, 160, 120, 320, 240, {0.05, -0.1, 0.001, 0.0005, 0.02}};
  cadfit::Image<float> depth(320, 240, 1, 0.f);
  depth(300, 20) = 2.0f;
  const auto c = cadfit::backproject(depth, K);
  REQUIRE(c.cloud.size() == 1);
  const Eigen::Vector2d uv = K.project(c.cloud.points.col(0));
  CHECK(uv.x() == Approx(300).margin(1e-6));
  CHECK(uv.y() == Approx(20).margin(1e-6));
}
