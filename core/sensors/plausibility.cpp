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
  // The gain of sensor axis i is the length of row i of K R: the device format lets a row of
  // the alignment be longer or shorter than 1 with the sensitivity scaled the other way (the
  // best representation params.writeToDevice chooses does so), and that is the same gain.
  const Mat3 gain = stored.gain_matrix();
  for (int i = 0; i < 3; ++i) {
    const double expected = spec->defaults.sensitivity[i] * spec->defaults.alignment.row(i).norm();
    // A sensitivity the device format cannot hold (zero, negative) is no calibration either.
    const double ratio = (stored.sensitivity[i] > 0 ? 1.0 : -1.0) * gain.row(i).norm() / expected;
    if (std::isfinite(ratio) && ratio >= lowest && ratio <= highest) continue;
    // Name the range whose datasheet value it is, when it is one: the usual cause.
    std::string looks_like;
    for (const RangeSpec& other : sc->ranges) {
      if (other.code == range_code) continue;
      if (std::abs(gain.row(i).norm() / (other.defaults.sensitivity[i] * other.defaults.alignment.row(i).norm()) - 1.0) <
          0.02) {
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
