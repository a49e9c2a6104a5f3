// The plausibility check of stored parameters (core/sensors/plausibility.hpp): calibrations
// pass, another range's datasheet value in a range's slot is flagged with a message naming
// sensor, range, value and expected value; the emulated LogAndStream 0.x defaults of a new-IMU
// Shimmer3 are flagged in exactly the slots the firmware's generator fills wrongly.
#include <gtest/gtest.h>

#include "core/protocol/calibration_block.hpp"
#include "core/sensors/plausibility.hpp"
#include "core/sim/firmware_memory.hpp"

namespace shimmercal::sensors {
namespace {

CalibrationParameters datasheet(SensorKind s, Chip c, uint8_t code) { return *default_parameters(s, c, code); }

TEST(StoredPlausibility, DatasheetValuesAndCalibrationsPass) {
  for (const SensorChip& sc : all_sensor_chips()) {
    for (const RangeSpec& r : sc.ranges) {
      EXPECT_FALSE(check_stored_plausibility(sc.sensor, sc.chip, r.code, r.defaults))
          << chip_name(sc.chip) << " " << sc.range_label(r);
      CalibrationParameters calibrated = r.defaults;
      calibrated.sensitivity *= 1.12;  // a generous real calibration
      calibrated.offset.array() += 40;
      EXPECT_FALSE(check_stored_plausibility(sc.sensor, sc.chip, r.code, calibrated)) << chip_name(sc.chip);
      calibrated.sensitivity = r.defaults.sensitivity * 0.9;
      EXPECT_FALSE(check_stored_plausibility(sc.sensor, sc.chip, r.code, calibrated)) << chip_name(sc.chip);
    }
  }
}

// The best representation params.writeToDevice stores may trade a row's length against its
// sensitivity (rows of 0.6 to 1.27): the gain is the same and so is the verdict.
TEST(StoredPlausibility, ARowScaledAgainstItsSensitivityIsTheSameGain) {
  for (const SensorChip& sc : all_sensor_chips()) {
    for (const RangeSpec& r : sc.ranges) {
      CalibrationParameters stored = r.defaults;
      for (const double row_length : {0.6, 1.27}) {
        stored.alignment.row(0) = r.defaults.alignment.row(0) * row_length;
        stored.sensitivity[0] = r.defaults.sensitivity[0] / row_length;
        EXPECT_FALSE(check_stored_plausibility(sc.sensor, sc.chip, r.code, stored))
            << chip_name(sc.chip) << " " << sc.range_label(r) << " row length " << row_length;
      }
      // Another range's gain in this slot is flagged, however it is factorised.
      if (sc.ranges.size() > 1 && sc.sensor != SensorKind::Mag) {
        const RangeSpec& other = sc.ranges[r.code == sc.ranges[0].code ? 1 : 0];
        stored = other.defaults;
        stored.alignment.row(1) *= 0.7;
        stored.sensitivity[1] /= 0.7;
        const auto w = check_stored_plausibility(sc.sensor, sc.chip, r.code, stored);
        if (std::abs(other.defaults.sensitivity[1] / r.defaults.sensitivity[1] - 1.0) > 0.5) {
          EXPECT_TRUE(w) << chip_name(sc.chip) << " " << sc.range_label(r);
        }
      }
    }
  }
}

TEST(StoredPlausibility, AnotherRangesValueIsFlaggedAndNamed) {
  // LSM303AHTR: code 2 is ±4 g (836), code 3 is ±8 g (418).
  CalibrationParameters p = datasheet(SensorKind::WrAccel, Chip::LSM303AHTR, 2);
  p.sensitivity = Vec3(418, 418, 418);
  const auto w = check_stored_plausibility(SensorKind::WrAccel, Chip::LSM303AHTR, 2, p);
  ASSERT_TRUE(w);
  EXPECT_EQ(w->code, kImplausibleStoredParameters);
  EXPECT_NE(w->message.find("wide-range accelerometer"), std::string::npos) << w->message;
  EXPECT_NE(w->message.find("±4 g"), std::string::npos) << w->message;
  EXPECT_NE(w->message.find("418"), std::string::npos) << w->message;
  EXPECT_NE(w->message.find("836"), std::string::npos) << w->message;
  EXPECT_NE(w->message.find("datasheet value of the ±8 g range"), std::string::npos) << w->message;
  EXPECT_FALSE(w->hint.empty());
  // One axis off is enough; zero, negative and non-finite values are flagged too.
  p = datasheet(SensorKind::Gyro, Chip::MPU9250, 1);
  p.sensitivity[2] = 131;
  EXPECT_TRUE(check_stored_plausibility(SensorKind::Gyro, Chip::MPU9250, 1, p));
  for (const double bad : {0.0, -65.5, std::nan("")}) {
    p.sensitivity[2] = bad;
    EXPECT_TRUE(check_stored_plausibility(SensorKind::Gyro, Chip::MPU9250, 1, p)) << bad;
  }
  // Unknown range: nothing to compare with.
  EXPECT_FALSE(check_stored_plausibility(SensorKind::Gyro, Chip::MPU9250, 9, p));
}

TEST(StoredPlausibility, MagnetometerInLocalFieldUnitsPasses) {
  // Counts per local field unit: the gain times a 0.22..0.67 Ga field.
  for (const double field_gauss : {0.22, 0.45, 0.67}) {
    CalibrationParameters p = datasheet(SensorKind::Mag, Chip::LSM303DLHC, 1);
    p.sensitivity *= field_gauss;
    EXPECT_FALSE(check_stored_plausibility(SensorKind::Mag, Chip::LSM303DLHC, 1, p)) << field_gauss;
  }
  CalibrationParameters p = datasheet(SensorKind::Mag, Chip::LSM303DLHC, 1);
  p.sensitivity *= 0.05;
  EXPECT_TRUE(check_stored_plausibility(SensorKind::Mag, Chip::LSM303DLHC, 1, p));
}

// The emulator follows the LogAndStream 0.x generator (ShimmerCalib_default), which indexes its
// LSM303AHTR table by the LSM303DLHC range order (2, 4, 8, 16 g) while the dump's range is the
// AHTR's config value (0 = 2 g, 1 = 16 g, 2 = 4 g, 3 = 8 g): docs/emulator.md.
TEST(StoredPlausibility, NewImuLogAndStreamDefaultsAreFlaggedWhereTheGeneratorIsWrong) {
  sim::fw::CalibrationDump dump;
  dump.reset(3, sim::FirmwareVersion{});
  ChipSet chips = identify_chips(Hardware::Shimmer3, DaughterCard{31, 6, 0});
  ASSERT_EQ(chips.wr_accel, Chip::LSM303AHTR);
  sim::fw::write_default_calibration(dump, /*v1=*/false, chips);
  std::vector<std::string> flagged;
  for (const uint8_t code : {0, 1, 2, 3}) {
    const auto block = dump.read(sim::fw::kDumpWrAccel, code);
    ASSERT_TRUE(block) << int(code);
    const auto decoded = protocol::decode_calibration_block(*block, SensorKind::WrAccel, Hardware::Shimmer3);
    ASSERT_EQ(decoded.state, protocol::BlockState::Valid);
    if (check_stored_plausibility(SensorKind::WrAccel, Chip::LSM303AHTR, code, decoded.parameters))
      flagged.push_back(find_sensor_chip(SensorKind::WrAccel, Chip::LSM303AHTR)->range_label(
          *find_sensor_chip(SensorKind::WrAccel, Chip::LSM303AHTR)->find_code(code)));
  }
  EXPECT_EQ(flagged, (std::vector<std::string>{"±16 g", "±4 g", "±8 g"}));
}

}  // namespace
}  // namespace shimmercal::sensors
