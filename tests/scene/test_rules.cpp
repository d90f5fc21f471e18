// The rule set and its text format (cadfit/scene/rules.hpp).
#include <cadfit/scene/rules.hpp>

#include <filesystem>
#include <fstream>
#include <string>

#include "support/catch.hpp"

TEST_CASE("default rules round-trip through the text format", "[scene][rules]") {
  const cadfit::RuleSet defaults = cadfit::default_rules();
  REQUIRE(defaults.classes.size() == 7);
  for (const char* name :
       {"floor", "ceiling", "wall", "shelf", "desk", "conference_table", "chair"})
    CHECK(defaults.find(name) != nullptr);
  const std::string text = cadfit::to_text(defaults);
  const cadfit::RuleSet parsed = cadfit::parse_rules(text);
  CHECK(parsed == defaults);
  CHECK(cadfit::to_text(parsed) == text);
  // Desks and conference tables are told apart by area: the ranges touch but do not overlap inside.
  const auto* desk = defaults.find("desk");
  const auto* conf = defaults.find("conference_table");
  CHECK(desk->area.max <= conf->area.min);
  CHECK(desk->height == conf->height);
}

TEST_CASE("a user class parses into the documented fields", "[scene][rules]") {
  const std::string text = R"(# a stool: a small round-ish seat without a backrest
class stool
  orientation horizontal   # seat
  height 0.5 0.8
  area 0.05 0.2
  short_side 0.2 inf
  relation foot orientation horizontal gap 0 above -0.9 -0.3 vertical_distance 0.3 0.9 top_above -1 1 area 0 0.5 count 2
  anchor lowest
  origin ground
  yaw normal foot
  crop_margin 0.15
  crop_to_ground yes
end

class sofa
end
)";
  const cadfit::RuleSet r = cadfit::parse_rules(text);
  REQUIRE(r.classes.size() == 2);
  const cadfit::ClassRule& s = r.classes[0];
  CHECK(s.name == "stool");
  CHECK(s.orientation == cadfit::OrientationRequirement::horizontal);
  CHECK(s.height == cadfit::Range{0.5, 0.8});
  CHECK(s.area == cadfit::Range{0.05, 0.2});
  CHECK(s.short_side.min == 0.2);
  CHECK(std::isinf(s.short_side.max));
  CHECK(s.long_side.unbounded());
  REQUIRE(s.relations.size() == 1);
  const cadfit::PlaneRelation& f = s.relations[0];
  CHECK(f.name == "foot");
  CHECK(f.max_gap == 0.0);
  CHECK(f.above == cadfit::Range{-0.9, -0.3});
  CHECK(f.vertical_distance == cadfit::Range{0.3, 0.9});
  CHECK(f.top_above == cadfit::Range{-1, 1});
  CHECK(f.area == cadfit::Range{0, 0.5});
  CHECK(f.min_count == 2);
  CHECK(s.anchor == cadfit::AnchorChoice::lowest);
  CHECK(s.origin == cadfit::PoseOrigin::ground);
  CHECK(s.yaw_relation == "foot");
  CHECK(s.crop_margin == 0.15);
  CHECK(s.crop_to_ground);
  // An empty class keeps every default.
  cadfit::ClassRule empty;
  empty.name = "sofa";
  CHECK(r.classes[1] == empty);
  CHECK(cadfit::parse_rules(cadfit::to_text(r)) == r);
}

