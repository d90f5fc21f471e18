// support_plane (camera/support_plane.hpp) and the support part of view_evidence
// (metrics/view_evidence.hpp) against a rendered table-top frame of known geometry: a camera
// above and in front of a table (world z = 0 its top, z up) looks down at a box standing on it.
// The estimated plane must be the true table top; the support factor is exp(-0.5 (gap/sigma)^2)
// of the box's lowest point, ~1 at the true pose and exp(-2) lifted or sunk by 2 sigma.
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include <cadfit/camera/backproject.hpp>
#include <cadfit/camera/mask.hpp>
#include <cadfit/camera/support_plane.hpp>
#include <cadfit/fit/detection.hpp>
#include <cadfit/mesh/render.hpp>
#include <cadfit/metrics/depth_consistency.hpp>
#include <cadfit/metrics/view_evidence.hpp>
#include <cadfit/sim/office.hpp>

#include "support/catch.hpp"
#include "support/random.hpp"

namespace {

const cadfit::PinholeIntrinsics table_K{300.0, 300.0, 159.5, 119.5, 320, 240, {}};

// World → camera: the camera at (0, -0.75, 0.55) looking at the world origin, x right, y down.
cadfit::Similarity3d camera_from_world() {
  const Eigen::Vector3d eye(0, -0.75, 0.55);
  const Eigen::Vector3d forward = (-eye).normalized();
  const Eigen::Vector3d right = forward.cross(Eigen::Vector3d::UnitZ()).normalized();
  const Eigen::Vector3d down = forward.cross(right);
  cadfit::Similarity3d T_world_camera;
  T_world_camera.rotation.col(0) = right;
  T_world_camera.rotation.col(1) = down;
  T_world_camera.rotation.col(2) = forward;
  T_world_camera.translation = eye;
  return T_world_camera.inverse();
}

// The object: a 6 x 6 x 10 cm box, its base at z = 0 of its model frame.
const cadfit::TriangleMeshD object_box =
    cadfit::sim::make_box({-0.03, -0.03, 0.0}, {0.03, 0.03, 0.10});

struct TableFrame {
  cadfit::Image<float> depth;  // metres, 0 = none, with 1 mm Gaussian noise
  cadfit::Mask object;         // the box's visible pixels
  cadfit::Mask front;          // the front box's visible pixels (empty without one)
  cadfit::Similarity3d T_camera_object;
  Eigen::Vector3d normal;  // the true table top in the camera frame: n . x + d = 0, n up
  double offset = 0;
};

// The table (1.2 x 0.8 m, top at z = 0), the box at (x, y) raised by `lift` (m), and optionally a
// taller box in front of it (nearer the camera) that hides its lower part.
TableFrame make_table_frame(double lift = 0.0, bool front_box = false) {
  const cadfit::Similarity3d T_cw = camera_from_world();
  cadfit::DepthRenderer r(table_K, 1e-3);
  r.draw(cadfit::sim::make_box({-0.6, -0.4, -0.05}, {0.6, 0.4, 0.0}), T_cw, 1);
  cadfit::Similarity3d T_world_object;
  T_world_object.translation = {0.02, 0.05, lift};
  const cadfit::Similarity3d T_co = T_cw * T_world_object;
  r.draw(object_box, T_co, 2);
  if (front_box) r.draw(cadfit::sim::make_box({-0.05, -0.07, 0.0}, {0.09, -0.03, 0.085}), T_cw, 3);
  TableFrame f{r.depth(),
               cadfit::Mask(table_K.width, table_K.height),
               cadfit::Mask(table_K.width, table_K.height),
               T_co,
               Eigen::Vector3d::Zero(),
               0.0};
  std::mt19937_64 rng(7);
  for (int v = 0; v < table_K.height; ++v)
    for (int u = 0; u < table_K.width; ++u) {
      f.object.set(u, v, r.labels()(u, v) == 2);
      f.front.set(u, v, r.labels()(u, v) == 3);
      float& z = f.depth(u, v, 0);
      if (z > 0) z += static_cast<float>(0.001 * cadfit_test::gaussian(rng));
    }
  f.normal = T_cw.rotation.col(2);
  f.offset = -f.normal.dot(T_cw.translation);
  return f;
}

cadfit::CloudD object_points(const TableFrame& f) {
  cadfit::DepthOptions o;
  o.depth_scale = 1.0;
  return cadfit::backproject<double>(f.depth, table_K, f.object, o).cloud;
}

cadfit::SupportPlaneOptions metres() {
  cadfit::SupportPlaneOptions o;
  o.depth_scale = 1.0;
  return o;
}

cadfit::ViewEvidenceOptions evidence_options() {
  cadfit::ViewEvidenceOptions o;
  o.depth_scale = 1.0;
  return o;
}

}  // namespace

