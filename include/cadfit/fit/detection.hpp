#pragma once
/// \file
/// Fitting every model of a detection's class to its object cloud and ranking them (stage 2 of the
/// RGB-D CAD paper's figure, used by pipeline/rgbd.hpp): `fit_detection` runs any `Registration`
/// solver from the multi-start driver against every model of a `ModelLibrary`, refines the best
/// starts (visible-surface refinement, scale-ICP polish, view-evidence scale search, settle) and
/// ranks the models with a margin; `view_evidence_scorer` makes its `FitOptions::evidence` from
/// a depth image and the detection mask.
///
/// Frames: the object cloud is in the camera frame. In the alignment the scan is the *source*
/// and the model the *target*, so solvers return T_model_scan (scan → model, scale ≈ model units
/// per metre); the pose reported is its inverse, T_camera_model (model → camera, scale ≈ metres
/// per model unit, 0.001 for millimetre models).

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <numbers>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/normals.hpp"
#include "cadfit/fit/turn_range.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/icp/refine_visible.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/init/scale_window.hpp"
#include "cadfit/metrics/view_evidence.hpp"
#include "cadfit/search/cell_index.hpp"
#include "cadfit/search/kdtree.hpp"

namespace cadfit {

/// One model's fit to a detection.
struct ModelFit {
  std::size_t model_index = 0;  ///< index into the library
  std::string model;            ///< the model's name in the library
  /// Best start's score: the inlier rate of the scan at `score_epsilon`, or, with
  /// `FitOptions::rescore`, what that returns (e.g. inlier rate × `depth_consistency`).
  double score = 0.0;
  double inlier_rate = 0.0;     ///< the best start's inlier rate of the scan
  double rmse = 0.0;            ///< best start's RMSE, scan units
  Similarity3d T_model_scan;    ///< the solver's transform (scan → model)
  Similarity3d T_camera_model;  ///< the pose: model → camera (the inverse), scale included
  Status status = Status::ok;   ///< the best start's solver status
  bool refined = false;         ///< the pose comes from the visible-surface refinement
  bool scale_searched = false;  ///< the pose comes from the view-evidence scale search
  bool polished = false;        ///< the pose comes from the scale-ICP polish (`polish_starts`)
  bool settled = false;  ///< the pose comes from the settle solve (`FitOptions::settle_iterations`)
  /// The pose comes from a cross start (`FitOptions::cross_starts`, `FitOptions::turn_starts`).
  bool cross_started = false;
  /// The pose comes from a flip start (`FitOptions::flip_starts`): one of the model's best
  /// starts turned upside down and re-solved.
  bool flip_started = false;
  bool score_searched = false;  ///< the pose comes from the score search (`score_search_models`)
  /// The pose comes from the axis search (`FitOptions::axis_search_deg`): the fit tilted onto
  /// the object cloud's axis of revolution, then scale- and score-searched.
  bool axis_searched = false;
  /// The pose comes from a leader start (`FitOptions::leader_starts`): a leading model's final
  /// pose given to this model and solved on (with the stages after it).
  bool leader_started = false;
  /// The pose comes from the duel (`FitOptions::duel_models`): a rival turned about the model's
  /// z axis by `duel_turn_deg` (and upside down when `duel_flipped`) from the pose before it,
  /// won on the pixels where the two renders differ by `duel_preference` (see
  /// `ViewDuel::preference`). All 0 / false when no rival won. (A turned rival meets the fit
  /// unsettled, a flipped one re-settled: see `FitOptions::duel_models`.)
  bool dueled = false;
  double duel_turn_deg = 0.0;    ///< see `dueled` (degrees, in [0, 360))
  bool duel_flipped = false;     ///< see `dueled`
  double duel_preference = 0.0;  ///< see `dueled`
  /// The parts of the view evidence at the pose (`FitOptions::evidence`; all 0 without it):
  /// silhouette IoU with the mask, free-space agreement, depth support of the visible surface
  /// (see `ViewEvidence`); `score` = inlier_rate × silhouette × free_space × visibility then.
  double silhouette = 0.0;  ///< see above: silhouette IoU with the mask
  double free_space = 0.0;  ///< see `silhouette`
  double visibility = 0.0;  ///< see `silhouette`
  /// The support part of the view evidence (`ViewEvidence::support`: the model's lowest point on
  /// `ViewEvidenceOptions::support_plane`; 1 with evidence but no plane, 0 without evidence);
  /// the score is then multiplied by it too.
  double support = 0.0;
  /// The turn range (`FitOptions::turn_range`; the best model only): `turn_ranged` when it ran;
  /// [`turn_lo_deg`, `turn_hi_deg`] the turns about the model's z axis (degrees, relative to
  /// the pose reported) that the frame cannot tell apart from it (see `turn_range`; [−180, 180]
  /// for a body of revolution), `turn_ambiguous` when that is wider than
  /// `TurnRangeOptions::ambiguity_deg`. `turn_shift_deg` is the turn the stage applied to the
  /// pose before it (degrees: to a turn that explains the frame clearly better,
  /// `turn_rescued`, and/or to the middle of the range, `turn_centred`); 0 when it applied none.
  bool turn_ranged = false;
  double turn_lo_deg = 0.0;     ///< see `turn_ranged`
  double turn_hi_deg = 0.0;     ///< see `turn_ranged`
  bool turn_ambiguous = false;  ///< see `turn_ranged`
  bool turn_rescued = false;    ///< see `turn_ranged`
  bool turn_centred = false;    ///< see `turn_ranged`
  double turn_shift_deg = 0.0;  ///< see `turn_ranged`
  /// Model → camera scale (camera units per model unit, ≈ 0.001 for mm models seen in metres).
  [[nodiscard]] double scale() const noexcept { return T_camera_model.scale; }
};

/// The ranked fits of one detection (best first).
struct DetectionFit {
  std::vector<ModelFit> ranking;  ///< one per model, by score (desc), ties by RMSE then index
  /// (best score − second score) / best score, in [0, 1]; 1 with a single model (or a best
  /// score of 0 with a single model), 0 for a tie.
  double margin = 1.0;
  /// margin < `FitOptions::ambiguity_margin`: the two best models explain the view about equally
  /// well (e.g. a can and a glass of the same size seen from the side), so the choice between
  /// them is not evidence.
  bool ambiguous = false;
  /// The best fit; throws `Error(empty_input)` when nothing was fitted.
  [[nodiscard]] const ModelFit& best() const {
    if (ranking.empty()) throw Error(Status::empty_input, "DetectionFit: no model was fitted");
    return ranking.front();
  }
};

/// Settings of `fit_detection`.
struct FitOptions {
  /// Starts (rotations; the cube group's 24 by default), score ε, threads over starts.
  /// `score_epsilon` is in scan units (metres); ≤ 0 there means "automatic" here:
  /// `auto_epsilon_factor` × the cloud's point spacing.
  MultiStartOptions multi_start{};
  double auto_epsilon_factor = 2.0;  ///< see `multi_start`
  /// Per-model scale window for scale-estimating solvers, relative to the size ratio
  /// ρ = diag(model samples) / diag(scan) (model units per scan unit): the scan → model scale is
  /// bounded to [lo·ρ, hi·ρ]. A partial view makes the scan smaller than the object, so the true
  /// scale lies below ρ; `lo` allows heavy occlusion, `hi` a scan with some background. Applied
  /// to solvers that expose bounds (`Icp<ScaledPointToPoint, ...>::estimator.bounds`,
  /// `Cpd<RigidTransform, ...>::transform.scale_min/max`) and to the first scale guess.
  /// Set `use_scale_window = false` to keep the solver's own bounds.
  bool use_scale_window = true;
  double scale_window_lo = 0.3;  ///< see above
  double scale_window_hi = 2.0;  ///< see above
  /// Optional re-scoring of every start: `rescore(model, T_camera_model, inlier_rate)` → score
  /// (higher is better). Starts and models are then ranked by it. Called on the calling thread.
  /// Typical: `inlier_rate * depth_consistency(...).score`, which rejects poses whose rendering
  /// disagrees with the depth image (upside-down cups, wrong proportions) that the scan-only
  /// inlier rate cannot tell apart. Called from several threads at once when the models run in
  /// parallel (see `parallel_models`), so it must be thread-safe (`depth_consistency` and the
  /// tools' callables are: they read the depth image and masks and render into their own buffers).
  std::function<double(const LibraryModel&, const Similarity3d&, double)> rescore{};
  /// Visible-surface refinement (`refine_visible`, symmetric scale-ICP on the model's
  /// camera-facing samples) of each model's `refine_starts` best starts (by score); a refined
  /// pose replaces the start's when it scores higher. 0 turns it off. Its scale bounds come from
  /// the scale window (a rigid solver's scale stays fixed); `refine.scale` is ignored.
  int refine_starts = 3;
  /// When in (0, 1] (0: off): each of those starts is refined a second time with this `model_keep`
  /// (for views where other objects hide part of the model), and the better-scoring one counts.
  double refine_occluded_keep = 0.7;
  VisibleRefineOptions refine{};  ///< see `refine_starts`
  /// Optional view evidence of a pose (`view_evidence_scorer` makes one from the depth image
  /// and the detection mask). When set, every start's score (the inlier rate, or what `rescore`
  /// returns) is multiplied by its `ViewEvidence::score`, the parts are reported in each
  /// `ModelFit`, and the scale search below runs. Thread-safe as `rescore` must be
  /// (`view_evidence_scorer`'s is).
  std::function<ViewEvidence(const LibraryModel&, const Similarity3d&)> evidence{};
  /// First-pass starts scored with `evidence` per model and solver (0: every start): each
  /// model's first-pass starts of each solver (the solver's, then CPD's scale-ICP companions
  /// apart) are ranked by their scan inlier rate and only the `evidence_starts` best get the full
  /// score (`rescore` and `evidence`, a rendering each; ranking both together, k = 8: cadfit-demo
  /// CPD seeds 1-6 median size error 0.56%, apart 0.50%); the others score 0, the evidence's
  /// lower bound (a scored start at exactly 0 ties with them, in start order), so that they
  /// rank after every scored start and never disturb the ranking of the scored ones (an upper
  /// bound would put them ahead of scored starts they may not beat). The stages that read the
  /// best starts (`refine_starts`, `polish_starts`, `flip_starts`, the scale search) then see
  /// only scored ones while they take at most this many; 0 or at least `refine_starts`. Off by
  /// default (0, the same bits).
  int evidence_starts = 0;
  /// Scale-ICP polish (scale-estimating solvers only; 0 turns it off): the fit so far and each
  /// model's `polish_starts` best starts (by score) are re-fitted by scan → model scale-ICP
  /// (`Icp<ScaledPointToPoint>`, scale inside the scale window, `polish_iterations` rounds) and
  /// re-scored; a polished pose replaces the fit when it scores higher. CPD's wide basin finds
  /// the orientation, but on a partial view its mixture pulls the scan toward the model's unseen
  /// back and the scale comes out small (0.66 on the YCB mustard bottle); scale-ICP from its pose
  /// removes that bias. For scale-ICP itself it re-runs converged starts (a few rounds each).
  int polish_starts = 3;
  /// For scale-estimating solvers other than scale-ICP (CPD): scale-ICP is also run from the
  /// same initial guesses and its starts are ranked with the solver's. CPD's 24 starts can all
  /// fall into one wrong orientation of a body that is not round (the YCB mustard bottle of
  /// YCB-Video 000001: all at 180° about its axis, the mesh 8th at scale 0.66), where scale-ICP
  /// from the cube rotations finds it (first, 0.98); CPD keeps the wide basin elsewhere.
  /// Off by default: on the synthetic table-top bottles (consistency scoring, 150-point clouds)
  /// the extra starts put bottle_02 upside down (168°) with a higher score (tests/pipeline_rgbd,
  /// 2 of 3 objects, and the half-occluded one). Measured on cadfit-demo seeds 1-6 with CPD
  /// (100-point clouds), off -> on: top-1 7/18 -> 9/18, gross misses (> 10° or > 10 mm) 5 -> 4,
  /// median size error 2.7% -> 3.6%, 5.0 -> 6.4 s CPU per detection. With the view evidence
  /// they run all the same (`scale_icp_starts_with_evidence`).
  bool scale_icp_starts = false;
  /// Coarse to fine (0 turns it off; solvers with `options.max_iterations`): every start is
  /// first solved for at most `coarse_iterations` on `coarse_points` scan points (evenly strided
  /// over the cloud), scored on the whole scan, and each model's `fine_starts` best go on from
  /// there on all points with the solver's own limit; the others keep their coarse result (and
  /// may still be refined and polished when they rank high). Most starts land in a wrong basin
  /// within a few rounds on a few points, so the full solve goes to the few that may win.
  /// Only for clouds over 2 × `coarse_points`. Off by default (0): scale-ICP per detection
  /// 7.3 → 4.4 s CPU on demo seed 1, but the synthetic bottle_02 then ends upside down and the
  /// real can of YCB-Video 000002 ranks a plastic cup first (0.60 vs 0.57).
  std::size_t coarse_points = 0;
  int coarse_iterations = 15;  ///< see `coarse_points`
  int fine_starts = 4;         ///< see `coarse_points`
  int polish_iterations = 40;  ///< see `polish_starts`
  /// View-evidence scale search (with `evidence` and a scale-estimating solver): each model's
  /// `scale_search_starts` best poses are re-fitted by fixed-scale ICP (scan → model, the scale
  /// held at s·(1 + k·`scale_search_step`), k = −`scale_search_steps`..`scale_search_steps`,
  /// inside the scale window) and scored; then around the best, at a quarter of the step. The
  /// best-scoring pose counts. A partial view leaves the scale weakly pinned by scan → model
  /// distances; the silhouette and free space pin it. 0 turns it off.
  int scale_search_starts = 2;
  double scale_search_step = 0.03;   ///< see `scale_search_starts` (relative)
  int scale_search_steps = 3;        ///< see `scale_search_starts`
  int scale_search_iterations = 15;  ///< ICP iterations per scale
  /// Settle (scale-estimating solvers; 0 turns it off): a model's fit whose last solve did not
  /// converge (status not_converged: CPD or the scale search stopped at their iteration limit)
  /// is solved on by scale-ICP (scale held when the scale search chose it) for at most this many
  /// rounds; the settled pose replaces it, status ok, when that converges and scores at least
  /// (1 − `settle_tolerance`) × the fit's score. So a sensible chosen fit reports ok, and a
  /// tool can treat a chosen fit that is still not_converged as a failure (cadfit-rgbd exits 1).
  /// On by default (100 rounds): cadfit-demo seeds 1-6 keep their top-1, gross misses and median
  /// size error with it (scale-ICP 11/18, 4, 2.6%; CPD 7/18, 5, 2.7%), at +0.1-0.4 s CPU per
  /// detection.
  int settle_iterations = 100;
  double settle_tolerance = 0.02;  ///< see `settle_iterations` (relative)
  /// The settle's trimming: the share of scan points (the closest) its scale-ICP matches, in
  /// (0, 1]. The default 1 (untrimmed) keeps the bits of before. A fit from the scale search
  /// stopped a solve trimmed to 0.9 (mixed pixels and background at the mask border), and the
  /// untrimmed settle solves another problem: on YCB-Video 000001 the mustard bottle's
  /// scale-searched pose (score 0.763, not_converged after 15 rounds) settles untrimmed in 17
  /// rounds at score 0.732 (below 0.98 × 0.763, so rejected and the fit stays not_converged),
  /// trimmed to 0.9 in 1 round at 0.763 (the pose was at the trimmed solve's fixed point).
  /// With the support plane its refined pose settles untrimmed with the scale sliding 1.01 ->
  /// 1.25 (score 0), trimmed to 0.9 in 9 rounds at 0.753 (fit 0.755). cadfit-rgbd uses 0.9.
  double settle_overlap = 1.0;
  /// Cross starts (scale-estimating solvers other than scale-ICP, unless
  /// `cross_starts_scale_icp`; 0 turns it off): after every model's first pass,
  /// the best poses (T_camera_model) of the `cross_starts` models that score highest start each
  /// other model as well, solved by scan → model scale-ICP (`polish_iterations` rounds, the
  /// model's scale window) and ranked with its own starts. The models of a class share a frame
  /// convention (up axis, base at the origin), so the pose one model found is a start near the
  /// truth for the others; a model whose own 24 starts all missed its basin (a mug's handle on
  /// the wrong side) gets it from a neighbour. cadfit-demo `--diagnose` shows why: on seeds 1-6,
  /// 5 of scale-ICP's 7 misses and 9 of CPD's 11 were the search's (the true model at its true
  /// pose outscores the chosen fit, but none of its starts reached it). Measured on seeds 1-6
  /// (1 thread), off -> 3: CPD top-1 7/18 -> 10/18, gross misses 5 -> 4, median size error
  /// 2.65% -> 2.70%, 5.9 -> 4.1 s CPU per detection (the machine shared); scale-ICP 11/18 ->
  /// 10/18, gross 4 -> 4, 2.65% -> 3.25% (the mugs' extra poses reach cups that outscore them:
  /// the score, not the search, limits it there), hence never for scale-ICP unless asked. Off
  /// by default (0) all the same: on tests/pipeline_rgbd's CPD scene (150-point clouds) the
  /// extra poses let bottle_01 outscore the true bottle_00 (0.88, 6.5% size error).
  int cross_starts = 0;
  bool cross_starts_scale_icp = false;  ///< see `cross_starts`
  /// Turn starts (scale-estimating solvers; 0 or 1: off): each model's best start turned about
  /// the model's z axis (its up axis in the class convention) by k·360°/`turn_starts`,
  /// k = 1..`turn_starts`−1, solved and ranked as the cross starts: the turn of a handle about a
  /// body of revolution is where the cube's 24 rotations are coarsest (90°).
  int turn_starts = 0;
  /// Flip starts (scale-estimating solvers; 0: off): each model's `flip_starts` best starts of
  /// the first pass (by score; after the cross starts) turned upside down (180° about the
  /// model's x axis through its samples' centre, as the duel's flipped rivals) are solved again
  /// by the solver (its scale in the model's window) and by scan → model scale-ICP with the
  /// scale held (`polish_iterations` rounds); those that outscore the model's best start join
  /// its starts (the best of them its fit) before the refinement, polish and scale search, and
  /// where none does the first pass stays as it was. A partial view of a bottle or a mug seen
  /// from above fits about as well upside down, and all of CPD's 24 starts can end there; the
  /// duel (`duel_models`) flips only the leading models' final fits and re-fits only their
  /// scale, so a true model upside down after its first pass either never meets its flip or
  /// keeps an upright pose off along its axis. cadfit-demo `--diagnose`, seed 4 with CPD:
  /// bottle_08 (object 0) flipped by the duel stays 27 mm off at ×1.106 and loses to bottle_05;
  /// bottle_05 (object 2) stays upside down, 217 mm off. With flip starts both are upright
  /// after the first pass: object 0 is right (bottle_08), object 2's bottle_05 fits within
  /// 4.7 mm at ×1.023 and scores as it does at its true pose (0.694), 0.2% below bottle_08 (a
  /// miss of the score now, not of the search). Measured on cadfit-demo seeds 1-6 (1 thread,
  /// its defaults otherwise), 0 -> 1: CPD top-1 13/18 -> 14/18, gross misses (> 10° or
  /// > 10 mm) 1 -> 1, median size error 0.87% either way; scale-ICP top-1 15/18 either way,
  /// gross 2 -> 1 (seed 2's mug_04, upside down as mug_14 at 102 mm, now upright as mug_14
  /// at 3.6 mm), 0.82% either way; +2% CPU; held-out seeds 7-12: CPD top-1 10/18 -> 11/18,
  /// scale-ICP 12/18, gross misses (8, 5) and median size errors unchanged. On the real frames with
  /// it on (tests/pipeline_rgbd_real and _real_cpd) every case passes as it does off and the
  /// occluded can of 000001 keeps its scale (scale-ICP 0.929, CPD 0.940; CPD's margin 0.24 ->
  /// 0.17). Off by default all the same, as the duel: cadfit-demo turns it on (`--flip-starts`,
  /// default 1).
  int flip_starts = 0;
  /// Each flip start also turned about the model's z axis by k·360°/`flip_turns`,
  /// k = 1..`flip_turns`−1 (1, the default: no turns), each turn solved as the flip itself. A
  /// handle's turn is the duel's to find: with 4 (before flips had to outscore the best start
  /// to join), demo seed 1 with CPD lost cup_03 to mug_14.
  int flip_turns = 1;
  /// Axis starts (0: off): the axis of revolution of the object cloud is estimated from its
  /// normals (`detail::revolution_axis`: the normal lines of a surface of revolution all meet its
  /// axis) and every model is also started with its z axis (the up axis of the class
  /// convention) along it, both ways, turned about it by k·360°/`axis_turns`,
  /// k = 0..`axis_turns`−1: 2·`axis_turns` starts beside `multi_start.rotations`, solved and
  /// ranked with them. The cube's 24 rotations leave a cup's axis up to ~55° from the nearest
  /// one, and a partial view of a cylinder pulls scale-ICP into a wrong basin from there.
  /// Off by default: cadfit-demo seeds 1-6 (consistency scoring, 1 thread), scale-ICP with 6:
  /// top-1 11/18 -> 12/18, gross misses 4 -> 3 (seed 2's mug_04 no longer upside down: 177 ->
  /// 13 deg), median size error 2.7% -> 2.5%; CPD (seeds 1-4) top-1 4/12 either way, median size
  /// error worse; ~+30% starts.
  int axis_turns = 0;
  /// Turn merging for bodies of revolution only (0: off, the default): with
  /// `MultiStartOptions::merging` and its `turn_axis` set, a model keeps the turn merging only
  /// when its samples turned about that axis (through the model's origin) by 45°, 90° and 180°
  /// each lie within `merge_turns_revolution` × its sampling spacing (`LibraryModel::spacing`)
  /// of a sample (`is_revolution`); for any other model (a mug: its handle) only starts whose
  /// poses agree are merged, so that a start is never reported at its survivor's turn. In
  /// [0, 100]; 2 measured: the demo's cups and bottles pass, every mug fails.
  double merge_turns_revolution = 0.0;
  /// First-pass starts by class for bodies of revolution (0: off, the default; the same bits):
  /// for a model that is a body of revolution about its z axis up to this many sampling spacings
  /// (`LibraryModel::is_revolution_about_z`, measured once per model and kept), two starts whose
  /// rotations differ by a turn Q about the model's z axis (R_j = Q·R_i: the same model axis in
  /// the scan frame, R_iᵀz = R_jᵀz) put the same surface at the same place, so only the first of
  /// each such class is solved and the others are reported as its result turned by Q, merged
  /// into it from iteration 0 (`MultiStartOptions::copies`). The cube group's 24 starts fall
  /// into 6 classes of 4, the axis starts (`axis_turns`) into 2 (the axis up and down). Models
  /// that fail the test (a mug: its handle) keep every start. In [0, 100]; 2 is
  /// `merge_turns_revolution`'s measured bound (the demo's cups and bottles pass, every mug
  /// fails). cadfit-demo seeds 1-12 (1 thread) with 2, CPD: top-1 17/18 and 17/18 either way,
  /// gross misses 2 and 2, median size error 0.60% -> 0.59% and 0.40% -> 0.48%; scale-ICP lost
  /// two objects of seeds 7-12 (see the README).
  double revolution_starts = 0.0;
  /// With `revolution_starts`: the companion scale-ICP starts (`scale_icp_starts`) by the same
  /// classes too (false, the default: all of them are solved). Measured worse: cadfit-demo seeds
  /// 7-12, CPD, top-1 17/18 -> 15/18 (seed 9's cup_09 lost to cup_13, seed 11's mug_08 to cup_01)
  /// with only these classes as with both.
  bool revolution_scale_icp_starts = false;
  /// Score search (with `evidence`; 0: off): after the other stages, the fits of the
  /// `score_search_models` models that score highest are moved by a pattern search on the score
  /// itself (translation along the camera axes by `score_search_step` × the scan's diagonal,
  /// rotation about the model's three axes through its centre by `score_search_angle`, scale
  /// about the scan centroid by `score_search_step`; each move kept when it raises the score, the
  /// steps halved `score_search_levels` − 1 times when none does). ICP minimises scan → model
  /// distances, whose optimum on a partial view is not the pose that best explains the depth
  /// image and the mask: cadfit-demo `--diagnose` finds the true model a few millimetres off
  /// scoring below a wrong model, and the true model at its true pose above it. Only with the
  /// view evidence, whose support term peaks at the surface: with `rescore` alone (depth
  /// consistency, 10 mm tolerance, a plateau) the search drifts (demo seed 1, scale-ICP:
  /// translation errors 3-6 -> 7-8 mm). Measured on cadfit-demo seeds 1-6 (--score evidence,
  /// 1 thread), scale-ICP, off -> 4: top-1 12/18 -> 15/18, median size error 1.23% -> 0.92%,
  /// gross misses 1 -> 3 (two of them the right mug within 1.2 mm whose handle is turned 31-42°,
  /// which the full rotation error counts; a cup found for it counts only its axis), +9% CPU;
  /// cadfit-demo turns it on with the view evidence (`--score-search`: every model for
  /// scale-ICP, 4 for CPD; scale-ICP 4 -> 15 on seeds 1-6: top-1 15/18 -> 17/18, gross misses
  /// 2 -> 1, median size error 0.82% -> 0.76%, +15% CPU; seeds 7-12: 12/18, 5 -> 4, 1.11%). Off by
  /// default all the same: on the lying can of YCB-Video 000002 (tests/pipeline_rgbd_real) it
  /// lifts the plastic cup, within 1-2% of the can before, past it (the can 0.637 at scale
  /// 1.016, ranked second).
  std::size_t score_search_models = 0;
  double score_search_step = 0.02;   ///< see `score_search_models` (relative)
  double score_search_angle = 0.06;  ///< see `score_search_models` (radians)
  int score_search_levels = 3;       ///< see `score_search_models`
  int score_search_sweeps = 4;       ///< sweeps over the moves per level at most
  /// Successive halving over the score-searched models (`score_search_models`; 0: off, the
  /// default and the same bits): every score-searched model first gets this many levels of the
  /// score search (the coarsest), and only those that then score within
  /// `score_search_prune_within` (relative) of the best of them go on with the other levels and
  /// the axis search (`axis_search_deg`); the others keep the fit of those first levels (the
  /// duel, `duel_models`, and the later stages see every model as before). In
  /// [0, `score_search_levels`).
  int score_search_prune_levels = 0;
  /// See `score_search_prune_levels`: a model goes on when its score is at least
  /// (1 − `score_search_prune_within`) × the best score-searched model's (in [0, 1]; 1: every
  /// model goes on, the same fits as off). cadfit-demo seeds 1-12 (1 thread), scale-ICP with
  /// every model searched and 1 level first, 0.6: every object's result as off, 17.5% fewer
  /// renders per detection (3210 -> 2647, seeds 1-4), 7.6% less CPU of the fits; 0.5 loses seed
  /// 8's true mug_12 (0.47 of the best after the first level, the best after the search).
  double score_search_prune_within = 0.6;
  /// Fine search (with `evidence`; 0: off): after the last stage (the leader starts), the
  /// `fine_search_models` models that score highest go on with the score search at
  /// `fine_search_levels` finer levels: the steps of `score_search_step` and
  /// `score_search_angle` halved `score_search_levels` times and on (`score_search_sweeps`
  /// sweeps per level at most), each move kept when it raises the score. The evidence peaks
  /// sharply at the true pose (a millimetre each way costs several per cent of the score) on a
  /// ridge that mixes translation and scale: at the score search's last step (0.5% of the
  /// scan's diagonal, 1.1 mm for a mug) no move along one axis climbs it, while the straight
  /// path to the truth rises all the way. cadfit-demo seed 8, object 0, scale-ICP: the true
  /// mug_14 stops 4.8 mm off at ×1.009, scoring 0.619 below mug_08's 0.683 (the truth 0.753);
  /// two finer levels take it to 0.738 (2.1 mm), mug_08 to 0.697. Only the leading models, for
  /// the cost (every level a few dozen pose scores a model). Measured on cadfit-demo seeds 1-12
  /// (scale-ICP, 1 thread), 0 -> 2: top-1 17/18 -> 18/18 and 16/18 -> 16/18 (seeds 1-6 | 7-12),
  /// median size error 0.71% -> 0.52% and 0.42% -> 0.30%, gross misses 1 -> 2 (a hidden handle
  /// found on the right model, flagged `turn_ambiguous`) and 1; +4.8% view evidence calls.
  /// Off by default (the same bits); cadfit-demo runs 2 for scale-ICP (`--fine-search`).
  std::size_t fine_search_models = 0;
  int fine_search_levels = 2;  ///< see `fine_search_models` (levels finer than the score search's)
  /// Leader starts (scale-estimating solvers, with `evidence`; 0: off): after the score search
  /// and the duel, the final poses (T_camera_model) of the `leader_starts` models that score
  /// highest start every other model: each pose as it is and rescaled so that the model's height
  /// (the z extent of its samples, the up axis of the class convention, base at the origin)
  /// matches the leader's, both solved by scan → model scale-ICP (`polish_iterations` rounds,
  /// the model's scale window). The better pose replaces the model's fit when it scores higher;
  /// when it then scores within `leader_search_within` (relative) of the best leader, it goes
  /// through the score search (`score_search_models` > 0) and the duel (`duel_models` > 0) as
  /// the leading models did. The
  /// first pass (and the first-pass cross starts, `cross_starts`) gives every model the same
  /// 24 rotations; where all of the true model's starts end in a wrong basin (upside down, or a
  /// handle on the wrong side) while a similar model found the object, the later stages never
  /// see it: cadfit-demo `--diagnose` on seeds 1-6 finds every top-1 miss to be the search's
  /// (the true model at its true pose outscores the chosen fit), and CPD's true bottle of seed
  /// 4 (objects 0 and 2) upside down 219-254 mm off at a score of 0.15 while the chosen model,
  /// upright and 4-5 mm off, scores 0.61-0.67. The leaders are the fits after the last stage,
  /// so the pose handed on is the most refined one.
  std::size_t leader_starts = 0;
  double leader_search_within = 0.1;  ///< see `leader_starts` (relative, in [0, 1])
  /// With `leader_starts`: a leader-started model within `leader_search_within` of the best
  /// also goes through the scale search (`scale_search_starts` > 0; from its new pose only)
  /// before the score search. The leader's size is the wrong model's: a height 12% off is
  /// beyond what the score search's 2% steps climb.
  bool leader_scale_search = false;
  /// With `leader_starts`: a leader-started model whose new fit scores below the window
  /// (`leader_search_within`) first goes through this many levels of the score search (0: off,
  /// the default; the steps of `score_search_step` and `score_search_angle`, halved per level),
  /// and the window test is made after it. A leader's pose given to a model of another size can
  /// leave it a few millimetres off, where the view evidence (its visibility above all) is a
  /// fraction of what the model scores at the pose it is near: cadfit-demo seed 2 with CPD, the
  /// true mug_04 leader-started 7 mm off at ×1.039 scores 0.081 (visibility 0.22), its true pose
  /// 0.384, so the window never lets it into the score search. Measured on cadfit-demo seeds
  /// 1-12 (1 thread), 0 -> 1: CPD seeds 1-6 top-1 15/18 -> 17/18, median size error 0.76% ->
  /// 0.62%, gross misses 1 -> 2 (seed 1's true mug_04 is found with its handle hidden behind
  /// the body, 90° off, inside the flagged turn range); seeds 7-12 and scale-ICP unchanged;
  /// about +1% CPU. Off (library and cadfit-demo) for that gross miss.
  int leader_presearch_levels = 0;
  /// Models finished (0: all): after every model's starts are solved and scored, only the
  /// `finish_models` models whose best start scores highest go through the refinement stages
  /// (`refine_starts`, `polish_starts`, the scale search, `settle_iterations`); the others keep
  /// their best start's fit (status as the solver left it). Those stages cost as much as the
  /// starts under `MultiStartOptions::halving` and change the ranking mostly among the models
  /// that already lead (successive halving over models, as `RetrievalOptions::race`). Off by
  /// default: cadfit-demo seeds 1-2 with 4 (scale-ICP 6.1 -> 4.4 s CPU per detection) lose
  /// top-1 2/6 -> 1/6 for each method and CPD's gross misses go 2 -> 5; with
  /// `MultiStartOptions::halving` as well, seeds 1-6: scale-ICP 1.9 s CPU per detection but
  /// top-1 11/18 -> 7/18 and gross misses 4 -> 8, CPD 1/12.
  std::size_t finish_models = 0;
  /// Duel (with `duel` set; 0: off): after the score search, the fits of the `duel_models`
  /// models that score highest meet their rivals: the pose turned about the model's z axis (the
  /// up axis of the class convention, through its origin) by k·360°/`duel_turns`,
  /// k = 1..`duel_turns`−1, and with `duel_flip` the pose upside down (180° about the model's x
  /// axis through its samples' centre) at every turn k = 0..`duel_turns`−1, then turns of
  /// ±1/2 and ±1/4 of the step about the best of those (or the fit). Each rival is compared
  /// with the fit by `duel` on the pixels where their renders differ (`view_duel`). Turned
  /// poses meet the fit as they are (a turn about the axis leaves a body of revolution in
  /// place, so the differing pixels are the handle's); flipped ones are re-settled by
  /// `duel_iterations` rounds of scale-ICP (scan → model, the scale free in the model's window:
  /// an upside-down fit's scale is off too) and meet the fit re-settled the same way. Of the
  /// rivals whose `ViewDuel::preference` exceeds `duel_margin` and whose cost is lower by at
  /// least `duel_min_pixels`, the one with the largest gain (cost_a − cost_b, pixels) replaces
  /// the fit (when it keeps `duel_min_score_share` of the fit's score); a flipped winner goes
  /// through the scale search again; its score is recomputed as every stage's (`rescore`,
  /// `evidence`) and, for a model of the score search, the score search runs again from it. The
  /// score sums over the whole mask: a handle or a bottle's cap and neck is a few per cent of the
  /// pixels, and fit noise on the body hides it; on the pixels where the two poses differ it
  /// decides. Measured on cadfit-demo seeds 1-6 (1 thread), off -> 4: CPD gross misses (> 10° or >
  /// 10 mm) 4 -> 1 (seed 2's mug_04 and seed 4's bottle_08 no longer upside down, seed 6's mug_08
  /// handle 27° -> right; seed 5's mug_02 stays 16° off: its handle is hidden behind the body, a
  /// 30° turn changes 4 pixels), top-1 14/18 -> 13/18 (seed 4's bottle_08, upright now, loses to
  /// bottle_05 9.6 mm off), median size error 0.87% either way; scale-ICP the same objects (15/18,
  /// 2 gross, 0.82%); +5% CPU over both methods. Off by default: on the lying can of YCB-Video
  /// 000002 with CPD (tests/pipeline_rgbd_real_cpd) the duel turns the plastic cup to a pose that
  /// outscores the can (0.622 vs 0.583, the can's own fit unchanged at scale 1.026); scale-ICP's
  /// real frames are unchanged (0.982, 1.021, 0.929). cadfit-demo turns it on (`--duel`, default
  /// 4), cadfit-rgbd offers `--duel`.
  std::size_t duel_models = 0;
  int duel_turns = 12;         ///< see `duel_models` (1: no turns)
  bool duel_flip = true;       ///< see `duel_models`
  int duel_iterations = 30;    ///< see `duel_models`
  double duel_margin = 0.1;    ///< see `duel_models` (a preference, in [0, 1))
  double duel_min_pixels = 5;  ///< see `duel_models` (pixels of cost)
  /// A rival that wins the duel replaces the fit only when its score (recomputed at its pose, a
  /// flipped one's after its scale search) is at least this share of the fit's (in [0, 1]; 0,
  /// the default: always). The duel decides on the pixels where the two renders differ, which
  /// for a turned handle are a few per cent of the mask, so the winner's score stays near the
  /// fit's; a flipped rival meets the fit re-settled by scale-ICP, and where that re-settled
  /// incumbent slid off, an upside-down rival wins against it and replaces a fit that explained
  /// the frame far better: cadfit-demo seed 8 with CPD, the true mug_12 at 0.541 (its true pose
  /// 0.546) turned upside down by the duel (the winner at 0.000, 0.254 after the score search),
  /// 99 mm off, and mug_02 chosen. Off: with 0.8 that mug
  /// is found (0.5 mm), but seed 12's cup_11, upside down, is no longer flipped away (its
  /// flipped winner scored 0.014), and cup_05 is lost with both methods.
  double duel_min_score_share = 0.0;
  /// Flipped rivals meet the fit re-settled by scale-ICP (`duel_models`); with this set, when
  /// that re-settled twin scores lower than the fit (`pose_score`), they meet the fit as it is
  /// instead: a re-settle that slid off is no stand-in for the fit, and an upside-down rival
  /// beats it while it would not beat the fit (cadfit-demo seed 8 with CPD: the true mug_12 at
  /// 0.541 turned upside down, 99 mm off, and mug_02 chosen). Costs one pose score per duel.
  /// Measured on cadfit-demo seeds 1-12 (1 thread) with `leader_presearch_levels` 1, off -> on:
  /// scale-ICP unchanged; CPD seeds 1-6 unchanged (17/18), seeds 7-12 top-1 15/18 -> 16/18,
  /// median size error 0.51% -> 0.43% (seed 8's mug_12 found, 0.5 mm). Off by default (the
  /// same bits); cadfit-demo turns it on (`--duel-keep-unsettled`).
  bool duel_keep_unsettled = false;
  /// With the duel (`duel_models`; 0: off): the `duel_search_turns` turned rivals (as they are,
  /// not flipped) with the largest gain on the differing pixels (`ViewDuel::cost_a − cost_b`,
  /// won or not) each go through the score search (`score_search_levels`, with `evidence`)
  /// from the turned pose, after the duel, and the best replaces the fit when it scores higher
  /// and, when turned from the fit by half the duel's step or more, wins the duel
  /// (`duel_margin`, `duel_min_pixels`) against itself turned back to the fit's turn (a turn
  /// the view cannot tell, a handle hidden, is no evidence: seed 11's
  /// object 2, mug_08 hidden-handled, would go from 1.5° to 29.7° on a higher score).
  /// A turn about the axis leaves the body in place only where the body is already right: a
  /// fit whose handle is turned off the view has its body pulled off with it, and the turned
  /// pose as it is wins nothing (cadfit-demo seed 11, object 0, scale-ICP: the true mug_04 at
  /// 0.377, 7.3 mm off with its handle 80° off, below cup_09 at 0.387; the truth scores 0.511).
  /// Off by default (the same bits).
  int duel_search_turns = 0;
  /// Axis search of the score-searched models (`score_search_models`, with `evidence`; 0: off):
  /// after its score search, a fit whose z axis (the class convention's up) lies more than
  /// `axis_search_deg` degrees from the object cloud's axis of revolution (the nearer of its
  /// two signs; `detail::revolution_axis`, as for the axis starts of `axis_turns`) is tried
  /// tilted onto that axis by the smallest rotation about its samples' centre (its turn about
  /// the axis kept), then moved by the scale search (`scale_search_steps` fixed-scale ICPs
  /// about its scale) and the score search; that pose replaces the fit when it scores higher.
  /// A first pass whose every start ends tilted leaves the score search a tilt it does not
  /// climb out of: cadfit-demo seed 11, object 0, CPD: the true mug_04's best start 71° from
  /// upright, 18° after the scale search, 10.6° and 13.8 mm off after the score search (0.343,
  /// below mug_06 at 0.385; the truth scores 0.486); tilted onto the axis (17° away) and
  /// searched, 0.401 (3° and 1.2 mm off after the duel, 0.449, chosen). Range [0, 90]; off by
  /// default (the same bits); a threshold below the axis estimate's error (a few degrees on
  /// ~100 points) searches fits that are right (demo seed 11 with 10: the true mug_08 of
  /// object 1 lost to cup_01).
  double axis_search_deg = 0.0;
  /// Turn range (with `duel` set; off by default): after the ranking, the best model's fit is
  /// duelled (`duel`) against itself turned about the model's z axis at every
  /// `turn.step_deg` (`turn_range`), and the range of turns the frame cannot tell apart from it
  /// is reported (`ModelFit::turn_lo_deg` ...). A mug whose handle hides behind its body, or
  /// behind another object, renders the same pixels over a wide range of turns: a pose anywhere
  /// in it is a coin toss against the truth, which the range makes visible.
  /// With `turn_rescue`, a sampled turn that explains the frame clearly better than the fit
  /// (gain above `turn.noise_pixels` and `ViewDuel::preference` above `duel_margin`: a handle
  /// the view shows where the fit puts none; the duel's 30° turns can step over a handle seen
  /// edge-on, whose basin is ±5° wide) is refined by ±1/2 and ±1/4 of the step and replaces the
  /// fit when it also scores higher, and the range is found again about it. With `turn_centre`, an
  /// ambiguous range (not a full turn) moves the pose to its middle (scale and translation kept),
  /// the turn of least worst-case error under a uniform prior over the range. The score and the
  /// evidence are recomputed at a moved pose and the models ranked again; a new best model goes
  /// through the stage too (each model at most once).
  bool turn_range = false;
  bool turn_rescue = true;   ///< see `turn_range`
  bool turn_centre = false;  ///< see `turn_range`
  TurnRangeOptions turn{};   ///< see `turn_range`
  /// The duel of two poses of one model (`view_duel_scorer` makes one from the depth image and
  /// the detection mask): (model, incumbent T_camera_model, rival T_camera_model) → `ViewDuel`,
  /// its preference > 0 when the rival explains the frame better. Thread-safe as `evidence`.
  std::function<ViewDuel(const LibraryModel&, const Similarity3d&, const Similarity3d&)> duel{};
  /// `DetectionFit::ambiguous` when the relative margin of the best over the second model is
  /// below this.
  double ambiguity_margin = 0.03;
  /// Called after each model (on the calling thread): (models done, model count, that fit).
  std::function<void(std::size_t, std::size_t, const ModelFit&)> progress{};
  /// With `evidence` set, the scale-ICP starts of `scale_icp_starts` run for CPD (solvers other
  /// than scale-ICP) even when `scale_icp_starts` is off; false: only `scale_icp_starts` decides.
  /// CPD's own 24 starts can all end in one wrong turn of a body that is not round: on the
  /// YCB-Video mustard bottle of frame 000001 (4 bottles, view evidence) CPD alone ranks the YCB
  /// mesh 3rd at scale 0.66 (axis starts change nothing), with the scale-ICP starts 1st at 0.988
  /// (tests/pipeline_rgbd_real_cpd, now on the library defaults). With the view evidence scoring
  /// them, the extra starts help where depth consistency alone let them rank wrong poses first:
  /// cadfit-demo seeds 1-6, CPD, `--score evidence`, 1 thread, off -> on: top-1 5/18 -> 14/18,
  /// gross misses (> 10° or > 10 mm) 8 -> 4, median size error 11.9% -> 0.87%, CPU of the CPD
  /// fits 140 -> 162 s (+16%; consistency scoring, off -> on: 7/18 -> 9/18, 5 -> 4, 2.9% -> 3.7%).
  bool scale_icp_starts_with_evidence = true;
  /// Rounds (at most) of each scale-ICP start of `scale_icp_starts` /
  /// `scale_icp_starts_with_evidence` (CPD's companion starts); 0: `polish_iterations`, the
  /// default (same bits). At 40 those starts stop unconverged, and CPD's fit of a model is the
  /// one whose iterate happened to score highest: on YCB-Video 000002 (cadfit-rgbd, the lying
  /// soup can, 276 points) CPD's own 24 starts score at most 0.001 and the best companion start
  /// (0.512) has the can end for end (axis 180° from scale-ICP's, 2 cm along it); the later
  /// stages keep that flip (final 0.620 at x1.020, margin 0.0065 over the 12 oz glass). At 100
  /// rounds the starts converge (200 gives the same fit): best start 0.655, final 0.686 at
  /// x1.020, margin 0.102 (50: the glass first; 60: 0.683 at x1.030); cadfit-rgbd uses 100.
  /// Off in the library: cadfit-demo seeds 1-12 with CPD (1 thread), 0 -> 100 (and 60): seeds
  /// 1-6 17/18, 2 gross misses, 0.59% either way, seeds 7-12 17/18, 0.48% either way but gross
  /// misses 2 -> 3 (seed 12's cup_05 upside down, 175°).
  int scale_icp_start_iterations = 0;
  /// Models in parallel: with `multi_start.threads` ≠ 1 (0: the machine's count) and at least as
  /// many models as threads, `fit_detection` runs each stage for different models on different
  /// threads (each model's starts then on one thread) instead of one model at a time with its
  /// starts in parallel. The results are the same bits either way (every stage is per model; the
  /// cross starts and the score search read only the stage before). `rescore` and `evidence`
  /// are then called concurrently; set false for callables that are not thread-safe. Measured
  /// (BM_RgbdDetection, demo frame, 2 threads): starts in parallel left the scoring and every
  /// finishing stage on one thread.
  bool parallel_models = true;
};

namespace detail {
/// The scale-ICP of the polish and of `FitOptions::scale_icp_starts` (scan → model, untrimmed).
using ScaleIcp = Icp<ScaledPointToPoint, KdTreeMatcher, Trimmed, Serial, CellIndex<double>>;

/// Whether `Solver`, fitted over a library model (`library_solver`), is that scale-ICP: the
/// stages that add scale-ICP starts (`scale_icp_starts`, cross starts) skip it. Scale-ICP with
/// the scaled point-to-plane step (`ScaledPointToPlane`) counts as scale-ICP here: its starts
/// are scale-ICP's, solved with another metric.
template <class Solver>
inline constexpr bool fits_as_scale_icp =
    std::is_same_v<decltype(library_solver(std::declval<const Solver&>())), ScaleIcp> ||
    std::is_same_v<decltype(library_solver(std::declval<const Solver&>())),
                   Icp<ScaledPointToPlane, KdTreeMatcher, Trimmed, Serial, CellIndex<double>>>;

/// That scale-ICP with `iterations` rounds at most, tolerances 1e-5, scale inside `window`.
inline ScaleIcp polish_icp(int iterations, const std::optional<ScaleBounds>& window) {
  ScaleIcp icp;
  icp.rejector.overlap = 1.0;
  icp.options.max_iterations = iterations;
  icp.options.rotation_epsilon = icp.options.translation_epsilon = 1e-5;
  icp.options.scale_epsilon = 1e-5;
  if (window) icp.estimator.bounds = *window;
  return icp;
}

/// `n` columns of `x` evenly strided over its order (column ⌊(2k+1)·N / 2n⌋, k < n ≤ N): the
/// coarse subsample of `FitOptions::coarse_points`.
inline Eigen::Matrix3Xd strided_subsample(const Eigen::Matrix3Xd& x, std::size_t n) {
  const auto N = static_cast<std::size_t>(x.cols());
  n = std::min(n, N);
  Eigen::Matrix3Xd out(3, static_cast<Eigen::Index>(n));
  for (std::size_t k = 0; k < n; ++k)
    out.col(static_cast<Eigen::Index>(k)) =
        x.col(static_cast<Eigen::Index>((2 * k + 1) * N / (2 * n)));
  return out;
}

/// Gives `f` a candidate's pose (scan → model `T_model_scan`, its `inlier` rate, `score`, RMSE in
/// scan units and solver `status`); `stage` is the `ModelFit` flag of the stage that made it
/// (`refined`, `polished`, `scale_searched`, `settled`).
inline void adopt(ModelFit& f, double score, double inlier, const Similarity3d& T_model_scan,
                  double rmse, Status status, bool ModelFit::*stage) {
  f.score = score;
  f.inlier_rate = inlier;
  f.T_model_scan = T_model_scan;
  f.T_camera_model = T_model_scan.inverse();
  f.rmse = rmse;
  f.status = status;
  f.*stage = true;
}

/// `adopt` when the candidate scores higher than `f`: the one "keep the better pose" rule of
/// every `fit_detection` stage. Returns whether it did.
inline bool adopt_if_better(ModelFit& f, double score, double inlier,
                            const Similarity3d& T_model_scan, double rmse, Status status,
                            bool ModelFit::*stage) {
  if (!(score > f.score)) return false;
  adopt(f, score, inlier, T_model_scan, rmse, status, stage);
  return true;
}

/// The object cloud as every stage of `fit_detection` uses it: the points (camera frame), the
/// multi-start options with the score ε resolved, and the scan's size and centroid.
struct DetectionScan {
  Eigen::Matrix3Xd points;                     ///< the object cloud, camera frame
  MultiStartOptions multi_start;               ///< `FitOptions::multi_start`, ε > 0 resolved
  double diagonal = 0.0;                       ///< the scan's bounding-box diagonal (scan units)
  Eigen::Vector3d centroid;                    ///< the scan's centroid (camera frame)
  std::shared_ptr<const KdTree<double>> tree;  ///< built on first use, shared by every model
  /// A cell index over `tree` (built on first use): the visible refinement's scan searches.
  std::optional<CellIndex<double>> cells;
  /// The axis starts' rotations (scan → model; `FitOptions::axis_turns`), empty without them.
  std::vector<Eigen::Matrix3d> axis_rotations;
  /// The object cloud's axis of revolution (unit, camera frame, its sign arbitrary), with
  /// `FitOptions::axis_turns` or `FitOptions::axis_search_deg`; none when not estimated.
  std::optional<Eigen::Vector3d> axis;
  /// The scan's kd-tree (built at the first call).
  const KdTree<double>& kd_tree() {
    if (!tree) tree = std::make_shared<const KdTree<double>>(points);
    return *tree;
  }
  /// The scan's cell index (built at the first call, with the kd-tree).
  const CellIndex<double>& cell_index() {
    if (!cells) {
      (void)kd_tree();
      cells.emplace(tree);
    }
    return *cells;
  }
};

/// The axis of a surface of revolution seen in `points` (camera frame) with unit `normals`:
/// the direction c and moment c̄ of the line that the normal lines (p_i, n_i) meet best, in the
/// least-squares sense of Pottmann and Randrup ("Rotational and helical surface approximation
/// for reverse engineering", Computing 1998): a line meets the normal line of p_i when
/// (p_i × n_i)·c + n_i·c̄ = 0, so c minimises cᵀ(A − B C⁻¹ Bᵀ)c over |c| = 1 with
/// A = Σ u uᵀ, B = Σ u nᵀ, C = Σ n nᵀ, u = p × n (points centred and scaled to unit size).
/// The normals of a cylinder side and of a flat base both meet the axis; points whose normal
/// line misses it by most (a handle, table pixels) are trimmed: `rounds` re-solves on the
/// `keep` share of smallest residuals. Returns the unit direction (its sign arbitrary), or
/// nothing for fewer than 6 points.
inline std::optional<Eigen::Vector3d> revolution_axis(const Eigen::Matrix3Xd& points,
                                                      const Eigen::Matrix3Xd& normals,
                                                      double keep = 0.75, int rounds = 3) {
  const Eigen::Index n = points.cols();
  if (n < 6 || normals.cols() != n) return std::nullopt;
  const Eigen::Vector3d c0 = points.rowwise().mean();
  const double L = std::max(diagonal_of(points), std::numeric_limits<double>::min());
  std::vector<Eigen::Matrix<double, 6, 1>> lines(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) {
    const Eigen::Vector3d q = (points.col(i) - c0) / L, nn = normals.col(i);
    lines[static_cast<std::size_t>(i)] << q.cross(nn), nn;
  }
  std::vector<char> use(lines.size(), 1);
  Eigen::Vector3d c = Eigen::Vector3d::UnitZ();
  for (int r = 0; r <= rounds; ++r) {
    Eigen::Matrix<double, 6, 6> M = Eigen::Matrix<double, 6, 6>::Zero();
    for (std::size_t i = 0; i < lines.size(); ++i)
      if (use[i]) M.noalias() += lines[i] * lines[i].transpose();
    const Eigen::Matrix3d A = M.topLeftCorner<3, 3>(), B = M.topRightCorner<3, 3>();
    const Eigen::Matrix3d C =
        M.bottomRightCorner<3, 3>() +
        (1e-9 * M.bottomRightCorner<3, 3>().trace() + 1e-300) * Eigen::Matrix3d::Identity();
    const Eigen::Matrix3d Cinv_Bt = C.ldlt().solve(B.transpose());
    const Eigen::Matrix3d S = A - B * Cinv_Bt;
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(0.5 * (S + S.transpose()));
    c = eig.eigenvectors().col(0).normalized();
    if (r == rounds) break;
    const Eigen::Vector3d cbar = -Cinv_Bt * c;
    std::vector<double> res(lines.size());
    for (std::size_t i = 0; i < lines.size(); ++i)
      res[i] = std::abs(lines[i].head<3>().dot(c) + lines[i].tail<3>().dot(cbar));
    std::vector<double> sorted = res;
    const auto k = static_cast<std::ptrdiff_t>(std::clamp(keep, 0.1, 1.0) *
                                               static_cast<double>(sorted.size() - 1));
    std::nth_element(sorted.begin(), sorted.begin() + k, sorted.end());
    const double cut = sorted[static_cast<std::size_t>(k)];
    for (std::size_t i = 0; i < lines.size(); ++i) use[i] = res[i] <= cut;
  }
  if (!c.allFinite()) return std::nullopt;
  return c;
}

/// The rotations (scan → model) that put the model's z axis along ±`axis` (camera frame),
/// turned about it by k·360°/`turns`: 2·`turns` of them.
inline std::vector<Eigen::Matrix3d> axis_start_rotations(const Eigen::Vector3d& axis, int turns) {
  std::vector<Eigen::Matrix3d> out;
  if (turns <= 0) return out;
  const Eigen::Vector3d e3 = axis.normalized();
  const Eigen::Vector3d e1 = e3.unitOrthogonal(), e2 = e3.cross(e1);
  Eigen::Matrix3d Ra;  // camera → model: e1, e2, e3 onto x, y, z
  Ra.row(0) = e1.transpose();
  Ra.row(1) = e2.transpose();
  Ra.row(2) = e3.transpose();
  const Eigen::Matrix3d flip =
      Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).matrix();
  for (const bool flipped : {false, true})
    for (int k = 0; k < turns; ++k) {
      const double a = 2.0 * std::numbers::pi * k / turns;
      const Eigen::Matrix3d turn = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix();
      out.push_back(flipped ? Eigen::Matrix3d(flip * turn * Ra) : Eigen::Matrix3d(turn * Ra));
    }
  return out;
}

/// Whether the first pass also runs scale-ICP from CPD's initial guesses:
/// `FitOptions::scale_icp_starts`, or `scale_icp_starts_with_evidence` with `evidence` set.
[[nodiscard]] inline bool runs_scale_icp_starts(const FitOptions& options) {
  return options.scale_icp_starts ||
         (options.scale_icp_starts_with_evidence && static_cast<bool>(options.evidence));
}

/// Stage check: throws `Error(invalid_argument)` naming the first option out of range.
inline void check_fit_options(const FitOptions& options) {
  if (options.refine_starts < 0)
    throw Error(Status::invalid_argument, "fit_detection: refine_starts must be >= 0");
  if (options.evidence_starts < 0 ||
      (options.evidence_starts > 0 && options.evidence_starts < options.refine_starts))
    throw Error(Status::invalid_argument,
                "fit_detection: evidence_starts must be 0 or >= refine_starts");
  if (options.polish_starts < 0 || options.polish_iterations < 1)
    throw Error(Status::invalid_argument,
                "fit_detection: polish_starts must be >= 0 and polish_iterations >= 1");
  if (options.scale_search_starts < 0 || options.scale_search_steps < 0 ||
      options.scale_search_iterations < 1 ||
      !(options.scale_search_step > 0.0 &&
        options.scale_search_step < 0.5 / std::max(1, options.scale_search_steps)))
    throw Error(Status::invalid_argument,
                "fit_detection: scale search needs starts >= 0, steps >= 0, iterations >= 1 and "
                "0 < step < 0.5 / steps");
  if (options.scale_icp_start_iterations < 0)
    throw Error(Status::invalid_argument,
                "fit_detection: scale_icp_start_iterations must be >= 0 (0: polish_iterations)");
  if (options.coarse_iterations < 1 || options.fine_starts < 0)
    throw Error(Status::invalid_argument,
                "fit_detection: coarse_iterations must be >= 1 and fine_starts >= 0");
  if (options.settle_iterations < 0 || !(options.settle_tolerance >= 0.0))
    throw Error(Status::invalid_argument,
                "fit_detection: settle_iterations and settle_tolerance must be >= 0");
  if (!(options.settle_overlap > 0.0 && options.settle_overlap <= 1.0))
    throw Error(Status::invalid_argument, "fit_detection: settle_overlap must be in (0, 1]");
  if (!(options.ambiguity_margin >= 0.0))
    throw Error(Status::invalid_argument, "fit_detection: ambiguity_margin must be >= 0");
  if (!(options.score_search_step > 0.0 && options.score_search_step < 0.5) ||
      !(options.score_search_angle > 0.0 && options.score_search_angle < 1.0) ||
      options.score_search_levels < 1 || options.score_search_sweeps < 1)
    throw Error(Status::invalid_argument,
                "fit_detection: score search needs 0 < step < 0.5, 0 < angle < 1, levels >= 1 "
                "and sweeps >= 1");
  if (options.score_search_prune_levels < 0 ||
      options.score_search_prune_levels >= options.score_search_levels)
    throw Error(Status::invalid_argument,
                "fit_detection: score_search_prune_levels must be in [0, score_search_levels)");
  if (!(options.score_search_prune_within >= 0.0 && options.score_search_prune_within <= 1.0))
    throw Error(Status::invalid_argument,
                "fit_detection: score_search_prune_within must be in [0, 1]");
  if (options.duel_turns < 1 || options.duel_iterations < 1 ||
      !(options.duel_min_score_share >= 0.0 && options.duel_min_score_share <= 1.0) ||
      !(options.duel_margin >= 0.0 && options.duel_margin < 1.0) ||
      !(options.duel_min_pixels >= 0.0))
    throw Error(Status::invalid_argument,
                "fit_detection: the duel needs duel_turns >= 1, duel_iterations >= 1, "
                "0 <= duel_min_score_share <= 1, 0 <= duel_margin < 1 and duel_min_pixels >= 0");
  check_turn_range_options(options.turn, "fit_detection");
  if (!(options.leader_search_within >= 0.0 && options.leader_search_within <= 1.0))
    throw Error(Status::invalid_argument, "fit_detection: leader_search_within must be in [0, 1]");
  if (options.leader_presearch_levels < 0)
    throw Error(Status::invalid_argument, "fit_detection: leader_presearch_levels must be >= 0");
  if (options.fine_search_levels < 1 || options.fine_search_levels > 8)
    throw Error(Status::invalid_argument, "fit_detection: fine_search_levels must be in [1, 8]");
  if (options.duel_search_turns < 0 || options.duel_search_turns > 16)
    throw Error(Status::invalid_argument, "fit_detection: duel_search_turns must be in [0, 16]");
  if (!(options.axis_search_deg >= 0.0 && options.axis_search_deg <= 90.0))
    throw Error(Status::invalid_argument, "fit_detection: axis_search_deg must be in [0, 90]");
  if (options.multi_start.merging) {
    check_merging(*options.multi_start.merging, "fit_detection");
    if (options.multi_start.halving || options.multi_start.stop_at_score)
      throw Error(Status::invalid_argument,
                  "fit_detection: merging does not combine with halving or stop_at_score");
  }
  if (!(options.merge_turns_revolution >= 0.0 && options.merge_turns_revolution <= 100.0))
    throw Error(Status::invalid_argument,
                "fit_detection: merge_turns_revolution must be in [0, 100]");
  if (!(options.revolution_starts >= 0.0 && options.revolution_starts <= 100.0))
    throw Error(Status::invalid_argument, "fit_detection: revolution_starts must be in [0, 100]");
  if (!options.multi_start.copies.empty())
    throw Error(Status::invalid_argument,
                "fit_detection: multi_start.copies must be empty (revolution_starts makes them)");
  if (options.cross_starts < 0 || options.turn_starts < 0 || options.axis_turns < 0 ||
      options.flip_starts < 0 || options.flip_turns < 1)
    throw Error(
        Status::invalid_argument,
        "fit_detection: cross_starts, turn_starts, flip_starts and axis_turns must be >= 0, "
        "flip_turns >= 1");
}

/// Stage check and set-up: the cloud checked (≥ 3 finite points) and converted, the automatic ε
/// resolved (`FitOptions::auto_epsilon_factor` × point spacing). Throws `Error` as
/// `fit_detection` documents.
template <PointCloud Scan>
[[nodiscard]] DetectionScan detection_scan(const Scan& cloud, const FitOptions& options) {
  require_valid_cloud(cloud, "fit_detection: object cloud");
  if (point_count(cloud) < 3)
    throw Error(Status::too_few_points, "fit_detection: the object cloud has fewer than 3 points");
  DetectionScan d;
  d.points = to_matrix<double>(cloud);
  d.multi_start = options.multi_start;
  if (!(d.multi_start.score_epsilon > 0.0))
    d.multi_start.score_epsilon = options.auto_epsilon_factor * scan_spacing(d.points);
  if (!(d.multi_start.score_epsilon > 0.0))
    throw Error(Status::degenerate_input, "fit_detection: the object cloud has zero point spacing");
  d.diagonal = diagonal_of(d.points);
  check_fit_options(options);
  d.centroid = d.points.rowwise().mean();
  if ((options.axis_turns > 0 || options.axis_search_deg > 0.0) && d.points.cols() >= 6) {
    NormalOptions no;
    no.k = 12;
    no.viewpoint = Eigen::Vector3d::Zero();
    const Eigen::Matrix3Xd normals = estimate_normals(d.kd_tree(), no);
    d.axis = revolution_axis(d.points, normals);
    if (d.axis && options.axis_turns > 0)
      d.axis_rotations = axis_start_rotations(*d.axis, options.axis_turns);
  }
  return d;
}

/// The score of `model` at `T_camera_model` whose scan inlier rate is `inlier`: the inlier rate,
/// or what `FitOptions::rescore` makes of it, times `FitOptions::evidence`'s score when set.
inline double pose_score(const FitOptions& options, const LibraryModel& model,
                         const Similarity3d& T_camera_model, double inlier) {
  // The evidence first: `view_evidence_scorer` leaves its rendering of the pose to a
  // `depth_consistency_scorer` rescore on this thread (one rendering for both).
  const double evidence = options.evidence ? options.evidence(model, T_camera_model).score : 1.0;
  const double base = options.rescore ? options.rescore(model, T_camera_model, inlier) : inlier;
  return options.evidence ? base * evidence : base;
}

/// The scan inlier rate of scan → model `T_model_scan` at the scan's ε.
inline double scan_inlier(const DetectionScan& d, const LibraryModel& model,
                          const Similarity3d& T_model_scan) {
  return source_inlier_rate(d.points, *model.cell_index(), T_model_scan,
                            d.multi_start.score_epsilon);
}

/// Indices 0..n−1 by `key(i)`, largest first; equal keys keep index order.
template <class Key>
[[nodiscard]] std::vector<std::size_t> descending_order(std::size_t n, Key key) {
  std::vector<std::size_t> by(n);
  for (std::size_t i = 0; i < n; ++i) by[i] = i;
  std::stable_sort(by.begin(), by.end(),
                   [&](std::size_t a, std::size_t b) { return key(a) > key(b); });
  return by;
}

/// Whether a solve gave a usable pose (converged or stopped at its limit).
inline bool usable(const Result& r) {
  return r.status == Status::ok || r.status == Status::not_converged;
}
/// Whether a start's solve gave a usable pose.
inline bool usable(const Start& st) {
  return usable(st.result);
}

/// One model's first pass: every start solved and scored, kept for the refinement stages.
struct ModelStarts {
  MultiStartResult fits;              ///< every start (`Start::score`: its scan inlier rate)
  std::vector<double> scores;         ///< each start's `pose_score`
  std::vector<std::size_t> order;     ///< starts by score, best first
  std::optional<ScaleBounds> window;  ///< the scan → model scale window (none: solver's own)
  ModelFit fit;                       ///< the best start's fit
  /// Recomputes `order` from `scores`.
  void rank() {
    order = descending_order(scores.size(), [&](std::size_t k) { return scores[k]; });
  }
};

/// The starts of `m` whose score is deferred (NaN, `FitOptions::evidence_starts`) scored: the
/// `evidence_starts` best by scan inlier rate (ties in start order) get their `pose_score`, the
/// others 0 (the view evidence's lower bound), so they rank after every scored start.
inline void score_best_starts(const LibraryModel& model, const FitOptions& options,
                              ModelStarts& m) {
  std::vector<std::size_t> pending;
  for (std::size_t k = 0; k < m.scores.size(); ++k)
    if (std::isnan(m.scores[k])) pending.push_back(k);
  if (pending.empty()) return;
  const std::vector<std::size_t> by = descending_order(
      pending.size(), [&](std::size_t r) { return m.fits.starts[pending[r]].score; });
  const std::size_t n =
      std::min<std::size_t>(static_cast<std::size_t>(options.evidence_starts), by.size());
  for (std::size_t r = 0; r < by.size(); ++r) {
    const std::size_t k = pending[by[r]];
    const Start& st = m.fits.starts[k];
    m.scores[k] = r < n ? pose_score(options, model, st.result.transform.inverse(), st.score) : 0.0;
  }
}

/// The starts of `use` from `mo`'s initial guesses (or rotations), appended to `m`: coarse to
/// fine when the scan is large enough and the solver has an iteration limit (every start on a
/// strided `coarse_points` subsample for `coarse_iterations`, scored, the `fine_starts` best
/// solved on from there on all points), else every start on all points.
template <class Use, class Target>
void run_starts(const DetectionScan& d, const LibraryModel& model, const FitOptions& options,
                const Use& use, const Target& target, const MultiStartOptions& mo, ModelStarts& m) {
  const Eigen::Matrix3Xd& scan = d.points;
  const bool defer = options.evidence_starts > 0 && static_cast<bool>(options.evidence);
  const auto add = [&](const Start& st, double inlier) {
    // Deferred (`FitOptions::evidence_starts`): scored by `score_best_starts` once all are in.
    m.scores.push_back(defer ? std::numeric_limits<double>::quiet_NaN()
                             : pose_score(options, model, st.result.transform.inverse(), inlier));
    m.fits.starts.push_back(st);
    m.fits.starts.back().score = inlier;
  };
  bool coarse = options.coarse_points >= 3 && options.fine_starts > 0 &&
                static_cast<std::size_t>(scan.cols()) > 2 * options.coarse_points;
  if constexpr (!requires(Use u) { u.options.max_iterations; }) coarse = false;
  if (!coarse) {
    for (const Start& st : multi_start(use, scan, target, *model.cell_index(), mo).starts)
      add(st, st.score);
    score_best_starts(model, options, m);
    return;
  }
  if constexpr (requires(Use u) { u.options.max_iterations; }) {
    Use quick = use;
    quick.options.max_iterations =
        std::min(quick.options.max_iterations, options.coarse_iterations);
    const Eigen::Matrix3Xd sub = strided_subsample(scan, options.coarse_points);
    std::vector<Start> rough = multi_start(quick, sub, target, *model.cell_index(), mo).starts;
    std::vector<double> rough_scores(rough.size()), rough_inliers(rough.size());
    for (std::size_t k = 0; k < rough.size(); ++k) {
      rough_inliers[k] = source_inlier_rate(scan, *model.cell_index(), rough[k].result.transform,
                                            mo.score_epsilon);
      rough_scores[k] =
          pose_score(options, model, rough[k].result.transform.inverse(), rough_inliers[k]);
    }
    const std::vector<std::size_t> by =
        descending_order(rough.size(), [&](std::size_t k) { return rough_scores[k]; });
    const std::size_t nf =
        std::min<std::size_t>(static_cast<std::size_t>(options.fine_starts), by.size());
    MultiStartOptions fine = mo;
    fine.initial_guesses.clear();
    fine.copies.clear();
    for (std::size_t r = 0; r < nf; ++r)
      fine.initial_guesses.push_back(rough[by[r]].result.transform);
    for (Start& st : multi_start(use, scan, target, *model.cell_index(), fine).starts) {
      const Start& from = rough[by[st.rotation_index]];
      st.rotation_index = from.rotation_index;
      st.initial = from.initial;
      add(st, st.score);
    }
    for (std::size_t r = nf; r < by.size(); ++r) {
      m.fits.starts.push_back(std::move(rough[by[r]]));
      m.fits.starts.back().score = rough_inliers[by[r]];
      m.scores.push_back(rough_scores[by[r]]);
    }
    score_best_starts(model, options, m);
  }
}

/// The fit of `m`'s best start (by score) into `m.fit`; `cross` marks it as a cross start's.
inline void fit_from_best_start(const LibraryModel& model, std::size_t i, bool cross,
                                ModelStarts& m) {
  const Start& best = m.fits.starts[m.order.front()];
  ModelFit& f = m.fit;
  f.model_index = i;
  f.model = model.name;
  f.score = m.scores[m.order.front()];
  f.inlier_rate = best.score;
  f.T_model_scan = best.result.transform;
  f.T_camera_model = f.T_model_scan.inverse();
  f.rmse = best.result.rmse / f.T_model_scan.scale;
  f.status = best.result.status;
  f.cross_started = cross;
}

/// Whether `model` is a body of revolution about `axis` (a unit vector of the model frame,
/// through its origin) up to `tolerance` × its sampling spacing: every sample turned by 45°, 90°
/// and 180° about the axis lies within that distance of a sample (the model's cell index). A
/// model without a spacing (0) is not. About the model's z axis the measure is the model's own,
/// kept from the first ask (`LibraryModel::is_revolution_about_z`: the same test, the same
/// answer).
[[nodiscard]] inline bool is_revolution(const LibraryModel& model, const Eigen::Vector3d& axis,
                                        double tolerance) {
  if (axis.normalized() == Eigen::Vector3d::UnitZ()) return model.is_revolution_about_z(tolerance);
  const double bound = tolerance * model.spacing;
  if (!(bound > 0.0) || model.samples.points.cols() == 0) return false;
  const CellIndex<double>& cells = *model.cell_index();
  const double bound_squared = bound * bound;
  for (const double deg : {45.0, 90.0, 180.0}) {
    const Eigen::Matrix3d R =
        Eigen::AngleAxisd(deg * std::numbers::pi / 180.0, axis.normalized()).matrix();
    for (Eigen::Index k = 0; k < model.samples.points.cols(); ++k)
      if (cells.nearest(R * model.samples.points.col(k)).squared_distance > bound_squared)
        return false;
  }
  return true;
}

/// The starts of `rotations` (applied to the centred scan, T_model_scan's rotations) that a
/// turn about the model's z axis makes the same for a body of revolution about it
/// (`FitOptions::revolution_starts`): start j is a copy of the first start i whose model axis in
/// the scan frame is its own (R_iᵀz · R_jᵀz ≥ 1 − 1e-9), turned by Q = R_j·R_iᵀ.
[[nodiscard]] inline std::vector<std::optional<StartCopy>> revolution_copies(
    const std::vector<Eigen::Matrix3d>& rotations) {
  std::vector<std::optional<StartCopy>> out(rotations.size());
  std::vector<std::size_t> firsts;  // the starts solved so far
  for (std::size_t j = 0; j < rotations.size(); ++j) {
    const Eigen::Vector3d axis_j = rotations[j].transpose() * Eigen::Vector3d::UnitZ();
    for (const std::size_t i : firsts)
      if ((rotations[i].transpose() * Eigen::Vector3d::UnitZ()).dot(axis_j) >= 1.0 - 1e-9) {
        out[j] = StartCopy{i, rotations[j] * rotations[i].transpose()};
        break;
      }
    if (!out[j]) firsts.push_back(j);
  }
  return out;
}

/// Stage first pass: model `i`'s starts with `solver` (its scale bounded to the model's scale
/// window, see `FitOptions::use_scale_window`), and for solvers other than scale-ICP with
/// `FitOptions::scale_icp_starts` (or the view evidence and
/// `FitOptions::scale_icp_starts_with_evidence`: `runs_scale_icp_starts`) scale-ICP's from the
/// same initial guesses; ranked by score, the best one as the model's fit.
template <Registration Solver>
[[nodiscard]] ModelStarts first_pass(const DetectionScan& d, const ModelLibrary& library,
                                     std::size_t i, const Solver& solver,
                                     const FitOptions& options) {
  const LibraryModel& model = library[i];
  ModelStarts m;
  MultiStartOptions msi = d.multi_start;
  if (options.merge_turns_revolution > 0.0 && msi.merging && msi.merging->turn_axis &&
      !is_revolution(model, *msi.merging->turn_axis, options.merge_turns_revolution))
    msi.merging->turn_axis.reset();
  if (msi.initial_guesses.empty())
    msi.rotations.insert(msi.rotations.end(), d.axis_rotations.begin(), d.axis_rotations.end());
  std::vector<std::optional<StartCopy>> classes;  // `FitOptions::revolution_starts`
  if (options.revolution_starts > 0.0 && msi.initial_guesses.empty() &&
      model.is_revolution_about_z(options.revolution_starts))
    classes = revolution_copies(msi.rotations);
  msi.copies = classes;
  Solver s = solver;
  if (Solver::estimates_scale && options.use_scale_window && d.diagonal > 0.0) {
    const double rho = diagonal_of(model.samples.points) / d.diagonal;
    const double lo = options.scale_window_lo * rho, hi = options.scale_window_hi * rho;
    s = with_scale_bounds(solver, ScaleBounds{lo, hi});
    msi.scale_guess_bounds = {lo, hi};
    m.window = ScaleBounds{lo, hi};
  }
  const auto ls = library_solver(s);  // over the model's cell index
  run_starts(d, model, options, ls, prepare_library_model(ls, model), msi, m);
  if constexpr (Solver::estimates_scale && !fits_as_scale_icp<Solver>) {
    if (runs_scale_icp_starts(options) && !m.fits.starts.empty()) {
      const int rounds = options.scale_icp_start_iterations > 0 ? options.scale_icp_start_iterations
                                                                : options.polish_iterations;
      const ScaleIcp icp = polish_icp(rounds, m.window);
      MultiStartOptions mss = msi;
      mss.initial_guesses.clear();
      mss.copies.clear();
      for (const Start& st : m.fits.starts) mss.initial_guesses.push_back(st.initial);
      if (!classes.empty() && options.revolution_scale_icp_starts) {        // the same classes
        std::vector<std::size_t> at(classes.size(), m.fits.starts.size());  // by rotation
        for (std::size_t k = 0; k < m.fits.starts.size(); ++k)
          at[m.fits.starts[k].rotation_index] = k;
        mss.copies.resize(m.fits.starts.size());
        for (std::size_t k = 0; k < m.fits.starts.size(); ++k)
          if (const auto& c = classes[m.fits.starts[k].rotation_index];
              c && at[c->of] < m.fits.starts.size())
            mss.copies[k] = StartCopy{at[c->of], c->turn};
      }
      // Only the solver's own starts are pruned (`StartMerging::prune_after`): a scale-ICP start
      // that lags part-way still wins at times (demo seed 7's bottle_07).
      if (mss.merging) mss.merging->prune_after = 0;
      run_starts(d, model, options, icp, icp.prepare(model.cell_index()), mss, m);
    }
  }
  m.rank();
  fit_from_best_start(model, i, false, m);
  return m;
}

/// The models by their fit's score, best first (ties in library order).
[[nodiscard]] inline std::vector<std::size_t> models_by_score(
    const std::vector<ModelStarts>& models) {
  return descending_order(models.size(), [&](std::size_t i) { return models[i].fit.score; });
}

/// Leading models of a stage that starts the other models from them (the cross starts, the
/// leader starts): the current poses (T_camera_model) of the models that score highest and
/// their indices, copied so that every model can then move without changing them.
struct CrossLeaders {
  std::vector<Similarity3d> poses;  ///< T_camera_model of each leader, best first
  std::vector<std::size_t> index;   ///< the leaders' model indices
};

/// The `count` models of `models` that score highest (fewer when there are fewer), best first.
[[nodiscard]] inline CrossLeaders top_models(const std::vector<ModelStarts>& models,
                                             std::size_t count) {
  CrossLeaders out;
  const std::vector<std::size_t> by = models_by_score(models);
  for (std::size_t r = 0; r < std::min(count, by.size()); ++r) {
    out.poses.push_back(models[by[r]].fit.T_camera_model);
    out.index.push_back(by[r]);
  }
  return out;
}

/// The leaders of `cross_starts_model`: the `FitOptions::cross_starts` + 1 best models, chosen
/// from the first pass only (so the result does not depend on the order in which the models
/// are finished).
[[nodiscard]] inline CrossLeaders cross_start_leaders(const std::vector<ModelStarts>& models,
                                                      const FitOptions& options) {
  return top_models(models, static_cast<std::size_t>(std::max(options.cross_starts, 0)) + 1);
}

/// Stage cross starts of model `i` (`FitOptions::cross_starts`, `FitOptions::turn_starts`;
/// scale-estimating solvers): started from the `leaders`' poses (the first pass's best models)
/// other than its own and from its own best pose turned about its z axis, each solved by
/// scale-ICP and ranked with its starts. The leaders come from the first pass only, so the
/// result does not depend on the order of the models. Writes only `m`.
inline void cross_starts_model(const DetectionScan& d, const LibraryModel& model, std::size_t i,
                               const FitOptions& options, const CrossLeaders& leaders,
                               ModelStarts& m) {
  std::vector<Similarity3d> seeds;  // T_camera_model
  for (std::size_t r = 0, used = 0;
       r < leaders.poses.size() && used < static_cast<std::size_t>(options.cross_starts); ++r)
    if (leaders.index[r] != i) {
      seeds.push_back(leaders.poses[r]);
      ++used;
    }
  const Similarity3d own = m.fit.T_camera_model;
  for (int k = 1; k < options.turn_starts; ++k) {
    const double a = 2.0 * std::numbers::pi * k / options.turn_starts;
    Similarity3d turned = own;
    turned.rotation = own.rotation * Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix();
    seeds.push_back(turned);
  }
  if (seeds.empty()) return;
  const ScaleIcp icp = polish_icp(options.polish_iterations, m.window);
  const ScaleIcp::Target target = icp.prepare(model.cell_index());
  const std::size_t before = m.fits.starts.size();
  for (std::size_t q = 0; q < seeds.size(); ++q) {
    Similarity3d T_model_scan = seeds[q].inverse();
    if (m.window) T_model_scan.scale = std::clamp(T_model_scan.scale, m.window->lo, m.window->hi);
    Start st;
    st.rotation_index = before + q;
    st.initial = T_model_scan;
    st.result = icp.solve(d.points, target, T_model_scan);
    if (!usable(st.result)) continue;
    st.score = scan_inlier(d, model, st.result.transform);
    m.scores.push_back(pose_score(options, model, st.result.transform.inverse(), st.score));
    m.fits.starts.push_back(std::move(st));
  }
  m.rank();
  if (m.order.front() >= before) fit_from_best_start(model, i, true, m);
}

/// The pose `T_camera_model` of `model` upside down: turned 180° about the model's x axis
/// through its samples' centre c (model frame: x → c + Rx·(x − c)), so the body stays where it
/// was and its top and bottom swap.
[[nodiscard]] inline Similarity3d flipped_pose(const LibraryModel& model,
                                               const Similarity3d& T_camera_model) {
  const Eigen::Vector3d centre = model.samples.points.rowwise().mean();
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).matrix();
  Similarity3d T = T_camera_model;
  T.rotation = T_camera_model.rotation * Rx;
  T.translation += T_camera_model.scale * (T_camera_model.rotation * (centre - Rx * centre));
  return T;
}

