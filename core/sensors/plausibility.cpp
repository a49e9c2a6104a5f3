#include "core/sensors/plausibility.hpp"

#include <fmt/format.h>

#include <cmath>

namespace shimmercal::sensors {

std::optional<calibration::Warning> check_stored_plausibility(SensorKind sensor, Chip chip, uint8_t range_code,
                                                              const calibration::CalibrationParameters& stored) {
  const SensorChip* sc = find_sensor_chip(sensor, chip);
  const RangeSpec* spec = sc ? sc->find_code(range_code) : nullptr;
  if (!spec) return std::nullopt;
  const double lowest = sensor == SensorKind::Mag ? kPlausibleLocalFieldMinGauss / kPlausibleSensitivityFactor
                                                  : 1.0 / kPlausibleSensitivityFactor;
  const double highest = kPlausibleSensitivityFactor;
  const char* axes = "xyz";
  for (int i = 0; i < 3; ++i) {
    const double expected = spec->defaults.sensitivity[i];
    const double ratio = stored.sensitivity[i] / expected;
    if (std::isfinite(ratio) && ratio >= lowest && ratio <= highest) continue;
    // Name the range whose datasheet value it is, when it is one: the usual cause.
    std::string looks_like;
    for (const RangeSpec& other : sc->ranges) {
      if (other.code == range_code) continue;
      if (std::abs(stored.sensitivity[i] / other.defaults.sensitivity[i] - 1.0) < 0.02) {
        looks_like = fmt::format("; it is the datasheet value of the {} range", sc->range_label(other));
        break;
      }
    }
    return calibration::Warning{
        kImplausibleStoredParameters,
        fmt::format("the {} ({}) stored at {} has sensitivity {:g} on axis {} ({:g} {:g} {:g}), {:.2g} times the "
                    "datasheet value {:g} for that range{}: these are not this range's parameters",
                    sensor_display_name(sensor), chip_name(chip), sc->range_label(*spec), stored.sensitivity[i],
                    axes[i], stored.sensitivity[0], stored.sensitivity[1], stored.sensitivity[2], ratio, expected,
                    looks_like),
        "do not use them as a calibration: calibrate this range (or load a parameter file) and write it with "
        "params.writeToDevice; until then the datasheet values (params.get source defaults) are closer"};
  }
  return std::nullopt;
}

}  // namespace shimmercal::sensors