TEST_CASE("bad rule lines throw a parse error naming the line", "[scene][rules]") {
  struct Case {
    std::string text;
    int line;
    std::string says;
  };
  const Case cases[] = {
      {"class a\n  colour red\nend\n", 2, "unknown statement 'colour'"},
      {"class a\n  height 0.8 0.6\nend\n", 2, "min > max"},
      {"class a\n  height 0.6\nend\n", 2, "takes 2 value"},
      {"class a\n  area 1 lots\nend\n", 2, "'lots' is not a number"},
      {"class a\n  height 0.5 0.6x\nend\n", 2, "'0.6x' is not a number"},
      {"\n\nheight 0 1\n", 3, "outside a class"},
      {"class a\nclass b\nend\n", 2, "missing 'end'"},
      {"class a\n  anchor middle\nend\n", 2, "unknown anchor 'middle'"},
      {"class a\n  orientation sideways\nend\n", 2, "unknown orientation 'sideways'"},
      {"class a\n  relation r gap -1\nend\n", 2, "gap must be non-negative"},
      {"class a\n  relation r count -1\nend\n", 2, "count must be"},
      {"class a\n  relation r colour 1\nend\n", 2, "unknown relation key 'colour'"},
      {"class a\n  relation r\n  relation r\nend\n", 3, "duplicate relation 'r'"},
      {"class a\nend\nclass a\nend\n", 3, "duplicate class 'a'"},
      {"class a\n  yaw normal back\nend\n", 2, "no relation of class 'a'"},
      {"class a\n  yaw sideways\nend\n", 2, "yaw takes"},
      {"class a\n  crop_to_ground maybe\nend\n", 2, "yes or no"},
      {"class a\n  crop_margin -0.1\nend\n", 2, "crop_margin"},
      {"class a\n  origin sky\nend\n", 2, "unknown origin 'sky'"},
      {"end\n", 1, "outside a class"},
      {"# fine\nclass a\n  height 0 1\n", 2, "has no 'end'"},
  };
  for (const Case& c : cases) {
    INFO(c.text);
    try {
      (void)cadfit::parse_rules(c.text, "office.rules");
      FAIL("no error thrown");
    } catch (const cadfit::Error& e) {
      CHECK(e.status() == cadfit::Status::parse_error);
      const std::string what = e.what();
      CHECK(what.rfind("office.rules:" + std::to_string(c.line) + ":", 0) == 0);
      CHECK(what.find(c.says) != std::string::npos);
    }
  }
}

TEST_CASE("load_rules reads a file and reports a missing one", "[scene][rules]") {
  const std::filesystem::path path =
      std::filesystem::path(CADFIT_TEST_BINARY_DIR) / "scene_default.rules";
  {
    std::ofstream out(path, std::ios::binary);
    out << cadfit::to_text(cadfit::default_rules());
  }
  CHECK(cadfit::load_rules(path.string()) == cadfit::default_rules());
  {
    std::ofstream out(path, std::ios::binary);
    out << "class a\r\n  height 0 1\r\n  bogus\r\nend\r\n";  // CRLF line ends are accepted
  }
  try {
    (void)cadfit::load_rules(path.string());
    FAIL("no error thrown");
  } catch (const cadfit::Error& e) {
    CHECK(std::string(e.what()).rfind(path.string() + ":3:", 0) == 0);
  }
  std::filesystem::remove(path);
  try {
    (void)cadfit::load_rules(path.string());
    FAIL("no error thrown");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::io_error);
  }
}

TEST_CASE("upright orientation and negative relations parse and round-trip", "[scene][rules]") {
  const cadfit::RuleSet r = cadfit::parse_rules(
      "class stool\n  orientation horizontal\n  relation back orientation upright count 1\n"
      "  relation skirt orientation vertical gap 0.1 count 0 max 0\nend\n");
  REQUIRE(r.classes.size() == 1);
  const auto& rel = r.classes[0].relations;
  REQUIRE(rel.size() == 2);
  CHECK(rel[0].orientation == cadfit::OrientationRequirement::upright);
  CHECK(rel[1].min_count == 0);
  CHECK(rel[1].max_count == 0);
  CHECK(cadfit::parse_rules(cadfit::to_text(r)) == r);
  CHECK_THROWS_AS(cadfit::parse_rules("class a\n relation b max -1\nend\n"), cadfit::Error);
  // The default chair: upright backrest, no skirt.
  const cadfit::RuleSet defaults = cadfit::default_rules();  // find() points into it
  const cadfit::ClassRule* chair = defaults.find("chair");
  REQUIRE(chair != nullptr);
  CHECK(chair->relations[0].orientation == cadfit::OrientationRequirement::upright);
  CHECK(chair->relations.back().max_count == 0);
}
