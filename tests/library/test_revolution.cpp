#include <cadfit/fit/detection.hpp>
#include <cadfit/sim/tabletop.hpp>

#include <Eigen/Geometry>
#include <cmath>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "support/catch.hpp"

TEST_CASE(
    "is_revolution: the demo's cups and bottles are bodies of revolution about z, its mugs are not",
    "[library]") {
  const auto family = cadfit::make_cup_family(7919 + 11);
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  cadfit::ModelLibrary lib;
  for (const auto& m : family) lib.add(m.name, m.mesh, spec);
  int cups = 0, mugs = 0;
  std::size_t first_cup = lib.size();
  for (std::size_t i = 0; i < lib.size(); ++i) {
    const bool handled = lib[i].name.rfind("mug_", 0) == 0;
    INFO(lib[i].name);
    CHECK(cadfit::detail::is_revolution(lib[i], Eigen::Vector3d::UnitZ(), 2.0) == !handled);
    (handled ? mugs : cups) += 1;
    if (!handled && first_cup == lib.size()) first_cup = i;
  }
  CHECK(cups > 0);
  CHECK(mugs > 0);
  cadfit::ModelLibrary bottles;
  for (const auto& m : cadfit::make_bottle_family(7919 + 13)) bottles.add(m.name, m.mesh, spec);
  for (std::size_t i = 0; i < bottles.size(); ++i) {
    INFO(bottles[i].name);
    CHECK(cadfit::detail::is_revolution(bottles[i], Eigen::Vector3d::UnitZ(), 2.0));
  }
  // about another axis a cup is not one; without a spacing nothing is
  REQUIRE(first_cup < lib.size());
  const cadfit::LibraryModel& cup = lib[first_cup];
  CHECK_FALSE(cadfit::detail::is_revolution(cup, Eigen::Vector3d::UnitX(), 2.0));
  cadfit::LibraryModel bare = cup;
  bare.spacing = 0.0;
  CHECK_FALSE(cadfit::detail::is_revolution(bare, Eigen::Vector3d::UnitZ(), 2.0));
}

TEST_CASE("fit_detection refuses merge_turns_revolution out of [0, 100]", "[library]") {
  cadfit::FitOptions o;
  o.merge_turns_revolution = -1.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.merge_turns_revolution = 101.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.merge_turns_revolution = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.merge_turns_revolution = 2.0;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(o));
  o.revolution_starts = -1.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.revolution_starts = 101.0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.revolution_starts = std::numeric_limits<double>::quiet_NaN();
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
  o.revolution_starts = 2.0;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(o));
  o.multi_start.copies.resize(o.multi_start.rotations.size());  // the option's to make
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(o), cadfit::Error);
}

TEST_CASE("revolution_starts: a cup's first pass solves one start per turn class, a mug's all",
          "[library]") {
  const auto family = cadfit::make_cup_family(7919 + 11);
  cadfit::SamplingSpec spec;
  spec.target_points = 400;
  cadfit::ModelLibrary lib;
  std::size_t cup = family.size(), mug = family.size();
  for (const auto& m : family) {
    const bool handled = m.name.rfind("mug_", 0) == 0;
    if ((handled ? mug : cup) != family.size()) continue;
    (handled ? mug : cup) = lib.size();
    lib.add(m.name, m.mesh, spec);
  }
  REQUIRE(cup < lib.size());
  REQUIRE(mug < lib.size());
  // The cache answers as the test it keeps (and the same about another axis, uncached).
  CHECK(lib[cup].is_revolution_about_z(2.0));
  CHECK_FALSE(lib[mug].is_revolution_about_z(2.0));
  CHECK(lib[cup].is_revolution_about_z(2.0));
  for (const std::size_t i : {cup, mug}) {
    INFO(lib[i].name);
    // A scan of the model's half facing +x, posed in front of a camera.
    std::vector<Eigen::Vector3d> half;
    for (Eigen::Index k = 0; k < lib[i].samples.points.cols(); ++k)
      if (lib[i].samples.points(0, k) > 0.0) half.push_back(lib[i].samples.points.col(k));
    Eigen::Matrix3Xd scan(3, static_cast<Eigen::Index>(half.size()));
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(0.4, Eigen::Vector3d(1, 2, 0).normalized()).matrix();
    for (std::size_t k = 0; k < half.size(); ++k)
      scan.col(static_cast<Eigen::Index>(k)) = R * half[k] + Eigen::Vector3d(0.02, -0.01, 0.6);
    cadfit::FitOptions o;
    o.multi_start.threads = 1;
    o.axis_turns = 3;  // 6 axis starts: 2 classes (the axis up and down), when the axis is found
    const cadfit::detail::DetectionScan d = cadfit::detail::detection_scan(scan, o);
    const std::size_t axis_starts = d.axis_rotations.size();
    cadfit::ScaleIcp sicp;
    sicp.estimator.bounds = {0.2, 5.0};
    const auto full = cadfit::detail::first_pass(d, lib, i, sicp, o);
    o.revolution_starts = 2.0;
    const auto reduced = cadfit::detail::first_pass(d, lib, i, sicp, o);
    REQUIRE(full.fits.starts.size() == 24 + axis_starts);
    REQUIRE(reduced.fits.starts.size() == full.fits.starts.size());
    std::size_t copies = 0;
    for (const auto& st : reduced.fits.starts) copies += st.merged_into ? 1 : 0;
    if (i == mug) {
      CHECK(copies == 0);  // not reduced: the same fit, bit for bit
      CHECK(reduced.fit.T_model_scan.matrix() == full.fit.T_model_scan.matrix());
      CHECK(reduced.fit.score == full.fit.score);
      continue;
    }
    CHECK(copies == 18 + (axis_starts > 0 ? axis_starts - 2 : 0));
    // The best pose is the full run's up to a turn about z (the cup's grid samples are not
    // exactly symmetric: the turned solve ends within a sample spacing of the solve from the
    // turned start, so the scores agree to a few points and the axes to a degree).
    const cadfit::Similarity3d& Ta = full.fit.T_model_scan;
    const cadfit::Similarity3d& Tb = reduced.fit.T_model_scan;
    const Eigen::Vector3d z = Eigen::Vector3d::UnitZ();
    CHECK((Ta.rotation.transpose() * z).dot(Tb.rotation.transpose() * z) >
          std::cos(std::numbers::pi / 180.0));
    CHECK(std::abs(Ta.scale - Tb.scale) < 0.01 * Ta.scale);
    CHECK(std::abs(full.fit.score - reduced.fit.score) < 0.03);
  }
}
