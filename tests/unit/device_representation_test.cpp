// Parameters as the device stores them (core/protocol/device_representation.hpp): the joint
// choice of the block's integers against rounding each number alone, the format's floor, and
// what every solution reports about storing it.
#include <gtest/gtest.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/protocol/calibration_block.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/sensors/sensors.hpp"
#include "core/sim/imu_model.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/random.hpp"
#include "monte_carlo.hpp"

namespace shimmercal {
namespace {

using calibration::CalibrationParameters;
using protocol::as_stored_on_device;
using protocol::choose_device_representation;
using protocol::RepresentationSearch;
using protocol::StorageError;
using sensors::Hardware;
using sensors::SensorKind;
using testing::median;
using testing::percentile;

// The format's floor (docs/calibration.md): the same lattice searched far more widely, every
// alignment row length from 0.4 to 1.27 and the 32 best candidates of each axis combined
// (32768 combinations instead of 216).
const RepresentationSearch kFloorSearch{.min_row_length = 0.4, .candidates_per_row = 32};

// What the chooser minimises, from the sampled figures: the |x| part plus a quarter of the
// direction part (RepresentationSearch::direction_weight).
double objective_of(const StorageError& e) {
  const double across = std::max(e.error_rms_pct * e.error_rms_pct - e.norm_error_rms_pct * e.norm_error_rms_pct, 0.0);
  return std::sqrt(e.norm_error_rms_pct * e.norm_error_rms_pct + RepresentationSearch{}.direction_weight * across);
}

CalibrationParameters issue_example() {
  // The best solve of issue 14 (an emulated Shimmer3's low-noise accelerometer): sensitivities
  // [90.41, 90.87, 96.52]; per-number rounding stores [90, 91, 97].
  CalibrationParameters p;
  p.offset = Vec3(2046.37, 2051.81, 2039.52);
  p.sensitivity = Vec3(90.41, 90.87, 96.52);
  p.alignment << 0.0132, -0.9998, 0.0121, -0.9999, -0.0087, 0.0104, 0.0071, -0.0155, -0.9998;
  for (int i = 0; i < 3; ++i) p.alignment.row(i).normalize();
  return p;
}

TEST(DeviceRepresentation, RepresentableValuesComeBackExactly) {
  for (const SensorKind s : sensors::kAllSensorKinds) {
    for (const auto chip : {sensors::Chip::KXRB5_2042, sensors::Chip::LSM303DLHC, sensors::Chip::MPU9150}) {
      const auto* table = sensors::find_sensor_chip(s, chip);
      if (!table) continue;
      for (const auto& range : table->ranges) {
        CalibrationParameters p = range.defaults;
        p.offset += Vec3(3, -7, 12);
        auto r = choose_device_representation(p, s, Hardware::Shimmer3, protocol::typical_magnitude(s, ""));
        ASSERT_TRUE(r.ok()) << r.error().message;
        EXPECT_TRUE(r->parameters == p) << sensors::sensor_api_name(s) << " range " << int(range.code);
        EXPECT_LT(r->error.error_max_pct, 1e-9);  // rounding noise of the inverse only
      }
    }
  }
}

TEST(DeviceRepresentation, TradesRowLengthAgainstSensitivity) {
  const CalibrationParameters solved = issue_example();
  auto rounded = protocol::rounded_to_device_format(solved, SensorKind::LnAccel, Hardware::Shimmer3);
  ASSERT_TRUE(rounded.ok());
  EXPECT_EQ(rounded->sensitivity, Vec3(90, 91, 97));
  const StorageError per_number = protocol::storage_error(solved, *rounded, kStandardGravity);

  auto chosen = choose_device_representation(solved, SensorKind::LnAccel, Hardware::Shimmer3, kStandardGravity);
  ASSERT_TRUE(chosen.ok()) << chosen.error().message;
  std::printf("issue example: per-number |g| %.3f %% RMS %.3f %% max; joint %.3f %% RMS %.3f %% max, direction "
              "%.3f deg; sensitivities %.0f %.0f %.0f\n",
              per_number.norm_error_rms_pct, per_number.norm_error_max_pct, chosen->error.norm_error_rms_pct,
              chosen->error.norm_error_max_pct, chosen->error.direction_error_rms_deg, chosen->parameters.sensitivity[0],
              chosen->parameters.sensitivity[1], chosen->parameters.sensitivity[2]);
  EXPECT_LT(chosen->error.norm_error_rms_pct, 0.15);
  EXPECT_LT(objective_of(chosen->error), objective_of(per_number) / 2);
  // The device's values: whole counts, hundredths, rows that need not be unit vectors.
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(chosen->parameters.sensitivity[i], std::round(chosen->parameters.sensitivity[i]));
    for (int j = 0; j < 3; ++j) {
      const double n = chosen->parameters.alignment(i, j) * 100;
      EXPECT_NEAR(n, std::round(n), 1e-9);
      EXPECT_LE(std::abs(n), 128);
    }
  }
  // What the device reads back is exactly what as_stored_on_device says (the comparison of
  // params.get), and encoding it changes nothing.
  auto stored = as_stored_on_device(solved, SensorKind::LnAccel, Hardware::Shimmer3, "m/s^2");
  ASSERT_TRUE(stored.ok());
  EXPECT_TRUE(*stored == chosen->parameters);
  auto again = as_stored_on_device(*stored, SensorKind::LnAccel, Hardware::Shimmer3, "m/s^2");
  ASSERT_TRUE(again.ok());
  EXPECT_TRUE(*again == *stored);
}

TEST(DeviceRepresentation, ValuesOutsideTheFieldsAreErrorsWithTheirName) {
  CalibrationParameters p = issue_example();
  p.offset[1] = 40000;
  auto r = choose_device_representation(p, SensorKind::LnAccel, Hardware::Shimmer3, kStandardGravity);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "parameterOutOfRange");
  EXPECT_NE(r.error().message.find("offset y"), std::string::npos) << r.error().message;
  p = issue_example();
  p.sensitivity[2] = std::nan("");
  EXPECT_EQ(choose_device_representation(p, SensorKind::LnAccel, Hardware::Shimmer3, kStandardGravity).error().code,
            "nonFinite");
}

