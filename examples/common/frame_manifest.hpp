// Many frames for one tool run: a manifest of frames, sharding (`--shard i/n`) and a resumable
// JSON-lines output, so that thousands of frames run under a job engine a user already has
// (GNU parallel, a Slurm array: one shard a task) without new code.
//
// Manifest format (text, UTF-8, one frame a line):
//   # a comment; blank lines are ignored
//   depth=rgbd/000001-depth.png detections=rgbd/000001.txt
//   id=f2 depth=/abs/000002.png detections=masks/000002/ color=000002.png
//   intrinsics=525,525,319.5,239.5 depth_scale=0.0002
// Fields are `key=value`, separated by spaces or tabs (a value holds no whitespace). Keys:
//   depth (required)       the depth image
//   detections (required)  the detections file or mask folder (as cadfit-rgbd --detections)
//   color                  the colour image (optional)
//   intrinsics             fx,fy,cx,cy (optional; default: the command line's --intrinsics)
//   depth_scale            metres per depth unit (optional; default: the command line's)
//   id                     the frame's name in the output (default: the depth path as written);
//                          letters, digits and . _ - / : only, unique in the manifest
// Relative paths are relative to the manifest's folder. Any other key, a missing required key, a
// repeated key or id, or a bad depth_scale is an error naming the line.
//
// Output: one JSON object a line, `{"frame": "<id>", "line": <manifest line>, "result": <what the
// per-frame function returned>}`, or `{"frame": ..., "line": ..., "error": "<message>"}` when it
// threw; each line is flushed when written. Resuming: the frames whose id already has a complete
// line in the output are skipped (failed ones too: delete their lines to retry them), and a last
// line cut short by a crash is removed before appending.
// Sharding: frame k (0-based position in the manifest) belongs to shard k mod n, so the shards
// 0/n .. n-1/n split the manifest into disjoint sets that cover it.
#pragma once
#include <cctype>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <istream>
#include <iterator>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace cadfit_examples {

/// A manifest problem (bad line, unreadable file, bad --shard): the tools report it as a usage
/// error (exit code 2, one stderr line).
struct ManifestError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

/// One frame of a manifest.
struct ManifestFrame {
  std::size_t line = 0;               ///< 1-based line of the manifest
  std::string id;                     ///< unique name in the output
  std::filesystem::path depth;        ///< depth image (resolved against the manifest folder)
  std::filesystem::path detections;   ///< detections file or mask folder (resolved)
  std::filesystem::path color;        ///< colour image; empty: none
  std::string intrinsics;             ///< "fx,fy,cx,cy"; empty: the command line's
  std::optional<double> depth_scale;  ///< metres per depth unit; unset: the command line's
};

/// Whether `id` uses only the characters a frame id may hold (see the file comment).
inline bool valid_frame_id(const std::string& id) {
  if (id.empty()) return false;
  for (const unsigned char c : id)
    if (!(std::isalnum(c) || c == '.' || c == '_' || c == '-' || c == '/' || c == ':'))
      return false;
  return true;
}