/// Stage flip starts of model `i` (`FitOptions::flip_starts`; scale-estimating solvers): its
/// best starts (by score) turned upside down (`flipped_pose`) and about the z axis
/// (`FitOptions::flip_turns`), each solved by `solver` (its scale in the model's window) and by
/// scale-ICP with the scale held; those that outscore the model's best start join its starts,
/// the best of them its fit. Writes only `m`.
template <Registration Solver>
void flip_starts_model(const DetectionScan& d, const LibraryModel& model, std::size_t i,
                       const Solver& solver, const FitOptions& options, ModelStarts& m) {
  if (options.flip_starts <= 0 || m.order.empty()) return;
  MultiStartOptions mo = d.multi_start;  // the seeds as T_model_scan
  mo.initial_guesses.clear();
  for (std::size_t r = 0, used = 0;
       r < m.order.size() && used < static_cast<std::size_t>(options.flip_starts); ++r) {
    const Start& st = m.fits.starts[m.order[r]];
    if (!usable(st)) continue;
    ++used;
    const Similarity3d flipped = flipped_pose(model, st.result.transform.inverse());
    for (int k = 0; k < options.flip_turns; ++k) {
      Similarity3d turned = flipped;
      const double a = 2.0 * std::numbers::pi * k / options.flip_turns;
      turned.rotation = flipped.rotation * Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix();
      Similarity3d T_model_scan = turned.inverse();
      if (m.window) T_model_scan.scale = std::clamp(T_model_scan.scale, m.window->lo, m.window->hi);
      mo.initial_guesses.push_back(T_model_scan);
    }
  }
  if (mo.initial_guesses.empty()) return;
  // The flipped poses solved into `flips`; only those that outscore the model's best start join
  // its starts, so where no flip wins the later stages see the first pass as it was (a flipped
  // start ranked second would take a place of the refinement's and polish's best starts).
  ModelStarts flips;
  // The solver's own basin from each flipped pose (CPD's is wide: a flipped fit of a partial
  // view can be tilted as well).
  const Solver s = m.window ? with_scale_bounds(solver, *m.window) : solver;
  const auto ls = library_solver(s);
  run_starts(d, model, options, ls, prepare_library_model(ls, model), mo, flips);
  // And scale-ICP with the scale held: an upside-down fit of a partial view is often the right
  // size, and a solve with the scale free from a pose that far off can inflate it (demo seed
  // 2's mug_04: x0.98 held, x1.39 free).
  for (const Similarity3d& seed : mo.initial_guesses) {
    const ScaleIcp icp = polish_icp(options.polish_iterations, ScaleBounds{seed.scale, seed.scale});
    Start st;
    st.initial = seed;
    st.result = icp.solve(d.points, icp.prepare(model.cell_index()), seed);
    if (!usable(st.result)) continue;
    st.score = scan_inlier(d, model, st.result.transform);
    flips.scores.push_back(pose_score(options, model, st.result.transform.inverse(), st.score));
    flips.fits.starts.push_back(std::move(st));
  }
  const double best = m.scores[m.order.front()];
  bool won = false;
  for (std::size_t k = 0; k < flips.fits.starts.size(); ++k) {
    if (!(flips.scores[k] > best) || !usable(flips.fits.starts[k])) continue;
    flips.fits.starts[k].rotation_index = m.fits.starts.size();
    m.fits.starts.push_back(std::move(flips.fits.starts[k]));
    m.scores.push_back(flips.scores[k]);
    won = true;
  }
  if (!won) return;
  m.rank();
  fit_from_best_start(model, i, false, m);
  m.fit.flip_started = true;
}

