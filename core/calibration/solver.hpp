#pragma once
// The one entry point from a captured run to parameters: solve(run, method, context).
// Method::Shimmer is the reference procedure of the user manual (Appendix III and IV,
// core/calibration/shimmer.hpp); Method::Best is the best-estimate family, provided by
// solve_best(). Both take the same inputs and return a Solution or a typed Error
// (codes in core/calibration/errors.hpp); no NaN ever leaves a solver.
#include <optional>
#include <vector>

#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"
#include "core/calibration/solution.hpp"
#include "core/util/error.hpp"

namespace shimmercal::calibration {

// What a solver may use besides the run itself.
struct SolveContext {
  // Calibrated parameters of the device's accelerometer that references alignment
  // (Shimmer3: wrAccel, Shimmer2/2r: lnAccel, see alignment_reference_sensor), if that
  // accelerometer has been calibrated ("in application" parameters).
  std::optional<CalibrationParameters> alignment_reference;
  // Calibrated parameters of the device's other accelerometer, when known (Shimmer3: lnAccel).
  // The best method takes a gyroscope's or magnetometer's gravity reference from a calibrated
  // accelerometer that streams in the run: the alignment reference first, else this one.
  std::optional<CalibrationParameters> other_accel;
  // Other runs of the same device (e.g. an accelerometer run's still intervals for the
  // magnetometer dip alignment, or gyro/mag runs' still intervals for the accelerometer fit).
  std::vector<const CalibrationRun*> related_runs;
  double gravity_mps2 = kStandardGravity;
  // Local field magnitude in gauss, when known (best method: output in Ga instead of units
  // of the local field).
  std::optional<double> field_gauss;
  // Calibrated parameters of the device's magnetometer at its current range ("in application"
  // or device parameters), when known. The best gyroscope solver measures the angle of a turn
  // about the vertical with the magnetometer: through these, else from the turn itself.
  std::optional<CalibrationParameters> magnetometer;
};

// Solves `run` (for run.sensor) with `method`.
Result<Solution> solve(const CalibrationRun& run, Method method, const SolveContext& ctx = {});

// The accelerometer whose alignment the magnetometer follows: wrAccel on Shimmer3 (same
// LSM303 die), lnAccel (the only accelerometer) on Shimmer2/2r; nullopt otherwise.
std::optional<sensors::SensorKind> alignment_reference_sensor(sensors::Hardware hw);

// Shimmer-compatible solvers, per sensor (dispatched by solve()).
Result<Solution> solve_shimmer(const CalibrationRun& run, const SolveContext& ctx = {});
Result<Solution> solve_shimmer_accel(const CalibrationRun& run, const SolveContext& ctx = {});  // lnAccel, wrAccel
Result<Solution> solve_shimmer_gyro(const CalibrationRun& run, const SolveContext& ctx = {});
Result<Solution> solve_shimmer_mag(const CalibrationRun& run, const SolveContext& ctx = {});

// The best-estimate solvers' context for a run (core/calibration/best.hpp).
struct BestContext;
BestContext best_context(const CalibrationRun& run, const SolveContext& ctx);

}  // namespace shimmercal::calibration
