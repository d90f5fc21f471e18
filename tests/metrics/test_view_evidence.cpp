// view_evidence (metrics/view_evidence.hpp) against closed forms: a box seen face-on in front of
// a background wall, its observed depth rendered exactly. At the true pose every part is 1; a
// model pushed toward the camera violates free space; a model shrunk (or grown) about its front
// face keeps its depth support but loses silhouette by the area ratio; an occluder in front of
// half the box costs nothing.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <tuple>
#include <vector>

#include <cadfit/camera/mask.hpp>
#include <cadfit/fit/detection.hpp>
#include <cadfit/metrics/depth_consistency.hpp>
#include <cadfit/metrics/view_evidence.hpp>
#include <cadfit/sim/office.hpp>

#include "support/catch.hpp"

namespace {

const cadfit::PinholeIntrinsics K{400.0, 400.0, 99.5, 99.5, 200, 200, {}};

// A 0.1 m cube whose front face (z = 0 in the model frame) is the plane z = 1 m, centred on the
// optical axis; the model frame's +z points away from the camera.
const cadfit::TriangleMeshD cube = cadfit::sim::make_box({-0.05, -0.05, 0.0}, {0.05, 0.05, 0.1});

cadfit::Similarity3d at(double scale, double z_front) {
  cadfit::Similarity3d T;
  T.scale = scale;
  T.translation = {0.0, 0.0, z_front};
  return T;
}

struct Frame {
  cadfit::Image<float> depth;  // metres, 0 = none
  cadfit::Mask mask;           // the cube's visible pixels
  cadfit::Mask plate;          // the occluding plate's pixels (another detection)
};

// Observed depth: the cube at `at(1, 1)`, a wall at z = 1.5 m behind it, and optionally an
// occluding plate covering the left half of the image at z = 0.8 m.
Frame make_frame(bool occluder) {
  cadfit::DepthRenderer r(K, 1e-3);
  r.draw(cube, at(1.0, 1.0), 1);
  r.draw(cadfit::sim::make_box({-2.0, -2.0, 1.5}, {2.0, 2.0, 1.6}), cadfit::Similarity3d{}, 2);
  if (occluder)
    r.draw(cadfit::sim::make_box({-1.0, -1.0, 0.8}, {0.0, 1.0, 0.81}), cadfit::Similarity3d{}, 3);
  Frame f{r.depth(), cadfit::Mask(K.width, K.height), cadfit::Mask(K.width, K.height)};
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      f.mask.set(u, v, r.labels()(u, v) == 1);
      f.plate.set(u, v, r.labels()(u, v) == 3);
    }
  return f;
}

cadfit::ViewEvidenceOptions options() {
  cadfit::ViewEvidenceOptions o;
  o.depth_scale = 1.0;  // the depth image is in metres
  return o;
}

}  // namespace

TEST_CASE("view_evidence: the true pose explains the view", "[view_evidence]") {
  const Frame f = make_frame(false);
  const auto e = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), options());
  CHECK(e.rendered == f.mask.count());
  CHECK(e.spill == 0);
  CHECK(e.free_space_violations == 0);
  CHECK(e.silhouette == Approx(1.0));
  CHECK(e.free_space == Approx(1.0));
  CHECK(e.visibility == Approx(1.0));
  CHECK(e.score == Approx(1.0));
}

TEST_CASE("view_evidence: a model in front of the observed surface violates free space",
          "[view_evidence]") {
  const Frame f = make_frame(false);
  // 3 cm nearer than the observed face (tolerance at 1 m: 3 mm + 3 mm): every pixel violates.
  const auto e = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 0.97), options());
  CHECK(e.free_space_violations == e.observed);
  CHECK(e.free_space == Approx(0.0).margin(1e-12));
  CHECK(e.score == Approx(0.0).margin(1e-12));
  // 3 cm behind it: the camera sees the object's surface in front of the model (unsupported).
  const auto b = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.03), options());
  CHECK(b.free_space == Approx(1.0));
  CHECK(b.unsupported == b.in_mask_observed);
  CHECK(b.visibility == Approx(0.0).margin(1e-12));
}