/// Stage choice of models to finish: per model whether it goes through the refinement stages
/// (the `FitOptions::finish_models` best by their best start's score; all with 0).
[[nodiscard]] inline std::vector<char> models_to_finish(const std::vector<ModelStarts>& models,
                                                        const FitOptions& options) {
  std::vector<char> finish(models.size(), 1);
  if (options.finish_models > 0 && options.finish_models < models.size()) {
    const std::vector<std::size_t> by = models_by_score(models);
    for (std::size_t r = options.finish_models; r < by.size(); ++r) finish[by[r]] = 0;
  }
  return finish;
}

/// Stage visible refinement (`FitOptions::refine_starts`): `refine_visible` of the model's best
/// starts, at `refine.model_keep` and `refine_occluded_keep`; a refined pose replaces the fit
/// when it scores higher. `estimates_scale`: the solver's; a rigid fit's scale stays fixed.
inline void refine_visible_stage(DetectionScan& d, const LibraryModel& model,
                                 const FitOptions& options, bool estimates_scale, ModelStarts& m) {
  if (!(options.refine_starts > 0 && model.samples.has_normals())) return;
  const CellIndex<double>& scan_cells = d.cell_index();
  const std::size_t n =
      std::min<std::size_t>(static_cast<std::size_t>(options.refine_starts), m.order.size());
  for (std::size_t r = 0; r < n; ++r) {
    const Start& st = m.fits.starts[m.order[r]];
    if (!usable(st)) continue;
    const Similarity3d T0 = st.result.transform.inverse();
    VisibleRefineOptions ro = options.refine;
    if (!estimates_scale)
      ro.scale = {T0.scale, T0.scale};
    else if (m.window)
      ro.scale = {1.0 / m.window->hi, 1.0 / m.window->lo};
    for (const double keep : {options.refine.model_keep, options.refine_occluded_keep}) {
      if (!(keep > 0.0)) continue;
      ro.model_keep = keep;
      // The model's cell index of the samples (over its tree, or a tree it builds when the model
      // has none), built once, not a tree per call.
      const VisibleRefinement ref =
          refine_visible(d.points, scan_cells, model.samples, *model.cell_index(), T0, ro);
      const Similarity3d T_model_scan = ref.T_camera_model.inverse();
      const double inlier = scan_inlier(d, model, T_model_scan);
      adopt_if_better(m.fit, pose_score(options, model, ref.T_camera_model, inlier), inlier,
                      T_model_scan, ref.rmse, ref.converged ? Status::ok : m.fit.status,
                      &ModelFit::refined);
    }
  }
}

