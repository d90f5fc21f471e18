// The global shape descriptor (init/descriptor.hpp), the saved library index
// (init/library_index.hpp), and retrieval at library scale: recall of the descriptor on the real
// meshes of ../shared/data with rendered partial views as queries, pruning checked against
// exhaustive registration, and a partial view among 200 stretched and turned distractors.
#include <cadfit/icp/icp.hpp>
#include <cadfit/init/descriptor.hpp>
#include <cadfit/init/library_index.hpp>
#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>

#include <filesystem>
#include <fstream>
#include <random>

#include "library/library_fixtures.hpp"
#include "support/catch.hpp"
#include "support/data.hpp"
#include "support/random.hpp"

namespace fs = std::filesystem;

namespace {

/// A fresh scratch folder under the test binary dir.
fs::path scratch(const std::string& name) {
  const fs::path d = fs::path(CADFIT_TEST_BINARY_DIR) / "library_scratch" / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

/// An axis-aligned closed box mesh with extents e (12 triangles).
cadfit::TriangleMeshD box(const Eigen::Vector3d& e) {
  cadfit::TriangleMeshD m;
  m.vertices.resize(3, 8);
  for (int i = 0; i < 8; ++i)
    m.vertices.col(i) =
        Eigen::Vector3d((i & 1) ? e.x() : 0, (i & 2) ? e.y() : 0, (i & 4) ? e.z() : 0);
  const std::uint32_t f[12][3] = {{0, 2, 1}, {1, 2, 3}, {4, 5, 6}, {5, 7, 6}, {0, 1, 4}, {1, 5, 4},
                                  {2, 6, 3}, {3, 6, 7}, {0, 4, 2}, {2, 4, 6}, {1, 3, 5}, {3, 7, 5}};
  m.triangles.resize(3, 12);
  for (int t = 0; t < 12; ++t) m.triangles.col(t) << f[t][0], f[t][1], f[t][2];
  return m;
}

/// The real meshes of ../shared/data that have triangles (two CGAL .ply files are point sets).
std::vector<std::pair<fs::path, cadfit::TriangleMeshD>> real_meshes(const fs::path& root) {
  std::vector<std::pair<fs::path, cadfit::TriangleMeshD>> out;
  for (const auto& f : cadfit_test::mesh_files_under(root)) {
    auto m = cadfit::read_mesh<double>(f);
    if (!m.empty()) out.emplace_back(f, std::move(m));
  }
  return out;
}

/// The message of the exception `f` throws ("(no error)" when it throws none).
template <class F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

/// Whether `s` contains `sub` (Catch2 2 and 3 spell their matchers differently).
bool has(const std::string& s, const std::string& sub) {
  return s.find(sub) != std::string::npos;
}

}  // namespace

TEST_CASE("the shape descriptor is invariant to rotation, translation and scale",
          "[library][descriptor]") {
  std::mt19937_64 rng(5);
  const Eigen::Matrix3Xd p = cadfit_test::asymmetric_surface(rng, 3000);
  const cadfit::DescriptorOptions opt;
  const auto a = cadfit::describe_points(p, opt);
  REQUIRE(a.size() == static_cast<std::size_t>(opt.size()));
  for (int trial = 0; trial < 5; ++trial) {
    const Eigen::Matrix3d R = cadfit_test::uniform_rotation(rng);
    const double s = cadfit_test::uniform(rng, 0.001, 1000.0);
    const Eigen::Matrix3Xd q = (s * R * p).colwise() + Eigen::Vector3d(3, -7, 11) * s;
    const auto b = cadfit::describe_points(q, opt);
    // Same points up to rounding: a pair distance on a bin edge may move one bin (1 of 32640).
    CHECK(cadfit::descriptor_distance(a, b, opt) < 1e-3);
  }
  // The histograms sum to one.
  double d2 = 0, rad = 0;
  for (int i = 0; i < opt.d2_bins; ++i) d2 += a[static_cast<std::size_t>(i)];
  for (int i = 0; i < opt.radial_bins; ++i) rad += a[static_cast<std::size_t>(opt.d2_bins + i)];
  CHECK(d2 == Approx(1.0).epsilon(1e-5));
  CHECK(rad == Approx(1.0).epsilon(1e-5));
}

TEST_CASE("the PCA part of the descriptor matches a box's closed form", "[library][descriptor]") {
  // Uniform points in a box of extents (4, 2, 1): variances e^2 / 12, so sqrt(l2/l1) = 2/4 and
  // sqrt(l3/l1) = 1/4.
  std::mt19937_64 rng(9);
  cadfit::DescriptorOptions opt;
  opt.max_points = 3000;
  const Eigen::Matrix3Xd p = cadfit_test::random_cloud(rng, 20000, Eigen::Vector3d(2, 1, 0.5));
  const auto d = cadfit::describe_points(p, opt);
  CHECK(d[static_cast<std::size_t>(opt.d2_bins + opt.radial_bins)] == Approx(0.5).epsilon(0.02));
  CHECK(d[static_cast<std::size_t>(opt.d2_bins + opt.radial_bins + 1)] ==
        Approx(0.25).epsilon(0.02));
  // A different shape is far: a cube's descriptor differs from the flat box's.
  const Eigen::Matrix3Xd c = cadfit_test::random_cloud(rng, 20000);
  CHECK(cadfit::descriptor_distance(d, cadfit::describe_points(c, opt), opt) > 0.3);
}

TEST_CASE("the shape descriptor rejects bad input", "[library][descriptor]") {
  const cadfit::DescriptorOptions opt;
  CHECK_THROWS_AS(cadfit::describe_points(Eigen::Matrix3Xd::Random(3, 7), opt), cadfit::Error);
  Eigen::Matrix3Xd nan = Eigen::Matrix3Xd::Random(3, 50);
  nan(1, 3) = std::nan("");
  {
    const std::string msg_ = error_of([&] { (void)cadfit::describe_points(nan, opt); });
    INFO(msg_);
    CHECK((has(msg_, "not finite")));
  }
  {
    const std::string msg_ =
        error_of([&] { (void)cadfit::describe_points(Eigen::Matrix3Xd::Ones(3, 50), opt); });
    INFO(msg_);
    CHECK((has(msg_, "no spread")));
  }
  cadfit::DescriptorOptions bad;
  bad.view_count = 0;
  {
    const std::string msg_ = error_of([&] { bad.validate(); });
    INFO(msg_);
    CHECK((has(msg_, "view_count")));
  }
  {
    const std::string msg_ = error_of([&] {
      (void)cadfit::descriptor_distance(cadfit::ShapeDescriptor(3), cadfit::ShapeDescriptor(3),
                                        opt);
    });
    INFO(msg_);
    CHECK((has(msg_, "sizes")));
  }
  {
    const std::string msg_ =
        error_of([&] { (void)cadfit::describe_mesh_views(cadfit::TriangleMeshD{}, opt); });
    INFO(msg_);
    CHECK((has(msg_, "no triangles")));
  }
}

TEST_CASE("descriptor recall on the real meshes with rendered partial views",
          "[library][descriptor][data][heavy]") {
  CADFIT_REQUIRE_DATA(root, "meshes");
  const auto meshes = real_meshes(root);
  REQUIRE(meshes.size() >= 20);
  const cadfit::DescriptorOptions opt;
  std::vector<std::vector<float>> views;
  for (const auto& [f, m] : meshes) views.push_back(cadfit::describe_mesh_views(m, opt));
  std::mt19937_64 rng(2024);  // view directions unrelated to the index's Fibonacci views
  std::vector<std::pair<Eigen::Matrix3Xd, std::size_t>> queries;
  for (std::size_t m = 0; m < meshes.size(); ++m)
    for (int q = 0; q < 3; ++q)
      queries.emplace_back(cadfit_test::render_partial_view(meshes[m].second, rng), m);
  const auto ranks = cadfit_test::descriptor_ranks(views, queries, opt);
  const double r1 = cadfit_test::recall_at(ranks, 1), r5 = cadfit_test::recall_at(ranks, 5),
               r10 = cadfit_test::recall_at(ranks, 10);
  INFO("recall@1 " << r1 << " @5 " << r5 << " @10 " << r10 << " over " << ranks.size()
                   << " queries, " << meshes.size() << " models");
  // Chance is 1/28, 5/28, 10/28; measured 0.59 / 0.95 / 0.98 with other seeds (bench).
  CHECK(r1 >= 0.4);
  CHECK(r5 >= 0.85);
  CHECK(r10 >= 0.9);
  // One whole-model view instead of the view set loses recall (the reason for view sets).
  cadfit::DescriptorOptions one = opt;
  one.view_count = 1;
  std::vector<std::vector<float>> single;
  for (const auto& [f, m] : meshes) single.push_back(cadfit::describe_mesh_views(m, one));
  CHECK(cadfit_test::recall_at(cadfit_test::descriptor_ranks(single, queries, one), 5) < r5);
}

TEST_CASE("a library index round-trips, notices changes and rejects corrupt files",
          "[library][index]") {
  const fs::path dir = scratch("index");
  const std::vector<Eigen::Vector3d> extents{{1, 1, 1}, {4, 1, 1}, {3, 2, 0.5}, {2, 2, 0.3}};
  for (std::size_t k = 0; k < extents.size(); ++k)
    cadfit::write_mesh(dir / ("box" + std::to_string(k) + ".off"), box(extents[k]));
  fs::create_directories(dir / "sub");
  std::ofstream(dir / "sub" / "broken.off") << "OFF\n3 1 0\n0 0 0\n";  // cut short
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  std::vector<std::string> skipped;
  const auto built = cadfit::LibraryIndex::build(dir, spec, {}, &skipped, 2);
  REQUIRE(built.models.size() == 4);
  REQUIRE(skipped.size() == 1);
  CHECK(has(skipped[0], "broken.off"));
  CHECK_THROWS_AS(cadfit::LibraryIndex::build(dir, spec), cadfit::Error);  // no skip list: throws
  // One thread or two: the same index.
  const auto serial = cadfit::LibraryIndex::build(dir, spec, {}, &skipped, 1);
  for (std::size_t k = 0; k < 4; ++k) {
    CHECK(serial.models[k].views == built.models[k].views);
    CHECK(serial.models[k].points == built.models[k].points);
  }

  const fs::path file = dir / "lib.cfidx";
  built.save(file);
  const auto loaded = cadfit::LibraryIndex::load(file);
  REQUIRE(loaded.models.size() == 4);
  for (std::size_t k = 0; k < 4; ++k) {
    CHECK(loaded.models[k].name == built.models[k].name);
    CHECK(loaded.models[k].points == built.models[k].points);
    CHECK(loaded.models[k].normals == built.models[k].normals);
    CHECK(loaded.models[k].views == built.models[k].views);
    CHECK(loaded.models[k].spacing == built.models[k].spacing);
  }
  CHECK(loaded.stale_reason(dir, spec, {}).empty());  // the unreadable file is remembered
  cadfit::SamplingSpec other = spec;
  other.target_points = 900;
  CHECK(has(loaded.stale_reason(dir, other, {}), "sampled"));
  cadfit::DescriptorOptions views8;
  views8.view_count = 8;
  CHECK(has(loaded.stale_reason(dir, spec, views8), "described"));

  // Candidates: a partial view of the 4x1x1 box ranks it first; the library of those builds.
  std::mt19937_64 rng(3);
  const Eigen::Matrix3Xd view = cadfit_test::render_partial_view(box(extents[1]), rng, 0.0005);
  std::vector<double> dist;
  const auto top = loaded.candidates(view, 2, &dist);
  REQUIRE(top.size() == 2);
  CHECK(top[0] == 1);
  CHECK(dist.size() == 4);
  CHECK(dist[top[0]] <= dist[top[1]]);
  const auto lib = loaded.library(top);
  REQUIRE(lib.size() == 2);
  CHECK(lib[0].name == "box1.off");
  CHECK(lib[0].samples.size() == static_cast<std::size_t>(loaded.models[1].points.cols()));
  CHECK(loaded.candidates(view, 99).size() == 4);

  // Changes to the folder make it stale, naming the file.
  cadfit::write_mesh(dir / "box9.off", box({1, 2, 3}));
  CHECK(has(loaded.stale_reason(dir, spec, {}), "box9.off is not in the index"));
  fs::remove(dir / "box9.off");
  fs::remove(dir / "box3.off");
  CHECK(has(loaded.stale_reason(dir, spec, {}), "not in the index"));
  cadfit::write_mesh(dir / "box3.off", box({2, 2, 0.31}));  // rewritten: another size or time
  const std::string why = loaded.stale_reason(dir, spec, {});
  CHECK(has(why, "box3.off"));

  // Corrupt files are clear errors.
  std::string bytes;
  {
    std::ifstream f(file, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  }
  auto write = [&](const std::string& b) {
    std::ofstream(file, std::ios::binary | std::ios::trunc) << b;
  };
  for (std::size_t cut : {std::size_t{4}, std::size_t{60}, bytes.size() / 2, bytes.size() - 1}) {
    write(bytes.substr(0, cut));
    INFO("cut at " << cut);
    {
      const std::string msg_ = error_of([&] { (void)cadfit::LibraryIndex::load(file); });
      INFO(msg_);
      CHECK((has(msg_, "cut short") || has(msg_, "not a cadfit")));
    }
  }
  std::string wrong = bytes;
  wrong[0] = 'X';
  write(wrong);
  {
    const std::string msg_ = error_of([&] { (void)cadfit::LibraryIndex::load(file); });
    INFO(msg_);
    CHECK((has(msg_, "not a cadfit library index")));
  }
  wrong = bytes;
  wrong[8] = 7;  // version 7
  write(wrong);
  {
    const std::string msg_ = error_of([&] { (void)cadfit::LibraryIndex::load(file); });
    INFO(msg_);
    CHECK((has(msg_, "format version 7")));
  }
  write(bytes + "x");
  {
    const std::string msg_ = error_of([&] { (void)cadfit::LibraryIndex::load(file); });
    INFO(msg_);
    CHECK((has(msg_, "end marker")));
  }
  CHECK_THROWS_AS(cadfit::LibraryIndex::load(dir / "absent.cfidx"), cadfit::Error);
  CHECK_THROWS_AS(cadfit::LibraryIndex::load(dir), cadfit::Error);  // a directory
  CHECK_THROWS_AS(cadfit::LibraryIndex::build(dir / "absent"), cadfit::Error);
  // ModelLibrary::add_samples checks its input.
  cadfit::ModelLibrary ml;
  CHECK_THROWS_AS(ml.add_samples("two", cadfit::CloudD(Eigen::Matrix3Xd::Ones(3, 2)), 1.0),
                  cadfit::Error);
  CHECK_THROWS_AS(ml.add_samples("s", cadfit::CloudD(Eigen::Matrix3Xd::Random(3, 9)), 0.0),
                  cadfit::Error);
}

namespace {
/// The registration the CLI runs on kept candidates (scale-ICP, 24 starts), made cheaper for a
/// test: few iterations on a 400-point subset of the scan.
std::vector<cadfit::RetrievalEntry> register_candidates(const Eigen::Matrix3Xd& scan,
                                                        const cadfit::ModelLibrary& lib) {
  const Eigen::Index n = std::min<Eigen::Index>(scan.cols(), 400);
  Eigen::Matrix3Xd sub(3, n);
  for (Eigen::Index i = 0; i < n; ++i) sub.col(i) = scan.col((i * scan.cols()) / n);
  cadfit::ScaleIcp sicp;
  sicp.options.max_iterations = 20;
  cadfit::MultiStartOptions ms;
  ms.score_epsilon = 2.0 * cadfit::scan_spacing(scan);
  return cadfit::retrieve(sub, lib, sicp, ms);
}
}  // namespace

TEST_CASE("descriptor pruning agrees with exhaustive registration on real meshes",
          "[library][data][heavy]") {
  CADFIT_REQUIRE_DATA(root, "meshes");
  const auto meshes = real_meshes(root);
  cadfit::ModelLibrary all;
  std::vector<std::vector<float>> views;
  for (const auto& [f, m] : meshes) {
    all.add(fs::relative(f, root).generic_string(), m, {0.0, 600});
    views.push_back(cadfit::describe_mesh_views(m));
  }
  std::mt19937_64 rng(77);
  const cadfit::DescriptorOptions opt;
  // A bath bottle and the coffee mug (sorted indices 3 and 13 of the 28 meshes with triangles).
  for (const std::size_t truth : {std::size_t{3}, std::size_t{13}}) {
    const Eigen::Matrix3Xd scan = cadfit_test::render_partial_view(meshes[truth].second, rng);
    const auto exhaustive = register_candidates(scan, all);
    const auto q = cadfit::describe_points(scan, opt);
    std::vector<double> d;
    for (const auto& v : views) d.push_back(cadfit::view_set_distance(q, v, opt));
    const auto keep = cadfit::smallest_k(d, 10);
    cadfit::ModelLibrary kept;
    for (const std::size_t i : keep) kept.add(all[i].name, all[i].mesh, {0.0, 600});
    const auto pruned = register_candidates(scan, kept);
    const std::string exhaustive_first = all[exhaustive[0].model_index].name;
    const std::string pruned_first = kept[pruned[0].model_index].name;
    INFO("truth " << all[truth].name << ", exhaustive first " << exhaustive_first << " ("
                  << exhaustive[0].score << "), pruned first " << pruned_first << " ("
                  << pruned[0].score << ")");
    CHECK(std::find(keep.begin(), keep.end(), truth) != keep.end());  // the right one is kept
    // Where the exhaustive winner is kept, pruning gives the same first model and fit.
    if (std::find(keep.begin(), keep.end(), exhaustive[0].model_index) != keep.end()) {
      CHECK(pruned_first == exhaustive_first);
      CHECK(pruned[0].score == exhaustive[0].score);
    } else {  // else the exhaustive winner was a wrong model the descriptor rejected
      CHECK(exhaustive[0].model_index != truth);
      CHECK(pruned[0].score <= exhaustive[0].score);
    }
  }
}

TEST_CASE("a partial view of a real mesh ranks it first among 200 stretched distractors",
          "[library][data][scale][heavy]") {
  CADFIT_REQUIRE_DATA(root, "meshes/sweethome3d/cups/coffee-mug/coffee-mug.obj");
  const fs::path meshes_root = cadfit_test::data_path("meshes");
  const auto meshes = real_meshes(meshes_root);
  std::vector<cadfit::TriangleMeshD> sources;
  for (const auto& [f, m] : meshes) sources.push_back(m);
  const fs::path dir = scratch("lib200");
  cadfit_test::write_distractors(dir, sources, 199, 11);
  const auto real = cadfit::read_mesh<double>(root);
  cadfit::write_mesh(dir / "distractor_0137b.ply", real);  // the real one, named like the others
  cadfit::SamplingSpec spec;
  spec.target_points = 1500;
  const auto index = cadfit::LibraryIndex::build(dir, spec, {}, nullptr, 0);
  REQUIRE(index.models.size() == 200);
  std::mt19937_64 rng(4);
  const Eigen::Matrix3Xd scan = cadfit_test::render_partial_view(real, rng);
  const auto keep = index.candidates(scan, 10);
  const auto lib = index.library(keep);
  const auto ranking = register_candidates(scan, lib);
  INFO("first " << lib[ranking[0].model_index].name << " score " << ranking[0].score << ", second "
                << lib[ranking[1].model_index].name << " score " << ranking[1].score);
  CHECK(lib[ranking[0].model_index].name == "distractor_0137b.ply");
  fs::remove_all(dir);
}
