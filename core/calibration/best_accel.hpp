#pragma once
// Best-estimate accelerometer calibration (lnAccel or wrAccel).
//
// 1. Static poses: the latest capture of each face, every "pose" step, the still stretches of
//    the run's other steps and of the related runs' steps (gyroscope and magnetometer runs
//    hold still between their turns).
// 2. Sphere-constraint fit |T (u_i - b)| = g over the pose means, weighted by each mean's
//    measured noise: offset, gains and non-orthogonality (symmetric T, 9 parameters) with 12
//    or more poses; offset and gains only (6) with fewer, the non-orthogonality is then
//    neither estimated nor claimed (its typical size enters the predicted error).
// 3. Rotation to the case frame by weighted Kabsch/Wahba of the calibrated face vectors onto
//    the known face directions (±g along the case axes). Without two non-parallel faces the
//    datasheet orientation is kept.
// Output M = (Q T)⁻¹ in the Shimmer form, SDs from the fit's covariance, predicted |g| and
// direction errors, per-face residuals.
#include "core/calibration/best.hpp"

namespace shimmercal::calibration {

Result<Solution> solve_best_accel(const CalibrationRun& run, const BestContext& ctx = {});

}  // namespace shimmercal::calibration