/// Stage polish (`FitOptions::polish_starts`, scale-estimating solvers): scan → model scale-ICP
/// from the fit and from the model's best starts; a polished pose replaces the fit when it scores
/// higher.
inline void polish_stage(const DetectionScan& d, const LibraryModel& model,
                         const FitOptions& options, ModelStarts& m) {
  if (!(options.polish_starts > 0)) return;
  const ScaleIcp icp = polish_icp(options.polish_iterations, m.window);
  const ScaleIcp::Target target = icp.prepare(model.cell_index());
  std::vector<Similarity3d> seeds{m.fit.T_model_scan};
  const std::size_t n =
      std::min<std::size_t>(static_cast<std::size_t>(options.polish_starts), m.order.size());
  for (std::size_t r = 0; r < n; ++r) {
    const Start& st = m.fits.starts[m.order[r]];
    if (usable(st)) seeds.push_back(st.result.transform);
  }
  for (const Similarity3d& seed : seeds) {
    const Result res = icp.solve(d.points, target, seed);
    if (!usable(res)) continue;
    const double inlier = scan_inlier(d, model, res.transform);
    adopt_if_better(m.fit, pose_score(options, model, res.transform.inverse(), inlier), inlier,
                    res.transform, res.rmse / res.transform.scale, res.status, &ModelFit::polished);
  }
}

