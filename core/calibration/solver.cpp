#include "core/calibration/solver.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/best.hpp"
#include "core/calibration/errors.hpp"
#include "core/protocol/device_representation.hpp"

namespace shimmercal::calibration {
namespace {

// The last line of defence for "no NaN ever leaves core", whichever solver ran.
Result<Solution> checked(Result<Solution> r) {
  if (!r) return r;
  const Solution& s = r.value();
  const auto& p = s.parameters;
  bool finite = p.offset.allFinite() && p.sensitivity.allFinite() && p.alignment.allFinite();
  for (const auto& q : s.quality) finite = finite && std::isfinite(q.value);
  if (s.uncertainty) {
    const auto& u = *s.uncertainty;
    finite = finite && u.offset_sd.allFinite() && u.sensitivity_sd.allFinite() && u.alignment_sd.allFinite();
  }
  if (!finite)
    return make_error(codes::kNonFinite,
                      fmt::format("the {} solver produced a non-finite number", method_name(s.method)),
                      "the captured data is degenerate; repeat the calibration steps");
  return r;
}

// A sensor the hardware is known not to have (e.g. a wide-range accelerometer run of a
// Shimmer2r). Unknown hardware passes: the solvers then warn that datasheet checks are off.
Result<void> check_sensor_exists(const CalibrationRun& run) {
  const auto known = sensors::identify_chips(run.device.hardware, std::nullopt);
  const bool hardware_known = known.ln_accel || known.wr_accel || known.gyro || known.mag;
  if (hardware_known && !known.of(run.sensor))
    return make_error(codes::kUnsupportedSensor,
                      fmt::format("a {} has no {}", sensors::hardware_name(run.device.hardware),
                                  sensors::sensor_display_name(run.sensor)),
                      "choose a sensor the device has");
  return {};
}

// Every solution says what storing it on the device costs (as_stored_* figures, and the
// storageCostsAccuracy warning when that is more than its own predicted error).
Result<Solution> with_storage_report(Result<Solution> r, const CalibrationRun& run) {
  if (r) protocol::report_storage(*r, run.device.hardware);
  return r;
}

}  // namespace

std::optional<sensors::SensorKind> alignment_reference_sensor(sensors::Hardware hw) {
  switch (hw) {
    case sensors::Hardware::Shimmer3: return sensors::SensorKind::WrAccel;
    case sensors::Hardware::Shimmer2:
    case sensors::Hardware::Shimmer2r: return sensors::SensorKind::LnAccel;
    default: return std::nullopt;
  }
}

Result<Solution> solve(const CalibrationRun& run, Method method, const SolveContext& ctx) {
  if (auto r = check_sensor_exists(run); !r) return r.error();
  switch (method) {
    case Method::Shimmer: return with_storage_report(checked(solve_shimmer(run, ctx)), run);
    case Method::Best: return with_storage_report(checked(solve_best(run, best_context(run, ctx))), run);
  }
  return make_error(codes::kMethodUnavailable, "unknown calibration method", "use shimmer or best");
}

Result<Solution> solve_shimmer(const CalibrationRun& run, const SolveContext& ctx) {
  switch (run.sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return solve_shimmer_accel(run, ctx);
    case SensorKind::Gyro: return solve_shimmer_gyro(run, ctx);
    case SensorKind::Mag: return solve_shimmer_mag(run, ctx);
  }
  return make_error(codes::kUnsupportedSensor, "unknown sensor");
}

BestContext best_context(const CalibrationRun& run, const SolveContext& ctx) {
  BestContext best;
  const SensorKind reference = alignment_reference_sensor(run.device.hardware).value_or(SensorKind::LnAccel);
  const SensorKind other = reference == SensorKind::LnAccel ? SensorKind::WrAccel : SensorKind::LnAccel;
  auto streams = [&run](SensorKind s) {
    return std::any_of(run.steps.begin(), run.steps.end(), [s](const StepCapture& st) { return st.of(s).size() > 0; });
  };
  // A calibrated accelerometer is only of use to the best solvers when it streams in the run.
  if (ctx.other_accel && !(ctx.alignment_reference && streams(reference)) && streams(other)) {
    best.accel = ctx.other_accel;
    best.accel_sensor = other;
  } else {
    best.accel = ctx.alignment_reference;
    best.accel_sensor = reference;
  }
  best.related_runs = ctx.related_runs;
  best.gravity_mps2 = ctx.gravity_mps2;
  best.field_gauss = ctx.field_gauss;
  best.mag = ctx.magnetometer;
  return best;
}

}  // namespace shimmercal::calibration
