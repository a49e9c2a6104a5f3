// Every input a fuzz target (tests/fuzz, docs/reliability.md "Findings") found to fail, fed
// through the normal build exactly as the target fed it. The inputs live in the targets' seed
// corpora (tests/fuzz/corpus/<target>/crash-*), so the fuzzers start from them too.
#include <gtest/gtest.h>

#include <fstream>
#include <sstream>
#include <string>

#include "core/formats/recording.hpp"
#include "tests/fuzz/stream_parser_harness.hpp"

namespace {

std::string corpus_file(const std::string& target, const std::string& name) {
  const std::string path = std::string(SHIMMERCAL_TEST_DATA_DIR) + "/../fuzz/corpus/" + target + "/" + name;
  std::ifstream in(path, std::ios::binary);
  EXPECT_TRUE(in) << "cannot read " << path;
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

// The parser counted a data unit's rhythm once per try while it waited for more bytes, so a
// stream cut into small reads left loose timing earlier and framed the rest differently.
TEST(FuzzRegression, StreamParserRhythmCountedOncePerUnit) {
  const std::string input = corpus_file("stream_parser", "crash-rhythm-counted-per-retry");
  ASSERT_FALSE(input.empty());
  EXPECT_TRUE(shimmercal::fuzz::stream_parser_harness::same_events_whole_and_bytewise(
      reinterpret_cast<const uint8_t*>(input.data()), input.size()));
}

// A number beyond double's range made nlohmann-json throw out_of_range, which the reader did
// not catch: the process ended (std::terminate) instead of reporting invalidRecording.
TEST(FuzzRegression, RecordingNumberOutOfRangeIsAnError) {
  const std::string input = corpus_file("recording", "crash-number-out-of-range");
  ASSERT_FALSE(input.empty());
  const auto run = shimmercal::formats::read_recording(input);
  ASSERT_FALSE(run.ok());
  EXPECT_EQ(run.error().code, shimmercal::formats::kInvalidRecording);
  EXPECT_NE(run.error().message.find("line 3"), std::string::npos) << run.error().message;
  EXPECT_NE(run.error().message.find("out of range"), std::string::npos) << run.error().message;
}

}  // namespace
