#pragma once
/// \file
/// Declarative rules that turn planar patches into furniture hypotheses (after Günther et al.,
/// "Matching CAD Object Models in Semantic Mapping", and Nüchter & Hertzberg, "Towards semantic
/// maps for mobile robots", RAS 2008), their default set and a small line-based text format, so
/// that a user adds a class without recompiling.
///
/// A `ClassRule` states conditions on one plane (orientation, height above the ground, occupied
/// area, bounding-rectangle sides) and relations to other planes ("has a vertical plane within
/// 0.3 m whose top is 0.3–0.6 m above this one"), which plane anchors the pose, where the model's
/// origin is and where its yaw comes from. `make_hypotheses` (scene/hypotheses.hpp) weighs every
/// class that a plane satisfies and keeps the best explanation (`rule_score`); the order breaks
/// ties.
///
/// Text format (one statement per line; `#` starts a comment; blank lines are ignored; numbers
/// are decimal, `inf` and `-inf` allowed; a range is `<min> <max>`):
/// \code
/// class <name>                      # starts a class; names are unique
///   orientation horizontal|vertical|other|upright|any   # upright: vertical or other
///   height <min> <max>              # rectangle centre above the ground (m)
///   top <min> <max>                 # highest inlier above the ground (m)
///   area <min> <max>                # occupied area (m²)
///   long_side <min> <max>           # longer side of the bounding rectangle (m)
///   short_side <min> <max>          # shorter side (m)
///   relation <name> [orientation O] [gap <m>] [top_above <min> <max>] [above <min> <max>]
///            [vertical_distance <min> <max>] [area <min> <max>] [count <n>] [max <n>]
///                                   # one line; count 0 max 0: no such plane
///   anchor self|largest|lowest|highest
///   origin plane|ground
///   yaw pca | yaw normal <relation name>
///   crop_margin <m>
///   crop_to_ground yes|no
/// end
/// \endcode
/// A malformed file throws `cadfit::Error(Status::parse_error)` whose message starts with
/// `<source>:<line>:` and names the problem.

#include <charconv>
#include <cmath>
#include <cstddef>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <string_view>
#include <system_error>
#include <utility>
#include <vector>

#include "cadfit/core/status.hpp"

