#pragma once
// Sensor kinds, chips, ranges and the datasheet default calibration of every chip and
// range (user manual Appendix I). Parameters are always keyed by (sensor, range).
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>

#include "core/calibration/parameters.hpp"
#include "core/util/error.hpp"

namespace shimmercal::sensors {

using calibration::CalibrationParameters;

// Hardware version byte of the 0x3F / 0x24 response.
enum class Hardware : uint8_t {
  Shimmer1 = 0,
  Shimmer2 = 1,
  Shimmer2r = 2,
  Shimmer3 = 3,
  Sr30 = 4,
  Shimmer3R = 10,
};
std::string_view hardware_name(Hardware hw);  // "Shimmer3"
std::optional<Hardware> hardware_from_byte(uint8_t b);
std::optional<Hardware> parse_hardware(std::string_view name);  // inverse of hardware_name

// The four calibratable sensors. Shimmer2/2r have one (analog) accelerometer, which uses the
// same calibration slot and opcodes as the Shimmer3 low-noise accelerometer; we call it
// lnAccel on every hardware (the API also accepts "accel").
enum class SensorKind : uint8_t { LnAccel, WrAccel, Gyro, Mag };
inline constexpr SensorKind kAllSensorKinds[] = {SensorKind::LnAccel, SensorKind::WrAccel,
                                                 SensorKind::Gyro, SensorKind::Mag};
std::string_view sensor_api_name(SensorKind s);     // "lnAccel", "wrAccel", "gyro", "mag"
std::string_view sensor_display_name(SensorKind s); // "low-noise accelerometer", ...
std::optional<SensorKind> parse_sensor_kind(std::string_view name);

enum class Chip : uint8_t {
  MMA7260,       // Shimmer2 accelerometer (1.5/2/4/6 g)
  MMA7361,       // Shimmer2r accelerometer (1.5/6 g only, manual Table 3)
  Shimmer2Gyro,  // Shimmer2/2r analog gyroscope (500 deg/s)
  HMC5843,       // Shimmer2/2r old magnetometer
  HMC5883L,      // Shimmer2/2r new magnetometer
  KXRB5_2042,    // Shimmer3 low-noise accelerometer, old IMU boards
  KXTC9_2050,    // Shimmer3 low-noise accelerometer, new IMU boards
  LSM303DLHC,    // Shimmer3 wide-range accelerometer + magnetometer, old IMU boards
  LSM303AHTR,    // Shimmer3 wide-range accelerometer + magnetometer, new IMU boards
  MPU9150,       // Shimmer3 gyroscope, old IMU boards
  MPU9250,       // Shimmer3 gyroscope, new IMU boards
};
std::string_view chip_name(Chip c);  // "KXRB5-2042"
std::optional<Chip> parse_chip(std::string_view name);

enum class Unit : uint8_t { MetresPerSecondSquared, DegreesPerSecond, Gauss };
std::string_view unit_symbol(Unit u);  // "m/s^2", "deg/s", "Ga"

// One range of one chip: the configuration code the device takes, the full scale in
// natural units (g, deg/s, gauss) and the datasheet default parameters for that range.
struct RangeSpec {
  uint8_t code;
  double full_scale;
  CalibrationParameters defaults;
};

// The table of one sensor function of one chip (LSM303DLHC has an accelerometer and a
// magnetometer table).
struct SensorChip {
  SensorKind sensor;
  Chip chip;
  Unit unit;
  std::string_view full_scale_unit;  // "g", "deg/s", "Ga"
  std::span<const RangeSpec> ranges; // in order of increasing full scale
  uint8_t default_code;              // range after a configuration reset
  // Per-sample standard deviation (natural units: m/s^2, deg/s) that this sensor stays below
  // at rest: the datasheet noise with a margin of about 2. It seeds stillness detection until
  // the device's own noise has been measured; empty for the magnetometers (not used there).
  std::optional<double> rest_noise_sd;

  const RangeSpec* find_code(uint8_t code) const;
  // Accepts the full scale with a small tolerance (1.3 matches 1.3 Ga).
  const RangeSpec* find_full_scale(double full_scale) const;
  const RangeSpec& default_range() const { return *find_code(default_code); }
  std::string range_label(const RangeSpec& r) const;  // "±2 g", "±500 deg/s", "±1.3 Ga"
  // Every range with its code, for messages: "±2 g (code 0), ±4 g (code 2), ...".
  std::string allowed_ranges() const;
  // The range a request names by full scale in natural units or by code (one of the two).
  // Error "invalidRange" saying which ranges the chip has.
  Result<const RangeSpec*> select_range(std::optional<double> full_scale, std::optional<int> code) const;
};

// nullptr when the chip has no such sensor (e.g. MPU9150 magnetometer is not calibrated here).
const SensorChip* find_sensor_chip(SensorKind sensor, Chip chip);
std::span<const SensorChip> all_sensor_chips();

// Daughter-card identification (0x66 response bytes 0..2).
struct DaughterCard {
  uint8_t board_id = 0;          // SR number, e.g. 31 (IMU), 47 (ExG), 48 (GSR+), 49 (Bridge amp)
  uint8_t revision = 0;
  uint8_t special_revision = 0;  // 171 marks a board with the new IMU chips
};

// Shimmer3 IMU generation from the board revision (manual Table 2).
enum class ImuGeneration : uint8_t { Old, New };
ImuGeneration shimmer3_imu_generation(const DaughterCard& card);

// The chip of each calibratable sensor of a device; empty when the hardware lacks it.
struct ChipSet {
  std::optional<Chip> ln_accel, wr_accel, gyro, mag;
  std::optional<Chip> of(SensorKind s) const;
};

// Chips of a device from its hardware version and (Shimmer3) daughter card (manual
// Tables 1-2). Shimmer2/2r magnetometer chips cannot be told apart over the protocol:
// Shimmer2 defaults to HMC5843, Shimmer2r to HMC5883L (the official hosts' choice);
// `shimmer2_mag` overrides it.
ChipSet identify_chips(Hardware hw, std::optional<DaughterCard> card,
                       std::optional<Chip> shimmer2_mag = std::nullopt);

// Output limits of one sensor channel in raw counts. A sample at a limit is saturated (its
// true value may lie beyond). An axis of a Shimmer2r or LSM303DLHC magnetometer that
// overflows reads `overflow_value` instead (-4096, manual §7.6).
struct SampleLimits {
  int32_t min = -32768;
  int32_t max = 32767;
  std::optional<int32_t> overflow_value;

  bool saturated(int32_t v) const { return v <= min || v >= max || (overflow_value && v == *overflow_value); }
  // A reading with an axis at the overflow marker (magnetometers whose field exceeds the range).
  bool overflowed(const Raw3& r) const {
    return overflow_value && (r[0] == *overflow_value || r[1] == *overflow_value || r[2] == *overflow_value);
  }
};
// The limits of a chip's sensor: 12-bit MSP430 ADC (0..4095) for the analog sensors,
// 12-bit signed with overflow marker for HMC5843/HMC5883L and the LSM303DLHC magnetometer,
// 16-bit signed otherwise.
SampleLimits sample_limits(SensorKind sensor, Chip chip);

// Default parameters of (sensor, chip, range code); nullopt for an unknown combination.
std::optional<CalibrationParameters> default_parameters(SensorKind sensor, Chip chip, uint8_t range_code);

}  // namespace shimmercal::sensors
