// The scale-ICP the RGB-D tests fit with: cadfit-rgbd's (untrimmed, step tolerances 1e-5), with
// the iteration limit each test chooses.
#pragma once
#include <cadfit/icp/icp.hpp>

namespace cadfit_test {

/// Scale-ICP over a kd-tree with the trimmed rejector (the type cadfit-rgbd instantiates).
using RgbdScaleIcp =
    cadfit::Icp<cadfit::ScaledPointToPoint, cadfit::KdTreeMatcher, cadfit::Trimmed>;

/// cadfit-rgbd's scale-ICP: every pair kept (overlap 1), rotation, translation and scale steps
/// below 1e-5 converge, at most `max_iterations` rounds.
inline RgbdScaleIcp rgbd_scale_icp(int max_iterations) {
  RgbdScaleIcp s;
  s.rejector.overlap = 1.0;
  s.options.max_iterations = max_iterations;
  s.options.rotation_epsilon = s.options.translation_epsilon = s.options.scale_epsilon = 1e-5;
  return s;
}

}  // namespace cadfit_test
