#pragma once
// Guided calibration of one sensor of one device: a state machine fed timestamped raw samples
// (device time) and user commands (begin a step, end a step), emitting events (events.hpp)
// and building the calibration::CalibrationRun that the solvers take unchanged.
//
// Modelled on ArduPilot's CompassCalibrator: each step is one small state machine (a
// StepRunner) with explicit acceptance criteria; the procedure owns what the steps share:
// the stillness detector (fed every sample, between steps too, so it knows the device's
// noise before a step starts), a short buffer of still samples before a rotation begins, the
// run, the event queue and progress pacing. Procedures own no clock: every timeout runs on
// the sample timestamps, so the same stream always gives the same events.
//
// Steps may be done in any order and repeated (the manual's rule); a repeat is appended to the
// run and the solvers use the latest capture of a face or turn. A step that fails leaves the
// run as it was.
#include <deque>
#include <memory>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "core/calibration/run.hpp"
#include "core/calibration/solver.hpp"
#include "core/calibration/still_intervals.hpp"
#include "core/procedure/events.hpp"
#include "core/util/error.hpp"

namespace shimmercal::procedure {

using calibration::ImuSample;
using sensors::SensorKind;

struct ProcedureOptions {
  calibration::StillnessConfig stillness;
  // Static steps (faces, pose, stationary).
  double static_window_s = 2.0;      // still window averaged for a face or a pose
  double stationary_window_s = 5.0;  // gyroscope offset window
  double settle_timeout_s = 30.0;    // not captured by then: deviceMoved
  // A face further from level than this is warned about. Judged with datasheet values, whose
  // offsets may be 40 counts off (3 deg on the low-noise accelerometer), so not finer.
  double tilt_warning_deg = 10.0;
  // Rotations.
  double pre_roll_s = 1.0;            // still samples just before beginStep kept as margin
  double rotation_timeout_s = 600.0;  // not ended by then: stepTimeout
  bool auto_end = true;               // turns, multi-pose and rotate-xyz may end by themselves
  // Gyroscope turns: end once still for turn_end_still_s after at least turn_auto_end_deg.
  double turn_auto_end_deg = 300.0;
  double turn_end_still_s = 1.0;
  double closure_warning_deg = 3.0;  // about 0.8 % scale error with the Shimmer method
  // Gyroscope multi-pose: a pose is held still for pose_still_s after a turn of at least
  // pose_turn_deg; the step ends by itself after multi_pose_target poses.
  int multi_pose_target = 12;
  int multi_pose_minimum = 4;
  double pose_still_s = 1.5;
  double pose_turn_deg = 30.0;
  // Magnetometer rotation: ends by itself after min_rotation_s once coverage_target_pct of the
  // sphere is covered and the field came within pole_gap_target_deg of both directions of
  // every case axis; refused below coverage_minimum_pct (a yaw-only rotation covers 10-15 %).
  // The pole gaps are what the Shimmer method needs: its extremes fall short of an axis the
  // field missed by g by (1 - cos g) of the half range, 13 % at 30 deg, 2 % at 12 deg, so at
  // 12 deg an auto-ended rotation is as good for it as a full two-minute tumble
  // (MagSphereProcedure.WhatEndsByItselfIsGoodForBothMethods).
  double min_rotation_s = 10.0;
  double coverage_target_pct = 70.0;
  double pole_gap_target_deg = 12.0;
  double coverage_minimum_pct = 20.0;
  double refit_interval_s = 0.5;  // live sphere fit and coverage update, device time
  // Progress events at most this often (device time), and whenever the message or the
  // stillness changes.
  double progress_interval_s = 0.1;
};

// What beginStep may carry besides the step's name.
struct StepArguments {
  // Step "face": the faces it accepts (empty: any). Other steps take none.
  std::vector<calibration::Face> faces;
};

enum class StepKind : uint8_t {
  Static,    // ends by itself once the capture is complete
  Rotation,  // ends by endStep, or by itself when the procedure can tell it is done
};

// What a step runner may read besides the sample.
struct StepContext {
  const calibration::DeviceInfo& device;
  SensorKind sensor;  // being calibrated
  const ProcedureOptions& options;
  // Null when the stream has no sensor to judge stillness by (no accelerometer, no gyroscope).
  const calibration::StillnessDetector* stillness;
  std::optional<SensorKind> stillness_accel;  // the accelerometer the detector watches, if any
  const calibration::CalibrationRun& run;     // the steps completed so far
};

// A step's capture and summary, once it completed.
struct StepResult {
  calibration::StepCapture capture;
  StepSummary summary;
  // The step it is recorded as, when not the step begun ("face" records the face captured).
  std::string recorded_as;
};
// Running (monostate), completed, or failed.
using StepOutcome = std::variant<std::monostate, StepResult, Error>;

struct StepStatus {
  double fraction = 0;
  std::string message;
  LiveValues live;
};

// One step in progress.
class StepRunner {
 public:
  virtual ~StepRunner() = default;
  // Called once when the step begins, with the still samples just before (oldest first).
  virtual void begin(std::span<const ImuSample> pre_roll, const StepContext& ctx) = 0;
  // One sample, already fed to the stillness detector.
  virtual StepOutcome feed(const ImuSample& sample, const StepContext& ctx) = 0;
  // endStep (rotations only).
  virtual StepOutcome end(const StepContext& ctx) = 0;
  virtual StepStatus status(const StepContext& ctx) const = 0;
  virtual std::string instruction() const = 0;
};

class Procedure {
 public:
  Procedure(calibration::DeviceInfo device, SensorKind sensor, ProcedureOptions options);
  virtual ~Procedure();
  Procedure(const Procedure&) = delete;
  Procedure& operator=(const Procedure&) = delete;

