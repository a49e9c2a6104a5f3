#pragma once
// Best-estimate magnetometer calibration.
//
// 1. Samples: every magnetometer reading of the run (rotation and static poses); overflow
//    readings (-4096 on the 12-bit chips) are dropped and reported.
// 2. Coverage first: a sphere fit with the datasheet shape (robust on any data) gives field
//    directions for an equal-area coverage map and the pole gaps.
// 3. Model order by coverage: good coverage -> Li-Griffiths algebraic fit refined by geometric
//    Levenberg-Marquardt (offset, gains, soft iron: 9 parameters); poor coverage -> the lower
//    of offset + per-axis gains (6) and offset + overall scale (4) whose predicted error,
//    including the typical size of what it leaves out, is smaller; too little coverage (a
//    yaw-only rotation) is refused: its fit residual is small but its parameters are not.
// 4. Field-magnitude outliers (a nearby magnet or metal) are removed and the fit repeated.
// 5. Rotation to the case frame from the constant dip angle: over the static poses (this run's
//    "pose" steps and still stretches, related runs' faces and poses) a_i · (Q m_i) is the
//    same, a = calibrated gravity direction. Linear homogeneous solve (>= 10 poses) or the
//    datasheet mounting as start, then Gauss-Newton on (rotation, dip).
// Output M = (Q T)⁻¹ in the Shimmer form (R carries soft iron and alignment), in local-field
// units (or Ga when BestContext::field_gauss is set).
#include "core/calibration/best.hpp"

namespace shimmercal::calibration {

Result<Solution> solve_best_mag(const CalibrationRun& run, const BestContext& ctx = {});

}  // namespace shimmercal::calibration