/// Stage scale search (`FitOptions::scale_search_starts`, with `evidence` and a
/// scale-estimating solver): fixed-scale ICP at a ladder of scales around the fit and the best
/// starts, then a finer ladder around the best; the best-scoring pose counts.
inline void scale_search_stage(const DetectionScan& d, const LibraryModel& model,
                               const FitOptions& options, ModelStarts& m) {
  if (!(options.evidence && options.scale_search_starts > 0 && options.scale_search_steps > 0))
    return;
  ModelFit& f = m.fit;
  using FixedScaleIcp = Icp<ScaledPointToPoint, KdTreeMatcher, Trimmed, Serial, CellIndex<double>>;
  FixedScaleIcp icp;
  icp.rejector.overlap = 0.9;  // mixed pixels and background at the mask border
  icp.options.max_iterations = options.scale_search_iterations;
  const FixedScaleIcp::Target target = icp.prepare(model.cell_index());
  const double s_lo = m.window ? 1.0 / m.window->hi : 0.0,
               s_hi = m.window ? 1.0 / m.window->lo : std::numeric_limits<double>::infinity();
  std::vector<Similarity3d> seeds{f.T_camera_model};
  for (std::size_t r = 0;
       r < m.order.size() && static_cast<int>(seeds.size()) < options.scale_search_starts; ++r)
    if (f.refined || f.polished || r > 0)
      seeds.push_back(m.fits.starts[m.order[r]].result.transform.inverse());
  Similarity3d best_seed = f.T_camera_model;
  // One ICP at a fixed model → camera scale from `seed` (rescaled about the scan centroid).
  const auto try_scale = [&](const Similarity3d& seed, double scale) {
    if (!(scale >= s_lo && scale <= s_hi)) return false;
    Similarity3d init = seed;
    init.scale = scale;
    init.translation = d.centroid - scale * (seed.rotation * (seed.inverse() * d.centroid));
    FixedScaleIcp solver = icp;
    solver.estimator.bounds = {1.0 / scale, 1.0 / scale};
    const Result res = solver.solve(d.points, target, init.inverse());
    if (!usable(res)) return false;
    const double inlier = scan_inlier(d, model, res.transform);
    if (!adopt_if_better(f, pose_score(options, model, res.transform.inverse(), inlier), inlier,
                         res.transform, res.rmse / res.transform.scale, res.status,
                         &ModelFit::scale_searched))
      return false;
    best_seed = f.T_camera_model;
    return true;
  };
  const int n = options.scale_search_steps;
  const double step = options.scale_search_step;
  for (const Similarity3d& seed : seeds)
    for (int k = -n; k <= n; ++k) try_scale(seed, seed.scale * (1.0 + k * step));
  const Similarity3d centre = best_seed;
  for (int k = -3; k <= 3; ++k)
    if (k != 0) try_scale(centre, centre.scale * (1.0 + k * step / 4.0));
}

