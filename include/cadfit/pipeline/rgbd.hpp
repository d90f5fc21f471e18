#pragma once
/// \file
/// The detection-to-cloud RGB-D pipeline as library stages (the figure of the RGB-D CAD paper:
/// depth + detection mask → object cloud → multi-start alignment against every model of the
/// detected class → ranked fits → placed CAD models), so that a user composes their own pipeline
/// from the same parts. The algorithms live in their layers; this header names the stages and
/// includes them:
///
///   1. `object_cloud(depth, mask, K, ObjectCloudOptions)` (camera/object_cloud.hpp):
///      back-projection under the eroded mask, statistical outlier removal, voxel down-sampling
///      to about `target_points` points.
///   2. `fit_detection(cloud, library, solver, FitOptions)` (fit/detection.hpp): any
///      `Registration` solver from the multi-start driver against every model of a
///      `ModelLibrary`, ranked; each fit carries the model's pose in the camera frame.
///   2b. `depth_consistency` (metrics/depth_consistency.hpp) and `view_evidence`
///      (metrics/view_evidence.hpp, through `view_evidence_scorer` of fit/detection.hpp):
///      render-and-compare checks of a pose against the depth image, used through
///      `FitOptions::rescore` and `FitOptions::evidence` to re-rank the starts; `other_detections`
///      (camera/object_cloud.hpp) gives them the frame's known occluders, and `support_plane`
///      (camera/support_plane.hpp) the plane the object rests on
///      (`ViewEvidenceOptions::support_plane`).
///   3. `draw_models(picture, K, placed)` and `scene_mesh(placed, scans)` (viz/models.hpp): a
///      picture of the best models projected onto the image and a merged virtual reconstruction.
///
/// Frames: the object cloud is in the camera frame (x right, y down, z forward, metres or
/// whatever unit `DepthOptions::depth_scale` gives). In the alignment the scan is the *source*
/// and the model the *target*, so solvers return T_model_scan (scan → model, scale ≈ model units
/// per metre); the pose reported is its inverse, T_camera_model (model → camera, scale ≈ metres
/// per model unit, 0.001 for millimetre models).

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <type_traits>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "cadfit/camera/intrinsics.hpp"
#include "cadfit/camera/mask.hpp"
#include "cadfit/camera/object_cloud.hpp"
#include "cadfit/camera/occlusion.hpp"
#include "cadfit/camera/support_plane.hpp"
#include "cadfit/camera/window.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/status.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/fit/detection.hpp"
#include "cadfit/icp/icp.hpp"
#include "cadfit/icp/policies.hpp"
#include "cadfit/icp/refine_visible.hpp"
#include "cadfit/image/image.hpp"
#include "cadfit/init/multistart.hpp"
#include "cadfit/init/retrieval.hpp"
#include "cadfit/init/scale_window.hpp"
#include "cadfit/mesh/render.hpp"
#include "cadfit/mesh/sample.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
#include "cadfit/metrics/depth_consistency.hpp"
#include "cadfit/metrics/view_evidence.hpp"
#include "cadfit/viz/models.hpp"
