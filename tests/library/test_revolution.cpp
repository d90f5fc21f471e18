#include <cadfit/fit/detection.hpp>
#include <cadfit/sim/tabletop.hpp>

#include <Eigen/Geometry>
#include <limits>
#include <string>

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
}
