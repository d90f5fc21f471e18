#include <cadfit/icp/icp.hpp>
#include <cadfit/init/library_index.hpp>
#include <cadfit/init/retrieval.hpp>
#include <cadfit/io/io.hpp>

#include <filesystem>
#include <fstream>

#include "support/catch.hpp"
#include "support/random.hpp"

namespace {
using cadfit::Similarity3d;

/// A closed UV ellipsoid with semi-axes a, and a bump at +x+y so that it has no symmetry.
cadfit::TriangleMeshD blob(const Eigen::Vector3d& a, double bump) {
  const int nu = 32, nv = 16;
  cadfit::TriangleMeshD m;
  m.vertices.resize(3, 2 + nu * (nv - 1));
  m.vertices.col(0) = Eigen::Vector3d(0, 0, a.z());
  m.vertices.col(1) = Eigen::Vector3d(0, 0, -a.z());
  for (int j = 1; j < nv; ++j)
    for (int i = 0; i < nu; ++i) {
      const double th = 3.14159265358979 * j / nv, ph = 2 * 3.14159265358979 * i / nu;
      const Eigen::Vector3d u(std::sin(th) * std::cos(ph), std::sin(th) * std::sin(ph),
                              std::cos(th));
      const double r =
          1.0 +
          bump * std::exp(-6.0 * (u - Eigen::Vector3d(0.7, 0.7, 0).normalized()).squaredNorm());
      m.vertices.col(2 + (j - 1) * nu + i) = r * a.cwiseProduct(u);
    }
  std::vector<Eigen::Matrix<std::uint32_t, 3, 1>> tris;
  auto v = [&](int j, int i) { return static_cast<std::uint32_t>(2 + (j - 1) * nu + (i % nu)); };
  for (int i = 0; i < nu; ++i) {
    tris.push_back({0, v(1, i), v(1, i + 1)});
    tris.push_back({1, v(nv - 1, i + 1), v(nv - 1, i)});
    for (int j = 1; j < nv - 1; ++j) {
      tris.push_back({v(j, i), v(j + 1, i), v(j + 1, i + 1)});
      tris.push_back({v(j, i), v(j + 1, i + 1), v(j, i + 1)});
    }
  }
  m.triangles.resize(3, static_cast<Eigen::Index>(tris.size()));
  for (std::size_t k = 0; k < tris.size(); ++k)
    m.triangles.col(static_cast<Eigen::Index>(k)) = tris[k];
  return m;
}
}  // namespace

TEST_CASE("retrieval ranks the right model first under noise and partial views",
          "[init][retrieval]") {
  // Models that differ in proportions, in "CAD units" (tens of units across).
  const std::vector<Eigen::Vector3d> axes{{10, 10, 10}, {16, 10, 7}, {20, 6, 6}, {12, 12, 4}};
  cadfit::ModelLibrary lib;
  for (std::size_t k = 0; k < axes.size(); ++k)
    lib.add("blob" + std::to_string(k), blob(axes[k], 0.3), {0.0, 5000});
  REQUIRE(lib.size() == 4);
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {10.0, 1000.0};  // scan (metres) -> model (CAD units): about x100
  sicp.options.max_iterations = 40;
  std::mt19937_64 rng(17);
  for (std::size_t truth_model = 0; truth_model < axes.size(); ++truth_model) {
    // A partial scan in metres: the half facing a random view direction, with noise.
    const auto surface = cadfit::sample_mesh_random(lib[truth_model].mesh, 1200, 100 + truth_model);
    const Eigen::Vector3d view = cadfit_test::random_unit(rng);
    const Similarity3d scan_from_model{cadfit_test::uniform_rotation(rng),
                                       cadfit_test::random_cloud(rng, 1).col(0),
                                       cadfit_test::uniform(rng, 0.008, 0.012)};
    std::vector<Eigen::Vector3d> pts;
    for (std::size_t i = 0; i < surface.size(); ++i)
      if (surface.normal(i).dot(view) > 0.1) {
        Eigen::Vector3d p = scan_from_model * surface.point(i);
        for (int c = 0; c < 3; ++c) p(c) += 0.001 * cadfit_test::gaussian(rng);
        pts.push_back(p);
      }
    cadfit::MultiStartOptions opt;
    opt.score_epsilon = 0.005;  // about the model sample spacing in metres
    const auto ranking = cadfit::retrieve(pts, lib, sicp, opt);
    REQUIRE(ranking.size() == 4);
    INFO("truth " << truth_model << ": top " << ranking[0].model_index << " score "
                  << ranking[0].score << ", second " << ranking[1].model_index << " score "
                  << ranking[1].score);
    CHECK(ranking[0].model_index == truth_model);
    // Scale from a half view is looser than from a full one (scale-ICP can slide a partial scan
    // along a smooth surface); the ranking is what retrieval is for.
    CHECK(std::abs(ranking[0].transform().scale * scan_from_model.scale - 1.0) < 0.15);
  }
}

