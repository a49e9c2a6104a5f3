#pragma once
// Best-estimate gyroscope calibration.
//
// 1. Still stretches of every step (accelerometer + gyroscope stillness). Each gives a bias
//    sample; the bias during motion is interpolated linearly in time between the neighbouring
//    stretches, so warm-up drift does not leak into the integrals. The output offset is the
//    bias at the end of the run (a weighted linear trend when the drift is significant).
// 2. Transitions: the bias-corrected rates between two consecutive still stretches of a step.
//    Each "rotate-x|y|z" step gives one (first to last stretch), a "multi-pose" step one per
//    turn between its static poses.
// 3. One weighted least-squares problem in G = (K R)⁻¹ (9 parameters):
//    - gravity residuals (imu_tk principle): the rotation integrated from the rates, applied
//      to the gravity direction before a transition, must give the one after it. For a
//      Shimmer 360 deg turn this is the closure error, measured instead of assumed.
//    - for the Shimmer turns, priors that the turn is 360 deg (SD 2 deg, what users achieve) about
//      the named case axis (SD 1 deg): with gravity they only decide what gravity cannot see
//      (the closure of a turn about the vertical and the axis tilt).
//    Gauss-Newton/LM with an analytic Jacobian of the integrated rotation.
// Output M = G⁻¹ in the Shimmer form, SDs from the covariance, predicted scale and axis errors.
#include "core/calibration/best.hpp"

namespace shimmercal::calibration {

Result<Solution> solve_best_gyro(const CalibrationRun& run, const BestContext& ctx = {});

}  // namespace shimmercal::calibration
