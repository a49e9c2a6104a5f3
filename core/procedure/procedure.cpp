#include "core/procedure/procedure.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/errors.hpp"

namespace shimmercal::procedure {

namespace codes = calibration::codes;

std::string_view event_name(const Event& event) {
  struct Name {
    std::string_view operator()(const StepStarted&) const { return "stepStarted"; }
    std::string_view operator()(const StepProgress&) const { return "stepProgress"; }
    std::string_view operator()(const StepCompleted&) const { return "stepCompleted"; }
    std::string_view operator()(const StepFailed&) const { return "stepFailed"; }
    std::string_view operator()(const SolutionReady&) const { return "solutionReady"; }
  };
  return std::visit(Name{}, event);
}

Procedure::Procedure(calibration::DeviceInfo device, SensorKind sensor, ProcedureOptions options)
    : sensor_(sensor), options_(std::move(options)) {
  run_.device = std::move(device);
  run_.sensor = sensor;
}

Procedure::~Procedure() = default;

std::optional<StepKind> Procedure::kind_of(std::string_view step) const {
  for (auto name : step_names())
    if (name == step) return step_kind(step);
  return std::nullopt;
}

std::vector<std::string> Procedure::pending_steps() const {
  std::vector<std::string> out;
  for (auto name : required_steps())
    if (!run_.latest(name)) out.emplace_back(name);
  return out;
}

std::optional<std::string> Procedure::active_step() const {
  if (!active_) return std::nullopt;
  return active_name_;
}

std::optional<StepStatus> Procedure::active_status() const {
  if (!active_) return std::nullopt;
  return active_->status(context());
}

StepContext Procedure::context() const {
  return StepContext{run_.device, sensor_, options_, stillness(), stillness_accel_, run_};
}

Result<void> Procedure::begin_step(std::string_view step, const StepArguments& args) {
  const auto kind = kind_of(step);
  if (!kind) {
    std::string names;
    for (auto n : step_names()) names += (names.empty() ? "" : ", ") + std::string(n);
    return make_error(codes::kUnknownStep,
                      fmt::format("the {} has no step '{}'", sensors::sensor_display_name(sensor_), step),
                      fmt::format("use one of: {}", names));
  }
  if (!args.faces.empty() && step != calibration::kAnyFaceStep)
    return make_error(codes::kUnknownStep, fmt::format("step {} takes no list of faces", step),
                      fmt::format("give faces only with step {}", calibration::kAnyFaceStep));
  if (active_)
    return make_error(codes::kStepInProgress, fmt::format("step {} is still in progress", active_name_),
                      *kind_of(active_name_) == StepKind::Static
                          ? fmt::format("wait for {} to end, or abort it", active_name_)
                          : fmt::format("end {} first (endStep), or abort it", active_name_));
  active_name_ = std::string(step);
  active_ = make_runner(step, args);
  const std::vector<ImuSample> pre_roll(pre_roll_.begin(), pre_roll_.end());
  active_->begin(pre_roll, context());
  events_.push_back(StepStarted{active_name_, device_time_s(), active_->instruction()});
  last_progress_message_.clear();
  maybe_progress(true);
  return {};
}

Result<void> Procedure::end_step(std::string_view step) {
  if (!active_ || active_name_ != step)
    return make_error(codes::kStepOutOfOrder,
                      active_ ? fmt::format("{} is not in progress ({} is)", step, active_name_)
                              : fmt::format("{} is not in progress", step),
                      fmt::format("begin {} first (beginStep), then end it", step));
  if (step_kind(step) == StepKind::Static)
    return make_error(codes::kStepOutOfOrder,
                      fmt::format("{} ends by itself once the device has been held still long enough", step),
                      "keep the device still; the step completes on its own");
  finish(active_->end(context()));
  return {};
}

void Procedure::fail_step(Error error) {
  if (!active_) return;
  finish(std::move(error));
}

void Procedure::finish(StepOutcome outcome) {
  if (std::holds_alternative<std::monostate>(outcome)) return;
  if (auto* result = std::get_if<StepResult>(&outcome)) {
    const std::string recorded = result->recorded_as.empty() ? active_name_ : result->recorded_as;
    result->capture.step = recorded;
    result->summary.step = recorded;
    if (recorded != active_name_) result->summary.requested = active_name_;
    run_.steps.push_back(std::move(result->capture));
    completed_.push_back(result->summary);
    events_.push_back(StepCompleted{std::move(result->summary)});
  } else {
    events_.push_back(StepFailed{active_name_, device_time_s(), std::get<Error>(std::move(outcome))});
  }
  active_.reset();
  active_name_.clear();
}

std::optional<SensorKind> Procedure::preferred_stillness_accel(const ImuSample& first) const {
  if ((sensor_ == SensorKind::LnAccel || sensor_ == SensorKind::WrAccel) && first.of(sensor_)) return sensor_;
  for (SensorKind s : {SensorKind::LnAccel, SensorKind::WrAccel})
    if (first.of(s)) return s;
  return std::nullopt;
}

void Procedure::start_detector(const ImuSample& first) {
  stillness_accel_ = preferred_stillness_accel(first);
  const bool gyro = first.of(SensorKind::Gyro).has_value();
  if (stillness_accel_) {
    stillness_primary_ = stillness_accel_;
    if (gyro) stillness_secondary_ = SensorKind::Gyro;
  } else if (gyro) {
    stillness_primary_ = SensorKind::Gyro;  // a triad like any other for the detector
  } else {
    return;  // nothing to judge stillness by: static steps will say so
  }
  // Datasheet noise until the first still period has been measured; without datasheet
  // values, the noise is learnt from the stream's first second (then assumed still).
  if (auto prior = calibration::datasheet_noise(run_.device, *stillness_primary_, stillness_secondary_))
    detector_ = calibration::StillnessDetector::with_prior(*prior, options_.stillness);
  else
    detector_.emplace(options_.stillness);
}

void Procedure::feed_detector(const ImuSample& sample) {
  if (!detector_) return;
  const auto& primary = sample.of(*stillness_primary_);
  if (!primary) return;
  const Raw3* secondary = nullptr;
  if (stillness_secondary_) {
    const auto& s = sample.of(*stillness_secondary_);
    if (!s) return;  // the detector takes both triads or neither
    secondary = &*s;
  }
  detector_->feed(sample.t_s, *primary, secondary);
  // Consecutive still samples of the last pre_roll_s: the still margin a rotation keeps.
  if (!detector_->still()) {
    pre_roll_.clear();
    return;
  }
  pre_roll_.push_back(sample);
  while (!pre_roll_.empty() && pre_roll_.front().t_s < sample.t_s - options_.pre_roll_s) pre_roll_.pop_front();
}

void Procedure::feed(const ImuSample& sample) {
  if (!std::isfinite(sample.t_s) || (last_t_s_ && sample.t_s < *last_t_s_)) {
    ++dropped_;
    return;
  }
  if (!last_t_s_) start_detector(sample);
  last_t_s_ = sample.t_s;
  feed_detector(sample);
  if (!active_) return;
  StepOutcome outcome = active_->feed(sample, context());
  if (std::holds_alternative<std::monostate>(outcome))
    maybe_progress(false);
  else
    finish(std::move(outcome));
}

void Procedure::maybe_progress(bool force) {
  const StepContext ctx = context();
  StepStatus st = active_->status(ctx);
  const bool still = detector_ && detector_->still();
  const double t = device_time_s();
  const bool changed = st.message != last_progress_message_ || still != last_progress_still_;
  if (!force && !changed && t - last_progress_t_s_ < options_.progress_interval_s) return;
  last_progress_t_s_ = t;
  last_progress_message_ = st.message;
  last_progress_still_ = still;
  events_.push_back(
      StepProgress{active_name_, t, std::clamp(st.fraction, 0.0, 1.0), still, std::move(st.message), std::move(st.live)});
}

std::vector<Event> Procedure::take_events() { return std::exchange(events_, {}); }

Result<calibration::Solution> Procedure::solve(calibration::Method method, const calibration::SolveContext& ctx) {
  auto solution = calibration::solve(run_, method, ctx);
  if (solution) events_.push_back(SolutionReady{*solution});
  return solution;
}

}  // namespace shimmercal::procedure
