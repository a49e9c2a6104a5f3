// One test per row of every table in the user manual's Appendix I, plus chip
// identification (manual Tables 1-2).
#include <gtest/gtest.h>

#include "core/sensors/sensors.hpp"

namespace shimmercal::sensors {
namespace {

struct Row {
  const char* table;
  SensorKind sensor;
  Chip chip;
  uint8_t code;
  double full_scale;
  double offset;
  double kx, ky, kz;
  int align[9];
};

constexpr int kS2Accel[9] = {-1, 0, 0, 0, -1, 0, 0, 0, 1};
constexpr int kS2Gyro[9] = {0, -1, 0, -1, 0, 0, 0, 0, -1};
constexpr int kS2Mag[9] = {1, 0, 0, 0, 1, 0, 0, 0, -1};
constexpr int kKionix[9] = {0, -1, 0, -1, 0, 0, 0, 0, -1};
constexpr int kDlhc[9] = {-1, 0, 0, 0, 1, 0, 0, 0, -1};
constexpr int kAhtr[9] = {0, -1, 0, 1, 0, 0, 0, 0, -1};

#define ALIGN(a) {a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8]}
const Row kRows[] = {
    // Table 4, Shimmer2 accelerometer (all four ranges) and Shimmer2r (1.5 g and 6 g)
    {"T4 S2 1.5g", SensorKind::LnAccel, Chip::MMA7260, 0, 1.5, 2048, 101, 101, 101, ALIGN(kS2Accel)},
    {"T4 S2 2g", SensorKind::LnAccel, Chip::MMA7260, 1, 2.0, 2048, 76, 76, 76, ALIGN(kS2Accel)},
    {"T4 S2 4g", SensorKind::LnAccel, Chip::MMA7260, 2, 4.0, 2048, 38, 38, 38, ALIGN(kS2Accel)},
    {"T4 S2 6g", SensorKind::LnAccel, Chip::MMA7260, 3, 6.0, 2048, 25, 25, 25, ALIGN(kS2Accel)},
    {"T4 S2r 1.5g", SensorKind::LnAccel, Chip::MMA7361, 0, 1.5, 2048, 101, 101, 101, ALIGN(kS2Accel)},
    {"T4 S2r 6g", SensorKind::LnAccel, Chip::MMA7361, 3, 6.0, 2048, 25, 25, 25, ALIGN(kS2Accel)},
    // Table 5, Shimmer2/2r gyroscope
    {"T5 500dps", SensorKind::Gyro, Chip::Shimmer2Gyro, 0, 500, 1843, 2.73, 2.73, 2.73, ALIGN(kS2Gyro)},
    // Table 6, HMC5843
    {"T6 0.7Ga", SensorKind::Mag, Chip::HMC5843, 0, 0.7, 0, 1620, 1620, 1620, ALIGN(kS2Mag)},
    {"T6 1.0Ga", SensorKind::Mag, Chip::HMC5843, 1, 1.0, 0, 1300, 1300, 1300, ALIGN(kS2Mag)},
    {"T6 1.5Ga", SensorKind::Mag, Chip::HMC5843, 2, 1.5, 0, 970, 970, 970, ALIGN(kS2Mag)},
    {"T6 2.0Ga", SensorKind::Mag, Chip::HMC5843, 3, 2.0, 0, 780, 780, 780, ALIGN(kS2Mag)},
    {"T6 3.2Ga", SensorKind::Mag, Chip::HMC5843, 4, 3.2, 0, 530, 530, 530, ALIGN(kS2Mag)},
    {"T6 3.8Ga", SensorKind::Mag, Chip::HMC5843, 5, 3.8, 0, 460, 460, 460, ALIGN(kS2Mag)},
    {"T6 4.5Ga", SensorKind::Mag, Chip::HMC5843, 6, 4.5, 0, 390, 390, 390, ALIGN(kS2Mag)},
    // Table 7, HMC5883L
    {"T7 0.88Ga", SensorKind::Mag, Chip::HMC5883L, 0, 0.88, 0, 1370, 1370, 1370, ALIGN(kS2Mag)},
    {"T7 1.3Ga", SensorKind::Mag, Chip::HMC5883L, 1, 1.3, 0, 1090, 1090, 1090, ALIGN(kS2Mag)},
    {"T7 1.9Ga", SensorKind::Mag, Chip::HMC5883L, 2, 1.9, 0, 820, 820, 820, ALIGN(kS2Mag)},
    {"T7 2.5Ga", SensorKind::Mag, Chip::HMC5883L, 3, 2.5, 0, 660, 660, 660, ALIGN(kS2Mag)},
    {"T7 4.0Ga", SensorKind::Mag, Chip::HMC5883L, 4, 4.0, 0, 440, 440, 440, ALIGN(kS2Mag)},
    {"T7 4.7Ga", SensorKind::Mag, Chip::HMC5883L, 5, 4.7, 0, 390, 390, 390, ALIGN(kS2Mag)},
    {"T7 5.6Ga", SensorKind::Mag, Chip::HMC5883L, 6, 5.6, 0, 330, 330, 330, ALIGN(kS2Mag)},
    {"T7 8.1Ga", SensorKind::Mag, Chip::HMC5883L, 7, 8.1, 0, 230, 230, 230, ALIGN(kS2Mag)},
    // Tables 8-9, Shimmer3 low-noise accelerometers
    {"T8 KXRB5-2042", SensorKind::LnAccel, Chip::KXRB5_2042, 0, 2, 2047, 83, 83, 83, ALIGN(kKionix)},
    {"T9 KXTC9-2050", SensorKind::LnAccel, Chip::KXTC9_2050, 0, 2, 2253, 92, 92, 92, ALIGN(kKionix)},
    // Table 10, LSM303DLHC accelerometer
    {"T10 2g", SensorKind::WrAccel, Chip::LSM303DLHC, 0, 2, 0, 1631, 1631, 1631, ALIGN(kDlhc)},
    {"T10 4g", SensorKind::WrAccel, Chip::LSM303DLHC, 1, 4, 0, 815, 815, 815, ALIGN(kDlhc)},
    {"T10 8g", SensorKind::WrAccel, Chip::LSM303DLHC, 2, 8, 0, 408, 408, 408, ALIGN(kDlhc)},
    {"T10 16g", SensorKind::WrAccel, Chip::LSM303DLHC, 3, 16, 0, 135, 135, 135, ALIGN(kDlhc)},
    // Table 11, LSM303AHTR accelerometer (FS codes 0, 2, 3, 1)
    {"T11 2g", SensorKind::WrAccel, Chip::LSM303AHTR, 0, 2, 0, 1671, 1671, 1671, ALIGN(kAhtr)},
    {"T11 4g", SensorKind::WrAccel, Chip::LSM303AHTR, 2, 4, 0, 836, 836, 836, ALIGN(kAhtr)},
    {"T11 8g", SensorKind::WrAccel, Chip::LSM303AHTR, 3, 8, 0, 418, 418, 418, ALIGN(kAhtr)},
    {"T11 16g", SensorKind::WrAccel, Chip::LSM303AHTR, 1, 16, 0, 209, 209, 209, ALIGN(kAhtr)},
    // Table 12, MPU9150 and MPU9250 gyroscope
    {"T12 9150 250", SensorKind::Gyro, Chip::MPU9150, 0, 250, 0, 131, 131, 131, ALIGN(kKionix)},
    {"T12 9150 500", SensorKind::Gyro, Chip::MPU9150, 1, 500, 0, 65.5, 65.5, 65.5, ALIGN(kKionix)},
    {"T12 9150 1000", SensorKind::Gyro, Chip::MPU9150, 2, 1000, 0, 32.8, 32.8, 32.8, ALIGN(kKionix)},
    {"T12 9150 2000", SensorKind::Gyro, Chip::MPU9150, 3, 2000, 0, 16.4, 16.4, 16.4, ALIGN(kKionix)},
    {"T12 9250 250", SensorKind::Gyro, Chip::MPU9250, 0, 250, 0, 131, 131, 131, ALIGN(kKionix)},
    {"T12 9250 500", SensorKind::Gyro, Chip::MPU9250, 1, 500, 0, 65.5, 65.5, 65.5, ALIGN(kKionix)},
    {"T12 9250 1000", SensorKind::Gyro, Chip::MPU9250, 2, 1000, 0, 32.8, 32.8, 32.8, ALIGN(kKionix)},
    {"T12 9250 2000", SensorKind::Gyro, Chip::MPU9250, 3, 2000, 0, 16.4, 16.4, 16.4, ALIGN(kKionix)},
    // Table 13, LSM303DLHC magnetometer (gain codes 1..7; lower Z gain)
    {"T13 1.3Ga", SensorKind::Mag, Chip::LSM303DLHC, 1, 1.3, 0, 1100, 1100, 980, ALIGN(kDlhc)},
    {"T13 1.9Ga", SensorKind::Mag, Chip::LSM303DLHC, 2, 1.9, 0, 855, 855, 760, ALIGN(kDlhc)},
    {"T13 2.5Ga", SensorKind::Mag, Chip::LSM303DLHC, 3, 2.5, 0, 670, 670, 600, ALIGN(kDlhc)},
    {"T13 4.0Ga", SensorKind::Mag, Chip::LSM303DLHC, 4, 4.0, 0, 450, 450, 400, ALIGN(kDlhc)},
    {"T13 4.7Ga", SensorKind::Mag, Chip::LSM303DLHC, 5, 4.7, 0, 400, 400, 355, ALIGN(kDlhc)},
    {"T13 5.6Ga", SensorKind::Mag, Chip::LSM303DLHC, 6, 5.6, 0, 330, 330, 295, ALIGN(kDlhc)},
    {"T13 8.1Ga", SensorKind::Mag, Chip::LSM303DLHC, 7, 8.1, 0, 230, 230, 205, ALIGN(kDlhc)},
    // Table 14, LSM303AHTR magnetometer
    {"T14 49.152Ga", SensorKind::Mag, Chip::LSM303AHTR, 0, 49.152, 0, 667, 667, 667, ALIGN(kAhtr)},
};
#undef ALIGN

class DefaultTableRow : public ::testing::TestWithParam<Row> {};

TEST_P(DefaultTableRow, MatchesManual) {
  const Row& row = GetParam();
  const SensorChip* sc = find_sensor_chip(row.sensor, row.chip);
  ASSERT_NE(sc, nullptr) << row.table;
  const RangeSpec* by_code = sc->find_code(row.code);
  ASSERT_NE(by_code, nullptr) << row.table;
  EXPECT_EQ(sc->find_full_scale(row.full_scale), by_code) << row.table;
  EXPECT_DOUBLE_EQ(by_code->full_scale, row.full_scale);
  const auto& p = by_code->defaults;
  EXPECT_EQ(p.offset, Vec3::Constant(row.offset)) << row.table;
  EXPECT_EQ(p.sensitivity, Vec3(row.kx, row.ky, row.kz)) << row.table;
  for (int i = 0; i < 9; ++i) EXPECT_EQ(p.alignment(i / 3, i % 3), row.align[i]) << row.table << " element " << i;
  const auto via_lookup = default_parameters(row.sensor, row.chip, row.code);
  ASSERT_TRUE(via_lookup.has_value());
  EXPECT_EQ(*via_lookup, p);
}

INSTANTIATE_TEST_SUITE_P(AppendixI, DefaultTableRow, ::testing::ValuesIn(kRows),
                         [](const auto& row_info) {
                           std::string n = row_info.param.table;
                           for (char& c : n)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

TEST(SensorTables, EveryTableIsCoveredAndHasNoExtraRanges) {
  std::size_t ranges = 0;
  for (const auto& sc : all_sensor_chips()) {
    ranges += sc.ranges.size();
    EXPECT_NE(sc.find_code(sc.default_code), nullptr) << chip_name(sc.chip);
  }
  EXPECT_EQ(ranges, std::size(kRows));
}

TEST(SensorTables, UnknownRangesAreRefused) {
  EXPECT_FALSE(default_parameters(SensorKind::LnAccel, Chip::MMA7361, 1).has_value());  // 2 g: not on 2r
  EXPECT_FALSE(default_parameters(SensorKind::Mag, Chip::LSM303DLHC, 0).has_value());
  EXPECT_FALSE(default_parameters(SensorKind::Gyro, Chip::MPU9150, 4).has_value());
  EXPECT_FALSE(default_parameters(SensorKind::WrAccel, Chip::KXRB5_2042, 0).has_value());
  EXPECT_EQ(find_sensor_chip(SensorKind::LnAccel, Chip::LSM303DLHC), nullptr);
}

TEST(SensorTables, RangeLabels) {
  const auto* sc = find_sensor_chip(SensorKind::Mag, Chip::LSM303DLHC);
  ASSERT_NE(sc, nullptr);
  EXPECT_EQ(sc->range_label(*sc->find_code(1)), "±1.3 Ga");
  const auto* g = find_sensor_chip(SensorKind::Gyro, Chip::MPU9150);
  EXPECT_EQ(g->range_label(g->default_range()), "±500 deg/s");
}

TEST(SensorTables, RangesAreSelectedByFullScaleOrCode) {
  const SensorChip* ahtr = find_sensor_chip(SensorKind::WrAccel, Chip::LSM303AHTR);
  ASSERT_NE(ahtr, nullptr);
  auto by_scale = ahtr->select_range(16.0, std::nullopt);
  ASSERT_TRUE(by_scale);
  EXPECT_EQ((*by_scale)->code, 1);  // the AHTR's 16 g is config value 1
  auto by_code = ahtr->select_range(std::nullopt, 2);
  ASSERT_TRUE(by_code);
  EXPECT_DOUBLE_EQ((*by_code)->full_scale, 4.0);
  auto bad = ahtr->select_range(6.0, std::nullopt);
  ASSERT_FALSE(bad);
  EXPECT_EQ(bad.error().code, "invalidRange");
  EXPECT_NE(bad.error().message.find("no ±6 g range"), std::string::npos) << bad.error().message;
  EXPECT_EQ(bad.error().hint, "use one of: ±2 g (code 0), ±4 g (code 2), ±8 g (code 3), ±16 g (code 1)");
  EXPECT_FALSE(ahtr->select_range(std::nullopt, 7));
  EXPECT_FALSE(ahtr->select_range(2.0, 0));           // both
  EXPECT_FALSE(ahtr->select_range(std::nullopt, std::nullopt));  // neither
  const SensorChip* kx = find_sensor_chip(SensorKind::LnAccel, Chip::KXRB5_2042);
  ASSERT_NE(kx, nullptr);
  auto fixed = kx->select_range(8.0, std::nullopt);
  ASSERT_FALSE(fixed);
  EXPECT_EQ(fixed.error().hint, "it has one range: ±2 g (code 0)");
}

TEST(SensorNames, RoundTrip) {
  for (SensorKind s : kAllSensorKinds) EXPECT_EQ(parse_sensor_kind(sensor_api_name(s)), s);
  EXPECT_EQ(parse_sensor_kind("accel"), SensorKind::LnAccel);
  EXPECT_FALSE(parse_sensor_kind("Gyro").has_value());
  for (const auto& sc : all_sensor_chips()) EXPECT_EQ(parse_chip(chip_name(sc.chip)), sc.chip);
  EXPECT_EQ(hardware_from_byte(3), Hardware::Shimmer3);
  EXPECT_EQ(hardware_from_byte(10), Hardware::Shimmer3R);
  EXPECT_FALSE(hardware_from_byte(7).has_value());
}

// Manual Table 2: the last revision with old chips and the first with new ones, per board.
struct BoardCase {
  uint8_t id, last_old, first_new;
};
class BoardRevision : public ::testing::TestWithParam<BoardCase> {};
TEST_P(BoardRevision, SwitchesAtTheManualsRevision) {
  const auto b = GetParam();
  EXPECT_EQ(shimmer3_imu_generation({b.id, b.last_old, 0}), ImuGeneration::Old);
  EXPECT_EQ(shimmer3_imu_generation({b.id, b.first_new, 0}), ImuGeneration::New);
  EXPECT_EQ(shimmer3_imu_generation({b.id, uint8_t(b.first_new + 3), 0}), ImuGeneration::New);
}
INSTANTIATE_TEST_SUITE_P(Table2, BoardRevision,
                         ::testing::Values(BoardCase{47, 2, 3}, BoardCase{48, 2, 3}, BoardCase{49, 1, 2},
                                           BoardCase{31, 5, 6}, BoardCase{38, 2, 3}, BoardCase{36, 2, 3}));

TEST(ChipIdentification, SpecialRevision171MeansNewChips) {
  EXPECT_EQ(shimmer3_imu_generation({55, 1, 171}), ImuGeneration::New);
  EXPECT_EQ(shimmer3_imu_generation({55, 1, 0}), ImuGeneration::Old);
}

TEST(ChipIdentification, Shimmer3OldAndNew) {
  const auto old_set = identify_chips(Hardware::Shimmer3, DaughterCard{31, 5, 0});
  EXPECT_EQ(old_set.ln_accel, Chip::KXRB5_2042);
  EXPECT_EQ(old_set.wr_accel, Chip::LSM303DLHC);
  EXPECT_EQ(old_set.gyro, Chip::MPU9150);
  EXPECT_EQ(old_set.mag, Chip::LSM303DLHC);
  // The fixture device: GSR+ board SR48 rev 4 (public-bytes.md A3).
  const auto new_set = identify_chips(Hardware::Shimmer3, DaughterCard{48, 4, 2});
  EXPECT_EQ(new_set.ln_accel, Chip::KXTC9_2050);
  EXPECT_EQ(new_set.wr_accel, Chip::LSM303AHTR);
  EXPECT_EQ(new_set.gyro, Chip::MPU9250);
  EXPECT_EQ(new_set.mag, Chip::LSM303AHTR);
  // Without a daughter-card answer we cannot know: old chips, as the manual's default.
  EXPECT_EQ(identify_chips(Hardware::Shimmer3, std::nullopt).mag, Chip::LSM303DLHC);
}

TEST(ChipIdentification, Shimmer2Family) {
  const auto s2 = identify_chips(Hardware::Shimmer2, std::nullopt);
  EXPECT_EQ(s2.ln_accel, Chip::MMA7260);
  EXPECT_EQ(s2.mag, Chip::HMC5843);
  EXPECT_FALSE(s2.wr_accel.has_value());
  const auto s2r = identify_chips(Hardware::Shimmer2r, std::nullopt);
  EXPECT_EQ(s2r.ln_accel, Chip::MMA7361);
  EXPECT_EQ(s2r.gyro, Chip::Shimmer2Gyro);
  EXPECT_EQ(s2r.mag, Chip::HMC5883L);
  EXPECT_EQ(identify_chips(Hardware::Shimmer2r, std::nullopt, Chip::HMC5843).mag, Chip::HMC5843);
  EXPECT_FALSE(identify_chips(Hardware::Shimmer3R, std::nullopt).gyro.has_value());
}

}  // namespace
}  // namespace shimmercal::sensors