/// Parses a manifest from `in`; `base` resolves relative paths, `what` names the source in
/// errors. Throws `ManifestError` naming the line for any bad line, and when no frame is listed.
inline std::vector<ManifestFrame> parse_manifest(std::istream& in,
                                                 const std::filesystem::path& base,
                                                 const std::string& what) {
  std::vector<ManifestFrame> frames;
  std::set<std::string> ids;
  std::string text;
  std::size_t line_no = 0;
  auto resolve = [&](const std::string& v) {
    const std::filesystem::path p(v);
    return p.is_absolute() ? p : base / p;
  };
  while (std::getline(in, text)) {
    ++line_no;
    if (!text.empty() && text.back() == '\r') text.pop_back();
    const auto first = text.find_first_not_of(" \t");
    if (first == std::string::npos || text[first] == '#') continue;
    auto fail = [&](const std::string& m) {
      throw ManifestError(what + " line " + std::to_string(line_no) + ": " + m);
    };
    ManifestFrame f;
    f.line = line_no;
    std::set<std::string> seen;
    std::string depth_text;
    std::istringstream words(text);
    std::string w;
    while (words >> w) {
      const auto eq = w.find('=');
      if (eq == std::string::npos || eq == 0 || eq + 1 == w.size())
        fail("expected key=value, got '" + w + "'");
      const std::string key = w.substr(0, eq), value = w.substr(eq + 1);
      if (!seen.insert(key).second) fail("the key '" + key + "' is given twice");
      if (key == "depth") {
        f.depth = resolve(value);
        depth_text = value;
      } else if (key == "detections") {
        f.detections = resolve(value);
      } else if (key == "color") {
        f.color = resolve(value);
      } else if (key == "intrinsics") {
        f.intrinsics = value;
      } else if (key == "depth_scale") {
        char* end = nullptr;
        const double s = std::strtod(value.c_str(), &end);
        if (end != value.c_str() + value.size() || !(s > 0) || !std::isfinite(s))
          fail("depth_scale must be a positive number, got '" + value + "'");
        f.depth_scale = s;
      } else if (key == "id") {
        f.id = value;
      } else {
        fail("unknown key '" + key +
             "' (keys: depth, detections, color, intrinsics, depth_scale, id)");
      }
    }
    if (f.depth.empty()) fail("no depth=");
    if (f.detections.empty()) fail("no detections=");
    if (f.id.empty()) f.id = depth_text;
    if (!valid_frame_id(f.id))
      fail("the frame id '" + f.id + "' may hold only letters, digits and . _ - / :");
    if (!ids.insert(f.id).second) fail("the frame id '" + f.id + "' is listed twice");
    frames.push_back(std::move(f));
  }
  if (frames.empty()) throw ManifestError(what + " lists no frame");
  return frames;
}

/// Reads the manifest file `path` (relative paths against its folder). Throws `ManifestError`.
inline std::vector<ManifestFrame> read_manifest(const std::filesystem::path& path) {
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec))
    throw ManifestError("manifest " + path.string() + " is a directory, not a file");
  std::ifstream in(path);
  if (!in) throw ManifestError("cannot open the manifest " + path.string());
  return parse_manifest(in, path.parent_path(), "manifest " + path.string());
}

/// One shard of a run: frames whose manifest position k has k mod count == index.
struct Shard {
  std::size_t index = 0;  ///< 0-based, < count
  std::size_t count = 1;  ///< number of shards (1: the whole manifest)
  /// Whether the frame at 0-based manifest position `k` belongs to this shard.
  [[nodiscard]] bool holds(std::size_t k) const noexcept { return k % count == index; }
};

/// Parses `--shard i/n` (0 ≤ i < n, n ≤ 1e6). Throws `ManifestError` naming the text.
inline Shard parse_shard(const std::string& s) {
  const auto slash = s.find('/');
  auto number = [&](const std::string& t) -> std::size_t {
    if (t.empty() || t.size() > 7 || t.find_first_not_of("0123456789") != std::string::npos)
      throw ManifestError("--shard needs i/n with 0 <= i < n, got '" + s + "'");
    return static_cast<std::size_t>(std::stoul(t));
  };
  if (slash == std::string::npos)
    throw ManifestError("--shard needs i/n with 0 <= i < n, got '" + s + "'");
  Shard sh{number(s.substr(0, slash)), number(s.substr(slash + 1))};
  if (sh.count == 0 || sh.index >= sh.count)
    throw ManifestError("--shard needs i/n with 0 <= i < n, got '" + s + "'");
  return sh;
}