TEST_CASE("view_evidence: the silhouette sees the size a partial view hides", "[view_evidence]") {
  const Frame f = make_frame(false);
  // Scaled about the front face centre: the front face stays in the observed plane, so depth
  // support stays perfect, and only the silhouette (and free space, for the larger one) tell.
  for (const double s : {0.8, 0.9}) {
    const auto e = cadfit::view_evidence(f.depth, f.mask, K, cube, at(s, 1.0), options());
    CHECK(e.visibility == Approx(1.0));
    CHECK(e.free_space == Approx(1.0));
    CHECK(e.silhouette == Approx(s * s).epsilon(0.05));  // area ratio (pixel rounding)
  }
  const auto g = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.2, 1.0), options());
  CHECK(g.visibility == Approx(1.0));  // the front face, inside the mask, is on the observed one
  // Outside the mask the grown face is 0.5 m in front of the wall: spill and free space.
  CHECK(g.silhouette == Approx(1.0 / 1.44).epsilon(0.05));
  CHECK(g.free_space == Approx(1.0 / 1.44).epsilon(0.05));
  CHECK(g.spill == g.free_space_violations);
}

TEST_CASE("view_evidence: model surface behind a nearer occluder costs occluded_weight",
          "[view_evidence]") {
  const Frame f = make_frame(true);
  // The left half of the cube is hidden: the mask holds only its right half.
  REQUIRE(f.mask.count() > 0);
  cadfit::ViewEvidenceOptions o = options();
  o.occluded_weight = 0.0;
  const auto e = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), o);
  CHECK(e.occluded > 0);
  CHECK(e.occluded + e.overlap == e.rendered);
  CHECK(e.spill == 0);
  CHECK(e.silhouette == Approx(1.0));
  CHECK(e.free_space == Approx(1.0));
  CHECK(e.visibility == Approx(1.0));
  // The default half weight: IoU = overlap / (mask + occluded / 2).
  const auto h = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), options());
  CHECK(h.silhouette == Approx(static_cast<double>(h.overlap) /
                               (static_cast<double>(h.mask_pixels) + 0.5 * h.occluded)));
}

TEST_CASE("view_evidence: model surface behind a known occluder costs known_occluder_weight",
          "[view_evidence]") {
  const Frame f = make_frame(true);
  REQUIRE(f.plate.count() > 0);
  // The plate is another detection: the hidden half of the cube is not contradicted (default 0).
  const auto e =
      cadfit::view_evidence(f.depth, f.mask, f.mask, K, cube, at(1.0, 1.0), options(), &f.plate);
  CHECK(e.occluded > 0);
  CHECK(e.occluded_known == e.occluded);
  CHECK(e.silhouette == Approx(1.0));
  CHECK(e.score == Approx(1.0));
  // The half-hidden cube at 0.9 scale (about its front face) is seen too small: it loses.
  const auto s =
      cadfit::view_evidence(f.depth, f.mask, f.mask, K, cube, at(0.9, 1.0), options(), &f.plate);
  CHECK(s.silhouette < e.silhouette - 0.05);
  // known_occluder_weight = occluded_weight gives the result without occluders.
  cadfit::ViewEvidenceOptions o = options();
  o.known_occluder_weight = o.occluded_weight;
  const auto w = cadfit::view_evidence(f.depth, f.mask, f.mask, K, cube, at(1.0, 1.0), o, &f.plate);
  const auto n = cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), options());
  CHECK(w.silhouette == Approx(n.silhouette));
  CHECK(n.occluded_known == 0);
  // An occluder mask of another size is an error.
  const cadfit::Mask small(10, 10);
  CHECK_THROWS_AS(
      cadfit::view_evidence(f.depth, f.mask, f.mask, K, cube, at(1.0, 1.0), options(), &small),
      cadfit::Error);
}

