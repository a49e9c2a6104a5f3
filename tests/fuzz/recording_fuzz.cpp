// libFuzzer target for the recording reader (core/formats/recording). The input is a recording's
// text. Oracles: no crash or sanitizer report; a recording the reader accepts, written back, is
// read again, and writing that gives the same text (the writer's form is a fixed point, so no
// value is lost or changed on the way through).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "core/formats/recording.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace shimmercal;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto run = formats::read_recording(text);
  if (!run) return 0;
  const std::string written = formats::write_recording(*run);
  const auto again = formats::read_recording(written);
  if (!again) {
    std::fprintf(stderr, "recording_fuzz: the writer's text is refused: %s\n", again.error().message.c_str());
    std::abort();
  }
  if (formats::write_recording(*again) != written) {
    std::fprintf(stderr, "recording_fuzz: a recording read back from the writer's text differs\n");
    std::abort();
  }
  return 0;
}