TEST_CASE("model libraries load directories and report bad input", "[init][retrieval]") {
  const auto dir = std::filesystem::temp_directory_path() / "cadfit_test_library";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir / "mugs");
  cadfit::write_mesh(dir / "mugs" / "a.ply", blob({1, 1, 1}, 0.2));
  cadfit::write_mesh(dir / "b.off", blob({2, 1, 1}, 0.2));
  { std::ofstream(dir / "notes.txt") << "not a mesh\n"; }
  const auto lib = cadfit::ModelLibrary::load_directory(dir);
  REQUIRE(lib.size() == 2);
  CHECK(lib[0].name == "b.off");
  CHECK(lib[1].name == "mugs/a.ply");
  CHECK(lib[0].samples.size() > 1000);
  CHECK(lib[0].samples.has_normals());
  // SamplingSpec::max_points: not stored in an index file, so refused there (0 builds).
  cadfit::SamplingSpec capped;
  capped.max_points = 200;
  CHECK_THROWS_AS(cadfit::LibraryIndex::build(dir, capped), cadfit::Error);
  const cadfit::LibraryIndex index = cadfit::LibraryIndex::build(dir);
  CHECK(index.models.size() == 2);
  CHECK(index.stale_reason(dir, {}, index.descriptor).empty());
  CHECK_FALSE(index.stale_reason(dir, capped, index.descriptor).empty());
  CHECK_THROWS_AS(cadfit::ModelLibrary::load_directory(dir / "missing"), cadfit::Error);
  std::filesystem::create_directories(dir / "empty");
  CHECK_THROWS_AS(cadfit::ModelLibrary::load_directory(dir / "empty"), cadfit::Error);
  { std::ofstream(dir / "mugs" / "broken.off") << "OFF\n3 1 0\n0 0 0\n1 0\n"; }
  CHECK_THROWS_AS(cadfit::ModelLibrary::load_directory(dir), cadfit::Error);
  cadfit::ModelLibrary empty;
  cadfit::ScaleIcp sicp;
  const Eigen::Matrix3Xd scan = Eigen::Matrix3Xd::Random(3, 10);
  CHECK_THROWS_AS(cadfit::retrieve(scan, empty, sicp), cadfit::Error);
  std::filesystem::remove_all(dir);
}

