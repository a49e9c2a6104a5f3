// The emulator's control language: parsing, clear errors, and the effect of each command on
// a device (motion, faults, dock, truth).
#include <gtest/gtest.h>

#include "core/sim/control.hpp"
#include "emulator_test_support.hpp"

namespace shimmercal::sim {
namespace {

using Kind = ControlCommand::Kind;
using testing::Harness;
using testing::hex;
using testing::profile;

ControlCommand parse_ok(std::string_view line) {
  auto c = parse_control_line(line);
  EXPECT_TRUE(c.ok()) << line << ": " << (c.ok() ? "" : c.error().message);
  return c.ok() ? *c : ControlCommand{};
}

TEST(EmulatorControl, ParsesEveryCommand) {
  EXPECT_EQ(parse_ok("list").kind, Kind::List);
  EXPECT_EQ(parse_ok("  quit  ").kind, Kind::Quit);
  const auto face = parse_ok("face 2 y- 3 0.5");
  EXPECT_EQ(face.kind, Kind::Face);
  EXPECT_EQ(face.device, 2);
  EXPECT_EQ(face.face, calibration::Face::YMinus);
  EXPECT_DOUBLE_EQ(face.angle_deg, 3);
  EXPECT_DOUBLE_EQ(face.seconds, 0.5);
  const auto turn = parse_ok("turn 0 -z 360 4");
  EXPECT_EQ(turn.axis, Vec3(0, 0, -1));
  EXPECT_DOUBLE_EQ(turn.angle_deg, 360);
  EXPECT_DOUBLE_EQ(turn.seconds, 4);
  EXPECT_EQ(parse_ok("turn 0 y- 90 1").axis, Vec3(0, -1, 0));
  EXPECT_DOUBLE_EQ(parse_ok("tumble 1 30").value, 90.0);
  EXPECT_DOUBLE_EQ(parse_ok("tumble 1 30 45").value, 45.0);
  const auto rpy = parse_ok("pose 0 90 0 0");
  EXPECT_LT((rpy.attitude * Vec3::UnitY() - Vec3::UnitZ()).norm(), 1e-12);  // roll 90: case y up
  const auto q = parse_ok("pose 0 0 1 0 0");  // 180 deg about x
  EXPECT_LT((q.attitude * Vec3::UnitZ() + Vec3::UnitZ()).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(parse_ok("fault 0 delay-ack 300").value, 300);
  EXPECT_EQ(parse_ok("fault 0 bad-write").fault, "bad-write");
  EXPECT_DOUBLE_EQ(parse_ok("fault 0 mute 12").value, 12);
  EXPECT_TRUE(parse_ok("dock 0 on").on);
  EXPECT_EQ(parse_ok("wait-idle 3").device, 3);
}

TEST(EmulatorControl, RefusesBadLinesWithAReason) {
  for (auto line : {"", "fly 0", "face", "face x x+", "face 0 w+", "turn 0 q 360 4", "turn 0 x 360 0", "turn 0 x 1e999 4",
                    "fault 0 lose 2", "fault 0 melt", "fault 0 drop now", "fault 0 stall", "fault 0 mute", "pose 0 0 0 0 0",
                    "hold 0 -1", "dock 0 maybe", "list 1"}) {
    auto c = parse_control_line(line);
    EXPECT_FALSE(c.ok()) << line;
    if (!c.ok()) {
      EXPECT_FALSE(c.error().code.empty());
      EXPECT_FALSE(c.error().message.empty()) << line;
    }
  }
}

TEST(EmulatorControl, MotionCommandsMoveTheDevice) {
  Harness h(profile("shimmer3-ls016"));
  Rng rng(1);
  auto r = apply_control(parse_ok("face 0 x+ 0 1"), h.dev, rng);
  EXPECT_TRUE(r["ok"].get<bool>());
  EXPECT_NEAR(r["queuedMotion_s"].get<double>(), 1.0, 1e-9);
  h.run(1.1);
  EXPECT_TRUE(h.dev.motion().idle());
  EXPECT_LT((h.dev.motion().state().world_from_case * Vec3::UnitX() - Vec3::UnitZ()).norm(), 1e-9);
  apply_control(parse_ok("turn 0 z 90 1"), h.dev, rng);
  apply_control(parse_ok("hold 0 2"), h.dev, rng);
  EXPECT_NEAR(h.dev.motion().queued_seconds(), 3.0, 1e-9);
  h.run(3.05);
  EXPECT_TRUE(h.dev.motion().idle());
  // A placement error tilts the face by exactly that angle.
  apply_control(parse_ok("face 0 z+ 5 0.5"), h.dev, rng);
  h.run(0.6);
  const double tilt = angle_between_deg(h.dev.motion().state().world_from_case * Vec3::UnitZ(), Vec3::UnitZ());
  EXPECT_NEAR(tilt, 5.0, 1e-6);
}

TEST(EmulatorControl, FaultCommandsSetTheFaultPlan) {
  Harness h(profile("shimmer3-ls016"));
  Rng rng(1);
  apply_control(parse_ok("fault 0 delay-ack 250"), h.dev, rng);
  EXPECT_DOUBLE_EQ(h.dev.faults().ack_delay_s, 0.25);
  apply_control(parse_ok("fault 0 lose 0.5"), h.dev, rng);
  apply_control(parse_ok("fault 0 nack"), h.dev, rng);
  EXPECT_TRUE(h.dev.faults().nack_next_command);
  apply_control(parse_ok("fault 0 mute 3"), h.dev, rng);
  EXPECT_TRUE(h.dev.muted());
  apply_control(parse_ok("fault 0 clear"), h.dev, rng);
  EXPECT_FALSE(h.dev.muted());
  EXPECT_EQ(h.dev.faults().lose_probability, 0.0);
  EXPECT_FALSE(h.dev.faults().nack_next_command);
  auto status = apply_control(parse_ok("fault 0 status"), h.dev, rng);
  EXPECT_TRUE(status["ok"].get<bool>());
  EXPECT_EQ(h.dev.take_output(), hex("FF 8A 71 20"));
  apply_control(parse_ok("fault 0 drop"), h.dev, rng);
  EXPECT_TRUE(h.dev.take_link_drop_request());
  Harness bts(profile("shimmer3-bts07"));
  auto refused = apply_control(parse_ok("fault 0 status"), bts.dev, rng);
  EXPECT_FALSE(refused["ok"].get<bool>());
  EXPECT_EQ(refused["error"]["code"], "unsupported");
}

TEST(EmulatorControl, TruthListsEveryRangeOfEverySensor) {
  Harness h(profile("shimmer3-ls016", 4, true));
  Rng rng(1);
  const auto t = apply_control(parse_ok("truth 0"), h.dev, rng);
  ASSERT_TRUE(t["ok"].get<bool>());
  EXPECT_EQ(t["sensors"]["wrAccel"]["chip"], "LSM303AHTR");
  EXPECT_EQ(t["sensors"]["wrAccel"]["ranges"].size(), 4u);
  EXPECT_EQ(t["sensors"]["gyro"]["ranges"].size(), 4u);
  EXPECT_EQ(t["sensors"]["mag"]["ranges"].size(), 1u);
  // The entry of the current range is the model's truth.
  const auto truth = *h.dev.model().truth(SensorKind::Gyro);
  for (const auto& r : t["sensors"]["gyro"]["ranges"]) {
    if (r["code"] != t["sensors"]["gyro"]["rangeCode"]) continue;
    EXPECT_DOUBLE_EQ(r["sensitivity"][0].get<double>(), truth.sensitivity.x());
    EXPECT_DOUBLE_EQ(r["offset"][2].get<double>(), truth.offset.z());
    EXPECT_DOUBLE_EQ(r["alignment"][1][0].get<double>(), truth.alignment(1, 0));
  }
}

}  // namespace
}  // namespace shimmercal::sim
