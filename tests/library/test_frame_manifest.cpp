// examples/common/frame_manifest.hpp: manifest parsing, sharding, and the resumable JSON-lines
// run that cadfit-rgbd calls per frame.
#include "frame_manifest.hpp"

#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "support/catch.hpp"
#include "support/status.hpp"

namespace ex = cadfit_examples;
namespace fs = std::filesystem;

namespace {

std::vector<ex::ManifestFrame> parse(const std::string& text) {
  std::istringstream in(text);
  return ex::parse_manifest(in, "/data/run", "m.txt");
}

std::string parse_error(const std::string& text) {
  try {
    (void)parse(text);
  } catch (const ex::ManifestError& e) {
    return e.what();
  }
  return "(no error)";
}

std::vector<std::string> read_lines(const fs::path& p) {
  std::ifstream in(p);
  std::vector<std::string> out;
  for (std::string l; std::getline(in, l);) out.push_back(l);
  return out;
}

fs::path manifest_scratch(const std::string& name) {
  const fs::path d = fs::path(CADFIT_TEST_BINARY_DIR) / "manifest_scratch" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

}  // namespace

TEST_CASE("manifests parse frames with defaults and relative paths", "[library][manifest]") {
  const auto frames = parse(
      "# frames of one sequence\n"
      "\n"
      "depth=d/000001.png detections=det/000001.txt\r\n"
      "  id=f2\tdepth=/abs/2.png detections=masks/2/ color=c/2.png intrinsics=525,525,319.5,239.5 "
      "depth_scale=0.0002\n");
  REQUIRE(frames.size() == 2);
  CHECK(frames[0].line == 3);
  CHECK(frames[0].id == "d/000001.png");
  CHECK(frames[0].depth == fs::path("/data/run/d/000001.png"));
  CHECK(frames[0].detections == fs::path("/data/run/det/000001.txt"));
  CHECK(frames[0].color.empty());
  CHECK(frames[0].intrinsics.empty());
  CHECK(!frames[0].depth_scale);
  CHECK(frames[1].line == 4);
  CHECK(frames[1].id == "f2");
  CHECK(frames[1].depth == fs::path("/abs/2.png"));
  CHECK(frames[1].detections == fs::path("/data/run/masks/2/"));
  CHECK(frames[1].color == fs::path("/data/run/c/2.png"));
  CHECK(frames[1].intrinsics == "525,525,319.5,239.5");
  REQUIRE(frames[1].depth_scale);
  CHECK(*frames[1].depth_scale == 0.0002);
}

TEST_CASE("bad manifest lines are errors naming the line", "[library][manifest]") {
  CHECK(cadfit_test::contains(parse_error("depth=a.png\n"), "line 1: no detections="));
  CHECK(cadfit_test::contains(parse_error("# c\ndetections=a.txt\n"), "line 2: no depth="));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b colour=c\n"),
                              "unknown key 'colour'"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b depth=c\n"),
                              "'depth' is given twice"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b depth_scale=-1\n"),
                              "depth_scale must be a positive number"));
  CHECK(
      cadfit_test::contains(parse_error("depth=a detections=b depth_scale=1mm\n"), "depth_scale"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b stray\n"),
                              "expected key=value, got 'stray'"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b id=\n"), "expected key=value"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b id=x\"y\n"), "may hold only"));
  CHECK(cadfit_test::contains(parse_error("depth=a detections=b\ndepth=a detections=c\n"),
                              "line 2: the frame id 'a' is listed twice"));
  CHECK(cadfit_test::contains(parse_error("# only comments\n\n"), "lists no frame"));
  CHECK_THROWS_AS(ex::read_manifest("/nonexistent/manifest.txt"), ex::ManifestError);
}

