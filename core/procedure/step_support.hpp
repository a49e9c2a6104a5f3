#pragma once
// Pieces the step runners share (internal to core/procedure): datasheet calibrators, running
// means of raw readings and the errors every step can end with.
#include <cstddef>
#include <optional>

#include "core/calibration/captures.hpp"
#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"
#include "core/util/error.hpp"

namespace shimmercal::procedure {

using sensors::SensorKind;

// Datasheet calibration of a sensor of the device at its recorded range (nullopt when the chip
// or range is unknown): what the procedures judge faces and turns with.
std::optional<calibration::Calibrator> datasheet_calibrator(const calibration::DeviceInfo& device, SensorKind sensor);

// Running mean of raw readings.
struct RawMean {
  Vec3 sum = Vec3::Zero();
  std::size_t n = 0;
  void add(const Raw3& r) {
    sum += to_vec3(r);
    ++n;
  }
  Vec3 mean() const { return n ? Vec3(sum / double(n)) : Vec3(Vec3::Zero()); }
  void clear() { *this = {}; }
};

// "the low-noise accelerometer is not streaming" with a hint to enable it.
Error not_streaming(SensorKind sensor, std::string_view step);
// No accelerometer and no gyroscope in the stream: stillness cannot be judged.
Error no_stillness_sensor(std::string_view step);
// A rotation step that ran past its time limit.
Error step_timeout(std::string_view step, double limit_s);

}  // namespace shimmercal::procedure