// [heavy]: 34 s under ASan; "retrieval ranks the right model first" runs the same solves there.
TEST_CASE("the model race ranks first what exhaustive retrieval ranks first",
          "[init][retrieval][heavy]") {
  // Eight blobs of different proportions (the oracle: every model solved to the end).
  const std::vector<Eigen::Vector3d> axes{{10, 10, 10}, {16, 10, 7}, {20, 6, 6}, {12, 12, 4},
                                          {14, 8, 8},   {10, 10, 6}, {18, 9, 5}, {9, 9, 12}};
  cadfit::ModelLibrary lib;
  for (std::size_t k = 0; k < axes.size(); ++k)
    lib.add("blob" + std::to_string(k), blob(axes[k], 0.3), {0.0, 1500});
  cadfit::ScaleIcp sicp;
  sicp.estimator.bounds = {10.0, 1000.0};
  sicp.options.max_iterations = 40;
  std::mt19937_64 rng(23);
  for (const std::size_t truth_model : {std::size_t{6}}) {  // one model: each costs ~5 s CPU
    const auto surface = cadfit::sample_mesh_random(lib[truth_model].mesh, 600, 7 + truth_model);
    const Similarity3d scan_from_model{cadfit_test::uniform_rotation(rng),
                                       cadfit_test::random_cloud(rng, 1).col(0), 0.01};
    Eigen::Matrix3Xd scan(3, static_cast<Eigen::Index>(surface.size()));
    for (std::size_t i = 0; i < surface.size(); ++i)
      scan.col(static_cast<Eigen::Index>(i)) = scan_from_model * surface.point(i);
    cadfit::RetrievalOptions all;
    all.starts.score_epsilon = 0.005;
    all.starts.threads = 1;
    cadfit::RetrievalOptions race = all;
    race.race = cadfit::ModelRace{};
    race.starts.halving = cadfit::HalvingSchedule{};
    const auto oracle = cadfit::retrieve(scan, lib, sicp, all);
    const auto fast = cadfit::retrieve(scan, lib, sicp, race);
    REQUIRE(fast.size() == lib.size());
    CHECK(oracle[0].model_index == truth_model);
    CHECK(fast[0].model_index == oracle[0].model_index);
    std::size_t finished = 0;
    for (std::size_t k = 0; k < fast.size(); ++k) {
      finished += fast[k].finished;
      if (k > 0) CHECK(fast[k - 1].finished >= fast[k].finished);
    }
    CHECK(finished == 3);  // max(min_models 3, ceil(0.3 * 8) = 3)
    race.starts.threads = 2;
    const auto two = cadfit::retrieve(scan, lib, sicp, race);
    for (std::size_t k = 0; k < fast.size(); ++k) {
      CHECK(two[k].model_index == fast[k].model_index);
      CHECK(two[k].score == fast[k].score);
    }
  }
  cadfit::RetrievalOptions bad;
  bad.race = cadfit::ModelRace{};
  bad.race->keep_fraction = 0.0;
  const Eigen::Matrix3Xd scan = Eigen::Matrix3Xd::Random(3, 50);
  CHECK_THROWS_AS(cadfit::retrieve(scan, lib, sicp, bad), cadfit::Error);
}

TEST_CASE("SamplingSpec::max_points thins a model's grid samples to at most that many",
          "[init][retrieval]") {
  const cadfit::TriangleMeshD mesh = blob({1, 0.6, 0.4}, 0.2);
  cadfit::SamplingSpec spec;
  spec.target_points = 150;
  cadfit::ModelLibrary lib;
  lib.add("grid", mesh, spec);
  const cadfit::CloudD grid = lib[0].samples;  // a copy: adding models moves lib[0]
  // The grid spacing for 150 is not a count: this 960-triangle mesh gets several times that.
  REQUIRE(grid.size() > 300);
  for (const std::size_t cap : {std::size_t{3}, std::size_t{150}, std::size_t{300}}) {
    CAPTURE(cap);
    spec.max_points = cap;
    lib.add("capped", mesh, spec);
    const cadfit::LibraryModel& m = lib[lib.size() - 1];
    REQUIRE(m.samples.size() <= cap);
    if (cap > 3) CHECK(static_cast<double>(m.samples.size()) >= 0.8 * static_cast<double>(cap));
    CHECK(m.spacing == lib[0].spacing);  // the grid spacing the samples came from
    REQUIRE(m.samples.has_normals());
    REQUIRE(m.tree);
    // Each kept sample is a grid sample with its normal.
    for (Eigen::Index k = 0; k < m.samples.points.cols(); ++k) {
      Eigen::Index j = 0;
      while (j < grid.points.cols() && grid.points.col(j) != m.samples.points.col(k)) ++j;
      REQUIRE(j < grid.points.cols());
      CHECK(grid.normals.col(j) == m.samples.normals.col(k));
    }
  }
  // Off (0) and a cap above the grid's count leave the grid samples as they are.
  spec.max_points = 0;
  lib.add("off", mesh, spec);
  CHECK(lib[lib.size() - 1].samples.points == grid.points);
  spec.max_points = grid.size();
  lib.add("loose", mesh, spec);
  CHECK(lib[lib.size() - 1].samples.points == grid.points);
  for (const std::size_t bad : {std::size_t{1}, std::size_t{2}}) {
    spec.max_points = bad;
    CHECK_THROWS_AS(lib.add("bad", mesh, spec), cadfit::Error);
  }
}