TEST_CASE("shards split a manifest into disjoint parts that cover it", "[library][manifest]") {
  const ex::Shard s = ex::parse_shard("2/5");
  CHECK(s.index == 2);
  CHECK(s.count == 5);
  for (const std::string bad : {"5/5", "1", "a/2", "1/0", "-1/3", "1/2/3", "", "1/99999999"})
    CHECK_THROWS_AS(ex::parse_shard(bad), ex::ManifestError);
  for (std::size_t n : {1u, 2u, 3u, 7u}) {
    std::vector<int> owners(23, 0);
    for (std::size_t i = 0; i < n; ++i)
      for (std::size_t k = 0; k < owners.size(); ++k)
        owners[k] += ex::parse_shard(std::to_string(i) + "/" + std::to_string(n)).holds(k) ? 1 : 0;
    for (int o : owners) CHECK(o == 1);
  }
}

TEST_CASE("a manifest run writes JSON lines, resumes, and records failures",
          "[library][manifest]") {
  const fs::path dir = manifest_scratch("run");
  std::string text;
  for (int i = 0; i < 6; ++i)
    text += "id=f" + std::to_string(i) + " depth=" + std::to_string(i) + ".png detections=x\n";
  std::istringstream in(text);
  const auto frames = ex::parse_manifest(in, dir, "m");
  const fs::path out = dir / "out.jsonl";
  std::vector<std::string> calls;
  auto fit = [&](const ex::ManifestFrame& f) -> std::string {
    calls.push_back(f.id);
    if (f.id == "f3") throw std::runtime_error("no \"points\" here");
    return "{\"detections\": [],\n \"depth\": \"" + f.depth.filename().string() + "\"}";
  };
  // Shard 0/2 first: frames 0, 2, 4.
  auto st = ex::run_manifest(frames, ex::parse_shard("0/2"), out, fit);
  CHECK(st.frames == 6);
  CHECK(st.in_shard == 3);
  CHECK(st.ran == 3);
  CHECK(st.failed == 0);
  CHECK(calls == std::vector<std::string>{"f0", "f2", "f4"});
  auto lines = read_lines(out);
  REQUIRE(lines.size() == 3);
  CHECK(lines[0] ==
        "{\"frame\": \"f0\", \"line\": 1, \"result\": {\"detections\": [],  \"depth\": "
        "\"0.png\"}}");
  // The whole manifest into the same file: only the other three run; f3's error is a line.
  calls.clear();
  st = ex::run_manifest(frames, ex::Shard{}, out, fit);
  CHECK(st.resumed == 3);
  CHECK(st.ran == 3);
  CHECK(st.failed == 1);
  CHECK(calls == std::vector<std::string>{"f1", "f3", "f5"});
  lines = read_lines(out);
  REQUIRE(lines.size() == 6);
  CHECK(lines[4] == "{\"frame\": \"f3\", \"line\": 4, \"error\": \"no \\\"points\\\" here\"}");
  // Nothing left: a rerun does nothing.
  calls.clear();
  st = ex::run_manifest(frames, ex::Shard{}, out, fit);
  CHECK(st.ran == 0);
  CHECK(st.resumed == 6);
  CHECK(calls.empty());
  // A run killed mid-line: the cut line is dropped and that frame runs again.
  {
    std::ofstream o(out, std::ios::binary | std::ios::app);
    o << "{\"frame\": \"f9\", \"line\": 9, \"resu";
  }
  std::string cut_text = text + "id=f9 depth=9.png detections=x\n";
  std::istringstream in2(cut_text);
  const auto frames9 = ex::parse_manifest(in2, dir, "m");
  calls.clear();
  st = ex::run_manifest(frames9, ex::Shard{}, out, fit);
  CHECK(calls == std::vector<std::string>{"f9"});
  lines = read_lines(out);
  REQUIRE(lines.size() == 7);
  CHECK(ex::output_line_frame(lines[6]) == "f9");
  // The wrong file as the output is refused, not appended to.
  const fs::path other = dir / "notes.txt";
  std::ofstream(other) << "hello\n";
  CHECK_THROWS_AS(ex::run_manifest(frames, ex::Shard{}, other, fit), ex::ManifestError);
  CHECK(read_lines(other) == std::vector<std::string>{"hello"});
  CHECK_THROWS_AS(ex::run_manifest(frames, ex::Shard{}, dir, fit), ex::ManifestError);
}
