#include "core/procedure/step_support.hpp"

#include <fmt/format.h>

#include "core/calibration/errors.hpp"

namespace shimmercal::procedure {

namespace codes = calibration::codes;

std::optional<calibration::Calibrator> datasheet_calibrator(const calibration::DeviceInfo& device, SensorKind sensor) {
  const auto ds = calibration::datasheet_for(device, sensor);
  if (!ds) return std::nullopt;
  auto cal = calibration::Calibrator::create(ds->defaults());
  if (!cal) return std::nullopt;
  return *cal;
}

Error not_streaming(SensorKind sensor, std::string_view step) {
  return make_error(codes::kSensorNotStreaming,
                    fmt::format("{} needs the {}, which is not streaming", step, sensors::sensor_display_name(sensor)),
                    fmt::format("enable the {} for streaming and begin {} again", sensors::sensor_display_name(sensor),
                                step));
}

Error no_stillness_sensor(std::string_view step) {
  return make_error(codes::kSensorNotStreaming,
                    fmt::format("{} waits for the device to be still, but neither an accelerometer nor the gyroscope "
                                "is streaming",
                                step),
                    "enable an accelerometer or the gyroscope for streaming and begin the step again");
}

Error step_timeout(std::string_view step, double limit_s) {
  return make_error(codes::kStepTimeout, fmt::format("{} did not end within {:.0f} s", step, limit_s),
                    fmt::format("begin {} again and end it (endStep) when the movement is done", step));
}

}  // namespace shimmercal::procedure