namespace cadfit {

/// A closed interval [min, max]; the default is unbounded.
struct Range {
  double min = -std::numeric_limits<double>::infinity();  ///< lower end
  double max = std::numeric_limits<double>::infinity();   ///< upper end
  /// min ≤ x ≤ max.
  [[nodiscard]] bool contains(double x) const { return x >= min && x <= max; }
  /// Both ends infinite.
  [[nodiscard]] bool unbounded() const {
    return std::isinf(min) && min < 0 && std::isinf(max) && max > 0;
  }
  friend bool operator==(const Range&, const Range&) = default;  ///< both ends equal
};

/// Which plane orientations a condition accepts.
enum class OrientationRequirement {
  any,
  horizontal,
  vertical,
  other,
  upright  ///< vertical or other: anything but horizontal (a reclined backrest)
};

/// "There are at least `min_count` (and, when `max_count` ≥ 0, at most `max_count`) other planes
/// such that ...": `count 0 max 0` states negative evidence ("no panel reaches down from the
/// seat to the floor": a chair has legs, a storage box has sides). Distances in metres, heights
/// measured above the ground plane (see `Plane::height`).
struct PlaneRelation {
  std::string name;  ///< referenced by `ClassRule::yaw_relation`; unique within its class
  OrientationRequirement orientation = OrientationRequirement::any;  ///< of the other plane
  /// Horizontal distance from the other plane's rectangle centre to this plane's rectangle
  /// (0 inside its footprint) at most this.
  double max_gap = std::numeric_limits<double>::infinity();
  Range top_above;          ///< other.height_max − this.height
  Range above;              ///< other.height − this.height
  Range vertical_distance;  ///< |other.height − this.height|
  Range area;               ///< other.area
  int min_count = 1;        ///< at least this many planes match (≥ 0)
  int max_count = -1;       ///< at most this many (−1: no limit)
  /// Every field equal.
  friend bool operator==(const PlaneRelation&, const PlaneRelation&) = default;
};

/// Which plane the pose is taken from: the candidate plane itself, or the largest / lowest /
/// highest among it and the planes its relations matched.
enum class AnchorChoice { self, largest, lowest, highest };

/// Where the model's origin goes: the anchor's rectangle centre (`plane`), or its foot on the
/// ground plane (`ground`, for models whose origin is on the floor, like the shelf).
enum class PoseOrigin { plane, ground };

/// One class of object and how planes reveal it.
struct ClassRule {
  std::string name;  ///< the class name hypotheses carry (unique in a `RuleSet`)
  OrientationRequirement orientation = OrientationRequirement::any;  ///< of the candidate plane
  Range height;                                                      ///< Plane::height
  Range top;                                                         ///< Plane::height_max
  Range area;                                                        ///< Plane::area
  Range long_side;                           ///< max of the rectangle extents
  Range short_side;                          ///< min of the rectangle extents
  std::vector<PlaneRelation> relations;      ///< all must hold
  AnchorChoice anchor = AnchorChoice::self;  ///< the plane the pose comes from
  PoseOrigin origin = PoseOrigin::plane;     ///< where the model origin goes
  /// Empty: yaw from PCA of the anchor (model x along its major axis; two candidates, θ and
  /// θ + π). Otherwise the name of a relation: model +y points along the horizontal normal of
  /// the largest plane it matched, away from the anchor (one candidate; chairs: the backrest).
  std::string yaw_relation;
  double crop_margin = 0.3;     ///< the crop box exceeds the planes' extents by this (m)
  bool crop_to_ground = false;  ///< the crop box reaches down to just above the ground
  /// Every field equal.
  friend bool operator==(const ClassRule&, const ClassRule&) = default;
};

/// An ordered list of class rules (the order breaks ties between equally good explanations).
struct RuleSet {
  std::vector<ClassRule> classes;  ///< in tie-breaking order
  /// The rule of a class, or nullptr.
  [[nodiscard]] const ClassRule* find(std::string_view name) const {
    for (const auto& c : classes)
      if (c.name == name) return &c;
    return nullptr;
  }
  /// The same classes in the same order.
  friend bool operator==(const RuleSet&, const RuleSet&) = default;
};

/// The default office rules, in this order: floor, ceiling, wall, shelf, desk,
/// conference_table, chair. Desks and conference tables are horizontal planes at 0.6–0.85 m told
/// apart by area (0.5–1.8 m² vs 1.8–6 m²); a chair is a seat at 0.3–0.6 m with an upright
/// (vertical or reclined) backrest within 0.3 m whose top is 0.3–0.6 m above it and no upright
/// panel hanging from its edge towards the floor; a shelf is a board
/// with at least two more boards stacked 0.15–2.5 m above or below within its footprint. The same
/// rules as text: `to_text(default_rules())`.
[[nodiscard]] inline RuleSet default_rules() {
  const double inf = std::numeric_limits<double>::infinity();
  using O = OrientationRequirement;
  RuleSet r;
  ClassRule floor;
  floor.name = "floor";
  floor.orientation = O::horizontal;
  floor.height = {-0.15, 0.15};
  floor.area = {2.0, inf};
  floor.crop_margin = 0.05;
  r.classes.push_back(floor);

  ClassRule ceiling = floor;
  ceiling.name = "ceiling";
  ceiling.height = {2.0, inf};
  r.classes.push_back(ceiling);

  ClassRule wall;
  wall.name = "wall";
  wall.orientation = O::vertical;
  wall.area = {2.0, inf};
  wall.long_side = {2.0, inf};
  wall.top = {1.5, inf};
  wall.crop_margin = 0.05;
  r.classes.push_back(wall);

  ClassRule shelf;
  shelf.name = "shelf";
  shelf.orientation = O::horizontal;
  shelf.height = {0.0, 2.5};
  shelf.area = {0.08, 0.6};
  shelf.long_side = {0.3, 1.5};
  PlaneRelation boards;
  boards.name = "board";
  boards.orientation = O::horizontal;
  boards.max_gap = 0.15;
  boards.vertical_distance = {0.15, 2.5};
  boards.area = {0.05, 0.6};
  boards.min_count = 2;
  shelf.relations.push_back(boards);
  shelf.anchor = AnchorChoice::largest;
  shelf.origin = PoseOrigin::ground;
  shelf.crop_margin = 0.2;
  shelf.crop_to_ground = true;
  r.classes.push_back(shelf);

  ClassRule desk;
  desk.name = "desk";
  desk.orientation = O::horizontal;
  desk.height = {0.6, 0.85};
  // 0.35: the visible part of a top that carries monitors and clutter (pcl_data_repo/
  // room_scan1.pcd: 0.44 m² of a desk of about 0.75 m²).
  desk.area = {0.35, 1.8};
  desk.long_side = {0.6, 2.2};
  desk.crop_margin = 0.25;
  desk.crop_to_ground = true;
  r.classes.push_back(desk);

  ClassRule conference = desk;
  conference.name = "conference_table";
  conference.area = {1.8, 6.0};
  conference.long_side = {1.2, 4.0};
  r.classes.push_back(conference);

  ClassRule chair;
  chair.name = "chair";
  chair.orientation = O::horizontal;
  chair.height = {0.3, 0.6};
  // 0.04: the part of a seat that shows beside its backrest (pcl/office1.pcd, the chair seen
  // from behind: 0.045 m²).
  chair.area = {0.04, 0.45};
  chair.long_side = {0.2, 0.8};
  PlaneRelation back;
  back.name = "backrest";
  back.orientation = O::upright;  // reclined backs are "other", not vertical
  back.max_gap = 0.3;
  back.top_above = {0.3, 0.6};
  back.area = {0.03, 0.8};
  chair.relations.push_back(back);
  // Negative evidence: no panel hangs from the seat's edge towards the floor (a chair stands on
  // legs; a storage box or cabinet of seat height has sides). Seat edges themselves (a few cm
  // tall) are too small to count.
  PlaneRelation skirt;
  skirt.name = "no_skirt";
  // Upright, not only vertical: the sides of a soft bag lean (pcl/office1.pcd: 10° and 15° off
  // vertical, 0.085 and 0.13 m²); with vertical only, its top was a chair's seat.
  skirt.orientation = O::upright;
  skirt.max_gap = 0.15;
  skirt.top_above = {-0.05, 0.05};
  skirt.above = {-0.5, -0.08};
  // Above the legs of the simulated office's chairs (a pair of legs seen as one plane: 0.04–
  // 0.045 m² after the area closing), below the storage box of pcl/office1.pcd (its front,
  // partly hidden: 0.07 m²; its side 0.26 m²).
  skirt.area = {0.055, inf};
  skirt.min_count = 0;
  skirt.max_count = 0;
  chair.relations.push_back(skirt);
  chair.yaw_relation = "backrest";
  chair.crop_margin = 0.2;
  chair.crop_to_ground = true;
  r.classes.push_back(chair);
  return r;
}

namespace detail::rules {

inline std::string format_number(double x) {
  if (std::isinf(x)) return x > 0 ? "inf" : "-inf";
  char buf[64];
  const auto res = std::to_chars(buf, buf + sizeof buf, x);
  return std::string(buf, res.ptr);
}

inline std::string_view orientation_name(OrientationRequirement o) {
  switch (o) {
    case OrientationRequirement::horizontal:
      return "horizontal";
    case OrientationRequirement::vertical:
      return "vertical";
    case OrientationRequirement::other:
      return "other";
    case OrientationRequirement::upright:
      return "upright";
    case OrientationRequirement::any:
      break;
  }
  return "any";
}

inline std::string_view anchor_name(AnchorChoice a) {
  switch (a) {
    case AnchorChoice::largest:
      return "largest";
    case AnchorChoice::lowest:
      return "lowest";
    case AnchorChoice::highest:
      return "highest";
    case AnchorChoice::self:
      break;
  }
  return "self";
}

/// Line tokenizer and error reporter of the rule parser.
class LineParser {
 public:
  LineParser(std::string_view source, std::size_t line, std::vector<std::string_view> tokens)
      : source_(source), line_(line), tokens_(std::move(tokens)) {}