TEST_CASE("support_plane: the table a box stands on, within 0.5 deg and 2 mm of the truth",
          "[support]") {
  const TableFrame f = make_table_frame();
  const cadfit::CloudD cloud = object_points(f);
  REQUIRE(cloud.size() > 200);
  const cadfit::SupportPlane sp =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, cloud, metres());
  INFO(sp.message);
  REQUIRE(sp.found());
  const double angle_deg =
      std::acos(std::min(1.0, sp.plane.normal.dot(f.normal))) * 180.0 / 3.14159265358979;
  CHECK(angle_deg < 0.5);  // and the normal points up, to the object (and the camera)
  CHECK(std::abs(sp.plane.offset - f.offset) < 0.002);
  CHECK(std::abs(sp.plane.normal.norm() - 1.0) < 1e-12);
  CHECK(sp.inliers > 1000);
  CHECK(sp.rms < 0.002);
  CHECK(std::abs(sp.gap) < 0.01);  // the box's lowest visible points touch it
  CHECK_FALSE(sp.occluded);
  // Deterministic: the same seed gives the same bits.
  const cadfit::SupportPlane again =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, cloud, metres());
  CHECK(again.plane.normal == sp.plane.normal);
  CHECK(again.plane.offset == sp.plane.offset);
}

TEST_CASE("support_plane: no plane when the object does not rest on one, or too few points",
          "[support]") {
  SECTION("a box floating 12 cm above the table") {
    const TableFrame f = make_table_frame(0.12);
    const cadfit::SupportPlane sp = cadfit::support_plane(f.depth, f.object, cadfit::Mask{},
                                                          table_K, object_points(f), metres());
    CHECK_FALSE(sp.found());
    CHECK(sp.status == cadfit::Status::degenerate_input);
    CHECK(sp.message.find("above it") != std::string::npos);
  }
  SECTION("no depth around the detection") {
    TableFrame f = make_table_frame();
    const cadfit::CloudD cloud = object_points(f);
    for (int v = 0; v < table_K.height; ++v)
      for (int u = 0; u < table_K.width; ++u)
        if (!f.object.at(u, v)) f.depth(u, v, 0) = std::numeric_limits<float>::quiet_NaN();
    const cadfit::SupportPlane sp =
        cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, cloud, metres());
    CHECK(sp.status == cadfit::Status::too_few_points);
    CHECK(sp.candidates == 0);
  }
}

TEST_CASE("support_plane: a box half hidden behind another detection still finds its table",
          "[support]") {
  const TableFrame f = make_table_frame(0.0, true);
  const cadfit::CloudD cloud = object_points(f);
  REQUIRE(cloud.size() > 50);
  cadfit::SupportPlaneOptions o = metres();
  // The front box hides its lower part, so its lowest visible points lie more than max_gap above
  // the table: without the other detection known, it does not rest on it as far as the frame
  // shows...
  const cadfit::SupportPlane alone =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, cloud, o);
  CHECK_FALSE(alone.found());
  // ... with it, the nearer detection bordering it explains the gap.
  const cadfit::SupportPlane sp =
      cadfit::support_plane(f.depth, f.object, f.front, table_K, cloud, o);
  INFO(sp.message);
  REQUIRE(sp.found());
  CHECK(sp.occluded);
  CHECK(sp.gap > o.max_gap);
  CHECK(std::acos(std::min(1.0, sp.plane.normal.dot(f.normal))) * 180.0 / 3.14159265358979 < 0.5);
  CHECK(std::abs(sp.plane.offset - f.offset) < 0.002);
}

