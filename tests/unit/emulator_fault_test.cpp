// Emulator fault injection: every fault does exactly what it says and nothing else.
#include <gtest/gtest.h>

#include <algorithm>

#include "emulator_test_support.hpp"

namespace shimmercal::sim {
namespace {

using testing::Bytes;
using testing::cat;
using testing::Harness;
using testing::hex;
using testing::profile;

TEST(EmulatorFault, LoseAndCorruptOneByteAtAStreamPosition) {
  Harness h(profile("shimmer3-ls016"));
  const uint64_t pos = h.dev.output_position();
  h.dev.faults().lose_at_byte = pos + 2;  // the third byte of the next reply
  EXPECT_EQ(h.send("2E"), hex("FF 2F 00 00 00 10 00"));
  h.dev.faults().corrupt_at_byte = h.dev.output_position() + 1;
  const Bytes r = h.send("03");
  ASSERT_EQ(r.size(), 4u);
  EXPECT_EQ(r[0], 0xFF);
  EXPECT_NE(r[1], 0x04);
  EXPECT_EQ(Bytes(r.begin() + 2, r.end()), hex("80 02"));
  EXPECT_EQ(h.send("03"), hex("FF 04 80 02"));  // one-shot: gone
}

TEST(EmulatorFault, LossAndCorruptionProbabilities) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("05 40 00 07"), hex("FF FF"));
  const Bytes clean = h.run(1.0);
  h.dev.faults().lose_probability = 0.1;
  const uint64_t before = h.dev.output_position();
  const Bytes lossy = h.run(2.0);
  const auto offered = double(h.dev.output_position() - before);
  EXPECT_NEAR(double(lossy.size()) / offered, 0.9, 0.02);
  h.dev.faults().lose_probability = 0;
  h.dev.faults().corrupt_probability = 1.0;  // every byte changes
  const uint64_t before2 = h.dev.output_position();
  const Bytes bad = h.run(0.2);
  EXPECT_EQ(bad.size(), h.dev.output_position() - before2);
  // Default packets are 24 bytes (10 channels, 3-byte timestamp); no header is 0x00 any more.
  ASSERT_EQ(clean.size() % 24, 0u);
  ASSERT_EQ(bad.size() % 24, 0u);
  for (std::size_t i = 0; i < bad.size(); i += 24) EXPECT_NE(bad[i], 0x00) << i;
}

TEST(EmulatorFault, OmitNextAckDropsOneReply) {
  Harness h(profile("shimmer3-ls016"));
  h.dev.faults().omit_next_ack = true;
  EXPECT_EQ(h.send("05 40 00"), Bytes{});
  EXPECT_EQ(h.send("03"), hex("FF 04 40 00"));  // the command was executed; only its ACK was lost
  // On BtStream the STOP ACK riding on the last packet is the one lost.
  Harness bts(profile("shimmer3-bts07"));
  const Bytes channels = bts.dev.channels();
  ASSERT_EQ(bts.send("07"), hex("FF"));
  bts.run(0.3);
  bts.dev.faults().omit_next_ack = true;
  EXPECT_EQ(bts.send("20"), Bytes{});
  const Bytes tail = bts.run(0.2);
  std::size_t used = 0;
  EXPECT_EQ(testing::decode_packets(tail, testing::Layout::Shimmer3, 2, channels, false, 0, &used).size(), 1u);
  EXPECT_EQ(used, tail.size());  // the last packet, without the ACK behind it
  EXPECT_FALSE(bts.dev.streaming());
}

TEST(EmulatorFault, DelayedAcksKeepOrderAndLetDataThrough) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("07"), hex("FF"));
  h.run(0.2);
  h.dev.faults().ack_delay_s = 0.3;
  EXPECT_EQ(h.send("03"), Bytes{});
  h.dev.receive(hex("36"));
  const Bytes early = h.run(0.25);
  EXPECT_FALSE(early.empty());  // data packets still flow
  const Bytes r1 = hex("FF 04 80 02"), r2 = hex("FF 35 01");
  EXPECT_EQ(std::search(early.begin(), early.end(), r1.begin(), r1.end()), early.end());
  const Bytes late = h.run(0.1);
  const auto at1 = std::search(late.begin(), late.end(), r1.begin(), r1.end());
  const auto at2 = std::search(late.begin(), late.end(), r2.begin(), r2.end());
  ASSERT_NE(at1, late.end());
  ASSERT_NE(at2, late.end());
  EXPECT_LT(at1, at2);
}

