#include "core/protocol/device_model.hpp"

#include <fmt/format.h>
#include <tuple>

#include "core/protocol/calib_dump.hpp"

namespace shimmercal::protocol {

std::string_view firmware_id_name(uint16_t id) {
  switch (id) {
    case 0: return "BoilerPlate";
    case 1: return "BtStream";
    case 2: return "SDLog";
    case 3: return "LogAndStream";
    case 13: return "BtStream_UARTStream";
    default: return "custom firmware";
  }
}

bool FirmwareVersion::at_least(uint16_t maj, uint8_t min, uint8_t internal_) const {
  return std::tie(major, minor, internal) >= std::tie(maj, min, internal_);
}

std::string FirmwareVersion::to_string() const {
  const std::string_view name = firmware_id_name(id);
  if (name == "custom firmware") return fmt::format("firmware {} {}.{}.{}", id, major, minor, internal);
  return fmt::format("{} {}.{}.{}", name, major, minor, internal);
}

int firmware_version_code(Hardware hw, const std::optional<FirmwareVersion>& fw) {
  if (!fw) return 0;
  const FirmwareVersion& v = *fw;
  if (hw == Hardware::Shimmer3R) return v.is(FirmwareId::LogAndStream) ? 8 : 0;
  if (hw == Hardware::Shimmer2 || hw == Hardware::Shimmer2r)
    return v.is(FirmwareId::BtStream) && v.at_least(1, 2) ? 1 : 0;
  if (hw != Hardware::Shimmer3) return 0;
  // Java ShimmerVerObject: first match wins, highest first (protocol.md §2.3).
  if (v.is(FirmwareId::LogAndStream)) {
    if (v.at_least(0, 16, 6)) return 9;
    if (v.at_least(0, 13, 7)) return 8;
    if (v.at_least(0, 6, 5)) return 7;
    if (v.at_least(0, 5, 4)) return 6;
    if (v.at_least(0, 3, 0)) return 5;
    if (v.at_least(0, 2, 0)) return 4;
    if (v.at_least(0, 1, 0)) return 3;
    return 0;
  }
  if (v.is(FirmwareId::BtStream)) {
    if (v.at_least(0, 7, 3)) return 6;
    if (v.at_least(0, 5, 0)) return 5;
    if (v.at_least(0, 4, 0)) return 4;
    if (v.at_least(0, 3, 0)) return 3;
    if (v.at_least(0, 2, 0)) return 2;
    if (v.at_least(0, 1, 0)) return 1;
    return 0;
  }
  if (v.is(FirmwareId::SdLog)) {
    if (v.at_least(0, 20, 1)) return 8;
    if (v.at_least(0, 11, 5)) return 6;
  }
  return 0;
}

Capabilities capabilities_of(Hardware hw, const std::optional<FirmwareVersion>& fw) {
  Capabilities c;
  const int code = firmware_version_code(hw, fw);
  const bool shimmer3 = hw == Hardware::Shimmer3;
  const bool las = fw && fw->is(FirmwareId::LogAndStream);
  c.device_version_3f = shimmer3 || hw == Hardware::Shimmer3R;
  c.reset_calibration = shimmer3;
  if (!shimmer3) return c;  // Shimmer2/2r BtStream: the base command set, 2-byte timestamps
  c.crc = code >= 8 && las;
  c.three_byte_timestamp = code >= 6;
  c.daughter_card_read = code >= 5;
  c.calib_dump = code >= 7 && las;
  c.in_stream_responses = las;
  c.infomem = las;
  c.keep_alive_command = las;
  c.status_ack_prefix = las && fw->at_least(0, 15, 4);
  c.nack_while_streaming = las && fw->major >= 1;
  c.config_changes_while_streaming = !c.nack_while_streaming;
  return c;
}

DeviceDescription DeviceDescription::identify(Hardware hw, std::optional<FirmwareVersion> fw,
                                              std::optional<sensors::DaughterCard> card,
                                              std::optional<sensors::Chip> shimmer2_mag) {
  DeviceDescription d;
  d.hardware = hw;
  d.firmware = fw;
  d.daughter_card = card;
  d.chips = sensors::identify_chips(hw, card, shimmer2_mag);
  d.capabilities = capabilities_of(hw, fw);
  d.version_code = firmware_version_code(hw, fw);
  if (hw == Hardware::Shimmer2 || hw == Hardware::Shimmer2r) d.capabilities.config_changes_while_streaming = true;
  return d;
}

std::string DeviceDescription::firmware_label() const {
  return firmware ? firmware->to_string() : std::string("BoilerPlate (no version reply)");
}

Result<void> DeviceModel::apply_inquiry(const Inquiry& inquiry) {
  if (inquiry.hardware != description_.hardware)
    return make_error("invalidInquiry", "the inquiry was parsed for different hardware");
  inquiry_ = inquiry;
  for (SensorKind s : sensors::kAllSensorKinds) {
    if (!description_.has(s)) continue;
    auto r = inquiry.range_of(s);
    if (!r) continue;
    // A chip with one fixed range ignores the configuration byte (the LSM303AHTR
    // magnetometer: ±49.152 Ga whatever the gain byte, which firmware leaves at the
    // LSM303DLHC default 1): the range is the chip's only one.
    const sensors::SensorChip* table = sensors::find_sensor_chip(s, *description_.chips.of(s));
    if (table && table->ranges.size() == 1) r = table->ranges.front().code;
    range_[index(s)] = *r;
  }
  return {};
}

Result<void> DeviceModel::set_range(SensorKind s, uint8_t code) {
  const auto chip = description_.chips.of(s);
  const sensors::SensorChip* table = chip ? sensors::find_sensor_chip(s, *chip) : nullptr;
  if (!table)
    return make_error("sensorNotAvailable", fmt::format("{} has no {}", sensors::hardware_name(description_.hardware),
                                                        sensors::sensor_display_name(s)));
  if (!table->find_code(code))
    return make_error("invalidRange", fmt::format("the device reports range code {} for the {} ({}), which does not exist",
                                                  code, sensors::sensor_display_name(s), sensors::chip_name(*chip)),
                      "reset the device configuration");
  range_[index(s)] = code;
  return {};
}

Result<void> DeviceModel::store(SensorKind s, uint8_t range, std::span<const uint8_t> block, uint64_t ticks) {
  auto defaults = defaults_for(s, range);  // validates sensor and range
  if (!defaults) return defaults.error();
  StoredCalibration sc = *defaults;
  const DecodedBlock d = decode_calibration_block(block, s, description_.hardware);
  sc.block_state = d.state;
  sc.calibrated_at_ticks = ticks;
  if (d.state == BlockState::Valid) {
    sc.parameters = d.parameters;
    sc.source = ParameterSource::Stored;
  } else {
    sc.source = ParameterSource::DatasheetDefault;
  }
  stored_[{s, range}] = sc;
  return {};
}

Result<void> DeviceModel::apply_calibration_block(SensorKind s, std::span<const uint8_t> block) {
  const auto range = range_of(s);
  if (!range)
    return make_error("rangeUnknown",
                      fmt::format("the {} range is not known yet", sensors::sensor_display_name(s)),
                      "read the inquiry (or the magnetometer gain on Shimmer2r) before the calibration");
  if (block.size() != kCalibrationBlockSize)
    return make_error("invalidResponse", fmt::format("a calibration block has 21 bytes; {} received", block.size()));
  return store(s, *range, block, 0);
}

Result<void> DeviceModel::apply_all_calibration(std::span<const uint8_t> payload) {
  const bool s3 = description_.hardware == Hardware::Shimmer3;
  const std::size_t expected = s3 ? 84 : 75;
  if (payload.size() != expected)
    return make_error("invalidResponse",
                      fmt::format("the all-calibration response has {} bytes; {} expected", payload.size(), expected));
  // Order on the wire: LN accel (S2r: accel), gyro, mag, then WR accel (Shimmer3 only).
  constexpr SensorKind kOrder[] = {SensorKind::LnAccel, SensorKind::Gyro, SensorKind::Mag, SensorKind::WrAccel};
  for (std::size_t i = 0; i < (s3 ? 4u : 3u); ++i) {
    const SensorKind s = kOrder[i];
    if (!description_.has(s) || !range_of(s)) continue;
    if (auto r = apply_calibration_block(s, payload.subspan(i * kCalibrationBlockSize, kCalibrationBlockSize)); !r)
      return r;
  }
  return {};
}

Result<void> DeviceModel::apply_calib_dump(const CalibDump& dump) {
  for (const auto& e : dump.entries) {
    const auto s = dump_sensor_kind(e.sensor_id);
    if (!s || !description_.has(*s)) continue;  // other sensors (pressure, MPU accel...) are kept by the dump only
    if (auto r = store(*s, e.range, e.data, e.timestamp_ticks); !r) {
      // A range the chip does not have: the entry was written for other hardware. Skip it
      // rather than lose the rest of the dump.
      continue;
    }
  }
  return {};
}

Result<StoredCalibration> DeviceModel::calibration(SensorKind s, uint8_t range_code) const {
  if (auto it = stored_.find({s, range_code}); it != stored_.end()) return it->second;
  return defaults_for(s, range_code);
}

Result<StoredCalibration> DeviceModel::defaults_for(SensorKind s, uint8_t range_code) const {
  const auto chip = description_.chips.of(s);
  if (!chip)
    return make_error("sensorNotAvailable", fmt::format("{} has no {}", sensors::hardware_name(description_.hardware),
                                                        sensors::sensor_display_name(s)));
  auto defaults = sensors::default_parameters(s, *chip, range_code);
  if (!defaults)
    return make_error("invalidRange", fmt::format("the {} ({}) has no range code {}", sensors::sensor_display_name(s),
                                                  sensors::chip_name(*chip), range_code));
  StoredCalibration sc;
  sc.sensor = s;
  sc.range_code = range_code;
  sc.parameters = *defaults;
  sc.source = ParameterSource::DatasheetDefault;
  sc.block_state = BlockState::Missing;
  return sc;
}

Result<StoredCalibration> DeviceModel::calibration(SensorKind s) const {
  const auto range = range_of(s);
  if (!range)
    return make_error("rangeUnknown", fmt::format("the {} range is not known yet", sensors::sensor_display_name(s)),
                      "read the device configuration first");
  return calibration(s, *range);
}

}  // namespace shimmercal::protocol