TEST_CASE("support_plane: bad inputs are refused by name", "[support]") {
  const TableFrame f = make_table_frame();
  const cadfit::CloudD cloud = object_points(f);
  const cadfit::Mask none;
  CHECK_THROWS_AS(
      cadfit::support_plane(f.depth, f.object, none, table_K, cadfit::CloudD{}, metres()),
      cadfit::Error);
  cadfit::CloudD nan_cloud = cloud;
  nan_cloud.points(1, 3) = std::numeric_limits<double>::quiet_NaN();
  try {
    (void)cadfit::support_plane(f.depth, f.object, none, table_K, nan_cloud, metres());
    FAIL("a NaN object point was accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::non_finite_input);
  }
  try {
    (void)cadfit::support_plane(f.depth, f.object, none, table_K, cadfit::CloudD{}, metres());
    FAIL("an empty object cloud was accepted");
  } catch (const cadfit::Error& e) {
    CHECK(e.status() == cadfit::Status::empty_input);
  }
  CHECK_THROWS_AS(cadfit::support_plane(f.depth, cadfit::Mask(table_K.width, table_K.height), none,
                                        table_K, cloud, metres()),
                  cadfit::Error);  // empty detection mask
  CHECK_THROWS_AS(
      cadfit::support_plane(f.depth, cadfit::Mask(10, 10), none, table_K, cloud, metres()),
      cadfit::Error);  // size mismatch
  cadfit::SupportPlaneOptions bad = metres();
  bad.stride_px = 0;
  CHECK_THROWS_AS(cadfit::support_plane(f.depth, f.object, none, table_K, cloud, bad),
                  cadfit::Error);
  bad = metres();
  bad.contact_quantile = 1.5;
  CHECK_THROWS_AS(cadfit::support_plane(f.depth, f.object, none, table_K, cloud, bad),
                  cadfit::Error);
}

TEST_CASE("view_evidence support: ~1 at the true pose, exp(-2) lifted or sunk by 2 sigma",
          "[support]") {
  const TableFrame f = make_table_frame();
  const cadfit::SupportPlane sp =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, object_points(f), metres());
  REQUIRE(sp.found());
  cadfit::ViewEvidenceOptions o = evidence_options();
  const cadfit::ViewEvidence off =
      cadfit::view_evidence(f.depth, f.object, table_K, object_box, f.T_camera_object, o);
  CHECK(off.support == 1.0);
  CHECK(off.support_gap == 0.0);
  CHECK(off.score == off.silhouette * off.free_space * off.visibility);  // today's bits
  o.support_plane = sp.plane;
  const double sigma = o.support_sigma;
  const cadfit::ViewEvidence at =
      cadfit::view_evidence(f.depth, f.object, table_K, object_box, f.T_camera_object, o);
  CHECK(std::abs(at.support_gap) < 0.0015);  // the plane estimate's error only
  CHECK(at.support > 0.95);
  CHECK(at.score == off.score * at.support);
  CHECK(at.silhouette == off.silhouette);
  // Lifted and sunk along the true table normal by 2 sigma.
  for (const double sign : {1.0, -1.0}) {
    cadfit::Similarity3d T = f.T_camera_object;
    T.translation += sign * 2.0 * sigma * f.normal;
    const cadfit::ViewEvidence e =
        cadfit::view_evidence(f.depth, f.object, table_K, object_box, T, o);
    CHECK(std::abs(e.support_gap - (at.support_gap + sign * 2.0 * sigma)) < 1e-4);
    CHECK(std::abs(e.support - std::exp(-2.0)) < 0.03);
  }
  // The closed form of the lowest point: the box's base corners, at every rotation and scale.
  std::mt19937_64 rng(3);
  for (int k = 0; k < 20; ++k) {
    cadfit::Similarity3d T;
    T.rotation = cadfit_test::random_rotation(rng, cadfit_test::uniform(rng, 0.0, 3.0));
    T.translation = {cadfit_test::uniform(rng, -1, 1), cadfit_test::uniform(rng, -1, 1), 1.0};
    T.scale = cadfit_test::uniform(rng, 0.5, 2.0);
    double low = std::numeric_limits<double>::infinity();
    for (const double x : {-0.03, 0.03})
      for (const double y : {-0.03, 0.03})
        for (const double z : {0.0, 0.10})
          low = std::min(low, sp.plane.signed_distance(T * Eigen::Vector3d(x, y, z)));
    CHECK(std::abs(cadfit::support_gap(object_box, T, sp.plane) - low) < 1e-12);
  }
}