// One sensor of one hardware: its true parameters are drawn from the emulator's error model.
struct Case {
  const char* label;
  Hardware hw;
  SensorKind sensor;
  bool new_imu = false;
};

CalibrationParameters truth_of(const Case& c, uint64_t seed) {
  const sim::ImuModel m = c.hw == Hardware::Shimmer2r ? sim::make_shimmer2r_model(seed)
                                                      : sim::make_shimmer3_model(seed, c.new_imu);
  CalibrationParameters t = *m.truth(c.sensor);
  // A magnetometer solve is in units of the local field (the sphere's radius is 1).
  if (c.sensor == SensorKind::Mag) t.sensitivity *= m.environment().field_gauss;
  return t;
}

// A good solution: the truth off by 0.006 % of gain and 0.03 counts of offset (1 SD), the
// best method's figures.
CalibrationParameters solved_from(const CalibrationParameters& truth, sim::Rng& rng) {
  CalibrationParameters s = truth;
  for (int i = 0; i < 3; ++i) {
    s.sensitivity[i] *= 1 + rng.normal(6e-5);
    s.offset[i] += rng.normal(0.03);
  }
  return s;
}

// Monte-Carlo over the emulator's devices: per (hardware, sensor) 100 seeded truths, each
// solved to 0.006 % and stored; the stored parameters against the truth (not the solution).
// Targets (issue 14): below 0.15 % RMS of the magnitude (median over trials), within 1.5 times
// the format's floor in every trial, never worse than rounding each number alone.
TEST(DeviceRepresentation, MonteCarloStoredParametersComeWithinTheFormatsFloor) {
  const Case cases[] = {
      {"Shimmer3 lnAccel KXRB5-2042", Hardware::Shimmer3, SensorKind::LnAccel},
      {"Shimmer3 lnAccel KXTC9-2050", Hardware::Shimmer3, SensorKind::LnAccel, true},
      {"Shimmer3 wrAccel LSM303DLHC", Hardware::Shimmer3, SensorKind::WrAccel},
      {"Shimmer3 wrAccel LSM303AHTR", Hardware::Shimmer3, SensorKind::WrAccel, true},
      {"Shimmer3 gyro MPU9150 500dps", Hardware::Shimmer3, SensorKind::Gyro},
      {"Shimmer3 gyro MPU9250 500dps", Hardware::Shimmer3, SensorKind::Gyro, true},
      {"Shimmer3 mag LSM303DLHC", Hardware::Shimmer3, SensorKind::Mag},
      {"Shimmer3 mag LSM303AHTR", Hardware::Shimmer3, SensorKind::Mag, true},
      {"Shimmer2r lnAccel MMA7361", Hardware::Shimmer2r, SensorKind::LnAccel},
      {"Shimmer2r gyro", Hardware::Shimmer2r, SensorKind::Gyro},
      {"Shimmer2r mag HMC5883L", Hardware::Shimmer2r, SensorKind::Mag},
  };
  constexpr int kTrials = 100;
  std::printf("%-30s | %-25s | %-25s | %-17s | %s\n", "|x| error against the truth, %", "per-number RMS (p95) / max",
              "joint RMS (p95) / max", "floor RMS (p95)",
              "against the solution: direction deg, vector % (per-number -> joint); objective / floor's (max)");
  for (const Case& c : cases) {
    const double magnitude = protocol::typical_magnitude(c.sensor, "local");
    std::vector<double> pn_rms, pn_max, joint_rms, joint_max, floor_rms, joint_dir, joint_vec, pn_dir, pn_vec, ratio;
    sim::Rng rng(1400 + uint64_t(c.sensor) * 7 + uint64_t(c.hw) * 131 + (c.new_imu ? 1 : 0));
    for (int t = 0; t < kTrials; ++t) {
      const CalibrationParameters truth = truth_of(c, 9000 + uint64_t(t));
      const CalibrationParameters solved = solved_from(truth, rng);
      auto rounded = protocol::rounded_to_device_format(solved, c.sensor, c.hw);
      auto joint = choose_device_representation(solved, c.sensor, c.hw, magnitude);
      auto floor = choose_device_representation(solved, c.sensor, c.hw, magnitude, kFloorSearch);
      ASSERT_TRUE(rounded.ok() && joint.ok() && floor.ok()) << c.label << " trial " << t;
      sim::Rng dirs(5);
      const auto pn = sim::vector_errors(*rounded, truth, magnitude, 1000, dirs);
      dirs = sim::Rng(5);
      const auto j = sim::vector_errors(joint->parameters, truth, magnitude, 1000, dirs);
      dirs = sim::Rng(5);
      const auto f = sim::vector_errors(floor->parameters, truth, magnitude, 1000, dirs);
      pn_rms.push_back(pn.norm_pct.rms);
      pn_max.push_back(pn.norm_pct.max);
      joint_rms.push_back(j.norm_pct.rms);
      joint_max.push_back(j.norm_pct.max);
      floor_rms.push_back(f.norm_pct.rms);
      joint_dir.push_back(joint->error.direction_error_rms_deg);
      joint_vec.push_back(joint->error.error_rms_pct);
      // Against the solution: the chooser's objective within 1.5 times the floor's, and never
      // above per-number rounding's.
      const double jo = objective_of(joint->error);
      const double fo = objective_of(floor->error);
      const StorageError pe = protocol::storage_error(solved, *rounded, magnitude);
      const double po = objective_of(pe);
      pn_dir.push_back(pe.direction_error_rms_deg);
      pn_vec.push_back(pe.error_rms_pct);
      ratio.push_back(jo / fo);
      EXPECT_LE(jo, 1.5 * fo) << c.label << " trial " << t;
      EXPECT_LE(jo, po * 1.01 + 1e-9) << c.label << " trial " << t;
    }
    std::printf("%-30s | %5.3f (%5.3f) / %5.3f   | %5.3f (%5.3f) / %5.3f   | %5.3f (%5.3f)     | %5.3f -> %5.3f, "
                "%5.3f -> %5.3f; %4.2f (%4.2f)\n",
                c.label, median(pn_rms), percentile(pn_rms, 95), median(pn_max), median(joint_rms),
                percentile(joint_rms, 95), median(joint_max), median(floor_rms), percentile(floor_rms, 95),
                median(pn_dir), median(joint_dir), median(pn_vec), median(joint_vec), median(ratio),
                percentile(ratio, 100));
    EXPECT_LT(median(joint_rms), 0.15) << c.label;
    EXPECT_LT(median(joint_rms), median(pn_rms)) << c.label;
  }
}

