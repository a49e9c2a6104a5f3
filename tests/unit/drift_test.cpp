// Drift against the previous calibration (core/calibration/drift.hpp): known rotations, known
// scale and offset changes, the three-valued "exceeds the uncertainty", and its JSON form with
// the solution JSON read back.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>

#include "core/calibration/drift.hpp"
#include "core/formats/solution_json.hpp"

namespace shimmercal::calibration {
namespace {

CalibrationParameters shimmer3_like() {
  CalibrationParameters p;
  p.offset = Vec3(2048, 2040, 2060);
  p.sensitivity = Vec3(83, 84, 82.5);
  p.alignment << 0, -1, 0, -1, 0, 0, 0, 0, -1;  // a Shimmer3 accelerometer's axes
  return p;
}

ParameterUncertainty uniform_sd(double offset_sd, double sensitivity_sd, double alignment_sd) {
  return {Vec3::Constant(offset_sd), Vec3::Constant(sensitivity_sd), Mat3::Constant(alignment_sd)};
}

TEST(Drift, IdenticalParametersDoNotMove) {
  const auto p = shimmer3_like();
  const Drift d = parameter_drift(p, uniform_sd(0.5, 0.05, 0.001), p, "m/s^2");
  EXPECT_EQ(d.offset.per_axis, Vec3::Zero());
  EXPECT_EQ(d.offset.norm, 0);
  EXPECT_EQ(d.offset.unit, "m/s^2");
  EXPECT_EQ(d.sensitivity.per_axis_percent, Vec3::Zero());
  EXPECT_EQ(d.sensitivity.max_abs_percent, 0);
  EXPECT_NEAR(d.alignment.rotation_deg, 0, 1e-6);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(d.alignment.per_axis_deg[i], 0, 1e-9);
  EXPECT_EQ(d.offset.exceeds_uncertainty, false);
  EXPECT_EQ(d.sensitivity.exceeds_uncertainty, false);
  EXPECT_EQ(d.alignment.exceeds_uncertainty, false);
  EXPECT_EQ(d.exceeds_uncertainty, false);
}

TEST(Drift, OffsetChangeIsInTheCalibratedUnitPerSensorAxis) {
  auto prev = shimmer3_like();
  auto cur = prev;
  cur.offset += Vec3(10, 0, -5);
  cur.sensitivity = Vec3(100, 100, 50);
  prev.sensitivity = cur.sensitivity;
  const Drift d = parameter_drift(cur, std::nullopt, prev, "deg/s");
  EXPECT_DOUBLE_EQ(d.offset.per_axis[0], 0.1);
  EXPECT_DOUBLE_EQ(d.offset.per_axis[1], 0.0);
  EXPECT_DOUBLE_EQ(d.offset.per_axis[2], -0.1);
  EXPECT_DOUBLE_EQ(d.offset.norm, std::sqrt(0.02));
  EXPECT_EQ(d.offset.unit, "deg/s");
}

TEST(Drift, KnownScaleChangesInPercent) {
  const auto prev = shimmer3_like();
  auto cur = prev;
  cur.sensitivity = prev.sensitivity.cwiseProduct(Vec3(1.01, 1.0, 0.98));
  const Drift d = parameter_drift(cur, std::nullopt, prev, "m/s^2");
  EXPECT_NEAR(d.sensitivity.per_axis_percent[0], 1.0, 1e-12);
  EXPECT_NEAR(d.sensitivity.per_axis_percent[1], 0.0, 1e-12);
  EXPECT_NEAR(d.sensitivity.per_axis_percent[2], -2.0, 1e-12);
  EXPECT_NEAR(d.sensitivity.max_abs_percent, 2.0, 1e-12);
}

TEST(Drift, KnownRotationOfTheCaseFrame) {
  const auto prev = shimmer3_like();
  auto cur = prev;
  // The sensor turned by 2 deg about the case's z axis: every row (a sensor axis in the case
  // frame) is turned by it; the sensor's z axis (case -z) stays.
  const Mat3 turn = Eigen::AngleAxisd(2 * kRadPerDeg, Vec3::UnitZ()).toRotationMatrix();
  cur.alignment = prev.alignment * turn.transpose();
  const Drift d = parameter_drift(cur, std::nullopt, prev, "m/s^2");
  EXPECT_NEAR(d.alignment.rotation_deg, 2.0, 1e-9);
  EXPECT_NEAR(d.alignment.per_axis_deg[0], 2.0, 1e-9);
  EXPECT_NEAR(d.alignment.per_axis_deg[1], 2.0, 1e-9);
  EXPECT_NEAR(d.alignment.per_axis_deg[2], 0.0, 1e-6);
}

TEST(Drift, RotationIsMeasuredBetweenOrthonormalisedAlignments) {
  // Solvers give near-orthonormal alignments: rows of norm 1 within a few per mille and a
  // little skew. Scaling rows changes no direction, so neither figure moves.
  const auto prev = shimmer3_like();
  auto cur = prev;
  const Mat3 turn = Eigen::AngleAxisd(3 * kRadPerDeg, Vec3(1, 2, 2).normalized()).toRotationMatrix();
  cur.alignment = prev.alignment * turn.transpose();
  auto scaled = cur;
  scaled.alignment.row(0) *= 1.004;
  scaled.alignment.row(2) *= 0.997;
  const Drift a = parameter_drift(cur, std::nullopt, prev, "m/s^2");
  const Drift b = parameter_drift(scaled, std::nullopt, prev, "m/s^2");
  EXPECT_NEAR(a.alignment.rotation_deg, 3.0, 1e-9);
  EXPECT_NEAR(b.alignment.rotation_deg, 3.0, 1e-9);
  for (int i = 0; i < 3; ++i) EXPECT_NEAR(a.alignment.per_axis_deg[i], b.alignment.per_axis_deg[i], 1e-9);
  // A row's angle is the rotation's component perpendicular to it: at most the rotation.
  for (int i = 0; i < 3; ++i) EXPECT_LE(a.alignment.per_axis_deg[i], 3.0 + 1e-9);
}

TEST(Drift, AMirroredAlignmentIsTheLargestChange) {
  const auto prev = shimmer3_like();
  auto cur = prev;
  cur.alignment.row(2) *= -1;  // sensor z now points the other way
  const Drift d = parameter_drift(cur, std::nullopt, prev, "m/s^2");
  EXPECT_EQ(d.alignment.rotation_deg, 180.0);
  EXPECT_NEAR(d.alignment.per_axis_deg[2], 180.0, 1e-9);
}

TEST(Drift, ExceedsComparesEachChangeWithItsStandardDeviation) {
  const auto prev = shimmer3_like();
  auto cur = prev;
  cur.offset[1] += 2;          // counts
  cur.sensitivity[0] += 0.04;  // counts per unit
  const Mat3 turn = Eigen::AngleAxisd(0.5 * kRadPerDeg, Vec3::UnitX()).toRotationMatrix();
  cur.alignment = prev.alignment * turn.transpose();

  // sd larger than every change: nothing exceeds.
  Drift d = parameter_drift(cur, uniform_sd(3, 0.05, 0.02), prev, "m/s^2");
  EXPECT_EQ(d.offset.exceeds_uncertainty, false);
  EXPECT_EQ(d.sensitivity.exceeds_uncertainty, false);
  EXPECT_EQ(d.alignment.exceeds_uncertainty, false);  // 0.5 deg = 0.0087 rad < 0.02 * sqrt(2)
  EXPECT_EQ(d.exceeds_uncertainty, false);

  // Offset sd 1 count: the 2-count change exceeds, the rest does not.
  d = parameter_drift(cur, uniform_sd(1, 0.05, 0.02), prev, "m/s^2");
  EXPECT_EQ(d.offset.exceeds_uncertainty, true);
  EXPECT_EQ(d.sensitivity.exceeds_uncertainty, false);
  EXPECT_EQ(d.exceeds_uncertainty, true);

  // Sensitivity and alignment sd small: both exceed.
  d = parameter_drift(cur, uniform_sd(3, 0.01, 0.001), prev, "m/s^2");
  EXPECT_EQ(d.offset.exceeds_uncertainty, false);
  EXPECT_EQ(d.sensitivity.exceeds_uncertainty, true);
  EXPECT_EQ(d.alignment.exceeds_uncertainty, true);
  EXPECT_EQ(d.exceeds_uncertainty, true);
}

TEST(Drift, AMissingUncertaintyIsUnknownNotFalse) {
  const auto prev = shimmer3_like();
  auto cur = prev;
  cur.offset[0] += 1;
  // The Shimmer method estimates no uncertainty.
  Drift d = parameter_drift(cur, std::nullopt, prev, "m/s^2");
  EXPECT_FALSE(d.offset.exceeds_uncertainty.has_value());
  EXPECT_FALSE(d.sensitivity.exceeds_uncertainty.has_value());
  EXPECT_FALSE(d.alignment.exceeds_uncertainty.has_value());
  EXPECT_FALSE(d.exceeds_uncertainty.has_value());

  // A zero sd (a solver whose covariance was not finite reports zeros) is unknown too...
  auto u = uniform_sd(3, 0.05, 0.02);
  u.offset_sd[2] = 0;
  d = parameter_drift(cur, u, prev, "m/s^2");
  EXPECT_FALSE(d.offset.exceeds_uncertainty.has_value());
  EXPECT_EQ(d.sensitivity.exceeds_uncertainty, false);
  EXPECT_FALSE(d.exceeds_uncertainty.has_value());
  // ...unless another axis exceeds: then the answer is known.
  u.offset_sd[0] = 0.5;
  d = parameter_drift(cur, u, prev, "m/s^2");
  EXPECT_EQ(d.offset.exceeds_uncertainty, true);
  EXPECT_EQ(d.exceeds_uncertainty, true);
}

TEST(Drift, JsonFormAndSolutionsReadBack) {
  Solution s;
  s.sensor = sensors::SensorKind::Mag;
  s.method = Method::Best;
  s.output_unit = "local";
  s.parameters = shimmer3_like();
  s.add_figure("norm_error_rms_pct", 0.21, "%", "RMS of |m| - 1");
  s.warnings.push_back({"someWarning", "a message", "a hint"});
  s.uncertainty = uniform_sd(0.25, 0.125, 0.0625);
  const nlohmann::json j = formats::solution_to_json(s);
  auto back = formats::solution_from_json(j);
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(back->parameters, s.parameters);
  EXPECT_EQ(back->method, s.method);
  EXPECT_EQ(back->sensor, s.sensor);
  EXPECT_EQ(back->output_unit, "local");
  ASSERT_EQ(back->quality.size(), 1u);
  EXPECT_EQ(back->quality[0].name, "norm_error_rms_pct");
  ASSERT_EQ(back->warnings.size(), 1u);
  EXPECT_EQ(back->warnings[0].hint, "a hint");
  ASSERT_TRUE(back->uncertainty.has_value());
  EXPECT_EQ(back->uncertainty->alignment_sd, s.uncertainty->alignment_sd);
  EXPECT_EQ(formats::solution_to_json(*back), j);
  EXPECT_FALSE(formats::solution_from_json({{"method", "best"}, {"error", {{"code", "missingFace"}}}}).ok());

  auto cur = s;
  cur.parameters.sensitivity[1] *= 1.5;
  cur.uncertainty.reset();
  const nlohmann::json d = formats::drift_to_json(solution_drift(cur, s.parameters));
  EXPECT_EQ(d["offset"]["unit"], "local");
  EXPECT_EQ(d["offset"]["per_axis"], nlohmann::json::array({0.0, 0.0, 0.0}));
  EXPECT_TRUE(d["offset"]["exceeds_uncertainty"].is_null());
  EXPECT_DOUBLE_EQ(d["sensitivity_percent"]["per_axis"][1].get<double>(), 50.0);
  EXPECT_DOUBLE_EQ(d["sensitivity_percent"]["max_abs"].get<double>(), 50.0);
  EXPECT_TRUE(d["alignment_deg"].contains("rotation"));
  EXPECT_TRUE(d["exceeds_uncertainty"].is_null());
}

}  // namespace
}  // namespace shimmercal::calibration