TEST(EmulatorFault, NackNextCommandRefusesIt) {
  Harness h(profile("shimmer3-bts07"));  // even firmware without NACK: the fault injects one
  h.dev.faults().nack_next_command = true;
  EXPECT_EQ(h.send("05 40 00"), hex("FE"));
  EXPECT_EQ(h.send("03"), hex("FF 04 80 02"));  // not executed
}

TEST(EmulatorFault, StallHoldsOutputThenReleasesIt) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("07"), hex("FF"));
  h.run(0.2);
  h.dev.stall(2.0);
  EXPECT_EQ(h.send("03"), Bytes{});
  EXPECT_TRUE(h.run(1.9).empty());
  const Bytes burst = h.run(0.2);
  EXPECT_GT(burst.size(), 90u * 24u);  // ~2 s of packets at 51.2 Hz, 24 bytes each
  const Bytes r = hex("FF 04 80 02");
  EXPECT_NE(std::search(burst.begin(), burst.end(), r.begin(), r.end()), burst.end());
}

TEST(EmulatorFault, MuteAnswersNothingLosesWhatItProducesAndOutlastsADrop) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("07"), hex("FF"));
  h.run(0.2);
  h.dev.mute(2.0);
  EXPECT_TRUE(h.dev.muted());
  EXPECT_EQ(h.send("03"), Bytes{});
  EXPECT_TRUE(h.run(0.5).empty());
  // The host reconnects: the device is still silent, and the command sent meanwhile was never
  // executed (a stall would have answered it afterwards).
  h.dev.link_dropped();
  h.dev.link_connected();
  EXPECT_TRUE(h.dev.muted());
  EXPECT_EQ(h.send("03"), Bytes{});
  EXPECT_TRUE(h.run(1.6).empty());
  EXPECT_FALSE(h.dev.muted());
  // Nothing was held back: the first reply after it is that of a new command.
  EXPECT_EQ(h.send("03"), hex("FF 04 80 02"));
  EXPECT_TRUE(h.run(0.5).empty());  // the drop stopped streaming, as on a real disconnect
}

TEST(EmulatorFault, MuteWhileStreamingLeavesAGapAndZeroEndsIt) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("07"), hex("FF"));
  h.run(0.2);
  h.dev.mute(5.0);
  EXPECT_TRUE(h.run(1.0).empty());
  h.dev.mute(0);
  EXPECT_FALSE(h.dev.muted());
  const Bytes after = h.run(0.5);
  EXPECT_GT(after.size(), 20u * 24u);  // streaming again at 51.2 Hz, 24-byte packets
  EXPECT_LT(after.size(), 30u * 24u);  // only new packets: the muted second was lost
}

TEST(EmulatorFault, BadCalibrationWriteIsSeenOnReadBack) {
  for (auto name : {"shimmer3-ls016", "shimmer3-bts07", "shimmer2r-bts12"}) {
    Harness h(profile(name));
    const Bytes b = hex("0001 0002 0003 0010 0020 0030 64 00 00 00 64 00 00 00 64");
    h.dev.faults().corrupt_next_calibration_write = true;
    EXPECT_EQ(h.send(cat(hex("14"), b)), hex("FF")) << name;
    const Bytes r = h.send("16");
    ASSERT_EQ(r.size(), 23u) << name;
    EXPECT_NE(Bytes(r.begin() + 2, r.end()), b) << name;
    EXPECT_EQ(h.send(cat(hex("14"), b)), hex("FF"));
    EXPECT_EQ(h.send("16"), cat(hex("FF 15"), b)) << name;  // the next write is clean
  }
}

TEST(EmulatorFault, DropLinkAsksTheHostToClose) {
  Harness h(profile("shimmer3-ls016"));
  ASSERT_EQ(h.send("07"), hex("FF"));
  h.run(0.2);
  h.dev.drop_link();
  EXPECT_TRUE(h.dev.take_link_drop_request());
  EXPECT_FALSE(h.dev.take_link_drop_request());
  EXPECT_FALSE(h.dev.link_up());
  EXPECT_TRUE(h.run(0.5).empty());
}

}  // namespace
}  // namespace shimmercal::sim