  SensorKind sensor() const { return sensor_; }
  const calibration::DeviceInfo& device() const { return run_.device; }
  const ProcedureOptions& options() const { return options_; }

  // The steps this procedure has, and the ones the Shimmer method needs.
  virtual std::span<const std::string_view> step_names() const = 0;
  virtual std::span<const std::string_view> required_steps() const = 0;
  std::optional<StepKind> kind_of(std::string_view step) const;
  // Required steps not completed yet, in step_names() order.
  std::vector<std::string> pending_steps() const;

  // Commands. beginStep refuses an unknown step (unknownStep), faces for a step other than
  // "face" (unknownStep) and a second step while one is in progress (stepInProgress); endStep
  // refuses a step that is not in progress and a static step (it ends by itself):
  // stepOutOfOrder. Errors leave the state unchanged.
  Result<void> begin_step(std::string_view step, const StepArguments& args = {});
  Result<void> end_step(std::string_view step);
  // Fails the step in progress with `error` (the caller's reasons: link lost, range changed,
  // aborted). Completed steps are kept. No effect without a step in progress.
  void fail_step(Error error);

  // One sample. Samples with a non-finite time or a time before the last one are dropped
  // (counted in dropped_samples()).
  void feed(const ImuSample& sample);
  std::vector<Event> take_events();

  // Solves the run built so far; on success queues solutionReady.
  Result<calibration::Solution> solve(calibration::Method method, const calibration::SolveContext& ctx = {});

  std::optional<std::string> active_step() const;
  std::optional<StepStatus> active_status() const;
  const std::vector<StepSummary>& completed_steps() const { return completed_; }
  const calibration::CalibrationRun& run() const { return run_; }
  const calibration::StillnessDetector* stillness() const { return detector_ ? &*detector_ : nullptr; }
  double device_time_s() const { return last_t_s_.value_or(0.0); }
  std::size_t dropped_samples() const { return dropped_; }

 protected:
  virtual std::unique_ptr<StepRunner> make_runner(std::string_view step, const StepArguments& args) const = 0;
  virtual StepKind step_kind(std::string_view step) const = 0;
  // The accelerometer stillness is judged by, when the stream has it: the sensor itself for an
  // accelerometer procedure, else the low-noise one, else the wide-range one.
  virtual std::optional<SensorKind> preferred_stillness_accel(const ImuSample& first) const;

 private:
  StepContext context() const;
  void start_detector(const ImuSample& first);
  void feed_detector(const ImuSample& sample);
  void finish(StepOutcome outcome);
  void maybe_progress(bool force);

  SensorKind sensor_;
  ProcedureOptions options_;
  calibration::CalibrationRun run_;
  std::vector<StepSummary> completed_;
  std::vector<Event> events_;

  std::optional<calibration::StillnessDetector> detector_;
  std::optional<SensorKind> stillness_accel_;
  std::optional<SensorKind> stillness_primary_, stillness_secondary_;
  std::deque<ImuSample> pre_roll_;  // consecutive still samples of the last pre_roll_s

  std::string active_name_;
  std::unique_ptr<StepRunner> active_;
  double last_progress_t_s_ = 0;
  std::string last_progress_message_;
  bool last_progress_still_ = false;

  std::optional<double> last_t_s_;
  std::size_t dropped_ = 0;
};

}  // namespace shimmercal::procedure
