#pragma once
// The devices the fuzz targets pick from with their first byte, shared by the targets and the
// seed corpus generator so that a seed's selector means the same device in both: a LogAndStream
// 1.1.2 Shimmer3 with IMU board revision 4 (the board stream_parser_fuzz always used), the
// emulator's Shimmer3 LogAndStream 0.16 with the new IMU chips, BtStream 0.7, and a Shimmer2r.
#include <string>
#include <utility>
#include <vector>

#include "core/protocol/device_model.hpp"
#include "core/sim/device_profile.hpp"

namespace shimmercal::fuzz {

// The emulator's firmware version in the protocol's terms (what 0x2E reports).
inline shimmercal::protocol::FirmwareVersion protocol_firmware(const shimmercal::sim::FirmwareVersion& f) {
  return {static_cast<uint16_t>(f.id), f.major, f.minor, f.internal};
}

struct EmulatedDevice {
  std::string label;
  sim::DeviceProfile profile;
  protocol::DeviceDescription description;
};

inline std::vector<EmulatedDevice> emulated_devices() {
  std::vector<EmulatedDevice> out;
  for (const auto& [name, new_imu] : {std::pair{"shimmer3-ls1", false}, std::pair{"shimmer3-ls016", true},
                                      std::pair{"shimmer3-bts07", false}, std::pair{"shimmer2r-bts12", false}}) {
    sim::ProfileOptions options;
    options.new_imu = new_imu;
    auto p = sim::make_profile(name, 7, options).value();
    if (out.empty()) p.card = sensors::DaughterCard{31, 4, 0};
    auto d = protocol::DeviceDescription::identify(p.hardware, protocol_firmware(p.firmware), p.card);
    out.push_back({std::string(name) + (new_imu ? "-newimu" : ""), std::move(p), std::move(d)});
  }
  return out;
}

}  // namespace shimmercal::fuzz