TEST_CASE("depth_consistency: a known occluder hides the model, an unknown one costs half",
          "[view_evidence]") {
  const Frame f = make_frame(true);
  cadfit::ConsistencyOptions o;
  o.depth_scale = 1.0;
  const auto n = cadfit::depth_consistency(f.depth, f.mask, K, cube, at(1.0, 1.0), o);
  REQUIRE(n.occluded > 0);
  CHECK(n.occluded_known == 0);
  CHECK(n.missed == 0);
  // agree / (agree + disagree + occluded / 2), the hidden half at the default weight 0.5.
  CHECK(n.score == Approx(static_cast<double>(n.agree) /
                          (static_cast<double>(n.agree + n.disagree) + 0.5 * n.occluded)));
  const auto k = cadfit::depth_consistency(f.depth, f.mask, K, cube, at(1.0, 1.0), o, &f.plate);
  CHECK(k.occluded_known + k.occluded == n.occluded);
  CHECK(k.occluded_known > 0);
  CHECK(k.score > n.score);
  CHECK(k.score ==
        Approx(static_cast<double>(k.agree) / (static_cast<double>(k.agree + k.disagree) +
                                               0.5 * static_cast<double>(k.occluded))));
  const cadfit::Mask small(10, 10);
  CHECK_THROWS_AS(cadfit::depth_consistency(f.depth, f.mask, K, cube, at(1.0, 1.0), o, &small),
                  cadfit::Error);
}

TEST_CASE("view_evidence: bad input is an error naming the problem", "[view_evidence]") {
  const Frame f = make_frame(false);
  cadfit::ViewEvidenceOptions o = options();
  o.depth_scale = 0.0;
  CHECK_THROWS_AS(cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), o), cadfit::Error);
  const cadfit::Mask small(10, 10);
  CHECK_THROWS_AS(cadfit::view_evidence(f.depth, small, K, cube, at(1.0, 1.0), options()),
                  cadfit::Error);
  // An empty mask gives no evidence (all zero), not an exception.
  const cadfit::Mask empty(K.width, K.height);
  CHECK(cadfit::view_evidence(f.depth, empty, K, cube, at(1.0, 1.0), options()).score == 0.0);
}

TEST_CASE("the scorers of one detection give the per-call metrics bit for bit", "[view_evidence]") {
  // depth_consistency_scorer and view_evidence_scorer find the window, the border ring and the
  // object's depth once, and the consistency reads the evidence's rendering of the same pose; at
  // every pose (on, beside, too large, too far, outside the view) they must give exactly what
  // depth_consistency and view_evidence give, occluders or not.
  const Frame f = make_frame(true);
  cadfit::ConsistencyOptions co;
  co.depth_scale = 1.0;
  const cadfit::ViewEvidenceOptions vo = options();
  const cadfit::LibraryModel model{"cube", cube, {}, nullptr, 0.0};
  for (const bool with_occluders : {false, true}) {
    const cadfit::Mask occ = with_occluders ? f.plate : cadfit::Mask{};
    const auto consistency = cadfit::depth_consistency_scorer(f.depth, f.mask, K, co, occ);
    const auto evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, vo, 2, occ);
    const cadfit::Mask inner = cadfit::erode_mask(f.mask, 2),
                       outer = cadfit::dilate_mask(f.mask, 2);
    const cadfit::Mask occ_outer =
        with_occluders ? cadfit::dilate_mask(f.plate, 2) : cadfit::Mask{};
    for (const auto& [scale, z, dx] :
         {std::tuple{1.0, 1.0, 0.0}, std::tuple{1.0, 1.0, 0.03}, std::tuple{1.3, 0.95, 0.0},
          std::tuple{0.8, 1.2, -0.02}, std::tuple{1.0, 1.0, 5.0}}) {
      cadfit::Similarity3d T = at(scale, z);
      T.translation.x() = dx;
      // the evidence first, as fit_detection asks: the consistency then reads its rendering
      const cadfit::ViewEvidence e = evidence(model, T);
      const cadfit::Consistency a = consistency(model.mesh, T), again = consistency(model.mesh, T),
                                b = cadfit::depth_consistency(f.depth, f.mask, K, cube, T, co,
                                                              with_occluders ? &f.plate : nullptr);
      CHECK(again.score == b.score);
      CHECK(a.agree == b.agree);
      CHECK(a.disagree == b.disagree);
      CHECK(a.occluded == b.occluded);
      CHECK(a.occluded_known == b.occluded_known);
      CHECK(a.missed == b.missed);
      CHECK(a.score == b.score);
      const cadfit::ViewEvidence g = cadfit::view_evidence(f.depth, inner, outer, K, cube, T, vo,
                                                           with_occluders ? &occ_outer : nullptr);
      CHECK(e.rendered == g.rendered);
      CHECK(e.mask_pixels == g.mask_pixels);
      CHECK(e.spill == g.spill);
      CHECK(e.occluded_known == g.occluded_known);
      CHECK(e.score == g.score);
    }
  }
  // the rendering is shared: the evidence leaves it, and it is taken by a score of the same mesh
  // (the model's, not a copy) at the same pose in a window inside its own, once
  const auto window = cadfit::mask_window(f.mask, K, co.margin_px, co.margin_fraction);
  REQUIRE(window);
  const auto evidence = cadfit::view_evidence_scorer(f.depth, f.mask, K, vo);
  (void)evidence(model, at(1.0, 1.0));
  CHECK(cadfit::detail::take_rendering(model.mesh, at(1.0, 1.0), *window) != nullptr);
  CHECK(cadfit::detail::take_rendering(model.mesh, at(1.0, 1.0), *window) == nullptr);
  (void)evidence(model, at(1.0, 1.0));
  CHECK(cadfit::detail::take_rendering(model.mesh, at(1.0, 1.01), *window) == nullptr);
  (void)evidence(model, at(1.0, 1.0));
  CHECK(cadfit::detail::take_rendering(cube, at(1.0, 1.0), *window) == nullptr);
  // the ring of pixels outside the mask within border_px (Chebyshev) of it, by brute force
  const std::vector<std::uint8_t> ring = cadfit::detail::mask_border_ring(f.mask, *window, 2);
  std::size_t set = 0;
  for (int v = window->v0; v < window->v1; ++v)
    for (int u = window->u0; u < window->u1; ++u) {
      bool near = false;
      for (int y = std::max(0, v - 4); y < std::min(K.height, v + 5); ++y)
        for (int x = std::max(0, u - 4); x < std::min(K.width, u + 5); ++x)
          near = near || (f.mask.at(x, y) && std::max(std::abs(x - u), std::abs(y - v)) <= 2);
      const bool expected = !f.mask.at(u, v) && near;
      const auto i =
          static_cast<std::size_t>((v - window->v0) * (window->u1 - window->u0) + (u - window->u0));
      CHECK((ring[i] != 0) == expected);
      set += expected;
    }
  CHECK(set > 0);
}

