#pragma once
// The inquiry response (0x01 -> [FF][02]...; protocol.md §4) and the Shimmer3 config setup
// bytes it carries (§7).
//   Shimmer3:  u16 LE rate ticks, config bytes 0..3, N, buffer size, N channel IDs
//   Shimmer2r: u8 rate code, u8 accel range, config byte 0, N, buffer size, N channel IDs
#include <array>
#include <cstdint>
#include <optional>
#include <span>

#include "core/protocol/channels.hpp"
#include "core/sensors/sensors.hpp"
#include "core/util/error.hpp"

namespace shimmercal::protocol {

// Sampling clocks: Shimmer3 counts ticks of the 32768 Hz crystal; Shimmer2r takes a period
// in TinyOS binary milliseconds (rate = 1024 / code).
inline constexpr double kShimmer3ClockHz = 32768.0;
inline constexpr double kShimmer2RateBaseHz = 1024.0;
inline constexpr uint8_t kShimmer2RateOff = 255;  // TinyOS: sampling off

// Shimmer3 config setup bytes 0..3 (infomem bytes 6..9), field by field.
struct Shimmer3Config {
  uint8_t wr_accel_rate = 0;          // byte0 bits 7-4 (LSM303 ODR code)
  uint8_t wr_accel_range = 0;         // byte0 bits 3-2 (LSM303AHTR: 0,2,3,1 = 2/4/8/16 g)
  bool wr_accel_low_power = false;    // byte0 bit 1
  bool wr_accel_high_resolution = false;  // byte0 bit 0
  uint8_t mpu_rate_divider = 0;       // byte1 (8 kHz / (1 + n))
  uint8_t mag_range = 0;              // byte2 bits 7-5 (mag gain code)
  uint8_t mag_rate = 0;               // byte2 bits 4-2
  uint8_t gyro_range = 0;             // byte2 bits 1-0
  uint8_t mpu_accel_range = 0;        // byte3 bits 7-6
  uint8_t pressure_oversampling = 0;  // byte3 bits 5-4
  uint8_t gsr_range = 0;              // byte3 bits 3-1
  bool expansion_power = false;       // byte3 bit 0

  static Shimmer3Config decode(std::span<const uint8_t, 4> bytes);
  std::array<uint8_t, 4> encode() const;  // fields are masked to their bit widths
  bool operator==(const Shimmer3Config&) const = default;
};

// The chips' own output rates for a sampling rate, as the official host sets them: for each
// chip the slowest output rate that is not below the sampling rate (LSM303DLHC accelerometer
// and magnetometer ODR codes, MPU9150/9250 divider of 8 kHz), so no sample repeats the one
// before. Fields of chips whose rate codes are not known (LSM303AHTR) are left as they are.
Shimmer3Config with_chip_rates_for(Shimmer3Config config, const sensors::ChipSet& chips, double rate_hz);

struct Inquiry {
  sensors::Hardware hardware = sensors::Hardware::Shimmer3;
  uint16_t rate_raw = 0;                // Shimmer3 ticks, Shimmer2r code
  std::array<uint8_t, 4> config_bytes{};  // Shimmer2r: only [0] is meaningful
  std::optional<Shimmer3Config> shimmer3_config;
  std::optional<uint8_t> shimmer2_accel_range;
  uint8_t buffer_size = 1;
  PacketLayout layout;

  double rate_hz() const;  // 0 when sampling is off or the value is 0
  uint32_t period_ticks() const;  // sampling period in 32768 Hz timestamp ticks (0 when off)
  // Range code of a sensor as the inquiry states it (nullopt when it does not: the Shimmer2r
  // magnetometer gain, fixed-range sensors return their only code).
  std::optional<uint8_t> range_of(sensors::SensorKind s) const;
};

// Payload layout needed to frame the response: bytes before the channel list, and the index
// of the channel count within them.
uint8_t inquiry_fixed_size(sensors::Hardware hw);
uint8_t inquiry_count_index(sensors::Hardware hw);

// `payload` = the bytes after the 0x02 opcode. Errors: "invalidInquiry", "unknownChannel",
// "unsupportedBufferSize" (Shimmer2r packs several samples per packet when > 1; set it to 1).
Result<Inquiry> parse_inquiry(std::span<const uint8_t> payload, sensors::Hardware hw,
                              const sensors::ChipSet& chips, uint8_t timestamp_bytes);

double shimmer3_rate_hz(uint16_t ticks);
double shimmer2_rate_hz(uint8_t code);

}  // namespace shimmercal::protocol
