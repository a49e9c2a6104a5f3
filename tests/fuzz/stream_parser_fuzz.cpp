// libFuzzer target for StreamParser (stream_parser_harness.hpp): the first input byte picks
// the device, CRC mode, timestamp width, buffer size and the command in flight; the rest is the
// byte stream (seeds: the emulator's replies, make_fuzz_corpus.cpp). Oracles: no crash or
// sanitizer report, and the same events whether the stream arrives whole or one byte at a time.
#include <cstdint>
#include <cstdlib>

#include "tests/fuzz/stream_parser_harness.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (!shimmercal::fuzz::stream_parser_harness::same_events_whole_and_bytewise(data, size)) std::abort();
  return 0;
}