TEST_CASE("a rendering cache scope renders a pose once, with a fresh rendering's bits",
          "[view_evidence][render_cache]") {
  // shared_render_in_window keeps a thread's last renderings while a RenderCacheScope is open:
  // a kept one is handed out only for the same mesh buffers, pose bits and window, and has the
  // bits of a fresh render_in_window; outside a scope every call renders.
  const Frame f = make_frame(false);
  const auto window = cadfit::mask_window(f.mask, K, 8, 0.25);
  REQUIRE(window);
  const auto same = [](const cadfit::WindowRendering& a, const cadfit::WindowRendering& b) {
    return a.depth.data == b.depth.data && a.depth.width == b.depth.width &&
           a.drawn.u0 == b.drawn.u0 && a.drawn.v0 == b.drawn.v0 && a.drawn.u1 == b.drawn.u1 &&
           a.drawn.v1 == b.drawn.v1 && a.window.u0 == b.window.u0 && a.window.v1 == b.window.v1;
  };
  cadfit::Similarity3d T = at(1.0, 1.0);
  T.rotation = Eigen::AngleAxisd(0.3, Eigen::Vector3d(1.0, 2.0, 0.5).normalized()).matrix();
  T.translation.x() = 0.004;
  const cadfit::WindowRendering fresh = cadfit::render_in_window(*window, cube, T);
  REQUIRE(!fresh.drawn.empty());
  using cadfit::detail::shared_render_in_window;
  {
    // no scope: a new rendering every call, the same bits
    const auto a = shared_render_in_window(*window, cube, T),
               b = shared_render_in_window(*window, cube, T);
    CHECK(a != b);
    CHECK(same(*a, fresh));
    CHECK(same(*b, fresh));
  }
  const auto one_ulp = [](double x) { return std::nextafter(x, 2.0 * x + 1.0); };
  cadfit::Similarity3d Tx = T, Ts = T, Tr = T;
  Tx.translation.x() = one_ulp(T.translation.x());
  Ts.scale = one_ulp(T.scale);
  Tr.rotation(0, 1) = one_ulp(T.rotation(0, 1));
  const cadfit::TriangleMeshD copy = cube;  // the same surface in other buffers
  cadfit::MaskWindow shifted = *window;     // the same size, one pixel to the right
  shifted.u0 += 1;
  shifted.u1 += 1;
  shifted.K.cx -= 1.0;
  // the duel outside a scope, to compare with the duel reading kept renderings below
  const auto duel = cadfit::view_duel_scorer(f.depth, f.mask, K, options());
  const cadfit::LibraryModel model{"cube", cube, {}, nullptr, 0.0};
  cadfit::Similarity3d Tfar = T;  // a rival a centimetre aside
  Tfar.translation.x() += 0.01;
  const cadfit::ViewDuel duel_x = duel(model, T, Tfar), duel_s = duel(model, T, Ts);
  {
    const cadfit::detail::RenderCacheScope scope;
    const auto a = shared_render_in_window(*window, cube, T);
    CHECK(same(*a, fresh));
    CHECK(shared_render_in_window(*window, cube, T) == a);  // kept: rendered once
    {
      const cadfit::detail::RenderCacheScope nested;  // nests: the same cache
      CHECK(shared_render_in_window(*window, cube, T) == a);
    }
    CHECK(shared_render_in_window(*window, cube, T) == a);  // the inner scope kept it
    // one ulp of the pose, another mesh or another window: rendered anew, with its own bits
    for (const cadfit::Similarity3d& U : {Tx, Ts, Tr}) {
      const auto b = shared_render_in_window(*window, cube, U);
      CHECK(b != a);
      CHECK(same(*b, cadfit::render_in_window(*window, cube, U)));
    }
    const auto c = shared_render_in_window(*window, copy, T);
    CHECK(c != a);
    CHECK(same(*c, fresh));
    const auto d = shared_render_in_window(shifted, cube, T);
    CHECK(d != a);
    CHECK(same(*d, cadfit::render_in_window(shifted, cube, T)));
    // the least recently used makes room: a, asked for before the five others, is gone
    const auto e = shared_render_in_window(*window, cube, T);
    CHECK(e != a);
    CHECK(same(*e, fresh));
    CHECK(shared_render_in_window(*window, cube, T) == e);
    // the duel of two poses reads the kept renderings (the fit once for both rivals): the bits
    // of the duel outside a scope
    for (int k = 0; k < 2; ++k) {
      const cadfit::ViewDuel x = duel(model, T, Tfar), s = duel(model, T, Ts);
      CHECK(x.differing > 0);
      CHECK(x.differing == duel_x.differing);
      CHECK(x.cost_a == duel_x.cost_a);
      CHECK(x.cost_b == duel_x.cost_b);
      CHECK(x.preference == duel_x.preference);
      CHECK(s.differing == duel_s.differing);
      CHECK(s.cost_a == duel_s.cost_a);
      CHECK(s.cost_b == duel_s.cost_b);
    }
  }
  // the scope closed: nothing kept
  const cadfit::detail::RenderCacheScope scope;
  const auto g = shared_render_in_window(*window, cube, T);
  CHECK(shared_render_in_window(*window, cube, T) == g);
  CHECK(same(*g, fresh));
  CHECK(cadfit::detail::render_cache().entries[1].used == 0);
}

