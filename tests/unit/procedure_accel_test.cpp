// AccelSixFaceProcedure fed a simulated device sample by sample: faces in any order and
// repeated, the run it builds solved against the truth, wrong faces, motion, and the same
// behaviour at 51.2 and 1024 Hz.
#include <gtest/gtest.h>

#include <algorithm>

#include "core/calibration/errors.hpp"
#include "core/formats/recording.hpp"
#include "core/sim/metrics.hpp"
#include "tests/unit/procedure_test_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using calibration::Face;
using calibration::kAllFaces;
using sensors::Hardware;
using testing::completed;
using testing::describe;
using testing::failed;
using testing::SimSession;

SimSession accel_session(SensorKind sensor, double rate_hz, uint64_t seed, ProcedureOptions o = {}) {
  return SimSession(sim::make_shimmer3_model(seed), Hardware::Shimmer3, sensor, rate_hz, seed + 100, o);
}

// Every face once, in `order`, each placed and captured.
void six_faces(SimSession& s, const std::vector<Face>& order) {
  for (Face f : order) {
    s.place(f, 0.0, s.rng().uniform(0, 360));
    const auto end = s.static_step(std::string(calibration::face_name(f)));
    ASSERT_TRUE(completed(end)) << calibration::face_name(f) << ": " << describe(end);
  }
}

TEST(AccelSixFaceProcedure, FacesInAnyOrderAndRepeatedCompleteAndSolveToTheTruth) {
  for (SensorKind sensor : {SensorKind::LnAccel, SensorKind::WrAccel}) {
    SimSession s = accel_session(sensor, 51.2, 7);
    std::vector<Face> order(std::begin(kAllFaces), std::end(kAllFaces));
    std::reverse(order.begin(), order.end());
    std::swap(order[1], order[4]);
    order.push_back(Face::YPlus);  // repeats replace the earlier capture in the solvers
    order.push_back(Face::XMinus);
    six_faces(s, order);
    EXPECT_TRUE(s.proc().pending_steps().empty());
    EXPECT_EQ(s.proc().run().steps.size(), order.size());
    EXPECT_EQ(s.all<StepStarted>().size(), order.size());
    EXPECT_TRUE(s.all<StepFailed>().empty());

    // Each capture is the averaged still window: 2 s of samples of every streamed sensor.
    for (const auto& step : s.proc().run().steps) {
      EXPECT_NEAR(step.of(sensor).t_s.back() - step.of(sensor).t_s.front(), 2.0, 0.05);
      EXPECT_EQ(step.of(SensorKind::Gyro).size(), step.of(sensor).size());
    }
    for (const auto& summary : s.proc().completed_steps()) {
      // Placed level; judged with datasheet values (offsets off by up to 40 counts, 3 deg).
      EXPECT_LT(summary.figure("tilt_deg")->value, 10.0) << summary.step;
      EXPECT_TRUE(summary.warnings.empty()) << summary.step;
    }

    auto sol = s.proc().solve(calibration::Method::Shimmer);
    ASSERT_TRUE(sol.ok()) << sol.error().message;
    const auto truth = *s.model().truth(sensor);
    sim::Rng rng(3);
    const auto e = sim::vector_errors(sol->parameters, truth, 9.81, 1000, rng);
    // As the solver's own test on perfect faces (ShimmerAccel.PerfectPlacement...).
    EXPECT_LE(e.norm_pct.rms, 0.03) << sensors::sensor_api_name(sensor);
    EXPECT_LE(e.direction_deg.rms, 0.05) << sensors::sensor_api_name(sensor);
    const auto ready = s.proc().take_events();
    ASSERT_EQ(ready.size(), 1u);
    EXPECT_EQ(event_name(ready[0]), "solutionReady");

    // The run records and solves again offline to the same parameters.
    auto again = formats::read_recording(formats::write_recording(s.proc().run()));
    ASSERT_TRUE(again.ok()) << again.error().message;
    auto resolved = calibration::solve(*again, calibration::Method::Shimmer);
    ASSERT_TRUE(resolved.ok()) << resolved.error().message;
    EXPECT_LT((resolved->parameters.offset - sol->parameters.offset).norm(), 1e-6);
    EXPECT_LT((resolved->parameters.alignment - sol->parameters.alignment).norm(), 1e-9);
  }
}

