// libFuzzer target for the calibration-dump decoder (core/protocol/calib_dump). The input is a
// dump image. Oracles: no crash or sanitizer report; an image that parses encodes back to the
// same bytes (the format has no slack: the length is exact and entries fill the image); read
// through CalibDumpReader in the chunks it asks for, the image arrives whole and unchanged and
// the reader finishes in at most 9 chunks.
#include <cstdint>
#include <cstdio>
#include <algorithm>
#include <cstdlib>
#include <span>
#include <vector>

#include "core/protocol/calib_dump.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace shimmercal::protocol;
  const std::span<const uint8_t> image(data, size);
  if (const auto dump = CalibDump::parse(image)) {
    const auto encoded = dump->encode();
    if (encoded.size() != size || !std::equal(encoded.begin(), encoded.end(), data)) {
      std::fprintf(stderr, "calib_dump_fuzz: a parsed dump encodes to other bytes\n");
      std::abort();
    }
    // find() sees every entry the parser kept (the first of duplicates).
    for (const auto& e : dump->entries)
      if (const auto kind = dump_sensor_kind(e.sensor_id))
        if (dump->find(*kind, e.range) == nullptr) std::abort();
  }

  // The reader, fed the chunks it asks for (0x99 payloads: len, offset, bytes) from a device
  // memory that holds the input and zeros after it, as the RAM past a short image does.
  std::vector<uint8_t> memory(data, data + size);
  memory.resize(std::max(size, kCalibDumpMaxImage + kCalibDumpMaxChunk), 0);
  CalibDumpReader reader;
  for (int chunks = 0; const auto chunk = reader.next(); ++chunks) {
    if (chunks > int(kCalibDumpMaxImage / kCalibDumpMaxChunk) + 1) std::abort();  // it must finish
    if (chunk->length == 0 || chunk->length > kCalibDumpMaxChunk) std::abort();
    if (memory.size() - chunk->offset < chunk->length) std::abort();
    std::vector<uint8_t> payload{chunk->length, uint8_t(chunk->offset & 0xFF), uint8_t(chunk->offset >> 8)};
    payload.insert(payload.end(), memory.begin() + chunk->offset, memory.begin() + chunk->offset + chunk->length);
    if (!reader.accept(payload)) break;
  }
  if (reader.done()) {
    const auto& got = reader.image();
    if (!std::equal(got.begin(), got.end(), memory.begin())) {
      std::fprintf(stderr, "calib_dump_fuzz: the reader's image differs from the device's memory\n");
      std::abort();
    }
    // An image the reader completed has the length its header declares.
    if (got.size() != std::size_t(got[0] | (got[1] << 8)) + 2) std::abort();
  }
  return 0;
}
