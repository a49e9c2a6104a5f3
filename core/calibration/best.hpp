#pragma once
// Best-estimate calibration (calibration.md §8): the entry point and what it needs besides the
// run. solve_best() dispatches on run.sensor to solve_best_accel / solve_best_gyro /
// solve_best_mag (best_accel.hpp, best_gyro.hpp, best_mag.hpp). Every solver returns
// parameters in the Shimmer form (b, K, R), their standard deviations, quality figures in user
// units and warnings with stable codes, or an Error when the data is useless. The codes and
// figures are listed in docs/calibration.md, section "Best estimate".
#include <optional>
#include <vector>

#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"
#include "core/calibration/solution.hpp"
#include "core/util/error.hpp"

namespace shimmercal::calibration {

struct BestContext {
  // Calibrated parameters of one accelerometer of the device (`accel_sensor`): its frame is the
  // case frame that the gyroscope's gravity reference and the magnetometer's dip alignment use.
  // Without it, an accelerometer run among `related_runs` is solved for it, else the datasheet
  // defaults are used (with a warning).
  std::optional<CalibrationParameters> accel;
  SensorKind accel_sensor = SensorKind::LnAccel;
  // Other runs of the same device (views, the caller keeps them alive). Their still intervals
  // add static poses to an accelerometer fit; an accelerometer run's face captures add
  // alignment poses to a magnetometer fit.
  std::vector<const CalibrationRun*> related_runs;
  double gravity_mps2 = kStandardGravity;
  // Local field magnitude in gauss, when known: the magnetometer output is then in Ga
  // (otherwise in units of the local field, the manual's convention).
  std::optional<double> field_gauss;
  // Calibrated parameters of the device's magnetometer at the range of the run, when known: the
  // gyroscope measures the angle of a turn about the vertical through them (else from a circle
  // fitted to the turn's readings).
  std::optional<CalibrationParameters> mag;
};

Result<Solution> solve_best(const CalibrationRun& run, const BestContext& ctx = {});

}  // namespace shimmercal::calibration