TEST(AccelSixFaceProcedure, PosesFeedTheBestEstimate) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 11);
  std::vector<Face> order(std::begin(kAllFaces), std::end(kAllFaces));
  six_faces(s, order);
  for (int i = 0; i < 12; ++i) {
    s.place(s.rng().rotation());
    const auto end = s.static_step("pose");
    ASSERT_TRUE(completed(end)) << describe(end);
  }
  auto best = s.proc().solve(calibration::Method::Best);
  ASSERT_TRUE(best.ok()) << best.error().message;
  EXPECT_EQ(best->figure("pose_count")->value, 18.0);
  sim::Rng rng(4);
  const auto e = sim::vector_errors(best->parameters, *s.model().truth(SensorKind::LnAccel), 9.81, 1000, rng);
  EXPECT_LE(e.norm_pct.rms, 0.02);  // the best-estimate target (calibration.md §0)
  EXPECT_LE(e.direction_deg.rms, 0.1);
}

TEST(AccelSixFaceProcedure, ProgressShowsStillnessTheFaceUpAndTheCapture) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 5);
  s.place(Face::YMinus);
  const auto end = s.static_step("y-");
  ASSERT_TRUE(completed(end)) << describe(end);
  const auto started = s.all<StepStarted>();
  ASSERT_EQ(started.size(), 1u);
  EXPECT_NE(started[0]->instruction.find("+y axis pointing down"), std::string::npos) << started[0]->instruction;
  const auto progress = s.all<StepProgress>();
  ASSERT_GE(progress.size(), 10u);
  double last_fraction = -1;
  for (const auto* p : progress) {
    EXPECT_EQ(p->step, "y-");
    EXPECT_TRUE(p->still);  // placed and settled before the step began
    ASSERT_TRUE(p->live.face_up.has_value());
    EXPECT_EQ(*p->live.face_up, "y-");
    EXPECT_GE(p->fraction, last_fraction);
    last_fraction = p->fraction;
  }
  EXPECT_GT(last_fraction, 0.9);
  // Paced by device time: about ten a second, not one per sample.
  EXPECT_LT(progress.size(), 30u);
}

TEST(AccelSixFaceProcedure, WrongFaceIsRefusedNamingTheFaceThatIsUp) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 6);
  s.place(Face::XMinus);
  auto end = s.static_step("x+");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kWrongFace);
  EXPECT_NE(failed(end)->error.message.find("x- is up, not x+"), std::string::npos) << failed(end)->error.message;
  EXPECT_NE(failed(end)->error.hint.find("turn the device so that its +x axis points up"), std::string::npos)
      << failed(end)->error.hint;

  // Another face of the same set: z+ up while y+ is asked for.
  s.place(Face::ZPlus);
  end = s.static_step("y+");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_NE(failed(end)->error.message.find("z+ is up, not y+"), std::string::npos) << failed(end)->error.message;

  // The right face, but tilted 40 deg.
  s.place(Face::YPlus, 40.0);
  end = s.static_step("y+");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kWrongFace);
  EXPECT_NE(failed(end)->error.message.find("deg away from y+ up"), std::string::npos) << failed(end)->error.message;

  // Some tilt is accepted, with a warning.
  s.place(Face::YPlus, 18.0);
  end = s.static_step("y+");
  ASSERT_TRUE(completed(end)) << describe(end);
  ASSERT_EQ(completed(end)->summary.warnings.size(), 1u);
  EXPECT_EQ(completed(end)->summary.warnings[0].code, codes::kFaceTilted);
  EXPECT_EQ(s.proc().run().steps.size(), 1u);  // failed steps leave nothing in the run
}