namespace {
// The cube's mask with its last `rows` rows (image rows, v growing downward) cut off, or its
// first `rows` when `top`: a mask drawn a few pixels short of the object at its contact line
// (bottom) or at its top, over observed depth that is the cube's own.
cadfit::Mask cut_mask(const cadfit::Mask& mask, int rows, bool top) {
  int v_lo = mask.height, v_hi = -1;
  for (int v = 0; v < mask.height; ++v)
    for (int u = 0; u < mask.width; ++u)
      if (mask.at(u, v)) v_lo = std::min(v_lo, v), v_hi = std::max(v_hi, v);
  cadfit::Mask out = mask;
  for (int v = 0; v < mask.height; ++v)
    for (int u = 0; u < mask.width; ++u)
      if (top ? v < v_lo + rows : v > v_hi - rows) out.set(u, v, false);
  return out;
}
}  // namespace

TEST_CASE("spill_depth_agree_px: model pixels below the mask over their own depth are not spill",
          "[view_evidence]") {
  const Frame f = make_frame(false);
  const int cut = 3;
  const cadfit::Mask short_mask = cut_mask(f.mask, cut, false);
  const std::size_t kept = short_mask.count(), below = f.mask.count() - kept;
  REQUIRE(below == static_cast<std::size_t>(40 * cut));  // 0.1 m at 1 m, f = 400 px: 40 columns
  cadfit::ViewEvidenceOptions off = options(), on = options();
  on.spill_depth_agree_px = cut;
  // Off: the cut rows are model pixels outside the mask over surface at the model's depth, spill.
  const auto a = cadfit::view_evidence(f.depth, short_mask, K, cube, at(1.0, 1.0), off);
  CHECK(a.spill == below);
  CHECK(a.spill_agreed == 0);
  CHECK(a.overlap == kept);
  CHECK(a.silhouette == Approx(static_cast<double>(kept) / static_cast<double>(kept + below)));
  // On, with a band as deep as the cut: none of them is spill, every part is 1.
  const auto b = cadfit::view_evidence(f.depth, short_mask, K, cube, at(1.0, 1.0), on);
  CHECK(b.spill == 0);
  CHECK(b.spill_agreed == below);
  CHECK(b.silhouette == 1.0);
  CHECK(b.free_space == 1.0);
  CHECK(b.visibility == 1.0);
  CHECK(b.score == 1.0);
  // A band of one row forgives the first row below the mask only.
  on.spill_depth_agree_px = 1;
  const auto c = cadfit::view_evidence(f.depth, short_mask, K, cube, at(1.0, 1.0), on);
  CHECK(c.spill_agreed == 40);
  CHECK(c.spill == below - 40);
  // The mask cut at the top: the model above it still spills, the band lies below the mask only.
  on.spill_depth_agree_px = 16;
  const cadfit::Mask low_mask = cut_mask(f.mask, cut, true);
  const auto d = cadfit::view_evidence(f.depth, low_mask, K, cube, at(1.0, 1.0), on);
  const auto d0 = cadfit::view_evidence(f.depth, low_mask, K, cube, at(1.0, 1.0), off);
  CHECK(d.spill == below);
  CHECK(d.spill_agreed == 0);
  CHECK(d.score == d0.score);
  // A model too large spills below the mask over the wall 0.5 m behind it: still spill, the same
  // bits as without the band.
  for (const double s : {1.2, 1.3}) {
    const auto g = cadfit::view_evidence(f.depth, f.mask, K, cube, at(s, 1.0), on);
    const auto g0 = cadfit::view_evidence(f.depth, f.mask, K, cube, at(s, 1.0), off);
    CHECK(g.spill_agreed == 0);
    CHECK(g.spill == g0.spill);
    CHECK(g.spill > 0);
    CHECK(g.score == g0.score);
  }
  // The same for depth consistency (no border ring, to count every pixel).
  cadfit::ConsistencyOptions co;
  co.depth_scale = 1.0;
  co.border_px = 0;
  const auto n = cadfit::depth_consistency(f.depth, short_mask, K, cube, at(1.0, 1.0), co);
  CHECK(n.agree == kept);
  CHECK(n.disagree == below);
  CHECK(n.contact == 0);
  co.spill_depth_agree_px = cut;
  const auto m = cadfit::depth_consistency(f.depth, short_mask, K, cube, at(1.0, 1.0), co);
  CHECK(m.agree == kept);
  CHECK(m.disagree == 0);
  CHECK(m.contact == below);
  CHECK(m.score == 1.0);
  CHECK(n.score == Approx(static_cast<double>(kept) / static_cast<double>(kept + below)));
  const auto t = cadfit::depth_consistency(f.depth, low_mask, K, cube, at(1.0, 1.0), co);
  CHECK(t.disagree == below);
  CHECK(t.contact == 0);
  // The scorers carry the option: as the per-call metrics, bit for bit.
  const cadfit::LibraryModel model{"cube", cube, {}, nullptr, 0.0};
  on.spill_depth_agree_px = cut + 2;  // the scorer's outer mask is the mask dilated by 2
  const auto scorer = cadfit::view_evidence_scorer(f.depth, short_mask, K, on);
  const auto sv = scorer(model, at(1.0, 1.0));
  const auto pv =
      cadfit::view_evidence(f.depth, cadfit::erode_mask(short_mask, 2),
                            cadfit::dilate_mask(short_mask, 2), K, cube, at(1.0, 1.0), on);
  CHECK(sv.spill_agreed == pv.spill_agreed);
  CHECK(sv.spill_agreed > 0);
  CHECK(sv.score == pv.score);
  const auto cs = cadfit::depth_consistency_scorer(f.depth, short_mask, K, co);
  CHECK(cs(cube, at(1.0, 1.0)).contact == m.contact);
  // Out of range: refused by name.
  for (const int bad : {-1, 257}) {
    cadfit::ViewEvidenceOptions o = options();
    o.spill_depth_agree_px = bad;
    CHECK_THROWS_AS(cadfit::view_evidence(f.depth, f.mask, K, cube, at(1.0, 1.0), o),
                    cadfit::Error);
    cadfit::ConsistencyOptions c2 = co;
    c2.spill_depth_agree_px = bad;
    CHECK_THROWS_AS(cadfit::depth_consistency(f.depth, f.mask, K, cube, at(1.0, 1.0), c2),
                    cadfit::Error);
  }
}