  [[noreturn]] void fail(const std::string& problem) const {
    throw Error(Status::parse_error,
                std::string(source_) + ":" + std::to_string(line_) + ": " + problem);
  }
  [[nodiscard]] std::size_t size() const { return tokens_.size(); }
  [[nodiscard]] std::string_view token(std::size_t i) const {
    if (i >= tokens_.size()) fail("'" + std::string(tokens_[0]) + "' needs more values");
    return tokens_[i];
  }
  [[nodiscard]] double number(std::size_t i) const {
    const std::string_view t = token(i);
    double x = 0.0;
    const auto res = std::from_chars(t.data(), t.data() + t.size(), x);
    if (res.ec != std::errc() || res.ptr != t.data() + t.size() || std::isnan(x))
      fail("'" + std::string(t) + "' is not a number");
    return x;
  }
  [[nodiscard]] Range range(std::size_t i) const {
    const Range r{number(i), number(i + 1)};
    if (r.min > r.max)
      fail("range " + std::string(tokens_[i]) + " " + std::string(tokens_[i + 1]) +
           " has min > max");
    return r;
  }
  void expect_count(std::size_t n) const {
    if (tokens_.size() != n)
      fail("'" + std::string(tokens_[0]) + "' takes " + std::to_string(n - 1) + " value(s), got " +
           std::to_string(tokens_.size() - 1));
  }
  [[nodiscard]] OrientationRequirement orientation(std::size_t i) const {
    const std::string_view t = token(i);
    if (t == "horizontal") return OrientationRequirement::horizontal;
    if (t == "vertical") return OrientationRequirement::vertical;
    if (t == "other") return OrientationRequirement::other;
    if (t == "any") return OrientationRequirement::any;
    if (t == "upright") return OrientationRequirement::upright;
    fail("unknown orientation '" + std::string(t) +
         "' (horizontal, vertical, other, upright, any)");
  }

