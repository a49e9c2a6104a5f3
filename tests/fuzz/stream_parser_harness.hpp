#pragma once
// The stream parser fuzz target's harness, shared with its regression tests in
// tests/unit/fuzz_regression_test.cpp (so an input found by the fuzzer is checked the same way
// in the GCC build). The first input byte picks the device (bits 6-7: emulated_devices.hpp),
// the CRC mode, timestamp width, buffer size and the command in flight; the rest is the stream.
#include <cstdint>
#include <span>
#include <variant>
#include <vector>

#include "core/protocol/commands.hpp"
#include "core/protocol/stream_parser.hpp"
#include "tests/fuzz/emulated_devices.hpp"

namespace shimmercal::fuzz::stream_parser_harness {

using namespace shimmercal::protocol;

struct Trace {
  std::vector<uint64_t> keys;
  void operator()(const ParserEvent& e) {
    uint64_t k = e.index();
    if (const auto* d = std::get_if<DataPacket>(&e)) k ^= uint64_t(d->timestamp_raw) << 8 ^ uint64_t(d->raw[0][0]) << 40;
    if (const auto* r = std::get_if<Response>(&e)) k ^= uint64_t(r->opcode) << 8 ^ uint64_t(r->payload.size()) << 16;
    if (const auto* g = std::get_if<Garbage>(&e)) k ^= uint64_t(g->bytes) << 8;
    keys.push_back(k);
  }
};

inline StreamParser make(uint8_t selector, const DeviceDescription& d, const CommandEncoder& enc) {
  StreamParser p(d);
  p.set_crc_mode(static_cast<CrcMode>(selector % 3));
  const uint8_t ts = (selector & 0x04) ? 3 : 2;
  const std::vector<uint8_t> ids = {0x00, 0x01, 0x02, 0x0A, 0x0B, 0x0C, 0x07, 0x09, 0x08};
  if (auto layout = PacketLayout::create(d.hardware, d.chips, ts, ids)) p.set_layout(*layout, (selector & 0x08) ? 640 : 64);
  switch ((selector >> 4) % 4) {
    case 0: break;
    case 1: p.expect(enc.inquiry()); break;
    case 2:  // LogAndStream only: other firmware has nothing to expect
      if (auto c = enc.get_status()) p.expect(*c);
      break;
    case 3:
      if (auto c = enc.get_calib_dump(0, 128)) p.expect(*c);
      break;
  }
  return p;
}

inline const std::vector<DeviceDescription>& devices() {
  static const std::vector<DeviceDescription> all = [] {
    std::vector<DeviceDescription> d;
    for (const auto& e : fuzz::emulated_devices()) d.push_back(e.description);
    return d;
  }();
  return all;
}

// True when the parser gives the same events for the stream whole and one byte at a time,
// before and after flush().
inline bool same_events_whole_and_bytewise(const uint8_t* data, std::size_t size) {
  if (size < 1) return true;
  const uint8_t selector = data[0];
  const std::span<const uint8_t> stream(data + 1, size - 1);
  const DeviceDescription& d = devices()[selector >> 6];
  const CommandEncoder enc(d);

  StreamParser whole = make(selector, d, enc);
  Trace a;
  whole.feed(stream, a);
  StreamParser bytewise = make(selector, d, enc);
  Trace b;
  for (uint8_t byte : stream) bytewise.feed(std::span(&byte, 1), b);
  if (a.keys != b.keys) return false;
  whole.flush(a);
  bytewise.flush(b);
  if (a.keys != b.keys) return false;
  return true;
}

}  // namespace shimmercal::fuzz::stream_parser_harness