/// The frame id of one output line (`{"frame": "<id>", ...`), or "" when the line is not one.
inline std::string output_line_frame(const std::string& line) {
  const std::string head = "{\"frame\": \"";
  if (line.compare(0, head.size(), head) != 0 || line.empty() || line.back() != '}') return "";
  const auto end = line.find('"', head.size());
  if (end == std::string::npos) return "";
  const std::string id = line.substr(head.size(), end - head.size());
  return valid_frame_id(id) ? id : "";
}

/// Prepares `path` for appending: returns the ids of the frames it already holds complete lines
/// for, and cuts off a last line without its newline (a run killed mid-write). A missing file
/// holds none. Throws `ManifestError` when the file exists but cannot be read or a complete line
/// is not an output line (the wrong file given as the output, say).
inline std::set<std::string> prepare_resumable_output(const std::filesystem::path& path) {
  std::set<std::string> done;
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return done;
  if (std::filesystem::is_directory(path, ec))
    throw ManifestError("output " + path.string() + " is a directory, not a file");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ManifestError("cannot read the output " + path.string() + " to resume it");
  const std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  in.close();
  std::size_t pos = 0, line_no = 0;
  while (pos < all.size()) {
    const auto nl = all.find('\n', pos);
    if (nl == std::string::npos) {  // cut short: drop it
      std::filesystem::resize_file(path, pos, ec);
      if (ec)
        throw ManifestError("cannot cut the unfinished last line of " + path.string() + ": " +
                            ec.message());
      break;
    }
    ++line_no;
    const std::string line = all.substr(pos, nl - pos);
    const std::string id = output_line_frame(line);
    if (id.empty())
      throw ManifestError("output " + path.string() + " line " + std::to_string(line_no) +
                          " is not a frame line of this tool; not resuming into it");
    done.insert(id);
    pos = nl + 1;
  }
  return done;
}

/// What `run_manifest` did.
struct ManifestRunStats {
  std::size_t frames = 0;    ///< frames in the manifest
  std::size_t in_shard = 0;  ///< of those, in this shard
  std::size_t resumed = 0;   ///< of those, skipped because the output already had them
  std::size_t ran = 0;       ///< run now (ok or failed)
  std::size_t failed = 0;    ///< of those, the function threw
};

/// Runs `fit_frame(frame)` for every frame of `frames` in `shard` that `out` does not hold yet,
/// in manifest order, appending one JSON line per frame to `out` (see the file comment).
/// `fit_frame` returns the frame's result as a JSON document (one object; newlines are
/// replaced by spaces); an exception from it becomes an "error" line and the run goes on.
/// Throws `ManifestError` when `out` cannot be resumed or written.
template <class FitFrame>
ManifestRunStats run_manifest(const std::vector<ManifestFrame>& frames, const Shard& shard,
                              const std::filesystem::path& out, FitFrame&& fit_frame) {
  ManifestRunStats st;
  st.frames = frames.size();
  const std::set<std::string> done = prepare_resumable_output(out);
  std::ofstream o(out, std::ios::binary | std::ios::app);
  if (!o) throw ManifestError("cannot write the output " + out.string());
  for (std::size_t k = 0; k < frames.size(); ++k) {
    if (!shard.holds(k)) continue;
    ++st.in_shard;
    const ManifestFrame& f = frames[k];
    if (done.count(f.id)) {
      ++st.resumed;
      continue;
    }
    ++st.ran;
    std::string line = "{\"frame\": \"" + f.id + "\", \"line\": " + std::to_string(f.line);
    try {
      std::string result = fit_frame(f);
      for (char& c : result)
        if (c == '\n' || c == '\r') c = ' ';
      line += ", \"result\": " + result + "}";
    } catch (const std::exception& e) {
      ++st.failed;
      // The message as a JSON string (bytes that are not UTF-8 replaced by U+FFFD).
      line +=
          ", \"error\": " +
          nlohmann::json(e.what()).dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) +
          "}";
    }
    o << line << '\n';
    o.flush();
    if (!o) throw ManifestError("cannot write the output " + out.string());
  }
  return st;
}

}  // namespace cadfit_examples