/// Stage settle (`FitOptions::settle_iterations`, scale-estimating solvers): a fit whose last
/// solve stopped at its iteration limit is solved on by scale-ICP (the scale held where the
/// scale search set it, trimmed to `settle_overlap`); the settled pose replaces it when that
/// converges and scores at least (1 − `settle_tolerance`) × the fit's score.
inline void settle_stage(const DetectionScan& d, const LibraryModel& model,
                         const FitOptions& options, ModelStarts& m) {
  ModelFit& f = m.fit;
  if (!(options.settle_iterations > 0 && f.status != Status::ok)) return;
  std::optional<ScaleBounds> bounds = m.window;
  if (f.scale_searched) bounds = ScaleBounds{f.T_model_scan.scale, f.T_model_scan.scale};
  ScaleIcp icp = polish_icp(options.settle_iterations, bounds);
  icp.rejector.overlap = options.settle_overlap;
  const Result res = icp.solve(d.points, icp.prepare(model.cell_index()), f.T_model_scan);
  if (res.status != Status::ok) return;
  const double inlier = scan_inlier(d, model, res.transform);
  const double sc = pose_score(options, model, res.transform.inverse(), inlier);
  if (sc >= (1.0 - options.settle_tolerance) * f.score)
    adopt(f, sc, inlier, res.transform, res.rmse / res.transform.scale, res.status,
          &ModelFit::settled);
}

/// The RMS distance (scan units) of scan → model `T_model_scan` to the model's samples.
inline double scan_rmse(const DetectionScan& d, const LibraryModel& model,
                        const Similarity3d& T_model_scan) {
  const Eigen::Matrix3d sR = T_model_scan.scale * T_model_scan.rotation;
  double sum = 0.0;
  for (Eigen::Index i = 0; i < d.points.cols(); ++i)
    sum += index_nearest(*model.cell_index(), sR * d.points.col(i) + T_model_scan.translation)
               .squared_distance;
  return std::sqrt(sum / static_cast<double>(d.points.cols())) / T_model_scan.scale;
}

/// Stage score search (`FitOptions::score_search_models`): a pattern search of the fit's pose
/// (T_camera_model) on `pose_score` over translation, rotation about the model's axes through
/// its samples' centre and scale about the scan centroid; a move is kept when it raises the
/// score. A move already tried from the same pose (an earlier sweep's, after its last kept move)
/// is not scored again, nor the move straight back along a translation or rotation just kept.
/// `levels` (> 0) replaces `FitOptions::score_search_levels` (the leader starts' pre-search);
/// the steps start halved `first_level` times (the fine search, `FitOptions::fine_search_models`).
inline void score_search_stage(const DetectionScan& d, const LibraryModel& model,
                               const FitOptions& options, ModelStarts& m, int levels = 0,
                               int first_level = 0) {
  ModelFit& f = m.fit;
  const double s_lo = m.window ? 1.0 / m.window->hi : 0.0,
               s_hi = m.window ? 1.0 / m.window->lo : std::numeric_limits<double>::infinity();
  const Eigen::Vector3d centre_model = model.samples.points.rowwise().mean();
  const auto try_pose = [&](const Similarity3d& T) {
    if (!(T.scale >= s_lo && T.scale <= s_hi)) return false;
    const Similarity3d T_model_scan = T.inverse();
    const double inlier = scan_inlier(d, model, T_model_scan);
    const double score = pose_score(options, model, T, inlier);
    if (!(score > f.score)) return false;  // adopt_if_better's rule; the RMS only for a move kept
    adopt(f, score, inlier, T_model_scan, scan_rmse(d, model, T_model_scan), f.status,
          &ModelFit::score_searched);
    return true;
  };
  double step = std::ldexp(options.score_search_step, -first_level),
         angle = std::ldexp(options.score_search_angle, -first_level);
  // The moves from the current pose that did not raise the score: tried again from the same pose
  // (the next sweep, before a move is kept) they give the same score, so they are skipped; a
  // kept move forgets them. And the move back along the translation or rotation just kept
  // (sign −1 right after +1) returns to the pose it left, up to round-off, which scored lower:
  // it is skipped too.
  std::array<bool, 14> failed{};
  if (levels <= 0) levels = options.score_search_levels;
  for (int level = 0; level < levels; ++level) {
    failed.fill(false);
    for (int sweep = 0; sweep < options.score_search_sweeps; ++sweep) {
      bool moved = false;
      for (int k = 0; k < 7; ++k) {
        bool forward_kept = false;
        for (const double sign : {1.0, -1.0}) {
          const std::size_t move = static_cast<std::size_t>(2 * k) + (sign < 0.0 ? 1 : 0);
          if (failed[move] || (sign < 0.0 && forward_kept && k < 6)) continue;
          const Similarity3d T = f.T_camera_model;
          Similarity3d U = T;
          if (k < 3) {
            U.translation += sign * step * d.diagonal * Eigen::Vector3d::Unit(k);
          } else if (k < 6) {
            const Eigen::Vector3d axis = T.rotation.col(k - 3);
            const Eigen::Matrix3d dR = Eigen::AngleAxisd(sign * angle, axis).matrix();
            const Eigen::Vector3d c = T * centre_model;
            U.rotation = dR * T.rotation;
            U.translation = c - dR * (c - T.translation);
          } else {
            U.scale = T.scale * (1.0 + sign * step);
            U.translation = d.centroid - U.scale * (T.rotation * (T.inverse() * d.centroid));
          }
          if (try_pose(U)) {
            moved = true;
            forward_kept = sign > 0.0;
            failed.fill(false);
          } else {
            failed[move] = true;
          }
        }
      }
      if (!moved) break;
    }
    step *= 0.5;
    angle *= 0.5;
  }
}

/// The models that go on with the score search after its first levels
/// (`FitOptions::score_search_prune_levels`): of the `searched` models first in `order`, those
/// whose fit scores at least (1 − `within`) × the best of them (by model index: 1 goes on, 0
/// does not; the models not searched are 0).
[[nodiscard]] inline std::vector<char> score_search_survivors(
    const std::vector<ModelStarts>& models, const std::vector<std::size_t>& order,
    std::size_t searched, double within) {
  std::vector<char> out(models.size(), 0);
  searched = std::min(searched, order.size());
  double best = -std::numeric_limits<double>::infinity();
  for (std::size_t r = 0; r < searched; ++r) best = std::max(best, models[order[r]].fit.score);
  const double bar = (1.0 - within) * best;
  for (std::size_t r = 0; r < searched; ++r)
    out[order[r]] = models[order[r]].fit.score >= bar ? 1 : 0;
  return out;
}

