#include "core/protocol/inquiry.hpp"

#include <algorithm>
#include <cmath>

#include <fmt/format.h>

namespace shimmercal::protocol {

using sensors::Hardware;
using sensors::SensorKind;

Shimmer3Config Shimmer3Config::decode(std::span<const uint8_t, 4> b) {
  Shimmer3Config c;
  c.wr_accel_rate = static_cast<uint8_t>(b[0] >> 4);
  c.wr_accel_range = static_cast<uint8_t>((b[0] >> 2) & 0x3);
  c.wr_accel_low_power = (b[0] & 0x2) != 0;
  c.wr_accel_high_resolution = (b[0] & 0x1) != 0;
  c.mpu_rate_divider = b[1];
  c.mag_range = static_cast<uint8_t>(b[2] >> 5);
  c.mag_rate = static_cast<uint8_t>((b[2] >> 2) & 0x7);
  c.gyro_range = static_cast<uint8_t>(b[2] & 0x3);
  c.mpu_accel_range = static_cast<uint8_t>(b[3] >> 6);
  c.pressure_oversampling = static_cast<uint8_t>((b[3] >> 4) & 0x3);
  c.gsr_range = static_cast<uint8_t>((b[3] >> 1) & 0x7);
  c.expansion_power = (b[3] & 0x1) != 0;
  return c;
}

std::array<uint8_t, 4> Shimmer3Config::encode() const {
  std::array<uint8_t, 4> b{};
  b[0] = static_cast<uint8_t>(((wr_accel_rate & 0xF) << 4) | ((wr_accel_range & 0x3) << 2) |
                              (wr_accel_low_power ? 0x2 : 0) | (wr_accel_high_resolution ? 0x1 : 0));
  b[1] = mpu_rate_divider;
  b[2] = static_cast<uint8_t>(((mag_range & 0x7) << 5) | ((mag_rate & 0x7) << 2) | (gyro_range & 0x3));
  b[3] = static_cast<uint8_t>(((mpu_accel_range & 0x3) << 6) | ((pressure_oversampling & 0x3) << 4) |
                              ((gsr_range & 0x7) << 1) | (expansion_power ? 0x1 : 0));
  return b;
}

Shimmer3Config with_chip_rates_for(Shimmer3Config c, const sensors::ChipSet& chips, double rate_hz) {
  using sensors::Chip;
  // LSM303DLHC ODR codes (normal mode): 1 Hz .. 1344 Hz; magnetometer 0.75 Hz .. 220 Hz.
  struct Code {
    uint8_t code;
    double hz;
  };
  static constexpr Code kDlhcAccel[] = {{1, 1}, {2, 10}, {3, 25}, {4, 50}, {5, 100}, {6, 200}, {7, 400}, {9, 1344}};
  static constexpr Code kDlhcMag[] = {{0, 0.75}, {1, 1.5}, {2, 3}, {3, 7.5}, {4, 15}, {5, 30}, {6, 75}, {7, 220}};
  const auto slowest_enough = [rate_hz](std::span<const Code> codes) {
    for (const auto& k : codes)
      if (k.hz >= rate_hz) return k.code;
    return codes.back().code;
  };
  if (chips.wr_accel == Chip::LSM303DLHC) c.wr_accel_rate = slowest_enough(kDlhcAccel);
  if (chips.mag == Chip::LSM303DLHC) c.mag_rate = slowest_enough(kDlhcMag);
  if (chips.gyro == Chip::MPU9150 || chips.gyro == Chip::MPU9250) {
    // rate = 8000 / (1 + divider)
    const double divider = std::floor(8000.0 / std::max(rate_hz, 1.0)) - 1.0;
    c.mpu_rate_divider = static_cast<uint8_t>(std::clamp(divider, 0.0, 255.0));
  }
  return c;
}

double shimmer3_rate_hz(uint16_t ticks) { return ticks == 0 ? 0.0 : kShimmer3ClockHz / ticks; }
double shimmer2_rate_hz(uint8_t code) {
  return (code == 0 || code == kShimmer2RateOff) ? 0.0 : kShimmer2RateBaseHz / code;
}

double Inquiry::rate_hz() const {
  return hardware == Hardware::Shimmer3 ? shimmer3_rate_hz(rate_raw)
                                        : shimmer2_rate_hz(static_cast<uint8_t>(rate_raw));
}

uint32_t Inquiry::period_ticks() const {
  if (hardware == Hardware::Shimmer3) return rate_raw;
  // Shimmer2r: code / 1024 s = code * 32 ticks of 32768 Hz.
  return (rate_raw == 0 || rate_raw == kShimmer2RateOff) ? 0 : uint32_t(rate_raw) * 32;
}

std::optional<uint8_t> Inquiry::range_of(SensorKind s) const {
  if (shimmer3_config) {
    switch (s) {
      case SensorKind::LnAccel: return uint8_t{0};  // fixed ±2 g
      case SensorKind::WrAccel: return shimmer3_config->wr_accel_range;
      case SensorKind::Gyro: return shimmer3_config->gyro_range;
      case SensorKind::Mag: return shimmer3_config->mag_range;
    }
  }
  switch (s) {
    case SensorKind::LnAccel: return shimmer2_accel_range;
    case SensorKind::Gyro: return uint8_t{0};  // one range (±500 deg/s)
    default: return std::nullopt;
  }
}

uint8_t inquiry_fixed_size(Hardware hw) { return hw == Hardware::Shimmer3 ? 8 : 5; }
uint8_t inquiry_count_index(Hardware hw) { return hw == Hardware::Shimmer3 ? 6 : 3; }

Result<Inquiry> parse_inquiry(std::span<const uint8_t> payload, Hardware hw, const sensors::ChipSet& chips,
                              uint8_t timestamp_bytes) {
  if (hw != Hardware::Shimmer3 && hw != Hardware::Shimmer2 && hw != Hardware::Shimmer2r)
    return make_error("unsupportedHardware",
                      fmt::format("the inquiry of {} is not supported", sensors::hardware_name(hw)));
  const std::size_t fixed = inquiry_fixed_size(hw);
  if (payload.size() < fixed)
    return make_error("invalidInquiry",
                      fmt::format("the inquiry response has {} bytes; at least {} expected", payload.size(), fixed));
  const std::size_t n = payload[inquiry_count_index(hw)];
  if (payload.size() != fixed + n)
    return make_error("invalidInquiry", fmt::format("the inquiry response lists {} channels but carries {} IDs", n,
                                                    payload.size() - fixed));
  Inquiry q;
  q.hardware = hw;
  if (hw == Hardware::Shimmer3) {
    q.rate_raw = static_cast<uint16_t>(payload[0] | (payload[1] << 8));
    for (std::size_t i = 0; i < 4; ++i) q.config_bytes[i] = payload[2 + i];
    q.shimmer3_config = Shimmer3Config::decode(std::span<const uint8_t, 4>(q.config_bytes));
    q.buffer_size = payload[7];
  } else {
    q.rate_raw = payload[0];
    q.shimmer2_accel_range = payload[1];
    q.config_bytes[0] = payload[2];
    q.buffer_size = payload[4];
  }
  if (q.buffer_size != 1)
    return make_error("unsupportedBufferSize",
                      fmt::format("the device packs {} samples per packet (buffer size {})", q.buffer_size,
                                  q.buffer_size),
                      "set the buffer size to 1 (shimmercal does so when it configures the device)");
  auto layout = PacketLayout::create(hw, chips, timestamp_bytes, payload.subspan(fixed));
  if (!layout) return layout.error();
  q.layout = *layout;
  return q;
}

}  // namespace shimmercal::protocol
