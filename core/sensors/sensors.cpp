#include "core/sensors/sensors.hpp"

#include "core/sensors/sensor_names.hpp"

#include <array>
#include <cmath>
#include <fmt/format.h>
#include <vector>

namespace shimmercal::sensors {
namespace {

Mat3 rows(double a, double b, double c, double d, double e, double f, double g, double h, double i) {
  Mat3 m;
  m << a, b, c, d, e, f, g, h, i;
  return m;
}

RangeSpec range(uint8_t code, double full_scale, double offset, Vec3 sens, const Mat3& align) {
  return RangeSpec{code, full_scale, CalibrationParameters{Vec3::Constant(offset), sens, align}};
}
RangeSpec range(uint8_t code, double full_scale, double offset, double sens, const Mat3& align) {
  return range(code, full_scale, offset, Vec3::Constant(sens), align);
}

// Rest-noise bounds (SensorChip::rest_noise_sd), per sample: the MPU gyroscopes' datasheet
// total RMS noise (MPU-9150 0.06 deg/s, MPU-9250 0.1 deg/s) doubled; generous bounds of 5 mg
// (MEMS) and 6 mg (analog) for the accelerometers and 0.3 deg/s for the analog Shimmer2
// gyroscope. They only need to be above the real noise: the first still period replaces them.
constexpr double kMemsAccelNoise = 0.05;    // m/s^2
constexpr double kAnalogAccelNoise = 0.06;  // m/s^2
constexpr double kAnalogGyroNoise = 0.3;    // deg/s
constexpr double kMpu9150Noise = 0.12;      // deg/s
constexpr double kMpu9250Noise = 0.2;       // deg/s

// Every table of the user manual's Appendix I. Alignment matrices are written row by row.
struct Tables {
  // Shimmer2/2r (Tables 4-7)
  Mat3 s2_accel_align = rows(-1, 0, 0, 0, -1, 0, 0, 0, 1);
  Mat3 s2_gyro_align = rows(0, -1, 0, -1, 0, 0, 0, 0, -1);
  Mat3 s2_mag_align = rows(1, 0, 0, 0, 1, 0, 0, 0, -1);
  // Shimmer3 (Tables 8-14)
  Mat3 kionix_align = rows(0, -1, 0, -1, 0, 0, 0, 0, -1);
  Mat3 mpu_align = rows(0, -1, 0, -1, 0, 0, 0, 0, -1);
  Mat3 dlhc_align = rows(-1, 0, 0, 0, 1, 0, 0, 0, -1);
  Mat3 ahtr_align = rows(0, -1, 0, 1, 0, 0, 0, 0, -1);

  // MMA7260 range codes 0..3 = 1.5/2/4/6 g (protocol.md §3.1).
  std::vector<RangeSpec> mma7260 = {
      range(0, 1.5, 2048, 101, s2_accel_align), range(1, 2.0, 2048, 76, s2_accel_align),
      range(2, 4.0, 2048, 38, s2_accel_align), range(3, 6.0, 2048, 25, s2_accel_align)};
  // Shimmer2r: only 1.5 g and 6 g exist (manual Table 3); same codes and sensitivities.
  std::vector<RangeSpec> mma7361 = {range(0, 1.5, 2048, 101, s2_accel_align),
                                    range(3, 6.0, 2048, 25, s2_accel_align)};
  std::vector<RangeSpec> s2_gyro = {range(0, 500, 1843, 2.73, s2_gyro_align)};
  // HMC5843 gain codes 0..6 (manual Table 6).
  std::vector<RangeSpec> hmc5843 = {
      range(0, 0.7, 0, 1620, s2_mag_align), range(1, 1.0, 0, 1300, s2_mag_align),
      range(2, 1.5, 0, 970, s2_mag_align),  range(3, 2.0, 0, 780, s2_mag_align),
      range(4, 3.2, 0, 530, s2_mag_align),  range(5, 3.8, 0, 460, s2_mag_align),
      range(6, 4.5, 0, 390, s2_mag_align)};
  // HMC5883L gain codes 0..7 (manual Table 7).
  std::vector<RangeSpec> hmc5883l = {
      range(0, 0.88, 0, 1370, s2_mag_align), range(1, 1.3, 0, 1090, s2_mag_align),
      range(2, 1.9, 0, 820, s2_mag_align),   range(3, 2.5, 0, 660, s2_mag_align),
      range(4, 4.0, 0, 440, s2_mag_align),   range(5, 4.7, 0, 390, s2_mag_align),
      range(6, 5.6, 0, 330, s2_mag_align),   range(7, 8.1, 0, 230, s2_mag_align)};

