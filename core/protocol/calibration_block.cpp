#include "core/protocol/calibration_block.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

namespace shimmercal::protocol {
namespace {

int16_t be16(std::span<const uint8_t> b, std::size_t at) {
  return static_cast<int16_t>(static_cast<uint16_t>((b[at] << 8) | b[at + 1]));
}

void put_be16(CalibrationBlock& out, std::size_t at, int16_t v) {
  const auto u = static_cast<uint16_t>(v);
  out[at] = static_cast<uint8_t>(u >> 8);
  out[at + 1] = static_cast<uint8_t>(u & 0xFF);
}

constexpr const char* kAxis = "xyz";

}  // namespace

std::string_view parameter_source_name(ParameterSource s) {
  return s == ParameterSource::Stored ? "stored" : "datasheetDefault";
}

std::string_view block_state_name(BlockState s) {
  switch (s) {
    case BlockState::Valid: return "valid";
    case BlockState::BlankFF: return "blankFF";
    case BlockState::BlankZero: return "blankZero";
    case BlockState::SentinelMinusOne: return "sentinelMinusOne";
    case BlockState::Invalid: return "invalid";
    case BlockState::Missing: return "missing";
  }
  return "unknown";
}

double sensitivity_wire_scale(sensors::SensorKind sensor, sensors::Hardware /*hw*/) {
  // Gyroscope sensitivities are sent x100 on both Shimmer3 and Shimmer2r (protocol.md §11.1;
  // for Shimmer2r we follow the C# host, see docs/protocol.md).
  return sensor == sensors::SensorKind::Gyro ? 100.0 : 1.0;
}

DecodedBlock decode_calibration_block(std::span<const uint8_t> block, sensors::SensorKind sensor,
                                      sensors::Hardware hw) {
  DecodedBlock out;
  if (block.size() != kCalibrationBlockSize) {
    out.state = BlockState::Invalid;
    return out;
  }
  if (std::all_of(block.begin(), block.end(), [](uint8_t b) { return b == 0xFF; })) {
    out.state = BlockState::BlankFF;
    return out;
  }
  if (std::all_of(block.begin(), block.end(), [](uint8_t b) { return b == 0x00; })) {
    out.state = BlockState::BlankZero;
    return out;
  }
  if (be16(block, 6) == -1) {
    out.state = BlockState::SentinelMinusOne;
    return out;
  }
  const double scale = sensitivity_wire_scale(sensor, hw);
  CalibrationParameters& p = out.parameters;
  for (int i = 0; i < 3; ++i) {
    p.offset[i] = be16(block, 2 * std::size_t(i));
    p.sensitivity[i] = be16(block, 6 + 2 * std::size_t(i)) / scale;
  }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c)
      p.alignment(r, c) = static_cast<int8_t>(block[12 + 3 * std::size_t(r) + std::size_t(c)]) / 100.0;
  out.state = calibration::validate(p).ok() ? BlockState::Valid : BlockState::Invalid;
  return out;
}

Result<CalibrationBlock> encode_calibration_block(const CalibrationParameters& p, sensors::SensorKind sensor,
                                                  sensors::Hardware hw) {
  if (!p.offset.allFinite() || !p.sensitivity.allFinite() || !p.alignment.allFinite())
    return make_error("nonFinite", "the parameters contain a non-finite number (NaN or infinity)",
                      "enter finite numbers, or repeat the calibration");
  const double scale = sensitivity_wire_scale(sensor, hw);
  const std::string_view name = sensors::sensor_display_name(sensor);
  CalibrationBlock out{};
  for (int i = 0; i < 3; ++i) {
    const double off = std::round(p.offset[i]);
    if (off < -32768 || off > 32767)
      return make_error("parameterOutOfRange",
                        fmt::format("{} offset {} = {:g} does not fit the device's int16 field", name, kAxis[i],
                                    p.offset[i]),
                        "offsets are raw counts between -32768 and 32767; check the calibration");
    put_be16(out, 2 * std::size_t(i), static_cast<int16_t>(off));
    const double sens = std::round(p.sensitivity[i] * scale);
    if (sens < -32768 || sens > 32767)
      return make_error("parameterOutOfRange",
                        fmt::format("{} sensitivity {} = {:g} does not fit the device's int16 field{}", name,
                                    kAxis[i], p.sensitivity[i], scale != 1.0 ? " (sent x100)" : ""),
                        "check the sensitivity; it is counts per unit");
    if (sens == 0 || sens == -1)
      return make_error("invalidParameters",
                        fmt::format("{} sensitivity {} = {:g} rounds to {} on the device, which the device "
                                    "reads as 'no calibration'",
                                    name, kAxis[i], p.sensitivity[i], sens),
                        "every axis needs a sensitivity of at least 1 count per unit on the wire");
    put_be16(out, 6 + 2 * std::size_t(i), static_cast<int16_t>(sens));
  }
  for (int r = 0; r < 3; ++r)
    for (int c = 0; c < 3; ++c) {
      const double v = std::round(p.alignment(r, c) * 100.0);
      if (v < -128 || v > 127)
        return make_error("parameterOutOfRange",
                          fmt::format("{} alignment entry ({},{}) = {:g} is outside -1.28..1.27", name, r + 1,
                                      c + 1, p.alignment(r, c)),
                          "alignment rows are unit direction vectors; each entry lies within -1..1");
      out[12 + 3 * std::size_t(r) + std::size_t(c)] = static_cast<uint8_t>(static_cast<int8_t>(v));
    }
  const auto decoded = decode_calibration_block(out, sensor, hw);
  if (decoded.state != BlockState::Valid)
    return make_error("invalidParameters",
                      fmt::format("the {} parameters become a block the device treats as unset ({})", name,
                                  block_state_name(decoded.state)),
                      "check that the alignment matrix is invertible after rounding to 0.01");
  return out;
}

Result<CalibrationParameters> rounded_to_device_format(const CalibrationParameters& p, sensors::SensorKind sensor,
                                                  sensors::Hardware hw) {
  auto block = encode_calibration_block(p, sensor, hw);
  if (!block) return block.error();
  return decode_calibration_block(*block, sensor, hw).parameters;  // Valid: encode checked it
}

}  // namespace shimmercal::protocol