namespace {
// The cube turned 20 deg about the camera's x axis at 1 m: its front face is seen 20 deg from
// its normal, its top face (model y = -0.05) 70 deg from it. The observed depth is the cube's
// own, the top face's read `late_top` later and the front face's `late_front` later (what a
// depth camera does at grazing incidence), over the wall 0.5 m behind.
struct TurnedFrame {
  cadfit::Image<float> depth;
  cadfit::Mask mask;
  std::size_t top = 0, top_interior = 0;      // top-face pixels; those whose 4 neighbours are too
  std::size_t front = 0, front_interior = 0;  // the same for the front face
};

cadfit::Similarity3d turned() {
  cadfit::Similarity3d T;
  T.rotation = Eigen::AngleAxisd(20.0 * std::acos(-1.0) / 180.0, Eigen::Vector3d::UnitX())
                   .toRotationMatrix();
  T.translation = {0.0, 0.0, 1.0};
  return T;
}

TurnedFrame make_turned_frame(double late_top, double late_front) {
  const cadfit::Similarity3d T = turned();
  cadfit::DepthRenderer r(K, 1e-3);
  r.draw(cube, T, 1);
  r.draw(cadfit::sim::make_box({-2.0, -2.0, 1.5}, {2.0, 2.0, 1.6}), cadfit::Similarity3d{}, 2);
  TurnedFrame f{r.depth(), cadfit::Mask(K.width, K.height)};
  // Which face a pixel shows, from its back-projected point in the model frame (closed form).
  std::vector<int> face(static_cast<std::size_t>(K.width * K.height), 0);  // 1 top, 2 front
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u) {
      if (r.labels()(u, v) != 1) continue;
      f.mask.set(u, v, true);
      const double z = f.depth(u, v);
      const Eigen::Vector3d p((u - K.cx) * z / K.fx, (v - K.cy) * z / K.fy, z);
      const Eigen::Vector3d q = T.rotation.transpose() * (p - T.translation);
      const std::size_t at = static_cast<std::size_t>(v * K.width + u);
      if (std::abs(q.y() + 0.05) < 1e-4) face[at] = 1;
      if (std::abs(q.z()) < 1e-4) face[at] = 2;
    }
  const auto is = [&](int u, int v, int which) {
    return u >= 0 && v >= 0 && u < K.width && v < K.height &&
           face[static_cast<std::size_t>(v * K.width + u)] == which;
  };
  for (int v = 0; v < K.height; ++v)
    for (int u = 0; u < K.width; ++u)
      for (const int which : {1, 2}) {
        if (!is(u, v, which)) continue;
        const bool interior = is(u - 1, v, which) && is(u + 1, v, which) && is(u, v - 1, which) &&
                              is(u, v + 1, which);
        (which == 1 ? f.top : f.front) += 1;
        (which == 1 ? f.top_interior : f.front_interior) += interior;
        f.depth(u, v) += static_cast<float>(which == 1 ? late_top : late_front);
      }
  return f;
}
}  // namespace