// Bounded in time: the widest lattice (a Shimmer3 gyroscope at 250 deg/s, 131 counts per deg/s
// in hundredths: over 4000 sensitivities per axis) well within the 2 ms a solve may spend.
TEST(DeviceRepresentation, ChoosingIsFastForTheFinestLattice) {
  const auto* table = sensors::find_sensor_chip(SensorKind::Gyro, sensors::Chip::MPU9150);
  ASSERT_NE(table, nullptr);
  sim::Rng rng(3);
  CalibrationParameters p = table->find_code(0)->defaults;
  for (int i = 0; i < 3; ++i) {
    p.sensitivity[i] *= 1 + rng.normal(0.02);
    p.offset[i] = rng.normal(40);
    for (int j = 0; j < 3; ++j) p.alignment(i, j) += rng.normal(0.01);
    p.alignment.row(i).normalize();
  }
  constexpr int kRepeats = 20;
  const auto start = std::chrono::steady_clock::now();
  for (int k = 0; k < kRepeats; ++k) {
    auto r = choose_device_representation(p, SensorKind::Gyro, Hardware::Shimmer3, 100);
    ASSERT_TRUE(r.ok());
  }
  const double ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count() / kRepeats;
  std::printf("choosing the stored parameters of a 250 deg/s gyroscope: %.3f ms\n", ms);
  EXPECT_LT(ms, 2.0);
}