TEST_CASE("view_evidence support: bad sigma or plane refused", "[support]") {
  const TableFrame f = make_table_frame();
  cadfit::ViewEvidenceOptions o = evidence_options();
  o.support_sigma = 0.0;
  CHECK_THROWS_AS(
      cadfit::view_evidence(f.depth, f.object, table_K, object_box, f.T_camera_object, o),
      cadfit::Error);
  o = evidence_options();
  o.support_plane = cadfit::PlaneEquation{Eigen::Vector3d(0, 0, 2), 0.0};  // not unit
  CHECK_THROWS_AS(
      cadfit::view_evidence(f.depth, f.object, table_K, object_box, f.T_camera_object, o),
      cadfit::Error);
  o.support_plane =
      cadfit::PlaneEquation{Eigen::Vector3d(0, 0, 1), std::numeric_limits<double>::quiet_NaN()};
  CHECK_THROWS_AS(
      cadfit::view_evidence(f.depth, f.object, table_K, object_box, f.T_camera_object, o),
      cadfit::Error);
}

// The asymmetric band (support_sink_tolerance): a model sunk into its table by less than the
// band costs nothing, one lifted off it by the same amount costs as without the band; the
// closed form of each from the gap the evidence reports.
TEST_CASE("view_evidence support: a sink tolerance forgives sinking, not floating", "[support]") {
  const TableFrame f = make_table_frame();
  const cadfit::SupportPlane sp =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, object_points(f), metres());
  REQUIRE(sp.found());
  cadfit::ViewEvidenceOptions sym = evidence_options();
  sym.support_plane = sp.plane;
  const double sigma = sym.support_sigma;
  cadfit::ViewEvidenceOptions asym = sym;
  asym.support_sink_tolerance = 3.0 * sigma;
  const auto evidence = [&](double lift, const cadfit::ViewEvidenceOptions& o) {
    cadfit::Similarity3d T = f.T_camera_object;
    T.translation += lift * f.normal;
    return cadfit::view_evidence(f.depth, f.object, table_K, object_box, T, o);
  };
  for (const double lift : {-2.0 * sigma, 2.0 * sigma, -4.0 * sigma}) {
    const cadfit::ViewEvidence s = evidence(lift, sym), a = evidence(lift, asym);
    CHECK(a.support_gap == s.support_gap);
    CHECK(a.silhouette == s.silhouette);
    const double gap = a.support_gap;
    CHECK(std::abs(gap - lift) < 0.0015);  // the plane estimate's error only
    CHECK(s.support == Approx(std::exp(-0.5 * (gap / sigma) * (gap / sigma))).epsilon(1e-12));
    const double excess = gap < 0 ? std::max(0.0, -gap - 3.0 * sigma) : gap;
    CHECK(a.support == Approx(std::exp(-0.5 * (excess / sigma) * (excess / sigma))).epsilon(1e-12));
    CHECK(a.score == Approx(s.score / s.support * a.support).epsilon(1e-12));
  }
  CHECK(evidence(-2.0 * sigma, asym).support == 1.0);                                // forgiven
  CHECK(evidence(2.0 * sigma, asym).support == evidence(2.0 * sigma, sym).support);  // not
  CHECK(evidence(-4.0 * sigma, asym).support < 0.85);  // about 1 sigma past the band: costs
  // A sink tolerance below support_tolerance changes nothing: the band is the larger of the two.
  cadfit::ViewEvidenceOptions wide = sym, wide_sink = sym;
  wide.support_tolerance = 0.004;
  wide_sink.support_tolerance = 0.004;
  wide_sink.support_sink_tolerance = 0.001;
  for (const double lift : {-0.008, 0.008}) {
    CHECK(evidence(lift, wide).support == evidence(lift, wide_sink).support);
    CHECK(evidence(lift, wide).score == evidence(lift, wide_sink).score);
  }
  // Refused: a negative or NaN sink tolerance.
  for (const double bad : {-0.001, std::numeric_limits<double>::quiet_NaN()}) {
    cadfit::ViewEvidenceOptions o = asym;
    o.support_sink_tolerance = bad;
    CHECK_THROWS_AS(evidence(0.0, o), cadfit::Error);
  }
}