TEST(AccelSixFaceProcedure, MotionRestartsTheCaptureAndTimesOutWithDeviceMoved) {
  for (double rate : {51.2, 1024.0}) {
    ProcedureOptions o;
    o.settle_timeout_s = 12.0;
    SimSession s = accel_session(SensorKind::LnAccel, rate, 8, o);
    s.place(Face::ZPlus);
    s.begin("z+");
    s.run(1.0);  // capturing
    ASSERT_TRUE(s.proc().active_status().has_value());
    EXPECT_EQ(s.proc().active_status()->message, "hold still: capturing");
    s.motion().tumble(30.0, 99, 60.0);  // picked up and turned about
    const auto end = s.run_until_step_ends(30.0);
    ASSERT_TRUE(failed(end)) << rate << " Hz: " << describe(end);
    EXPECT_EQ(failed(end)->error.code, codes::kDeviceMoved);
    EXPECT_NE(failed(end)->error.message.find("moved during z+ (1 time)"), std::string::npos)
        << failed(end)->error.message;
    EXPECT_NEAR(failed(end)->t_s - s.all<StepStarted>()[0]->t_s, 12.0, 0.1) << rate;  // device time
    bool told = false;
    for (const auto* p : s.all<StepProgress>()) told |= p->message == "the device moved: hold it still" && !p->still;
    EXPECT_TRUE(told) << rate;
    EXPECT_TRUE(s.proc().run().steps.empty());
  }
}

TEST(AccelSixFaceProcedure, AWobbleRestartsTheCaptureWhichThenCompletes) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 9);
  s.place(Face::XPlus);
  s.begin("x+");
  s.run(1.0);
  s.motion().turn(Vec3::UnitY(), 15.0, 0.5);  // nudged and put back
  s.motion().turn(Vec3::UnitY(), -15.0, 0.5);
  const auto end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.figure("restarts")->value, 1.0);
  // The capture is the still window after the wobble, not the interrupted one.
  const auto& cap = s.proc().run().steps[0].of(SensorKind::LnAccel);
  EXPECT_GT(cap.t_s.front() - s.all<StepStarted>()[0]->t_s, 2.0);
}

TEST(AccelSixFaceProcedure, SameEventsAndResultAt51And1024Hz) {
  struct Outcome {
    std::vector<std::string> ends;
    std::vector<double> end_times;
    calibration::CalibrationParameters parameters;
  };
  auto play = [](double rate) {
    SimSession s = accel_session(SensorKind::WrAccel, rate, 12);
    Outcome out;
    const std::vector<Face> order = {Face::ZMinus, Face::XPlus, Face::XMinus, Face::YMinus, Face::ZPlus, Face::YPlus};
    for (Face f : order) {
      s.place(f);
      const auto end = s.static_step(std::string(calibration::face_name(f)));
      out.ends.push_back(describe(end).substr(0, 9));
      out.end_times.push_back(completed(end) ? completed(end)->summary.t_end_s : 0.0);
    }
    s.place(Face::YMinus);
    const auto wrong = s.static_step("x+");
    out.ends.push_back(failed(wrong) ? failed(wrong)->error.code : "none");
    auto sol = s.proc().solve(calibration::Method::Shimmer);
    EXPECT_TRUE(sol.ok());
    if (sol) out.parameters = sol->parameters;
    return out;
  };
  const Outcome slow = play(51.2), fast = play(1024.0);
  EXPECT_EQ(slow.ends, fast.ends);
  EXPECT_EQ(slow.ends.back(), codes::kWrongFace);
  for (std::size_t i = 0; i < slow.end_times.size(); ++i)
    EXPECT_NEAR(slow.end_times[i], fast.end_times[i], 0.2) << i;  // same detector timing in seconds
  EXPECT_LT((slow.parameters.offset - fast.parameters.offset).norm(), 10.0);  // wide-range: 16 LSB noise
  EXPECT_LT((slow.parameters.sensitivity - fast.parameters.sensitivity).cwiseQuotient(slow.parameters.sensitivity).norm(),
            0.002);
}

