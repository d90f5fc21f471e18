#include <cadfit/init/retrieval.hpp>

#include <memory>
#include <random>
#include <thread>
#include <vector>

#include "support/catch.hpp"
#include "support/random.hpp"

TEST_CASE("a library model's cell index: built once, shared, the kd-tree's answers", "[library]") {
  std::mt19937_64 rng(31);
  cadfit::CloudD samples;
  samples.points = cadfit_test::asymmetric_surface(rng, 1200);
  cadfit::ModelLibrary lib;
  lib.add_samples("blob", samples, 0.05);
  const cadfit::LibraryModel& m = lib[0];
  // many threads asking at once get one index, over the model's own kd-tree
  std::vector<const cadfit::CellIndex<double>*> seen(4, nullptr);
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < seen.size(); ++t)
    threads.emplace_back([&, t] { seen[t] = m.cell_index().get(); });
  for (auto& t : threads) t.join();
  for (const auto* p : seen) CHECK(p == m.cell_index().get());
  CHECK(&m.cell_index()->tree() == m.tree.get());
  const cadfit::LibraryModel copy = m;
  CHECK(copy.cell_index().get() == m.cell_index().get());
  for (int k = 0; k < 300; ++k) {
    const Eigen::Vector3d q =
        m.samples.points.col(k) + 0.1 * cadfit_test::gaussian(rng) * cadfit_test::random_unit(rng);
    const cadfit::Neighbor<double> a = m.tree->nearest(q), b = m.cell_index()->nearest(q);
    CHECK(a.squared_distance == b.squared_distance);
    CHECK((a.index == b.index || m.tree->point(a.index) == m.tree->point(b.index)));
  }
  // a model without a kd-tree (made by hand): the index builds one of the samples
  cadfit::LibraryModel bare;
  bare.samples = samples;
  CHECK(bare.cell_index()->size() == 1200);
  bare.cells.reset();
  CHECK_THROWS_AS((void)bare.cell_index(), cadfit::Error);
}

TEST_CASE("library_solver: ICP over a kd-tree goes over the cell index", "[library]") {
  using KdIcp = cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed>;
  KdIcp icp;
  icp.options.max_iterations = 17;
  const auto cell = cadfit::detail::library_solver(icp);
  static_assert(cadfit::detail::searches_cells<std::remove_cvref_t<decltype(cell)>>);
  static_assert(!cadfit::detail::searches_cells<KdIcp>);
  CHECK(cell.options.max_iterations == 17);
  // already over cells: unchanged type
  static_assert(std::is_same_v<decltype(cadfit::detail::library_solver(cell)),
                               std::remove_cvref_t<decltype(cell)>>);
}