// table_band: a detector's mask spills past the object, and under a box on a table the spilled
// pixels show the table. Known truth from the renderer's labels: the mask is the box's visible
// pixels dilated by 3 px, so every mask pixel outside them is table. With the band those are no
// longer the object: at the true pose the silhouette is 1 but for the box's own base rows, and
// the rescore misses none of them; off, it is the same bits as without the option, and a box 6%
// too large covers table pixels the true one cannot and gains silhouette, which the band takes
// away.
TEST_CASE("table_band: mask pixels on the support plane are the table, not the object",
          "[support]") {
  const TableFrame f = make_table_frame();
  const cadfit::SupportPlane sp =
      cadfit::support_plane(f.depth, f.object, cadfit::Mask{}, table_K, object_points(f), metres());
  REQUIRE(sp.found());
  const cadfit::Mask mask = cadfit::dilate_mask(f.object, 3);
  const cadfit::Mask inner = cadfit::erode_mask(mask, 2), outer = cadfit::dilate_mask(mask, 2);
  std::size_t inner_box = 0, inner_table = 0, mask_table = 0;
  for (int v = 0; v < table_K.height; ++v)
    for (int u = 0; u < table_K.width; ++u) {
      if (inner.at(u, v)) ++(f.object.at(u, v) ? inner_box : inner_table);
      if (mask.at(u, v) && !f.object.at(u, v)) ++mask_table;
    }
  REQUIRE(inner_table > 100);
  cadfit::ViewEvidenceOptions off = evidence_options(), on = off;
  off.support_plane = sp.plane;
  on.support_plane = sp.plane;
  on.table_band = 0.003;  // 3 sigma of the frame's 1 mm depth noise
  // A box s times the true one about its base centre (it stays on the table).
  const auto grown = [&](double s) {
    cadfit::Similarity3d T = f.T_camera_object;
    T.scale = s;
    return T;
  };
  const auto ev = [&](double s, const cadfit::ViewEvidenceOptions& o) {
    return cadfit::view_evidence(f.depth, inner, outer, table_K, object_box, grown(s), o);
  };
  const cadfit::ViewEvidence t_off = ev(1.0, off), t_on = ev(1.0, on);
  // Off: the inner pixels of the table near the box count as the object, which the truth misses.
  CHECK(t_off.mask_pixels > inner_box + inner_table / 2);  // less the far table above the box
  CHECK(t_off.silhouette < 0.95);
  // On: the table pixels are gone (noise past 3 sigma aside) and so are the box's base rows,
  // within 3 mm of the table; the truth covers what is left.
  CHECK(t_on.mask_pixels <= inner_box + inner_table / 100);
  CHECK(t_on.mask_pixels > inner_box * 95 / 100);
  CHECK(t_on.silhouette > 0.99);
  CHECK(t_on.score > t_off.score);
  // Grown by 6%: off, the larger box covers the table ring and outscores its own truth's
  // silhouette; on, it gains nothing there.
  const cadfit::ViewEvidence g_off = ev(1.06, off), g_on = ev(1.06, on);
  CHECK(g_off.silhouette > t_off.silhouette);
  CHECK(g_on.silhouette <= t_on.silhouette);
  CHECK(t_on.score > g_on.score);
  // The rescore: off, the mask's table ring is missed by the true box; on, it counts nowhere.
  cadfit::ConsistencyOptions c_off;
  c_off.depth_scale = 1.0;
  c_off.support_plane = sp.plane;
  cadfit::ConsistencyOptions c_on = c_off;
  c_on.table_band = on.table_band;
  const auto cons = [&](double s, const cadfit::ConsistencyOptions& o) {
    return cadfit::depth_consistency(f.depth, mask, table_K, object_box, grown(s), o);
  };
  const cadfit::Consistency k_off = cons(1.0, c_off), k_on = cons(1.0, c_on);
  CHECK(k_off.missed >= mask_table * 95 / 100);
  CHECK(k_on.missed <= mask_table / 100);
  CHECK(k_on.score > 0.97);
  CHECK(k_on.score > k_off.score);
  CHECK(cons(1.0, c_on).score > cons(1.06, c_on).score);
  // Off (a band of 0, or no plane): the bits of the options without it.
  cadfit::ViewEvidenceOptions band_no_plane = evidence_options();
  band_no_plane.table_band = 0.003;
  const cadfit::ViewEvidence plain = cadfit::view_evidence(
      f.depth, inner, outer, table_K, object_box, grown(1.0), evidence_options());
  const cadfit::ViewEvidence np =
      cadfit::view_evidence(f.depth, inner, outer, table_K, object_box, grown(1.0), band_no_plane);
  CHECK(np.score == plain.score);
  CHECK(np.mask_pixels == plain.mask_pixels);
  cadfit::ConsistencyOptions c_np;
  c_np.depth_scale = 1.0;
  c_np.table_band = 0.003;
  cadfit::ConsistencyOptions c_plain;
  c_plain.depth_scale = 1.0;
  CHECK(cadfit::depth_consistency(f.depth, mask, table_K, object_box, grown(1.0), c_np).score ==
        cadfit::depth_consistency(f.depth, mask, table_K, object_box, grown(1.0), c_plain).score);
  // The scorers carry the option: the per-call metrics, bit for bit.
  const cadfit::LibraryModel model{"box", object_box, {}, nullptr, 0.0};
  for (const double s : {1.0, 1.06}) {
    const auto scorer = cadfit::view_evidence_scorer(f.depth, mask, table_K, on);
    const cadfit::ViewEvidence a = scorer(model, grown(s)), b = ev(s, on);
    CHECK(a.score == b.score);
    CHECK(a.mask_pixels == b.mask_pixels);
    const auto cscorer = cadfit::depth_consistency_scorer(f.depth, mask, table_K, c_on);
    CHECK(cscorer(object_box, grown(s)).score == cons(s, c_on).score);
  }
  // Refused: a negative, NaN or infinite band.
  for (const double bad : {-0.001, std::numeric_limits<double>::quiet_NaN(),
                           std::numeric_limits<double>::infinity()}) {
    cadfit::ViewEvidenceOptions o = on;
    o.table_band = bad;
    CHECK_THROWS_AS(ev(1.0, o), cadfit::Error);
    cadfit::ConsistencyOptions c = c_on;
    c.table_band = bad;
    CHECK_THROWS_AS(cons(1.0, c), cadfit::Error);
  }
}