calibration::CalibrationRun load_sample(const std::string& name) {
  std::ifstream in(std::filesystem::path(SHIMMERCAL_TEST_DATA_DIR) / ("sample-" + name + ".jsonl"));
  auto run = formats::read_recording(in);
  EXPECT_TRUE(run.ok());
  return run.ok() ? *run : calibration::CalibrationRun{};
}

TEST(DeviceRepresentation, EverySolutionReportsWhatStoringCosts) {
  for (const char* name : {"lnaccel", "wraccel", "gyro", "mag"}) {
    const calibration::CalibrationRun run = load_sample(name);
    for (const auto method : {calibration::Method::Shimmer, calibration::Method::Best}) {
      auto sol = calibration::solve(run, method);
      if (method == calibration::Method::Best && !sol.ok()) continue;  // a refusal has nothing to store
      ASSERT_TRUE(sol.ok()) << name << ": " << sol.error().message;
      for (const char* figure : {"as_stored_error_rms_pct", "as_stored_error_max_pct", "as_stored_norm_error_rms_pct",
                                 "as_stored_norm_error_max_pct", "as_stored_direction_error_rms_deg"}) {
        const auto* f = sol->figure(figure);
        ASSERT_NE(f, nullptr) << name << " " << figure;
        EXPECT_GT(f->value, 0) << name << " " << figure;
        EXPECT_FALSE(f->description.empty());
      }
      const double stored = sol->figure("as_stored_norm_error_rms_pct")->value;
      const auto* predicted = sol->figure(run.sensor == SensorKind::Gyro ? "predicted_scale_error_rms_pct"
                                                                         : "predicted_norm_error_rms_pct");
      const bool warned = std::any_of(sol->warnings.begin(), sol->warnings.end(), [](const calibration::Warning& w) {
        return w.code == "storageCostsAccuracy";
      });
      if (predicted && stored > predicted->value) {
        EXPECT_TRUE(warned) << name << ": stored " << stored << " % vs predicted " << predicted->value;
      }
      for (const auto& w : sol->warnings) {
        if (w.code != "storageCostsAccuracy") continue;
        EXPECT_NE(w.message.find(" % RMS"), std::string::npos) << w.message;
        EXPECT_FALSE(w.hint.empty());
      }
    }
  }
}

TEST(DeviceRepresentation, WarningComparesWithTheSolutionsOwnUncertainty) {
  StorageError e;
  e.norm_error_rms_pct = 0.18;
  e.norm_error_max_pct = 0.35;
  e.direction_error_rms_deg = 0.1;
  // No predicted error: the bound is fixed (0.2 % of |g|).
  EXPECT_FALSE(protocol::storage_cost_warning(SensorKind::LnAccel, e, {}).has_value());
  e.norm_error_rms_pct = 0.21;
  auto w = protocol::storage_cost_warning(SensorKind::LnAccel, e, {});
  ASSERT_TRUE(w.has_value());
  EXPECT_EQ(w->code, "storageCostsAccuracy");
  EXPECT_NE(w->message.find("0.210 %"), std::string::npos) << w->message;
  // With one: more than it warns, less does not.
  std::vector<calibration::QualityFigure> q = {{"predicted_norm_error_rms_pct", 0.006, "%", ""},
                                               {"predicted_direction_error_rms_deg", 0.5, "deg", ""}};
  w = protocol::storage_cost_warning(SensorKind::LnAccel, e, q);
  ASSERT_TRUE(w.has_value());
  EXPECT_NE(w->message.find("0.0060 %"), std::string::npos) << w->message;
  q[0].value = 0.5;
  EXPECT_FALSE(protocol::storage_cost_warning(SensorKind::LnAccel, e, q).has_value());
  q = {{"predicted_scale_error_rms_pct", 0.2, "%", ""}, {"predicted_axis_error_rms_deg", 0.05, "deg", ""}};
  EXPECT_TRUE(protocol::storage_cost_warning(SensorKind::Gyro, e, q).has_value());  // direction 0.1 > 0.05 deg
}

}  // namespace
}  // namespace shimmercal
