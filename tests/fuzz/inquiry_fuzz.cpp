// libFuzzer target for the inquiry decoder (core/protocol/inquiry). The first input byte picks the
// device (bits 0-1: one of the emulator's profiles, as in stream_parser_fuzz) and the timestamp
// width (bit 2); the rest is the inquiry response payload (after the 0x02 opcode). Oracles: no
// crash or sanitizer report; an accepted inquiry lists as many channels as its count byte says,
// its rate is finite and not negative, and the Shimmer3 config bytes decode and encode back to
// themselves (every bit of the four bytes is a field).
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <span>
#include <vector>

#include "core/protocol/device_model.hpp"
#include "core/protocol/inquiry.hpp"
#include "tests/fuzz/emulated_devices.hpp"

namespace {

using namespace shimmercal;
using namespace shimmercal::protocol;

const std::vector<DeviceDescription>& devices() {
  static const std::vector<DeviceDescription> all = [] {
    std::vector<DeviceDescription> d;
    for (const auto& e : fuzz::emulated_devices()) d.push_back(e.description);
    return d;
  }();
  return all;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  const DeviceDescription& d = devices()[data[0] & 0x03];
  const uint8_t timestamp_bytes = (data[0] & 0x04) ? 3 : 2;
  const std::span<const uint8_t> payload(data + 1, size - 1);
  const auto q = parse_inquiry(payload, d.hardware, d.chips, timestamp_bytes);
  if (!q) return 0;
  if (q->layout.channel_count != payload[inquiry_count_index(d.hardware)]) std::abort();
  if (!std::isfinite(q->rate_hz()) || q->rate_hz() < 0) std::abort();
  (void)q->period_ticks();
  for (auto s : {sensors::SensorKind::LnAccel, sensors::SensorKind::WrAccel, sensors::SensorKind::Gyro,
                 sensors::SensorKind::Mag})
    (void)q->range_of(s);
  if (q->shimmer3_config) {
    if (q->shimmer3_config->encode() != q->config_bytes) std::abort();
    (void)with_chip_rates_for(*q->shimmer3_config, d.chips, q->rate_hz());
  }
  return 0;
}