TEST(AccelSixFaceProcedure, CommandsThatDoNotFitAreRefusedAndChangeNothing) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 13);
  s.run(1.0);
  auto r = s.proc().begin_step("rotate-x");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnknownStep);
  EXPECT_NE(r.error().hint.find("x+, x-, y+, y-, z+, z-, pose"), std::string::npos) << r.error().hint;
  r = s.proc().end_step("x+");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kStepOutOfOrder);

  s.begin("z+");
  r = s.proc().begin_step("x+");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kStepInProgress);
  r = s.proc().end_step("z+");  // a static step ends by itself
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kStepOutOfOrder);
  EXPECT_EQ(s.proc().active_step(), "z+");

  // The caller fails the step (a link drop): completed steps stay, the run is unchanged.
  s.proc().fail_step(make_error("linkLost", "the link dropped", "reconnect"));
  const auto events = s.proc().take_events();
  ASSERT_EQ(events.size(), 1u);
  ASSERT_TRUE(std::holds_alternative<StepFailed>(events[0]));
  EXPECT_EQ(std::get<StepFailed>(events[0]).error.code, "linkLost");
  EXPECT_FALSE(s.proc().active_step().has_value());
  const auto again = s.static_step("z+");
  EXPECT_TRUE(completed(again)) << describe(again);
}

TEST(AccelSixFaceProcedure, StepsNeedTheirSensorInTheStream) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 14);
  s.tamper = [](calibration::ImuSample& x) { x.of(SensorKind::LnAccel).reset(); };
  s.run(1.0);
  const auto end = s.static_step("z+");
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kSensorNotStreaming);
  EXPECT_NE(failed(end)->error.message.find("low-noise accelerometer"), std::string::npos);
}

TEST(AccelSixFaceProcedure, SamplesGoingBackInTimeAreDropped) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 15);
  s.run(1.0);
  calibration::ImuSample old;
  old.t_s = 0.5;
  old.of(SensorKind::LnAccel) = Raw3{0, 0, 0};
  s.proc().feed(old);
  old.t_s = std::numeric_limits<double>::quiet_NaN();
  s.proc().feed(old);
  EXPECT_EQ(s.proc().dropped_samples(), 2u);
  EXPECT_NEAR(s.proc().device_time_s(), 1.0, 0.03);
}

// Step "face": whichever face is up, captured as the named step would and recorded under the
// face's name; its progress says step "face" with the face up in the live values.
TEST(AccelSixFaceProcedure, FaceStepCapturesWhicheverFaceIsUpUnderItsName) {
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 21);
  const std::vector<Face> order = {Face::YMinus, Face::ZPlus, Face::XPlus, Face::ZMinus, Face::XMinus, Face::YPlus};
  for (Face f : order) {
    const std::string name(calibration::face_name(f));
    s.place(f, 0.0, s.rng().uniform(0, 360));
    const std::size_t progress_before = s.all<StepProgress>().size();
    const auto end = s.static_step("face");
    ASSERT_TRUE(completed(end)) << name << ": " << describe(end);
    const StepSummary& summary = completed(end)->summary;
    EXPECT_EQ(summary.step, name);
    EXPECT_EQ(summary.requested, std::optional<std::string>("face"));
    EXPECT_EQ(summary.message.rfind(name + " captured: 2.0 s still", 0), 0u) << summary.message;
    EXPECT_LT(summary.figure("tilt_deg")->value, 10.0) << name;
    EXPECT_EQ(s.proc().run().steps.back().step, name);
    const auto progress = s.all<StepProgress>();
    ASSERT_GT(progress.size(), progress_before);
    for (std::size_t i = progress_before; i < progress.size(); ++i) {
      EXPECT_EQ(progress[i]->step, "face");
      EXPECT_EQ(progress[i]->live.face_up, std::optional<std::string>(name));
    }
  }
  EXPECT_EQ(s.all<StepStarted>().back()->step, "face");
  EXPECT_TRUE(s.proc().pending_steps().empty());
  ASSERT_EQ(s.proc().completed_steps().size(), 6u);
  auto sol = s.proc().solve(calibration::Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  sim::Rng rng(3);
  const auto e = sim::vector_errors(sol->parameters, *s.model().truth(SensorKind::LnAccel), 9.81, 1000, rng);
  EXPECT_LE(e.norm_pct.rms, 0.03);
  // The recording has ordinary faces.
  auto again = formats::read_recording(formats::write_recording(s.proc().run()));
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_EQ(again->steps.size(), 6u);
}

