#pragma once
// What a calibration procedure tells its user, as values. A procedure queues these while it
// is fed samples and commands; the caller drains them (Procedure::take_events) and sends them
// on (the API's `event` notifications). Times are device times (the sample timestamps).
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "core/calibration/solution.hpp"
#include "core/util/error.hpp"
#include "core/util/math.hpp"

namespace shimmercal::procedure {

// Step-specific live values of a step in progress; each step fills what it has.
struct LiveValues {
  // Static accelerometer steps: the face that is up (datasheet judgement) and the angle of
  // gravity from the requested face's axis.
  std::optional<std::string> face_up;
  std::optional<double> tilt_deg;
  // Static steps: how long the device has been held still in the current capture.
  std::optional<double> still_s;
  // Turns: the rotation so far in the case frame (datasheet gain, offset removed) and its
  // component about the step's axis, in degrees.
  std::optional<Vec3> rotation_deg;
  std::optional<double> turn_deg;
  // Multi-pose: static poses held so far.
  std::optional<int> poses;
  // Magnetometer rotation: covered share of the equal-area sphere grid, the readings per
  // grid region (calibration::SphereCoverage bin order), the closest approach of the field
  // to each case axis (+x -x +y -y +z -z), the regions still missing in words, the RMS |m|
  // misfit of the live sphere fit and the overflow readings rejected so far.
  std::optional<double> coverage_pct;
  std::vector<int> coverage_bins;
  std::optional<std::array<double, 6>> pole_gap_deg;
  std::vector<std::string> missing_regions;
  std::optional<double> fit_error_pct;
  std::optional<std::size_t> overflow_samples;
};

struct StepStarted {
  std::string step;
  double t_s = 0;
  std::string instruction;  // what the user should do now
};

struct StepProgress {
  std::string step;
  double t_s = 0;
  double fraction = 0;  // 0..1 of the step's acceptance criterion
  bool still = false;   // the stillness detector's judgement
  std::string message;
  LiveValues live;
};

// What a completed step captured, in figures a user understands.
struct StepSummary {
  std::string step;  // as recorded in the run: the face captured for a "face" step
  std::optional<std::string> requested;  // the step begun, when it is recorded as another ("face")
  double t_begin_s = 0, t_end_s = 0;  // of the capture
  std::size_t samples = 0;            // readings of the sensor being calibrated
  std::string message;
  std::vector<calibration::QualityFigure> figures;
  std::vector<calibration::Warning> warnings;

  const calibration::QualityFigure* figure(std::string_view name) const {
    for (const auto& f : figures)
      if (f.name == name) return &f;
    return nullptr;
  }
};

struct StepCompleted {
  StepSummary summary;
};

struct StepFailed {
  std::string step;
  double t_s = 0;
  Error error;
};

struct SolutionReady {
  calibration::Solution solution;
};

using Event = std::variant<StepStarted, StepProgress, StepCompleted, StepFailed, SolutionReady>;

// "stepStarted", "stepProgress", "stepCompleted", "stepFailed", "solutionReady".
std::string_view event_name(const Event& event);

}  // namespace shimmercal::procedure
