// The flip starts (fit/detection.hpp `FitOptions::flip_starts`) on a rendered frame with a known
// truth: a bottle standing upright before a wall, whose only first-pass start is the truth
// upside down (its scale 8% off, as an upside-down fit's is). The flip start re-solved from it
// puts the bottle back upright, and the polish and scale search after it find its true size and
// place; the upside-down pose itself maps back to the truth.
#include <algorithm>
#include <cmath>
#include <numbers>

#include <cadfit/pipeline/rgbd.hpp>
#include <cadfit/sim/tabletop.hpp>

#include "rendered_frame.hpp"
#include "support/catch.hpp"

using namespace rendered_frame;

namespace {

double up_deg(const cadfit::Similarity3d& a, const cadfit::Similarity3d& b) {
  const double c = std::clamp(a.rotation.col(2).dot(b.rotation.col(2)), -1.0, 1.0);
  return std::acos(c) * 180 / std::numbers::pi;
}

}  // namespace

TEST_CASE("flip starts put an upside-down bottle upright at its size", "[pipeline_rgbd][flip]") {
  const cadfit::TriangleMeshD bottle = cadfit::make_bottle(cadfit::BottleShape{});
  const cadfit::Similarity3d T = upright(0.12);
  const Frame f = render(bottle, T);
  cadfit::ModelLibrary library;
  cadfit::SamplingSpec spec;
  spec.target_points = 800;
  library.add("bottle", bottle, spec);
  const cadfit::LibraryModel& model = library[0];

  // flipped_pose: the samples' centre stays where it is, the up axis reverses, and twice is
  // the identity.
  const Eigen::Vector3d centre = model.samples.points.rowwise().mean();
  const cadfit::Similarity3d U = cadfit::detail::flipped_pose(model, T);
  CHECK((U * centre - T * centre).norm() < 1e-12);
  CHECK(up_deg(U, T) == Approx(180.0).margin(1e-6));
  const cadfit::Similarity3d UU = cadfit::detail::flipped_pose(model, U);
  CHECK((UU.rotation - T.rotation).norm() < 1e-12);
  CHECK((UU.translation - T.translation).norm() < 1e-12);

  cadfit::FitOptions options;
  cadfit::ViewEvidenceOptions metres;
  metres.depth_scale = 1.0;
  options.evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, metres);
  options.flip_starts = 1;
  options.flip_turns = 4;
  cadfit::ObjectCloudOptions co;
  co.depth.depth_scale = 1.0;
  co.target_points = 600;
  const auto cloud = cadfit::object_cloud(f.depth, f.mask, K, co);
  REQUIRE(cloud.status == cadfit::Status::ok);
  const cadfit::detail::DetectionScan scan = cadfit::detail::detection_scan(cloud.cloud, options);

  // The first pass as it would end on a partial view: one start, the truth upside down and 8%
  // too large.
  cadfit::detail::ModelStarts m;
  m.window = cadfit::ScaleBounds{1000.0 / 1.3, 1000.0 / 0.7};
  cadfit::Similarity3d wrong = U;
  wrong.scale *= 1.08;
  cadfit::Start st;
  st.result.transform = wrong.inverse();
  st.result.status = cadfit::Status::ok;
  st.score = cadfit::detail::scan_inlier(scan, model, st.result.transform);
  m.fits.starts.push_back(st);
  m.scores.push_back(cadfit::detail::pose_score(options, model, wrong, st.score));
  m.rank();
  cadfit::detail::fit_from_best_start(model, 0, false, m);
  REQUIRE(up_deg(m.fit.T_camera_model, T) > 170.0);
  const double before = m.fit.score;

  const cadfit::ScaleIcp solver{};
  cadfit::detail::flip_starts_model(scan, model, 0, solver, options, m);
  // The flipped pose at 4 turns, each by the solver and by scale-ICP with the scale held: those
  // that outscore the upside-down start join the starts.
  CHECK(m.fits.starts.size() > 1);
  CHECK(m.fits.starts.size() <= 1 + 2 * 4);
  const cadfit::ModelFit& fit = m.fit;
  CHECK(fit.flip_started);
  CHECK(fit.score > before);
  CHECK(up_deg(fit.T_camera_model, T) < 3.0);
  // Upright, it goes on through the stages every start goes through: the polish and the view
  // evidence's scale search find its size and place.
  cadfit::detail::polish_stage(scan, model, options, m);
  cadfit::detail::scale_search_stage(scan, model, options, m);
  CHECK(up_deg(fit.T_camera_model, T) < 3.0);
  CHECK(std::abs(fit.scale() / T.scale - 1.0) < 0.03);
  CHECK((fit.T_camera_model.translation - T.translation).norm() < 0.010);  // the demo's gross bar

  // Off: nothing added. Bad options are named.
  cadfit::detail::ModelStarts off = m;
  cadfit::FitOptions none = options;
  none.flip_starts = 0;
  cadfit::detail::flip_starts_model(scan, model, 0, solver, none, off);
  CHECK(off.fits.starts.size() == m.fits.starts.size());
  cadfit::FitOptions bad;
  bad.flip_starts = -1;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.flip_starts = 1;
  bad.flip_turns = 0;
  CHECK_THROWS_AS(cadfit::detail::check_fit_options(bad), cadfit::Error);
  bad.flip_turns = 4;
  CHECK_NOTHROW(cadfit::detail::check_fit_options(bad));
}
