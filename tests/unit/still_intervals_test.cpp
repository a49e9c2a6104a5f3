// Stillness detection: the streaming detector's thresholds and hysteresis on deterministic
// inputs, and the offline segmentation against the known schedule of a synthetic capture.
#include <gtest/gtest.h>

#include "core/calibration/still_intervals.hpp"
#include "core/sim/scenario.hpp"

namespace shimmercal::calibration {
namespace {

using State = StillnessDetector::State;

// Accelerometer counts alternating ±amplitude around a level: window variance ≈ amplitude².
Raw3 square(int i, int amplitude, int level = 2000) {
  const int s = (i % 2 == 0) ? amplitude : -amplitude;
  return {level + s, level - s, level + s};
}

struct Feed {
  StillnessDetector det;
  double t = 0;
  int i = 0;
  double rate_hz = 50.0;
  State run(double seconds, int amplitude, int level = 2000) {
    const int n = int(seconds * rate_hz);
    for (int k = 0; k < n; ++k, ++i) {
      t += 1.0 / rate_hz;
      det.feed(t, square(i, amplitude, level));
    }
    return det.state();
  }
};

NoiseLevels unit_noise() { return NoiseLevels{Vec3::Ones(), std::nullopt}; }

TEST(StillnessDetector, QuietWindowIsStillAndMotionIsMoving) {
  Feed f{StillnessDetector({}, unit_noise())};
  EXPECT_EQ(f.det.state(), State::Moving);
  EXPECT_EQ(f.run(0.3, 1), State::Moving);  // the window is not yet full
  EXPECT_FALSE(f.det.window_quiet());
  EXPECT_EQ(f.run(0.5, 1), State::Still);
  EXPECT_NEAR(f.det.ratio(), 1.0, 0.1);
  EXPECT_EQ(f.run(0.5, 40), State::Moving);
}

TEST(StillnessDetector, HysteresisHoldsTheStateBetweenTheThresholds) {
  // Ratio ≈ 4: above quiet (2.5), below moving (5).
  Feed f{StillnessDetector({}, unit_noise())};
  f.run(1.0, 40);
  EXPECT_EQ(f.run(2.0, 2), State::Moving);  // not quiet enough to become still
  EXPECT_EQ(f.run(1.0, 1), State::Still);
  EXPECT_EQ(f.run(2.0, 2), State::Still);   // not moving enough to leave still
  EXPECT_FALSE(f.det.window_quiet());
  EXPECT_EQ(f.run(1.0, 3), State::Moving);  // ratio ≈ 9
}

TEST(StillnessDetector, LearnsTheNoiseFromTheFirstStillPeriod) {
  Feed f{StillnessDetector()};
  EXPECT_EQ(f.run(0.9, 2), State::Learning);
  EXPECT_EQ(f.run(0.2, 2), State::Still);
  ASSERT_TRUE(f.det.noise().has_value());
  EXPECT_NEAR(f.det.noise()->accel.x(), 4.0, 0.2);
  EXPECT_EQ(f.run(1.0, 2), State::Still);
  EXPECT_EQ(f.run(1.0, 8), State::Moving);
}

TEST(StillnessDetector, WindowsAreInSecondsSoTheRateDoesNotMatter) {
  auto first_still_s = [](double rate) {
    Feed f{StillnessDetector({}, unit_noise())};
    f.rate_hz = rate;
    f.run(1.0, 40);
    while (f.run(1.0 / rate, 1) != State::Still) {
    }
    return f.t - 1.0;
  };
  const double a = first_still_s(51.2), b = first_still_s(204.8);
  EXPECT_NEAR(a, 0.5, 0.03);
  EXPECT_NEAR(a, b, 0.03);
}

TEST(StillnessDetector, DeterministicAndExactOverLongStreams) {
  StillnessDetector a({}, unit_noise()), b({}, unit_noise());
  for (int i = 0; i < 200000; ++i) {
    const Raw3 r = square(i, (i / 5000) % 3 == 2 ? 30 : 1, 30000);
    ASSERT_EQ(a.feed(i * 0.01, r), b.feed(i * 0.01, r));
  }
  EXPECT_EQ(a.ratio(), b.ratio());
  EXPECT_NEAR(a.ratio(), 1.0, 0.05);  // integer sums: no drift after 2000 s at a large level
}

TEST(StillnessDetector, DatasheetPriorJudgesUntilTheFirstStillPeriodIsMeasured) {
  for (double rate : {51.2, 1024.0}) {
    // Prior: 16 counts² per axis; the stream's real noise is about 1 count².
    Feed f{StillnessDetector::with_prior(NoiseLevels{Vec3::Constant(16.0), std::nullopt})};
    f.rate_hz = rate;
    EXPECT_EQ(f.run(0.3, 1), State::Moving);  // window not full yet
    EXPECT_EQ(f.run(0.3, 1), State::Still);   // judged with the prior
    EXPECT_FALSE(f.det.noise_measured());
    EXPECT_EQ(f.det.noise()->accel.x(), 16.0);
    f.run(1.0, 1);  // learn_s of Still state
    ASSERT_TRUE(f.det.noise_measured()) << rate;
    EXPECT_NEAR(f.det.noise()->accel.x(), 1.0, 0.1) << rate;
    // Now judged with the measured noise: a wobble of 3 counts (ratio 9) is motion, which
    // the prior (ratio 0.6) would have missed.
    EXPECT_EQ(f.run(1.0, 3), State::Moving) << rate;
  }
}

TEST(StillnessDetector, MeasuredNoiseStaysBetweenTheFloorAndThePrior) {
  // A constant signal measures zero noise: the floor keeps quantisation from reading as motion.
  Feed quiet{StillnessDetector::with_prior(NoiseLevels{Vec3::Constant(16.0), std::nullopt})};
  quiet.run(2.0, 0);
  ASSERT_TRUE(quiet.det.noise_measured());
  EXPECT_EQ(quiet.det.noise()->accel.x(), StillnessConfig{}.noise_floor_counts2);
  // Slow motion the prior lets through is never learnt as noise above the prior.
  Feed noisy{StillnessDetector::with_prior(NoiseLevels{Vec3::Constant(4.0), std::nullopt})};
  noisy.run(2.0, 3);  // ratio 9/4 = 2.25: quiet under the prior
  ASSERT_TRUE(noisy.det.noise_measured());
  EXPECT_EQ(noisy.det.noise()->accel.x(), 4.0);
}

TEST(StillnessDetector, DatasheetNoiseOfADevice) {
  const auto model = sim::make_shimmer3_model(1);
  const auto device = sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2);
  const auto n = datasheet_noise(device, SensorKind::LnAccel, SensorKind::Gyro);
  ASSERT_TRUE(n.has_value());
  // KXRB5-2042: 83 counts per m/s², 0.05 m/s² -> (4.15 counts)²; MPU9150 at 500 deg/s: 65.5
  // counts per deg/s, 0.12 deg/s -> (7.86 counts)².
  EXPECT_NEAR(n->accel.x(), 4.15 * 4.15, 1e-9);
  ASSERT_TRUE(n->gyro.has_value());
  EXPECT_NEAR(n->gyro->x(), 7.86 * 7.86, 1e-9);
  EXPECT_FALSE(datasheet_noise(device, SensorKind::Mag).has_value());  // no bound for magnetometers
  calibration::DeviceInfo unknown = device;
  unknown.range_code[std::size_t(SensorKind::Gyro)].reset();
  EXPECT_FALSE(datasheet_noise(unknown, SensorKind::LnAccel, SensorKind::Gyro).has_value());
}

// Offline segmentation against the schedule of turns_between_poses: static 2.5 s, turn 1.5 s.
std::vector<StillInterval> segment(double rate_hz, double& capture_start_s) {
  sim::ImuModel model = sim::make_shimmer3_model(17);
  sim::ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, rate_hz), SensorKind::Gyro,
                         4, rate_hz);
  b.wait(1.0);
  b.turns_between_poses(8);
  const auto& step = b.run().steps[0];
  capture_start_s = step.of(SensorKind::LnAccel).t_s.front() - 1.0 / rate_hz;
  return segment_still_intervals(step.of(SensorKind::LnAccel), &step.of(SensorKind::Gyro));
}