  std::vector<RangeSpec> kxrb5 = {range(0, 2.0, 2047, 83, kionix_align)};
  std::vector<RangeSpec> kxtc9 = {range(0, 2.0, 2253, 92, kionix_align)};
  // LSM303DLHC accel range codes 0..3 = 2/4/8/16 g (Table 10).
  std::vector<RangeSpec> dlhc_accel = {
      range(0, 2, 0, 1631, dlhc_align), range(1, 4, 0, 815, dlhc_align),
      range(2, 8, 0, 408, dlhc_align), range(3, 16, 0, 135, dlhc_align)};
  // LSM303AHTR accel: the chip's FS code order is 0 = 2 g, 2 = 4 g, 3 = 8 g, 1 = 16 g (Table 11).
  std::vector<RangeSpec> ahtr_accel = {
      range(0, 2, 0, 1671, ahtr_align), range(2, 4, 0, 836, ahtr_align),
      range(3, 8, 0, 418, ahtr_align), range(1, 16, 0, 209, ahtr_align)};
  // MPU9150/MPU9250 gyro range codes 0..3 = 250/500/1000/2000 deg/s (Table 12).
  std::vector<RangeSpec> mpu_gyro = {
      range(0, 250, 0, 131, mpu_align), range(1, 500, 0, 65.5, mpu_align),
      range(2, 1000, 0, 32.8, mpu_align), range(3, 2000, 0, 16.4, mpu_align)};
  // LSM303DLHC mag gain codes 1..7, with the lower Z gain (Table 13). For 4.7 Ga our copy
  // of the manual reads Z = 300 in a visibly damaged table; every other row has Z/XY = 0.89
  // and the datasheet and the official hosts give 355, which we use (docs/calibration.md).
  std::vector<RangeSpec> dlhc_mag = {
      range(1, 1.3, 0, Vec3(1100, 1100, 980), dlhc_align),
      range(2, 1.9, 0, Vec3(855, 855, 760), dlhc_align),
      range(3, 2.5, 0, Vec3(670, 670, 600), dlhc_align),
      range(4, 4.0, 0, Vec3(450, 450, 400), dlhc_align),
      range(5, 4.7, 0, Vec3(400, 400, 355), dlhc_align),
      range(6, 5.6, 0, Vec3(330, 330, 295), dlhc_align),
      range(7, 8.1, 0, Vec3(230, 230, 205), dlhc_align)};
  // LSM303AHTR mag: one fixed range, ±49.152 Ga, config value 0 (Table 14).
  std::vector<RangeSpec> ahtr_mag = {range(0, 49.152, 0, 667, ahtr_align)};

  std::vector<SensorChip> chips;