/// Stage axis search of one score-searched model (`FitOptions::axis_search_deg`, with the
/// cloud's axis `d.axis`), after its score search: a fit tilted more than that from the axis is
/// tilted onto it, then scale-searched (`scale_search_stage`) and score-searched
/// (`score_search_stage`); that pose replaces the fit when it scores higher. Returns whether it
/// did.
inline bool axis_search_stage(const DetectionScan& d, const LibraryModel& model,
                              const FitOptions& options, ModelStarts& m) {
  if (!(options.axis_search_deg > 0.0 && d.axis)) return false;
  ModelFit& f = m.fit;
  const Similarity3d T = f.T_camera_model;
  const Eigen::Vector3d z = T.rotation.col(2);
  const Eigen::Vector3d a = z.dot(*d.axis) >= 0.0 ? Eigen::Vector3d(*d.axis) : -*d.axis;
  const double tilt = std::acos(std::clamp(z.dot(a), -1.0, 1.0));
  if (!(tilt > options.axis_search_deg * std::numbers::pi / 180.0)) return false;
  const Eigen::Matrix3d Q = Eigen::Quaterniond::FromTwoVectors(z, a).toRotationMatrix();
  const Eigen::Vector3d c = T * Eigen::Vector3d(model.samples.points.rowwise().mean());
  Similarity3d U = T;
  U.rotation = Q * T.rotation;
  U.translation = c - Q * (c - T.translation);
  const Similarity3d U_model_scan = U.inverse();
  // The tilted pose keeps the tilted fit's scale and translation, neither right for it: the
  // scale search's fixed-scale ladder from it first (scale-ICP with the scale free slid to the
  // window's top on demo seed 11's mug_04), then the score search.
  ModelStarts one;
  one.window = m.window;
  one.fit = f;
  one.fit.inlier_rate = scan_inlier(d, model, U_model_scan);
  one.fit.score = pose_score(options, model, U, one.fit.inlier_rate);
  one.fit.T_camera_model = U;
  one.fit.T_model_scan = U_model_scan;
  one.fit.rmse = scan_rmse(d, model, U_model_scan);
  scale_search_stage(d, model, options, one);
  score_search_stage(d, model, options, one);
  if (!(one.fit.score > f.score)) return false;
  f = one.fit;
  f.axis_searched = true;
  return true;
}

/// Stage duel (`FitOptions::duel_models`, with `FitOptions::duel`): the fit against its turned
/// rivals (as they are) and flipped ones (re-settled by scale-ICP with the scale free in the
/// model's window, against the fit re-settled the same way), on the pixels where their renders
/// differ; the rival preferred most (above `duel_margin`, by `duel_min_pixels` at
/// least) replaces the fit, its score recomputed. Returns whether one did.
inline bool duel_stage(const DetectionScan& d, const LibraryModel& model, const FitOptions& options,
                       ModelStarts& m) {
  if (!options.duel) return false;
  ModelFit& f = m.fit;
  const Similarity3d T0 = f.T_camera_model;
  // An upside-down fit's scale is off as its pose is (a bottle pushed through the table), so
  // the flipped poses are re-settled with the scale free in the model's window.
  const ScaleIcp icp = polish_icp(options.duel_iterations, m.window);
  const ScaleIcp::Target target = icp.prepare(model.cell_index());
  const Eigen::Vector3d centre = model.samples.points.rowwise().mean();
  const Eigen::Matrix3d Rx = Eigen::AngleAxisd(std::numbers::pi, Eigen::Vector3d::UnitX()).matrix();
  struct Rival {
    Result result;
    ViewDuel duel;
    double turn = 0.0;  // radians about the model's z axis
    bool flipped = false;
  };
  // Model frame: x -> F(Rz(a) x), F the flip about the x axis through the samples' centre.
  const auto rival_pose = [&](double a, bool flip) {
    const Eigen::Matrix3d Rz = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ()).matrix();
    Similarity3d T = T0;
    T.rotation = flip ? Eigen::Matrix3d(T0.rotation * Rx * Rz) : Eigen::Matrix3d(T0.rotation * Rz);
    if (flip) T.translation += T0.scale * (T0.rotation * (centre - Rx * centre));
    return T;
  };
  // A turn about the model's axis leaves a body of revolution where it was, so the turned pose
  // meets the fit as it is: the pixels where they differ are the handle's. An upside-down body
  // is not where the fit's was, so it is re-settled, and meets the fit re-settled the same way
  // (the fit came out of the score search, whose moves along the silhouette a re-settled pose
  // lacks; against the fit itself it would lose on the border pixels first).
  std::optional<Similarity3d> T_own;
  std::optional<Rival> best;
  // (gain, turn) of every turned rival met as it is, for `duel_search_turns`.
  std::vector<std::pair<double, double>> turned;
  // Each rival met; the one preferred most (by the margins) kept in `best`.
  const auto meet = [&](double a, bool flip) {
    const Similarity3d start = rival_pose(a, flip);
    Result res;
    res.transform = start.inverse();
    res.status = f.status;
    Similarity3d incumbent = T0;
    if (flip) {
      if (!T_own) {
        const Result own = icp.solve(d.points, target, T0.inverse());
        T_own = usable(own) ? own.transform.inverse() : T0;
        if (options.duel_keep_unsettled && usable(own) &&
            pose_score(options, model, *T_own, scan_inlier(d, model, own.transform)) < f.score)
          T_own = T0;
      }
      incumbent = *T_own;
      res = icp.solve(d.points, target, start.inverse());
      if (!usable(res)) return;
    }
    const ViewDuel duel = options.duel(model, incumbent, res.transform.inverse());
    if (!flip && options.duel_search_turns > 0) turned.emplace_back(duel.cost_a - duel.cost_b, a);
    if (!(duel.preference > options.duel_margin &&
          duel.cost_a - duel.cost_b >= options.duel_min_pixels))
      return;
    // The gain in pixels (cost_a − cost_b) ranks the rivals: it is the difference of the two
    // renders' costs over the whole window (where they agree they cost alike), while the
    // preference, per differing pixel, is larger for a rival that differs on fewer pixels.
    if (!best || duel.cost_a - duel.cost_b > best->duel.cost_a - best->duel.cost_b)
      best = Rival{res, duel, a, flip};
  };
  const double step = 2.0 * std::numbers::pi / options.duel_turns;
  for (const bool flip : {false, true}) {
    if (flip && !options.duel_flip) continue;
    for (int k = flip ? 0 : 1; k < options.duel_turns; ++k) meet(k * step, flip);
  }
  // Then finer turns about the best so far (the fit itself when no rival won): a handle turned by
  // less than the step lies between two rivals.
  if (options.duel_turns > 1) {
    const double a0 = best ? best->turn : 0.0;
    const bool flip0 = best && best->flipped;
    for (const double f : {-0.5, 0.5, -0.25, 0.25}) meet(a0 + f * step, flip0);
  }
  const auto adopt_best = [&]() -> bool {
    if (best->flipped) {
      // The scale search runs again for the upside-down winner (from its pose only, as the starts
      // the first pass ranked are the pose it beat): its scale came from ICP alone.
      ModelStarts flipped;
      flipped.window = m.window;
      flipped.fit = f;
      const Similarity3d& T = best->result.transform;
      const double inlier = scan_inlier(d, model, T);
      adopt(flipped.fit, pose_score(options, model, T.inverse(), inlier), inlier, T,
            scan_rmse(d, model, T), best->result.status, &ModelFit::dueled);
      scale_search_stage(d, model, options, flipped);
      best->result.transform = flipped.fit.T_model_scan;
      best->result.status = flipped.fit.status;
    }
    const Similarity3d& T_model_scan = best->result.transform;
    const double inlier = scan_inlier(d, model, T_model_scan);
    const double score = pose_score(options, model, T_model_scan.inverse(), inlier);
    if (score < options.duel_min_score_share * f.score) return false;
    adopt(f, score, inlier, T_model_scan, scan_rmse(d, model, T_model_scan), best->result.status,
          &ModelFit::dueled);
    f.duel_turn_deg = std::fmod(best->turn * 180.0 / std::numbers::pi + 360.0, 360.0);
    f.duel_flipped = best->flipped;
    f.duel_preference = best->duel.preference;
    return true;
  };
  const bool won = best && adopt_best();
  if (options.duel_search_turns <= 0 || !options.evidence || turned.empty()) return won;
  // The turned rivals of largest gain, each through the score search from its pose.
  std::stable_sort(turned.begin(), turned.end(),
                   [](const auto& x, const auto& y) { return x.first > y.first; });
  std::optional<ModelStarts> searched;
  for (std::size_t r = 0;
       r < std::min(turned.size(), static_cast<std::size_t>(options.duel_search_turns)); ++r) {
    const Similarity3d T = rival_pose(turned[r].second, false);
    ModelStarts one;
    one.window = m.window;
    one.fit = f;
    const Similarity3d T_model_scan = T.inverse();
    const double inlier = scan_inlier(d, model, T_model_scan);
    adopt(one.fit, pose_score(options, model, T, inlier), inlier, T_model_scan,
          scan_rmse(d, model, T_model_scan), f.status, &ModelFit::dueled);
    score_search_stage(d, model, options, one);
    if (one.fit.score > (searched ? searched->fit.score : f.score)) {
      one.fit.duel_turn_deg = std::fmod(turned[r].second * 180.0 / std::numbers::pi + 360.0, 360.0);
      one.fit.duel_flipped = false;
      searched = std::move(one);
    }
  }
  if (!searched) return won;
  // A turn the view cannot tell (a handle hidden behind the body) is no evidence: a searched
  // pose turned from the fit by half the duel's step or more must win the duel against itself
  // turned back to the fit's turn about the axis (the body where the search put it, so the
  // pixels where they differ are the handle's), as every turned rival wins against the fit.
  const Similarity3d& S = searched->fit.T_camera_model;
  const Eigen::Matrix3d R = f.T_camera_model.rotation.transpose() * S.rotation;
  const double back = -std::atan2(R(1, 0), R(0, 0)) * 180.0 / std::numbers::pi;
  if (std::abs(back) >= 180.0 / options.duel_turns) {
    const ViewDuel duel = options.duel(model, turned_about_up(S, back), S);
    if (!(duel.preference > options.duel_margin &&
          duel.cost_a - duel.cost_b >= options.duel_min_pixels))
      return won;
    searched->fit.duel_preference = duel.preference;
  }
  f = searched->fit;
  return true;
}

/// The leaders of `leader_starts_model`: the final poses (T_camera_model) of the
/// `FitOptions::leader_starts` models that score highest and their indices (`top_models`),
/// their models' heights (z extent of the samples, model units) and the best score, copied
/// before any model moves.
struct FinalLeaders : CrossLeaders {
  std::vector<double> heights;  ///< each leader's model height (model units)
  double best_score = 0.0;      ///< the best leader's score (0 without leaders)
};

/// The z extent of `model`'s samples (model units): its height in the class convention.
[[nodiscard]] inline double sample_height(const LibraryModel& model) {
  if (model.samples.points.cols() == 0) return 0.0;
  return model.samples.points.row(2).maxCoeff() - model.samples.points.row(2).minCoeff();
}

/// See `FinalLeaders`.
[[nodiscard]] inline FinalLeaders final_leaders(const std::vector<ModelStarts>& models,
                                                const ModelLibrary& library,
                                                const FitOptions& options) {
  FinalLeaders out;
  static_cast<CrossLeaders&>(out) = top_models(models, options.leader_starts);
  for (const std::size_t i : out.index) out.heights.push_back(sample_height(library[i]));
  if (!out.index.empty()) out.best_score = models[out.index.front()].fit.score;
  return out;
}

/// Stage leader starts of model `i` (`FitOptions::leader_starts`): every leader's pose other
/// than its own, as it is and rescaled to the leader's height, solved by scale-ICP in the
/// model's window; the best-scoring pose replaces the fit when it scores higher. Returns whether
/// it did. Writes only `m`.
inline bool leader_starts_model(const DetectionScan& d, const LibraryModel& model, std::size_t i,
                                const FitOptions& options, const FinalLeaders& leaders,
                                ModelStarts& m) {
  const ScaleIcp icp = polish_icp(options.polish_iterations, m.window);
  const ScaleIcp::Target target = icp.prepare(model.cell_index());
  const double h = sample_height(model);
  bool won = false;
  for (std::size_t r = 0; r < leaders.poses.size(); ++r) {
    if (leaders.index[r] == i) continue;
    const Similarity3d& lead = leaders.poses[r];
    std::vector<double> scales{lead.scale};
    if (h > 0.0 && leaders.heights[r] > 0.0) scales.push_back(lead.scale * leaders.heights[r] / h);
    for (const double scale : scales) {
      Similarity3d seed = lead;
      seed.scale = scale;
      Similarity3d T_model_scan = seed.inverse();
      if (m.window) T_model_scan.scale = std::clamp(T_model_scan.scale, m.window->lo, m.window->hi);
      const Result res = icp.solve(d.points, target, T_model_scan);
      if (!usable(res)) continue;
      const double inlier = scan_inlier(d, model, res.transform);
      won = adopt_if_better(m.fit, pose_score(options, model, res.transform.inverse(), inlier),
                            inlier, res.transform, res.rmse / res.transform.scale, res.status,
                            &ModelFit::leader_started) ||
            won;
    }
  }
  return won;
}

/// The parts of the view evidence at the fit's pose into `f` (with `FitOptions::evidence`).
inline void record_evidence(const LibraryModel& model, const FitOptions& options, ModelFit& f) {
  if (!options.evidence) return;
  const ViewEvidence ev = options.evidence(model, f.T_camera_model);
  f.silhouette = ev.silhouette;
  f.free_space = ev.free_space;
  f.visibility = ev.visibility;
  f.support = ev.support;
}

/// Stage turn range of one model's fit `f` (`FitOptions::turn_range`, with `FitOptions::duel`):
/// the range of turns about the model's z axis the frame cannot tell apart from the fit, the
/// rescue to a clearly better turn and the move to the middle (see there) into `f`. Returns
/// whether the pose moved (its score and evidence then recomputed).
inline bool turn_range_stage(const DetectionScan& d, const LibraryModel& model,
                             const FitOptions& options, ModelFit& f) {
  if (!options.duel) return false;
  const auto duel = [&](const Similarity3d& a, const Similarity3d& b) {
    return options.duel(model, a, b);
  };
  const Similarity3d T0 = f.T_camera_model;
  double shift = 0.0;
  TurnRange range = turn_range(duel, T0, options.turn);
  if (options.turn_rescue && range.best_gain > options.turn.noise_pixels &&
      range.best_preference > options.duel_margin) {
    // Finer turns about the best sampled one, each against the fit.
    const double step = 180.0 / std::max(1.0, std::round(180.0 / options.turn.step_deg));
    double best = range.best_turn_deg, gain = range.best_gain;
    const double a0 = best;
    for (const double k : {-0.5, 0.5, -0.25, 0.25}) {
      const ViewDuel q = duel(T0, turned_about_up(T0, a0 + k * step));
      if (q.cost_a - q.cost_b > gain) gain = q.cost_a - q.cost_b, best = a0 + k * step;
    }
    // Only a pose that also scores higher (the "keep the better pose" rule of every stage): on
    // the lying can of YCB-Video 000002 a turn preferred on the differing pixels scores lower
    // and let the plastic cup past the can.
    const Similarity3d T1 = turned_about_up(T0, best);
    if (pose_score(options, model, T1, scan_inlier(d, model, T1.inverse())) > f.score) {
      shift = best;
      f.turn_rescued = true;
      range = turn_range(duel, T1, options.turn);
    }
  }
  if (options.turn_centre && range.ambiguous && !range.full && range.middle_deg() != 0.0) {
    const double mid = range.middle_deg();
    shift += mid;
    range.lo_deg -= mid;
    range.hi_deg -= mid;
    f.turn_centred = true;
  }
  f.turn_ranged = true;
  f.turn_lo_deg = range.lo_deg;
  f.turn_hi_deg = range.hi_deg;
  f.turn_ambiguous = range.ambiguous;
  if (shift == 0.0) return false;
  f.turn_shift_deg = std::remainder(shift, 360.0);
  const Similarity3d T_model_scan = turned_about_up(T0, shift).inverse();
  const double inlier = scan_inlier(d, model, T_model_scan);
  f.score = pose_score(options, model, T_model_scan.inverse(), inlier);
  f.inlier_rate = inlier;
  f.T_model_scan = T_model_scan;
  f.T_camera_model = T_model_scan.inverse();
  f.rmse = scan_rmse(d, model, T_model_scan);
  record_evidence(model, options, f);
  return true;
}

