#include <cadfit/cloud/eigen.hpp>
#include <cadfit/icp/icp.hpp>
#include <cadfit/search/cell_index.hpp>

#include <memory>
#include <random>

#include "support/catch.hpp"
#include "support/random.hpp"
#include "support/transform.hpp"

TEST_CASE("scale-ICP through a cell index gives the kd-tree's solve, bit for bit", "[icp]") {
  using KdIcp = cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed>;
  std::mt19937_64 rng(77);
  const Eigen::Matrix3Xd model = cadfit_test::asymmetric_surface(rng, 3000);
  auto tree = std::make_shared<const cadfit::KdTree<double>>(model);
  const auto cells = std::make_shared<const cadfit::CellIndex<double>>(tree);
  for (int trial = 0; trial < 4; ++trial) {
    // a partial view (one side of the model), moved, scaled, with noise
    Eigen::Matrix3Xd part(3, 0);
    for (Eigen::Index i = 0; i < model.cols(); i += 5)
      if (model(0, i) > -0.3) {
        part.conservativeResize(3, part.cols() + 1);
        part.col(part.cols() - 1) = model.col(i) + 0.005 * cadfit_test::random_unit(rng);
      }
    const cadfit::Similarity3d truth{cadfit_test::random_rotation(rng, 0.25),
                                     0.2 * cadfit_test::random_unit(rng), 1.3};
    const Eigen::Matrix3Xd scan = cadfit_test::apply(truth.inverse(), part);
    KdIcp kd;
    kd.rejector.overlap = trial % 2 ? 0.9 : 1.0;
    kd.options.max_iterations = 60;
    const auto cell = cadfit::with_index<cadfit::CellIndex<double>>(kd);
    static_assert(std::is_same_v<decltype(cell)::Target::IndexType, cadfit::CellIndex<double>>);
    CHECK(cell.rejector.overlap == kd.rejector.overlap);
    const cadfit::Similarity3d init{Eigen::Matrix3d::Identity(), Eigen::Vector3d::Zero(), 1.2};
    const cadfit::Result a = kd.solve(scan, kd.prepare(tree), init);
    const cadfit::Result b = cell.solve(scan, cell.prepare(cells), init);
    REQUIRE(a.iterations == b.iterations);
    CHECK(a.status == b.status);
    CHECK(a.rmse == b.rmse);
    CHECK(a.transform.rotation == b.transform.rotation);
    CHECK(a.transform.translation == b.transform.translation);
    CHECK(a.transform.scale == b.transform.scale);
    // and the solve is right (not only the same)
    CHECK((b.transform.translation - truth.translation).norm() < 0.05);
    CHECK(std::abs(b.transform.scale - truth.scale) < 0.05);
  }
}