TEST(StillIntervals, FindsEveryStaticPoseOfAContinuousCaptureAndNothingElse) {
  double t0 = 0;
  const auto ivs = segment(51.2, t0);
  ASSERT_EQ(ivs.size(), 9u);
  for (std::size_t k = 0; k < ivs.size(); ++k) {
    const double static_begin = t0 + 4.0 * double(k), static_end = static_begin + 2.5;
    EXPECT_GE(ivs[k].t_begin_s, static_begin - 1e-9) << k;
    EXPECT_LE(ivs[k].t_end_s, static_end + 1e-9) << k;
    EXPECT_GT(ivs[k].duration_s(), 1.8) << k;  // most of each pose is kept
  }
}

TEST(StillIntervals, SegmentationDoesNotDependOnTheRate) {
  double t0a = 0, t0b = 0;
  const auto a = segment(51.2, t0a), b = segment(204.8, t0b);
  ASSERT_EQ(a.size(), b.size());
  for (std::size_t k = 0; k < a.size(); ++k) {
    EXPECT_NEAR(a[k].t_begin_s - t0a, b[k].t_begin_s - t0b, 0.1) << k;
    EXPECT_NEAR(a[k].t_end_s - t0a, b[k].t_end_s - t0b, 0.1) << k;
  }
}

TEST(StillIntervals, ACaptureThatNeverStopsHasNoStillStretchAtRestNoise) {
  sim::ImuModel model = sim::make_shimmer3_model(18);
  sim::ScenarioBuilder b(model, sim::device_info_for(model, sensors::Hardware::Shimmer3, 51.2), SensorKind::Mag, 5);
  b.stationary(3.0);
  b.tumble(20.0);
  const auto& still = b.run().steps[0];
  const auto& tumble = b.run().steps[1];
  const NoiseLevels noise =
      noise_of(still.of(SensorKind::LnAccel), &still.of(SensorKind::Gyro), 0, still.of(SensorKind::LnAccel).size());
  const auto ivs = segment_still_intervals(tumble.of(SensorKind::LnAccel), &tumble.of(SensorKind::Gyro), {}, noise);
  EXPECT_TRUE(ivs.empty());
  EXPECT_TRUE(segment_still_intervals(SensorSeries{}, nullptr).empty());
}

}  // namespace
}  // namespace shimmercal::calibration