/// Stage ranking: `out.ranking` by score (desc; ties by RMSE, then index), and the margin of the
/// best over the second and whether it is below `FitOptions::ambiguity_margin`.
inline void rank_fits(DetectionFit& out, const FitOptions& options) {
  std::stable_sort(out.ranking.begin(), out.ranking.end(),
                   [](const ModelFit& a, const ModelFit& b) {
                     if (a.score != b.score) return a.score > b.score;
                     return a.rmse < b.rmse;
                   });
  if (out.ranking.size() > 1) {
    const double s1 = out.ranking[0].score, s2 = out.ranking[1].score;
    out.margin = s1 > 0.0 ? std::clamp((s1 - s2) / s1, 0.0, 1.0) : 0.0;
  }
  out.ambiguous = out.margin < options.ambiguity_margin;
}
}  // namespace detail

/// Stage 2: aligns `cloud` (source: the object cloud, camera frame) to every model of `library`
/// (target: each model's samples) with `solver` from the multi-start driver, and ranks the
/// models by their best start's score (the inlier rate of the scan; ties by RMSE in scan units,
/// then by index) — Table 2 of the RGB-D CAD paper. Each fit carries T_model_scan and the pose
/// T_camera_model = T_model_scan⁻¹. Generic over the solver (any `Registration`: ICP,
/// scale-ICP, CPD). See `FitOptions` for the per-model scale window and the automatic ε.
///
/// Stages (each a `detail::` function): the first pass (every model's starts, with the axis
/// starts of `FitOptions::axis_turns`), the choice of models to finish, the cross starts and the
/// flip starts (`FitOptions::flip_starts`), then
/// per finished model the visible refinement, the polish, the scale search and the settle
/// solve, the score search of the leading models (`FitOptions::score_search_models`, with
/// `evidence`; with `FitOptions::score_search_prune_levels` its first levels for all of them,
/// then the rest for those near the best) and their axis search (`FitOptions::axis_search_deg`),
/// the duel
/// (`FitOptions::duel_models`), the leader starts (`FitOptions::leader_starts`), the fine
/// search of the leading models (`FitOptions::fine_search_models`), the ranking with its
/// margin, and the turn range of the best model (`FitOptions::turn_range`).
///
/// Throws `Error` for an empty library or an invalid cloud (fewer than 3 points, non-finite).
/// Complexity: |library| × |rotations| solves. Thread safety: pure; the models (or, with fewer
/// models than threads or without `FitOptions::parallel_models`, each model's starts) run on
/// `multi_start.threads` threads, and the result does not depend on their number; `rescore` and
/// `evidence` are then called concurrently.
template <Registration Solver, PointCloud Scan>
[[nodiscard]] DetectionFit fit_detection(const Scan& cloud, const ModelLibrary& library,
                                         const Solver& solver, const FitOptions& options = {}) {
  if (library.empty())
    throw Error(Status::empty_input, "fit_detection: the model library is empty");
  detail::DetectionScan scan = detail::detection_scan(cloud, options);
  const std::size_t n = library.size();
  const int threads = options.multi_start.threads > 0 ? options.multi_start.threads : max_threads();
  // Models in parallel (FitOptions::parallel_models), each model's starts then on its thread;
  // else one model at a time, its starts on `threads` threads. Every task below writes only its
  // model's ModelStarts, so the bits do not depend on the choice or on the thread count.
  const bool by_model =
      options.parallel_models && threads > 1 && n >= static_cast<std::size_t>(threads);
  const int model_threads = by_model ? threads : 1;
  if (by_model) scan.multi_start.threads = 1;
  if (options.refine_starts > 0) (void)scan.cell_index();  // built here, read by every task
  // Each task renders a pose once (the duel renders its fit once per rival): the library's
  // meshes stay alive and unchanged for the call (see `detail::RenderCacheScope`).
  const auto each_model = [&](std::size_t count, const auto& task) {
    detail::parallel_tasks(model_threads, static_cast<std::ptrdiff_t>(count),
                           [&](std::ptrdiff_t k) {
                             const detail::RenderCacheScope cache;
                             task(static_cast<std::size_t>(k));
                           });
  };
  std::vector<detail::ModelStarts> models(n);

  each_model(
      n, [&](std::size_t i) { models[i] = detail::first_pass(scan, library, i, solver, options); });
  const std::vector<char> finish = detail::models_to_finish(models, options);
  bool cross = false;
  if constexpr (Solver::estimates_scale)
    cross = (!detail::fits_as_scale_icp<Solver> || options.cross_starts_scale_icp) &&
            (options.cross_starts > 0 || options.turn_starts > 1);
  const detail::CrossLeaders leaders =
      cross ? detail::cross_start_leaders(models, options) : detail::CrossLeaders{};
  each_model(n, [&](std::size_t i) {
    if (!finish[i]) return;
    const LibraryModel& model = library[i];
    detail::ModelStarts& m = models[i];
    if (cross) detail::cross_starts_model(scan, model, i, options, leaders, m);
    if (Solver::estimates_scale) detail::flip_starts_model(scan, model, i, solver, options, m);
    detail::refine_visible_stage(scan, model, options, Solver::estimates_scale, m);
    if (Solver::estimates_scale) {
      detail::polish_stage(scan, model, options, m);
      detail::scale_search_stage(scan, model, options, m);
      detail::settle_stage(scan, model, options, m);
    }
  });
  // The score search of the leading models (chosen after every model's stages), then every
  // model's evidence: the searched models first, the costliest tasks at the front of the queue.
  // The duel of the leading models follows their score search (and, when a rival wins, the
  // score search again from it).
  std::vector<std::size_t> tasks = detail::models_by_score(models);
  const std::size_t searched =
      options.evidence ? std::min(options.score_search_models, n) : std::size_t{0};
  const std::size_t dueled = options.duel ? std::min(options.duel_models, n) : std::size_t{0};
  // Successive halving (FitOptions::score_search_prune_levels): every searched model's first
  // levels, then the rest for those near the best. The levels split at a level boundary: the
  // same steps and moves as one search.
  const int first_levels = searched > 0 ? options.score_search_prune_levels : 0;
  std::vector<char> goes_on(n, 1);
  if (first_levels > 0) {
    each_model(searched, [&](std::size_t r) {
      detail::score_search_stage(scan, library[tasks[r]], options, models[tasks[r]], first_levels);
    });
    goes_on =
        detail::score_search_survivors(models, tasks, searched, options.score_search_prune_within);
  }
  each_model(n, [&](std::size_t r) {
    const std::size_t i = tasks[r];
    if (r < searched && goes_on[i]) {
      detail::score_search_stage(scan, library[i], options, models[i],
                                 options.score_search_levels - first_levels, first_levels);
      detail::axis_search_stage(scan, library[i], options, models[i]);
    }
    if (r < dueled && detail::duel_stage(scan, library[i], options, models[i]) && r < searched)
      detail::score_search_stage(scan, library[i], options, models[i]);
    detail::record_evidence(library[i], options, models[i].fit);
  });
  if constexpr (Solver::estimates_scale) {
    if (options.leader_starts > 0 && options.evidence) {
      // The leaders' poses and score are copied first: every task then writes only its model.
      const detail::FinalLeaders leaders = detail::final_leaders(models, library, options);
      const double near = (1.0 - options.leader_search_within) * leaders.best_score;
      each_model(n, [&](std::size_t i) {
        detail::ModelStarts& m = models[i];
        if (!detail::leader_starts_model(scan, library[i], i, options, leaders, m)) return;
        if (m.fit.score < near && options.leader_presearch_levels > 0)
          detail::score_search_stage(scan, library[i], options, m, options.leader_presearch_levels);
        if (m.fit.score >= near) {
          if (options.leader_scale_search) {
            // From the new pose only (the first pass's starts are the poses it beat).
            detail::ModelStarts one;
            one.window = m.window;
            one.fit = m.fit;
            detail::scale_search_stage(scan, library[i], options, one);
            m.fit = one.fit;
          }
          const bool search = options.score_search_models > 0;
          if (search) detail::score_search_stage(scan, library[i], options, m);
          if (options.duel_models > 0 && detail::duel_stage(scan, library[i], options, m) && search)
            detail::score_search_stage(scan, library[i], options, m);
        }
        detail::record_evidence(library[i], options, m.fit);
      });
    }
  }
  if (options.evidence && options.fine_search_models > 0) {
    // The fine search of the leading models, chosen after every stage.
    const std::vector<std::size_t> order = detail::models_by_score(models);
    each_model(std::min(options.fine_search_models, n), [&](std::size_t r) {
      const std::size_t i = order[r];
      detail::score_search_stage(scan, library[i], options, models[i], options.fine_search_levels,
                                 options.score_search_levels);
      detail::record_evidence(library[i], options, models[i].fit);
    });
  }
  DetectionFit out;
  out.ranking.reserve(n);
  for (std::size_t i = 0; i < n; ++i) {
    out.ranking.push_back(models[i].fit);
    if (options.progress) options.progress(i + 1, n, out.ranking.back());
  }
  detail::rank_fits(out, options);
  if (options.turn_range && options.duel) {
    // The best model's turn range; a moved pose is re-ranked, and a new best goes through it too.
    std::vector<char> ranged(n, 0);
    const detail::RenderCacheScope cache;
    while (!out.ranking.empty() && !ranged[out.ranking.front().model_index]) {
      ModelFit& best = out.ranking.front();
      ranged[best.model_index] = 1;
      if (detail::turn_range_stage(scan, library[best.model_index], options, best))
        detail::rank_fits(out, options);
    }
  }
  return out;
}

namespace detail {
/// What the view scorers (`view_evidence_scorer`, `view_duel_scorer`) find once per detection:
/// the mask eroded and dilated by `border_px` (the object for sure, and outside it not the
/// object), the occluders dilated as the mask is, the window around the dilated mask
/// (`mask_window`; none when it leaves the image) and the object's observed depth under the
/// eroded mask (`inner_mask_depth`). None of it depends on the pose.
struct ScorerInputs {
  /// The mask eroded by `border_px`, less its pixels on the support plane
  /// (`ViewEvidenceOptions::table_band`).
  Mask inner;
  Mask outer;                        ///< the mask dilated by `border_px`
  Mask occluders;                    ///< the occluders dilated by `border_px` (empty: none)
  std::optional<MaskWindow> window;  ///< the window around `outer`
  double inner_depth = 0.0;          ///< `inner_mask_depth` in `window` (0 without one)
  PixelBounds inner_bounds;          ///< `inner`'s pixels in `window` (`mask_bounds_in`)
  /// `occluders`, or null when there are none (as `view_evidence` takes them).
  [[nodiscard]] const Mask* occluders_or_null() const noexcept {
    return occluders.data.empty() ? nullptr : &occluders;
  }
};

/// See `ScorerInputs`; shared by the callable's copies. Throws `Error`, naming `who`, for a
/// negative `border_px` or an invalid mask or occluder mask, and, naming `checked_as`, for the
/// inputs `view_evidence` / `view_duel` refuse.
template <class T>
std::shared_ptr<const ScorerInputs> scorer_inputs(const char* who, const char* checked_as,
                                                  const Image<T>& depth, const Mask& mask,
                                                  const PinholeIntrinsics& K,
                                                  const ViewEvidenceOptions& options, int border_px,
                                                  const Mask& occluders) {
  if (border_px < 0) throw Error(Status::invalid_argument, std::string(who) + ": border_px < 0");
  mask.validate(std::string(who) + ": mask");
  if (!occluders.data.empty()) occluders.validate(std::string(who) + ": occluders");
  auto in = std::make_shared<ScorerInputs>();
  in->inner = border_px ? erode_mask(mask, border_px) : mask;
  in->outer = border_px ? dilate_mask(mask, border_px) : mask;
  in->occluders =
      border_px && !occluders.data.empty() ? dilate_mask(occluders, border_px) : occluders;
  check_view_inputs(checked_as, depth, in->inner, in->outer, K, options, in->occluders_or_null());
  in->inner = inner_off_table(in->inner, depth, K, options);
  in->window = mask_window(in->outer, K, options.margin_px, options.margin_fraction);
  if (in->window) {
    in->inner_depth = inner_mask_depth(depth, in->inner, *in->window, options.depth_scale);
    in->inner_bounds = mask_bounds_in(in->inner, *in->window);
  }
  return in;
}
}  // namespace detail

/// A `FitOptions::evidence` callable: `view_evidence` of a model at a pose against `depth`
/// under `mask` with `K`. The mask border is uncertain by `border_px` pixels either way
/// (detector masks overlap the background by a few pixels, hand-drawn ones miss by one or two):
/// the mask eroded by `border_px` is the object for sure and outside the mask dilated by it is
/// not (see the two-mask `view_evidence`); both are made once here. The callable keeps a
/// reference to `depth`, which must outlive it. The window around the mask and the observed
/// depth of the object under the eroded mask do not depend on the pose: they are found here,
/// once, and every call gives what `view_evidence` gives, bit for bit. Each call leaves its
/// rendering for a `depth_consistency_scorer` call of the same pose that follows on the same
/// thread (see there). Throws `Error` for a
/// negative `border_px` or inputs that `view_evidence` refuses (here, not at the call).
///
/// `occluders` (empty: none) is the union of the *other* detections' masks of the frame: model
/// pixels there, behind the observed surface, are hidden by another object and weigh
/// `ViewEvidenceOptions::known_occluder_weight` (see `view_evidence`). It is dilated by
/// `border_px` as the mask is.
template <class T>
[[nodiscard]] std::function<ViewEvidence(const LibraryModel&, const Similarity3d&)>
view_evidence_scorer(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                     const ViewEvidenceOptions& options = {}, int border_px = 2,
                     const Mask& occluders = {}) {
  const auto in = detail::scorer_inputs("view_evidence_scorer", "view_evidence", depth, mask, K,
                                        options, border_px, occluders);
  return [&depth, in, options](const LibraryModel& model, const Similarity3d& T_camera_model) {
    if (!in->window) return ViewEvidence{};
    return detail::view_evidence_in(depth, in->inner, in->outer, *in->window, in->inner_depth,
                                    in->inner_bounds, model.mesh, T_camera_model, options,
                                    in->occluders_or_null(), true);
  };
}

/// A `FitOptions::duel` callable: `view_duel` of a model at two poses against `depth` under
/// `mask` with `K`, the masks and occluders made as `view_evidence_scorer` makes them (the same
/// `options`, `border_px` and `occluders`), and, as there, the window around the mask and the
/// object's observed depth found once here: every call gives what `view_duel` gives, bit for
/// bit. The callable keeps a reference to `depth`, which must outlive it. Throws `Error` for a
/// negative `border_px` or inputs that `view_duel` refuses (here, not at the call).
template <class T>
[[nodiscard]] std::function<ViewDuel(const LibraryModel&, const Similarity3d&, const Similarity3d&)>
view_duel_scorer(const Image<T>& depth, const Mask& mask, const PinholeIntrinsics& K,
                 const ViewEvidenceOptions& options = {}, int border_px = 2,
                 const Mask& occluders = {}) {
  const auto in = detail::scorer_inputs("view_duel_scorer", "view_duel", depth, mask, K, options,
                                        border_px, occluders);
  return [&depth, in, options](const LibraryModel& model, const Similarity3d& T_incumbent,
                               const Similarity3d& T_rival) {
    if (!in->window) return ViewDuel{};
    return detail::view_duel_in(depth, in->inner, in->outer, *in->window, in->inner_depth,
                                model.mesh, T_incumbent, model.mesh, T_rival, options,
                                in->occluders_or_null());
  };
}

}  // namespace cadfit