 private:
  std::string_view source_;
  std::size_t line_;
  std::vector<std::string_view> tokens_;
};

}  // namespace detail::rules

/// Writes `rules` in the text format of the file comment; `parse_rules` of the result gives
/// back an equal `RuleSet` (numbers are written in shortest round-trip form). Unbounded ranges
/// and default values are omitted.
[[nodiscard]] inline std::string to_text(const RuleSet& rules) {
  using detail::rules::format_number;
  std::string out;
  auto range = [&](std::string_view key, const Range& r, std::string& dst) {
    if (r.unbounded()) return;
    dst += ' ';
    dst += key;
    dst += ' ' + format_number(r.min) + ' ' + format_number(r.max);
  };
  for (const ClassRule& c : rules.classes) {
    out += "class " + c.name + "\n";
    if (c.orientation != OrientationRequirement::any)
      out += "  orientation " + std::string(detail::rules::orientation_name(c.orientation)) + "\n";
    const std::pair<std::string_view, const Range*> unary[] = {{"height", &c.height},
                                                               {"top", &c.top},
                                                               {"area", &c.area},
                                                               {"long_side", &c.long_side},
                                                               {"short_side", &c.short_side}};
    for (const auto& [key, r] : unary) {
      std::string line;
      range(key, *r, line);
      if (!line.empty()) out += " " + line + "\n";
    }
    for (const PlaneRelation& rel : c.relations) {
      out += "  relation " + rel.name;
      if (rel.orientation != OrientationRequirement::any)
        out += " orientation " + std::string(detail::rules::orientation_name(rel.orientation));
      if (!std::isinf(rel.max_gap)) out += " gap " + format_number(rel.max_gap);
      range("top_above", rel.top_above, out);
      range("above", rel.above, out);
      range("vertical_distance", rel.vertical_distance, out);
      range("area", rel.area, out);
      out += " count " + std::to_string(rel.min_count);
      if (rel.max_count >= 0) out += " max " + std::to_string(rel.max_count);
      out += "\n";
    }
    out += "  anchor " + std::string(detail::rules::anchor_name(c.anchor)) + "\n";
    out += std::string("  origin ") + (c.origin == PoseOrigin::ground ? "ground" : "plane") + "\n";
    out += c.yaw_relation.empty() ? std::string("  yaw pca\n")
                                  : "  yaw normal " + c.yaw_relation + "\n";
    out += "  crop_margin " + format_number(c.crop_margin) + "\n";
    out += std::string("  crop_to_ground ") + (c.crop_to_ground ? "yes" : "no") + "\n";
    out += "end\n";
  }
  return out;
}

/// Parses rules in the text format of the file comment. `source` names the text in error
/// messages (a file name). Throws `Error(parse_error)` naming the line for: an unknown
/// statement or value, a wrong number of values, a malformed number, a range with min > max, a
/// statement outside `class … end`, a nested or unterminated class, a duplicate class or
/// relation name, `count` < 1, a negative `gap` or `crop_margin`, and `yaw normal` naming no
/// relation of its class. O(length).
[[nodiscard]] inline RuleSet parse_rules(std::string_view text, std::string_view source = "rules") {
  using detail::rules::LineParser;
  RuleSet rules;
  bool open = false;
  std::size_t yaw_line = 0, class_line = 0;
  std::size_t line_no = 0;
  auto finish = [&]() {
    const ClassRule& c = rules.classes.back();
    if (!c.yaw_relation.empty()) {
      bool found = false;
      for (const auto& r : c.relations) found = found || r.name == c.yaw_relation;
      if (!found)
        LineParser(source, yaw_line, {"yaw"})
            .fail("yaw normal names '" + c.yaw_relation + "', which is no relation of class '" +
                  c.name + "'");
    }
  };
  std::size_t pos = 0;
  while (pos <= text.size()) {
    std::size_t eol = text.find('\n', pos);
    if (eol == std::string_view::npos) eol = text.size();
    std::string_view line = text.substr(pos, eol - pos);
    pos = eol + 1;
    ++line_no;
    if (const auto hash = line.find('#'); hash != std::string_view::npos)
      line = line.substr(0, hash);
    std::vector<std::string_view> tokens;
    for (std::size_t i = 0; i < line.size();) {
      while (i < line.size() && (line[i] == ' ' || line[i] == '\t' || line[i] == '\r')) ++i;
      std::size_t j = i;
      while (j < line.size() && !(line[j] == ' ' || line[j] == '\t' || line[j] == '\r')) ++j;
      if (j > i) tokens.push_back(line.substr(i, j - i));
      i = j;
    }
    if (tokens.empty()) {
      if (eol == text.size()) break;
      continue;
    }
    const LineParser p(source, line_no, tokens);
    const std::string_view key = tokens[0];
    if (key == "class") {
      if (open) p.fail("'class' inside class '" + rules.classes.back().name + "' (missing 'end')");
      p.expect_count(2);
      if (rules.find(tokens[1])) p.fail("duplicate class '" + std::string(tokens[1]) + "'");
      rules.classes.push_back({});
      rules.classes.back().name = std::string(tokens[1]);
      open = true;
      class_line = line_no;
      continue;
    }
    if (!open) p.fail("'" + std::string(key) + "' outside a class (expected 'class <name>')");
    ClassRule& c = rules.classes.back();
    if (key == "end") {
      p.expect_count(1);
      finish();
      open = false;
    } else if (key == "orientation") {
      p.expect_count(2);
      c.orientation = p.orientation(1);
    } else if (key == "height" || key == "top" || key == "area" || key == "long_side" ||
               key == "short_side") {
      p.expect_count(3);
      const Range r = p.range(1);
      (key == "height"      ? c.height
       : key == "top"       ? c.top
       : key == "area"      ? c.area
       : key == "long_side" ? c.long_side
                            : c.short_side) = r;
    } else if (key == "relation") {
      PlaneRelation rel;
      rel.name = std::string(p.token(1));
      for (const auto& other : c.relations)
        if (other.name == rel.name) p.fail("duplicate relation '" + rel.name + "'");
      for (std::size_t i = 2; i < p.size();) {
        const std::string_view k = p.token(i);
        if (k == "orientation") {
          rel.orientation = p.orientation(i + 1);
          i += 2;
        } else if (k == "gap") {
          rel.max_gap = p.number(i + 1);
          if (!(rel.max_gap >= 0)) p.fail("gap must be non-negative");
          i += 2;
        } else if (k == "count") {
          const double n = p.number(i + 1);
          if (!(n >= 0 && n == std::floor(n) && n < 1e6))
            p.fail("count must be a whole number ≥ 0");
          rel.min_count = static_cast<int>(n);
          i += 2;
        } else if (k == "max") {
          const double n = p.number(i + 1);
          if (!(n >= 0 && n == std::floor(n) && n < 1e6)) p.fail("max must be a whole number ≥ 0");
          rel.max_count = static_cast<int>(n);
          i += 2;
        } else if (k == "top_above" || k == "above" || k == "vertical_distance" || k == "area") {
          const Range r = p.range(i + 1);
          (k == "top_above"           ? rel.top_above
           : k == "above"             ? rel.above
           : k == "vertical_distance" ? rel.vertical_distance
                                      : rel.area) = r;
          i += 3;
        } else {
          p.fail("unknown relation key '" + std::string(k) +
                 "' (orientation, gap, top_above, above, vertical_distance, area, count, max)");
        }
      }
      c.relations.push_back(std::move(rel));
    } else if (key == "anchor") {
      p.expect_count(2);
      const std::string_view v = tokens[1];
      if (v == "self")
        c.anchor = AnchorChoice::self;
      else if (v == "largest")
        c.anchor = AnchorChoice::largest;
      else if (v == "lowest")
        c.anchor = AnchorChoice::lowest;
      else if (v == "highest")
        c.anchor = AnchorChoice::highest;
      else
        p.fail("unknown anchor '" + std::string(v) + "' (self, largest, lowest, highest)");
    } else if (key == "origin") {
      p.expect_count(2);
      if (tokens[1] == "plane")
        c.origin = PoseOrigin::plane;
      else if (tokens[1] == "ground")
        c.origin = PoseOrigin::ground;
      else
        p.fail("unknown origin '" + std::string(tokens[1]) + "' (plane, ground)");
    } else if (key == "yaw") {
      if (p.size() == 2 && tokens[1] == "pca") {
        c.yaw_relation.clear();
      } else if (p.size() == 3 && tokens[1] == "normal") {
        c.yaw_relation = std::string(tokens[2]);
        yaw_line = line_no;
      } else {
        p.fail("yaw takes 'pca' or 'normal <relation>'");
      }
    } else if (key == "crop_margin") {
      p.expect_count(2);
      c.crop_margin = p.number(1);
      if (!(c.crop_margin >= 0 && std::isfinite(c.crop_margin)))
        p.fail("crop_margin must be finite and non-negative");
    } else if (key == "crop_to_ground") {
      p.expect_count(2);
      if (tokens[1] == "yes")
        c.crop_to_ground = true;
      else if (tokens[1] == "no")
        c.crop_to_ground = false;
      else
        p.fail("crop_to_ground takes yes or no");
    } else {
      p.fail("unknown statement '" + std::string(key) + "'");
    }
    if (eol == text.size()) break;
  }
  if (open)
    LineParser(source, class_line, {"class"})
        .fail("class '" + rules.classes.back().name + "' has no 'end'");
  return rules;
}

/// Reads and parses a rule file (`parse_rules` with the path as source). Throws
/// `Error(io_error)` when the file cannot be read and what `parse_rules` throws.
[[nodiscard]] inline RuleSet load_rules(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(Status::io_error, "load_rules: cannot open '" + path + "'");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_rules(ss.str(), path);
}

}  // namespace cadfit