  Tables() {
    using S = SensorKind;
    using U = Unit;
    chips = {
        {S::LnAccel, Chip::MMA7260, U::MetresPerSecondSquared, "g", mma7260, 0, kAnalogAccelNoise},
        {S::LnAccel, Chip::MMA7361, U::MetresPerSecondSquared, "g", mma7361, 0, kAnalogAccelNoise},
        {S::Gyro, Chip::Shimmer2Gyro, U::DegreesPerSecond, "deg/s", s2_gyro, 0, kAnalogGyroNoise},
        {S::Mag, Chip::HMC5843, U::Gauss, "Ga", hmc5843, 1, std::nullopt},
        {S::Mag, Chip::HMC5883L, U::Gauss, "Ga", hmc5883l, 1, std::nullopt},
        {S::LnAccel, Chip::KXRB5_2042, U::MetresPerSecondSquared, "g", kxrb5, 0, kMemsAccelNoise},
        {S::LnAccel, Chip::KXTC9_2050, U::MetresPerSecondSquared, "g", kxtc9, 0, kMemsAccelNoise},
        {S::WrAccel, Chip::LSM303DLHC, U::MetresPerSecondSquared, "g", dlhc_accel, 0, kMemsAccelNoise},
        {S::WrAccel, Chip::LSM303AHTR, U::MetresPerSecondSquared, "g", ahtr_accel, 0, kMemsAccelNoise},
        {S::Gyro, Chip::MPU9150, U::DegreesPerSecond, "deg/s", mpu_gyro, 1, kMpu9150Noise},
        {S::Gyro, Chip::MPU9250, U::DegreesPerSecond, "deg/s", mpu_gyro, 1, kMpu9250Noise},
        {S::Mag, Chip::LSM303DLHC, U::Gauss, "Ga", dlhc_mag, 1, std::nullopt},
        {S::Mag, Chip::LSM303AHTR, U::Gauss, "Ga", ahtr_mag, 0, std::nullopt},
    };
  }
};

const Tables& tables() {
  static const Tables t;
  return t;
}

struct ChipName {
  Chip chip;
  std::string_view name;
};
constexpr ChipName kChipNames[] = {
    {Chip::MMA7260, "MMA7260"},       {Chip::MMA7361, "MMA7361"},
    {Chip::Shimmer2Gyro, "Shimmer2Gyro"}, {Chip::HMC5843, "HMC5843"},
    {Chip::HMC5883L, "HMC5883L"},     {Chip::KXRB5_2042, "KXRB5-2042"},
    {Chip::KXTC9_2050, "KXTC9-2050"}, {Chip::LSM303DLHC, "LSM303DLHC"},
    {Chip::LSM303AHTR, "LSM303AHTR"}, {Chip::MPU9150, "MPU9150"},
    {Chip::MPU9250, "MPU9250"},
};

}  // namespace

std::string_view hardware_name(Hardware hw) {
  switch (hw) {
    case Hardware::Shimmer1: return "Shimmer1";
    case Hardware::Shimmer2: return "Shimmer2";
    case Hardware::Shimmer2r: return "Shimmer2r";
    case Hardware::Shimmer3: return "Shimmer3";
    case Hardware::Sr30: return "SR30";
    case Hardware::Shimmer3R: return "Shimmer3R";
  }
  return "unknown";
}

std::optional<Hardware> hardware_from_byte(uint8_t b) {
  switch (b) {
    case 0: case 1: case 2: case 3: case 4: case 10: return static_cast<Hardware>(b);
    default: return std::nullopt;
  }
}

std::optional<Hardware> parse_hardware(std::string_view name) {
  for (Hardware hw : {Hardware::Shimmer1, Hardware::Shimmer2, Hardware::Shimmer2r, Hardware::Shimmer3,
                      Hardware::Sr30, Hardware::Shimmer3R})
    if (hardware_name(hw) == name) return hw;
  return std::nullopt;
}

std::string_view sensor_api_name(SensorKind s) {
  switch (s) {
    case SensorKind::LnAccel: return "lnAccel";
    case SensorKind::WrAccel: return "wrAccel";
    case SensorKind::Gyro: return "gyro";
    case SensorKind::Mag: return "mag";
  }
  return "unknown";
}

std::string_view sensor_display_name(SensorKind s) {
  switch (s) {
    case SensorKind::LnAccel: return "low-noise accelerometer";
    case SensorKind::WrAccel: return "wide-range accelerometer";
    case SensorKind::Gyro: return "gyroscope";
    case SensorKind::Mag: return "magnetometer";
  }
  return "unknown sensor";
}

std::optional<SensorKind> parse_sensor_kind(std::string_view name) {
  for (SensorKind s : kAllSensorKinds)
    if (name == sensor_api_name(s)) return s;
  if (name == kSensorNames[4]) return SensorKind::LnAccel;  // "accel"
  return std::nullopt;
}

std::string_view chip_name(Chip c) {
  for (const auto& n : kChipNames)
    if (n.chip == c) return n.name;
  return "unknown";
}

std::optional<Chip> parse_chip(std::string_view name) {
  for (const auto& n : kChipNames)
    if (n.name == name) return n.chip;
  return std::nullopt;
}

std::string_view unit_symbol(Unit u) {
  switch (u) {
    case Unit::MetresPerSecondSquared: return "m/s^2";
    case Unit::DegreesPerSecond: return "deg/s";
    case Unit::Gauss: return "Ga";
  }
  return "";
}

const RangeSpec* SensorChip::find_code(uint8_t code) const {
  for (const auto& r : ranges)
    if (r.code == code) return &r;
  return nullptr;
}

const RangeSpec* SensorChip::find_full_scale(double fs) const {
  for (const auto& r : ranges)
    if (std::abs(r.full_scale - fs) <= 1e-6 * std::max(1.0, r.full_scale) + 1e-9) return &r;
  return nullptr;
}

std::string SensorChip::range_label(const RangeSpec& r) const {
  return fmt::format("±{:g} {}", r.full_scale, full_scale_unit);
}

std::string SensorChip::allowed_ranges() const {
  std::string out;
  for (const auto& r : ranges) out += fmt::format("{}{} (code {})", out.empty() ? "" : ", ", range_label(r), r.code);
  return out;
}

Result<const RangeSpec*> SensorChip::select_range(std::optional<double> full_scale, std::optional<int> code) const {
  const auto what = fmt::format("the {} ({})", sensor_display_name(sensor), chip_name(chip));
  const auto hint = ranges.size() == 1 ? fmt::format("it has one range: {}", allowed_ranges())
                                       : fmt::format("use one of: {}", allowed_ranges());
  if (full_scale.has_value() == code.has_value())
    return make_error("invalidRange", fmt::format("name the range of {} by its full scale or by its code", what), hint);
  if (full_scale) {
    if (const RangeSpec* r = find_full_scale(*full_scale); r) return r;
    return make_error("invalidRange", fmt::format("{} has no ±{:g} {} range", what, *full_scale, full_scale_unit),
                      hint);
  }
  if (*code >= 0 && *code <= 255)
    if (const RangeSpec* r = find_code(static_cast<uint8_t>(*code)); r) return r;
  return make_error("invalidRange", fmt::format("{} has no range code {}", what, *code), hint);
}

const SensorChip* find_sensor_chip(SensorKind sensor, Chip chip) {
  for (const auto& c : tables().chips)
    if (c.sensor == sensor && c.chip == chip) return &c;
  return nullptr;
}

std::span<const SensorChip> all_sensor_chips() { return tables().chips; }

ImuGeneration shimmer3_imu_generation(const DaughterCard& card) {
  // Manual Table 2: the first revision with the new chips, per board.
  if (card.special_revision == 171) return ImuGeneration::New;
  struct FirstNew {
    uint8_t board_id;
    uint8_t revision;
  };
  constexpr FirstNew kFirstNew[] = {
      {47, 3},  // ExG Unified      >= SR47-3-0
      {48, 3},  // GSR+ Unified     >= SR48-3-0
      {49, 2},  // Bridge Amplifier >= SR49-2-0
      {31, 6},  // IMU              >= SR31-6-0
      {38, 3},  // Proto3 Deluxe    >= SR38-3-0
      {36, 3},  // Proto3 Mini      >= SR36-3-0
  };
  for (const auto& f : kFirstNew)
    if (card.board_id == f.board_id) return card.revision >= f.revision ? ImuGeneration::New : ImuGeneration::Old;
  return ImuGeneration::Old;
}

std::optional<Chip> ChipSet::of(SensorKind s) const {
  switch (s) {
    case SensorKind::LnAccel: return ln_accel;
    case SensorKind::WrAccel: return wr_accel;
    case SensorKind::Gyro: return gyro;
    case SensorKind::Mag: return mag;
  }
  return std::nullopt;
}

ChipSet identify_chips(Hardware hw, std::optional<DaughterCard> card, std::optional<Chip> shimmer2_mag) {
  ChipSet set;
  switch (hw) {
    case Hardware::Shimmer2:
    case Hardware::Shimmer2r:
      set.ln_accel = hw == Hardware::Shimmer2 ? Chip::MMA7260 : Chip::MMA7361;
      set.gyro = Chip::Shimmer2Gyro;
      set.mag = shimmer2_mag.value_or(hw == Hardware::Shimmer2 ? Chip::HMC5843 : Chip::HMC5883L);
      break;
    case Hardware::Shimmer3: {
      const bool is_new = card && shimmer3_imu_generation(*card) == ImuGeneration::New;
      set.ln_accel = is_new ? Chip::KXTC9_2050 : Chip::KXRB5_2042;
      set.wr_accel = is_new ? Chip::LSM303AHTR : Chip::LSM303DLHC;
      set.gyro = is_new ? Chip::MPU9250 : Chip::MPU9150;
      set.mag = is_new ? Chip::LSM303AHTR : Chip::LSM303DLHC;
      break;
    }
    default: break;  // Shimmer1, SR30 and Shimmer3R are not calibrated by this product
  }
  return set;
}

SampleLimits sample_limits(SensorKind sensor, Chip chip) {
  switch (chip) {
    case Chip::MMA7260:
    case Chip::MMA7361:
    case Chip::Shimmer2Gyro:
    case Chip::KXRB5_2042:
    case Chip::KXTC9_2050:
      return {0, 4095, std::nullopt};
    case Chip::HMC5843:
    case Chip::HMC5883L:
      return {-2048, 2047, -4096};
    case Chip::LSM303DLHC:
      if (sensor == SensorKind::Mag) return {-2048, 2047, -4096};
      return {-32768, 32767, std::nullopt};
    case Chip::LSM303AHTR:
    case Chip::MPU9150:
    case Chip::MPU9250:
      return {-32768, 32767, std::nullopt};
  }
  return {};
}

std::optional<CalibrationParameters> default_parameters(SensorKind sensor, Chip chip, uint8_t range_code) {
  const SensorChip* sc = find_sensor_chip(sensor, chip);
  if (!sc) return std::nullopt;
  const RangeSpec* r = sc->find_code(range_code);
  if (!r) return std::nullopt;
  return r->defaults;
}

}  // namespace shimmercal::sensors