TEST_CASE(
    "grazing_deg: model surface seen at grazing incidence over depth read late violates "
    "nothing",
    "[view_evidence]") {
  // The top face read 2 cm late (tolerance at 1 m: 6 mm; 1 cm for the rescore).
  const TurnedFrame f = make_turned_frame(0.02, 0.0);
  REQUIRE(f.top_interior > 100);
  REQUIRE(f.front_interior > 1000);
  cadfit::ViewEvidenceOptions off = options(), on = options();
  on.grazing_deg = 60.0;
  const auto e0 = cadfit::view_evidence(f.depth, f.mask, K, cube, turned(), off);
  const auto e1 = cadfit::view_evidence(f.depth, f.mask, K, cube, turned(), on);
  // Off: every top-face pixel is a free-space violation.
  CHECK(e0.free_space_violations == f.top);
  // On: none inside the face (its crease with the front face and its outline may keep a few);
  // those forgiven count as pixels without depth, the front face is untouched.
  CHECK(e1.free_space_violations <= f.top - f.top_interior);
  const std::size_t forgiven = f.top - e1.free_space_violations;
  CHECK(e1.observed == e0.observed - forgiven);
  CHECK(e1.in_mask_observed == e0.in_mask_observed - forgiven);
  CHECK(e1.supported == e0.supported);
  CHECK(e1.silhouette == e0.silhouette);
  CHECK(e1.free_space > e0.free_space);
  CHECK(e1.score > e0.score);
  // 80 deg: the face at 70 deg is not grazing enough; its inside violates again.
  on.grazing_deg = 80.0;
  const auto e2 = cadfit::view_evidence(f.depth, f.mask, K, cube, turned(), on);
  CHECK(e2.free_space_violations >= f.top_interior);
  // A late reading of the face seen 20 deg from its normal is a violation, on or off.
  const TurnedFrame g = make_turned_frame(0.0, 0.02);
  on.grazing_deg = 60.0;
  const auto g0 = cadfit::view_evidence(g.depth, g.mask, K, cube, turned(), off);
  const auto g1 = cadfit::view_evidence(g.depth, g.mask, K, cube, turned(), on);
  CHECK(g0.free_space_violations == g.front);
  CHECK(g1.free_space_violations >= g.front_interior);
  // Depth consistency (no border ring, to count every pixel): the same pixels.
  cadfit::ConsistencyOptions co;
  co.depth_scale = 1.0;
  co.border_px = 0;
  const auto c0 = cadfit::depth_consistency(f.depth, f.mask, K, cube, turned(), co);
  co.grazing_deg = 60.0;
  const auto c1 = cadfit::depth_consistency(f.depth, f.mask, K, cube, turned(), co);
  CHECK(c0.disagree == f.top);
  CHECK(c1.disagree <= f.top - f.top_interior);
  CHECK(c1.agree == c0.agree);
  CHECK(c1.missed == c0.missed);
  CHECK(c1.score > c0.score);
  const auto d1 = cadfit::depth_consistency(g.depth, g.mask, K, cube, turned(), co);
  CHECK(d1.disagree >= g.front_interior);
  // The scorers carry it: the per-call metrics, bit for bit.
  const cadfit::LibraryModel model{"cube", cube, {}, nullptr, 0.0};
  const auto scorer = cadfit::view_evidence_scorer(f.depth, f.mask, K, on);
  const auto sv = scorer(model, turned());
  const auto pv = cadfit::view_evidence(f.depth, cadfit::erode_mask(f.mask, 2),
                                        cadfit::dilate_mask(f.mask, 2), K, cube, turned(), on);
  CHECK(sv.free_space_violations == pv.free_space_violations);
  CHECK(sv.score == pv.score);
  const auto cs = cadfit::depth_consistency_scorer(f.depth, f.mask, K, co);
  const auto cv = cs(cube, turned());
  CHECK(cv.disagree == c1.disagree);
  CHECK(cv.score == c1.score);
  // Out of range: refused by name.
  for (const double bad : {-1.0, 90.0, std::nan("")}) {
    cadfit::ViewEvidenceOptions o = options();
    o.grazing_deg = bad;
    CHECK_THROWS_AS(cadfit::view_evidence(f.depth, f.mask, K, cube, turned(), o), cadfit::Error);
    cadfit::ConsistencyOptions c2 = co;
    c2.grazing_deg = bad;
    CHECK_THROWS_AS(cadfit::depth_consistency(f.depth, f.mask, K, cube, turned(), c2),
                    cadfit::Error);
  }
}