TEST(AccelSixFaceProcedure, FaceStepWaitsWhileTheDeviceLiesBetweenFaces) {
  ProcedureOptions o;
  o.settle_timeout_s = 12.0;
  SimSession s = accel_session(SensorKind::WrAccel, 51.2, 22, o);
  s.place(Face::ZPlus, 45.0);  // on an edge: 45 deg from z+ and from y-
  s.begin("face");
  s.run(8.0);
  ASSERT_EQ(s.proc().active_step(), "face");
  EXPECT_EQ(s.proc().active_status()->message, "lay the device flat on one face");
  EXPECT_TRUE(s.all<StepFailed>().empty());
  EXPECT_TRUE(s.all<StepCompleted>().empty());
  s.place(Face::YMinus);
  auto end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.step, "y-");

  // Left on the edge, it fails after the settle timeout (device time).
  s.place(Face::XPlus, 45.0);
  s.begin("face");
  end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->step, "face");
  EXPECT_EQ(failed(end)->error.code, codes::kDeviceMoved);
  EXPECT_NE(failed(end)->error.message.find("not lying flat on a face within 12 s"), std::string::npos)
      << failed(end)->error.message;
  EXPECT_NE(failed(end)->error.hint.find("lay the device flat on one face"), std::string::npos);
  EXPECT_NEAR(failed(end)->t_s - s.all<StepStarted>().back()->t_s, 12.0, 0.1);
  EXPECT_EQ(s.proc().run().steps.size(), 1u);

  // Moved during the capture: the face is chosen again once still, here another one.
  s.place(Face::ZMinus);
  s.begin("face");
  s.run(1.0);
  EXPECT_EQ(s.proc().active_status()->message, "hold still: capturing");
  s.place(Face::XMinus);
  end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.step, "x-");
  EXPECT_EQ(completed(end)->summary.figure("restarts")->value, 1.0);
}

TEST(AccelSixFaceProcedure, FaceStepTakesOnlyTheFacesAskedFor) {
  ProcedureOptions o;
  o.settle_timeout_s = 12.0;
  SimSession s = accel_session(SensorKind::LnAccel, 51.2, 23, o);
  s.place(Face::ZPlus);
  ASSERT_TRUE(s.proc().begin_step("face", {{Face::XPlus, Face::YMinus}}).ok());
  EXPECT_NE(std::get<StepStarted>(s.proc().take_events().front()).instruction.find("one of x+, y- up"),
            std::string::npos);
  s.run(4.0);
  ASSERT_EQ(s.proc().active_step(), "face");
  EXPECT_EQ(s.proc().active_status()->message, "z+ is up: lay the device with one of x+, y- up");
  auto end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(failed(end)) << describe(end);
  EXPECT_EQ(failed(end)->error.code, codes::kWrongFace);
  EXPECT_NE(failed(end)->error.message.find("z+ is up, and face accepts only x+, y-: nothing was captured within 12 s"), std::string::npos)
      << failed(end)->error.message;

  // A face in the list that was captured before is captured again (a repeat replaces it).
  s.place(Face::YMinus);
  ASSERT_TRUE(s.proc().begin_step("face", {{Face::XPlus, Face::YMinus}}).ok());
  end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(completed(end)->summary.step, "y-");
  ASSERT_TRUE(s.proc().begin_step("face", {{Face::YMinus}}).ok());
  end = s.run_until_step_ends(30.0);
  ASSERT_TRUE(completed(end)) << describe(end);
  EXPECT_EQ(s.proc().run().steps.size(), 2u);

  // Faces belong to step "face" only; other procedures have no "face".
  auto r = s.proc().begin_step("x+", {{Face::XPlus}});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnknownStep);
  SimSession gyro(sim::make_shimmer3_model(24), Hardware::Shimmer3, SensorKind::Gyro, 51.2, 124);
  r = gyro.proc().begin_step("face");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, codes::kUnknownStep);
}

TEST(MakeProcedure, RefusesASensorTheHardwareLacks) {
  const auto model = sim::make_shimmer2r_model(1);
  auto p = make_procedure(SensorKind::WrAccel, sim::device_info_for(model, Hardware::Shimmer2r, 51.2));
  ASSERT_FALSE(p.ok());
  EXPECT_EQ(p.error().code, codes::kUnsupportedSensor);
  EXPECT_NE(p.error().message.find("Shimmer2r has no wide-range accelerometer"), std::string::npos) << p.error().message;
}

}  // namespace
}  // namespace shimmercal::procedure
