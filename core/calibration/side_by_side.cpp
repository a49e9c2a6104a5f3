#include "core/calibration/side_by_side.hpp"

#include <fmt/format.h>

namespace shimmercal::calibration {

std::optional<CalibrationParameters> alignment_reference_from(const CalibrationRun& run,
                                                              std::span<const CalibrationRun> related, Method method,
                                                              std::vector<std::string>& notes) {
  const auto ref = alignment_reference_sensor(run.device.hardware);
  if (!ref) return std::nullopt;
  for (const auto& other : related) {
    if (!other.latest("x+")) continue;  // not a face run
    CalibrationRun acc = other;
    acc.sensor = *ref;
    auto sol = solve(acc, method);
    if (!sol && method != Method::Shimmer) sol = solve(acc, Method::Shimmer);
    if (!sol) {
      notes.push_back(fmt::format("the {} of the related recording could not be solved ({}): {}",
                                  sensors::sensor_api_name(*ref), sol.error().code, sol.error().message));
      continue;
    }
    if (other.device.id != run.device.id)
      notes.push_back(fmt::format("the related recording is of device {}, not {}", other.device.id, run.device.id));
    return sol->parameters;
  }
  return std::nullopt;
}

std::vector<MethodOutcome> solve_side_by_side(const CalibrationRun& run, std::span<const Method> methods,
                                              std::span<const CalibrationRun> related) {
  std::vector<MethodOutcome> out;
  out.reserve(methods.size());
  for (Method m : methods) {
    SolveContext ctx;
    std::vector<std::string> notes;
    if (run.sensor == SensorKind::Mag) ctx.alignment_reference = alignment_reference_from(run, related, m, notes);
    // A related magnetometer run calibrates the magnetometer the best gyroscope solver measures
    // turns about the vertical with (without one it fits a circle to each such turn).
    if (run.sensor == SensorKind::Gyro && m == Method::Best) {
      for (const auto& other : related) {
        if (other.sensor != SensorKind::Mag || other.device.range_of(SensorKind::Mag) != run.device.range_of(SensorKind::Mag))
          continue;
        SolveContext mag_ctx;
        mag_ctx.alignment_reference = alignment_reference_from(other, related, Method::Best, notes);
        for (const auto& o : related) mag_ctx.related_runs.push_back(&o);
        if (auto sol = solve(other, Method::Best, mag_ctx)) {
          ctx.magnetometer = sol->parameters;
          break;
        }
      }
    }
    for (const auto& o : related) ctx.related_runs.push_back(&o);
    auto solution = solve(run, m, ctx);
    out.push_back(MethodOutcome{m, std::move(solution), std::move(notes)});
  }
  return out;
}

}  // namespace shimmercal::calibration
