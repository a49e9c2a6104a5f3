#include "core/procedure/gyro_steps.hpp"

#include <cmath>
#include <fmt/format.h>

#include "core/calibration/errors.hpp"
#include "core/calibration/shimmer.hpp"
#include "core/procedure/step_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using State = calibration::StillnessDetector::State;

constexpr const char* kAxisNames = "xyz";
constexpr std::string_view kTurnSteps[] = {"rotate-x", "rotate-y", "rotate-z"};
// Still time that makes an offset or a gravity reference before / after a turn.
constexpr double kMinMarginS = 0.5;
// A turn axis this close to the vertical leaves gravity unchanged whatever the closure.
constexpr double kClosureObservableDeg = 20.0;

// Trapezoid integral of raw rates over device time, offset applied when read, so the offset
// estimate may improve while the step runs.
struct RateIntegral {
  Vec3 counts_s = Vec3::Zero();
  double duration_s = 0;
  std::optional<Vec3> previous;
  double previous_t_s = 0;

  void add(double t_s, const Raw3& raw) {
    const Vec3 u = to_vec3(raw);
    if (previous) {
      const double dt = t_s - previous_t_s;
      counts_s += 0.5 * (u + *previous) * dt;
      duration_s += dt;
    }
    previous = u;
    previous_t_s = t_s;
  }
  // Rotation vector in degrees, case frame.
  Vec3 rotation_deg(const calibration::Calibrator& gain, const Vec3& offset) const {
    return gain.inverse_gain() * (counts_s - offset * duration_s);
  }
  void restart() {
    counts_s.setZero();
    duration_s = 0;
  }
};

// Readings while still: their means and how long the stretch lasted.
struct StillStretch {
  RawMean gyro, accel;
  std::optional<double> t_first_s;
  double t_last_s = 0;

  void add(double t_s, const Raw3* g, const Raw3* a) {
    if (!t_first_s) t_first_s = t_s;
    t_last_s = t_s;
    if (g) gyro.add(*g);
    if (a) accel.add(*a);
  }
  double duration_s() const { return t_first_s ? t_last_s - *t_first_s : 0.0; }
  void clear() { *this = {}; }
};

// The gyroscope offset a rotation step integrates with: the stationary step of this run,
// else the still readings this step collected (once they last kMinMarginS), else the
// datasheet's.
struct OffsetEstimate {
  std::optional<Vec3> stationary;
  Vec3 datasheet = Vec3::Zero();

  void begin(const StepContext& ctx) {
    if (const auto* st = ctx.run.latest("stationary"); st && !st->of(SensorKind::Gyro).empty())
      stationary = st->of(SensorKind::Gyro).mean();
    if (auto ds = calibration::datasheet_for(ctx.device, SensorKind::Gyro)) datasheet = ds->defaults().offset;
  }
  Vec3 value(const StillStretch& still) const {
    if (stationary) return *stationary;
    if (still.duration_s() >= kMinMarginS && still.gyro.n > 0) return still.gyro.mean();
    return datasheet;
  }
};

class TurnStep final : public StepRunner {
 public:
  explicit TurnStep(int axis) : axis_(axis), step_(kTurnSteps[axis]) {}

  void begin(std::span<const ImuSample> pre_roll, const StepContext& ctx) override {
    gain_ = datasheet_calibrator(ctx.device, SensorKind::Gyro);
    if (ctx.stillness_accel) gravity_ = datasheet_calibrator(ctx.device, *ctx.stillness_accel);
    offset_.begin(ctx);
    for (const auto& s : pre_roll) take(s, State::Still, ctx);
  }

  std::string instruction() const override {
    return fmt::format("hold the device still, then turn it one full turn clockwise about its {} axis (the +{} axis "
                       "pointing into the clock face) until it is back where it started, and hold it still again",
                       kAxisNames[axis_], kAxisNames[axis_]);
  }

  StepOutcome feed(const ImuSample& s, const StepContext& ctx) override {
    if (!t_begin_s_) t_begin_s_ = s.t_s;
    if (!s.of(SensorKind::Gyro)) return not_streaming(SensorKind::Gyro, step_);
    // A detector that has not judged a full window yet (a run that has just started) says
    // nothing: taken for motion, it would count as the turn's start and discard the still
    // time before the turn, whose gyroscope offset the angle needs.
    const State state = ctx.stillness && ctx.stillness->judged() ? ctx.stillness->state() : State::Learning;
    take(s, state, ctx);
    if (ctx.options.auto_end && gain_ && turned_ && state == State::Still &&
        rotation().norm() >= ctx.options.turn_auto_end_deg && after_.duration_s() >= ctx.options.turn_end_still_s)
      return finish(ctx);
    if (s.t_s - *t_begin_s_ > ctx.options.rotation_timeout_s) return step_timeout(step_, ctx.options.rotation_timeout_s);
    return {};
  }

  StepOutcome end(const StepContext& ctx) override { return finish(ctx); }

  StepStatus status(const StepContext& ctx) const override {
    StepStatus st;
    const bool still = ctx.stillness && ctx.stillness->still();
    if (gain_) {
      const Vec3 rot = rotation();
      st.live.rotation_deg = rot;
      st.live.turn_deg = rot[axis_];
      st.fraction = std::abs(rot[axis_]) / 360.0;
    }
    if (!turned_)
      st.message = fmt::format("turn the device one full turn clockwise about {}", kAxisNames[axis_]);
    else if (!still)
      st.message = "turning";
    else if (gain_ && rotation().norm() >= ctx.options.turn_auto_end_deg)
      st.message = ctx.options.auto_end ? "hold still to end the step" : "end the step when the device is back where it started";
    else
      st.message = "keep turning until the device is back where it started";
    return st;
  }

 private:
  Vec3 rotation() const { return gain_ ? rates_.rotation_deg(*gain_, offset_.value(before_)) : Vec3(Vec3::Zero()); }

  void take(const ImuSample& s, State state, const StepContext& ctx) {
    capture_.push(s);
    const auto& gyro = s.of(SensorKind::Gyro);
    if (!gyro) return;
    rates_.add(s.t_s, *gyro);
    if (state == State::Moving) {
      turned_ = true;
      after_.clear();
      return;
    }
    if (state != State::Still) return;
    const Raw3* accel = nullptr;
    if (ctx.stillness_accel)
      if (const auto& a = s.of(*ctx.stillness_accel)) accel = &*a;
    (turned_ ? after_ : before_).add(s.t_s, &*gyro, accel);
  }

  StepOutcome finish(const StepContext& ctx) {
    const auto& gyro = capture_.of(SensorKind::Gyro);
    if (gyro.size() < calibration::kMinStepSamples)
      return make_error(codes::kInsufficientData,
                        fmt::format("{} captured {} gyroscope samples; at least {} are needed", step_, gyro.size(),
                                    calibration::kMinStepSamples),
                        fmt::format("begin {}, turn, and end it when the device is back where it started", step_));
    StepResult r;
    auto& s = r.summary;
    s.t_begin_s = gyro.t_s.front();
    s.t_end_s = gyro.t_s.back();
    s.samples = gyro.size();
    s.figures.push_back({"duration_s", s.t_end_s - s.t_begin_s, "s", "length of the capture"});
    std::string closure_text;
    if (gain_) {
      const Vec3 rot = rotation();
      if (auto bad = calibration::check_shimmer_turn(axis_, rot); !bad) return bad.error();
      const double along = rot[axis_];
      s.figures.push_back({"turn_deg", along, "deg",
                           fmt::format("rotation about {} (datasheet gain)", kAxisNames[axis_])});
      s.figures.push_back({"rotation_deg", rot.norm(), "deg", "whole rotation (datasheet gain)"});
      s.figures.push_back({"cross_axis_pct", Vec3(rot - along * Vec3::Unit(axis_)).norm() / std::abs(along) * 100.0,
                           "%", "rotation seen on the other two axes, in % of the turn (datasheet gain)"});
      closure_text = closure(rot, s, ctx);
    } else {
      s.warnings.push_back(calibration::datasheet_unknown_warning(ctx.device, SensorKind::Gyro));
    }
    const double before_s = before_.duration_s(), after_s = after_.duration_s();
    s.figures.push_back({"still_before_s", before_s, "s", "still time captured before the turn"});
    s.figures.push_back({"still_after_s", after_s, "s", "still time captured after the turn"});
    if (before_s < kMinMarginS || after_s < kMinMarginS)
      s.warnings.push_back({codes::kNoStillMargin,
                            fmt::format("{} has no still moment {} the turn, so its closure error cannot be measured",
                                        step_, before_s < kMinMarginS ? "before" : "after"),
                            "hold the device still for a second before and after turning"});
    s.message = gain_ ? fmt::format("{}: {:.1f} deg about {}{}", step_, rotation()[axis_], kAxisNames[axis_], closure_text)
                      : fmt::format("{} captured ({:.1f} s)", step_, s.t_end_s - s.t_begin_s);
    r.capture = std::move(capture_);
    return r;
  }

  // The closure error from gravity before and after the turn; a text for the message.
  std::string closure(const Vec3& rot, StepSummary& s, const StepContext& ctx) const {
    if (!gravity_ || before_.duration_s() < kMinMarginS || after_.duration_s() < kMinMarginS || before_.accel.n == 0 ||
        after_.accel.n == 0)
      return "";
    const Vec3 g0 = gravity_->apply(before_.accel.mean()), g1 = gravity_->apply(after_.accel.mean());
    const double axis_to_vertical = angle_between_deg(rot, g0);
    if (axis_to_vertical < kClosureObservableDeg || axis_to_vertical > 180.0 - kClosureObservableDeg) {
      s.warnings.push_back({codes::kClosureUnobservable,
                            fmt::format("{} turned about the vertical, so gravity cannot tell whether it stopped where "
                                        "it began",
                                        step_),
                            fmt::format("rest the device on its side (the {} axis horizontal, e.g. against a wedge) "
                                        "and repeat {}",
                                        kAxisNames[axis_], step_)});
      return "; closure not measurable (turned about the vertical)";
    }
    const double closure_deg = angle_between_deg(g0, g1);
    s.figures.push_back({"closure_deg", closure_deg, "deg",
                         "angle between gravity before and after the turn: how far from its start the device stopped"});
    if (closure_deg > ctx.options.closure_warning_deg)
      s.warnings.push_back({codes::kClosureError,
                            fmt::format("{} stopped {:.1f} deg away from where it began; with the Shimmer method that "
                                        "is about {:.1f} % scale error",
                                        step_, closure_deg, closure_deg / 360.0 * 100.0),
                            "turn against a fixed edge and stop exactly where you started, or use the best method, "
                            "which measures the closure"});
    return fmt::format("; closure {:.1f} deg", closure_deg);
  }

  int axis_;
  std::string_view step_;
  std::optional<calibration::Calibrator> gain_, gravity_;
  OffsetEstimate offset_;
  RateIntegral rates_;
  StillStretch before_, after_;  // still before the turn (offset, gravity) and after it (gravity)
  bool turned_ = false;
  std::optional<double> t_begin_s_;
  calibration::StepCapture capture_;
};

class MultiPoseStep final : public StepRunner {
 public:
  void begin(std::span<const ImuSample> pre_roll, const StepContext& ctx) override {
    gain_ = datasheet_calibrator(ctx.device, SensorKind::Gyro);
    offset_.begin(ctx);
    for (const auto& s : pre_roll) capture_.push(s);
  }

  std::string instruction() const override {
    return "hold the device still, then turn it to a new attitude and hold it still again; repeat, changing the axis "
           "of each turn";
  }

  StepOutcome feed(const ImuSample& s, const StepContext& ctx) override {
    if (!t_begin_s_) t_begin_s_ = s.t_s;
    const auto& gyro = s.of(SensorKind::Gyro);
    if (!gyro) return not_streaming(SensorKind::Gyro, step_);
    if (!ctx.stillness) return no_stillness_sensor(step_);
    capture_.push(s);
    since_pose_.add(s.t_s, *gyro);
    const State state = ctx.stillness->state();
    const auto& o = ctx.options;
    if (state == State::Still) {
      if (!still_since_s_) still_since_s_ = s.t_s;
      still_.add(s.t_s, &*gyro, nullptr);
      const bool turned_enough =
          poses_ == 0 || !gain_ || since_pose_.rotation_deg(*gain_, offset_.value(still_)).norm() >= o.pose_turn_deg;
      if (!in_pose_ && s.t_s - *still_since_s_ >= o.pose_still_s && turned_enough) {
        ++poses_;
        in_pose_ = true;
        since_pose_.restart();
      }
      if (in_pose_ && o.auto_end && poses_ >= o.multi_pose_target) return finish(ctx);
    } else {
      still_since_s_.reset();
      if (state == State::Moving) in_pose_ = false;
    }
    if (s.t_s - *t_begin_s_ > o.rotation_timeout_s) return step_timeout(step_, o.rotation_timeout_s);
    return {};
  }

  StepOutcome end(const StepContext& ctx) override { return finish(ctx); }

  StepStatus status(const StepContext& ctx) const override {
    StepStatus st;
    st.fraction = double(poses_) / double(std::max(1, ctx.options.multi_pose_target));
    st.live.poses = poses_;
    if (in_pose_)
      st.message = "pose held: turn to a new attitude";
    else if (ctx.stillness && ctx.stillness->state() == State::Moving)
      st.message = "turning: stop at a new attitude and hold still";
    else
      st.message = "hold still";
    return st;
  }

 private:
  StepOutcome finish(const StepContext& ctx) {
    if (poses_ < ctx.options.multi_pose_minimum)
      return make_error(codes::kTooFewPoses,
                        fmt::format("multi-pose held {} pose{}; at least {} are needed", poses_, poses_ == 1 ? "" : "s",
                                    ctx.options.multi_pose_minimum),
                        fmt::format("hold each attitude still for {:g} s and turn at least {:.0f} deg between them",
                                    ctx.options.pose_still_s, ctx.options.pose_turn_deg));
    StepResult r;
    const auto& gyro = capture_.of(SensorKind::Gyro);
    auto& s = r.summary;
    s.t_begin_s = gyro.t_s.front();
    s.t_end_s = gyro.t_s.back();
    s.samples = gyro.size();
    s.figures.push_back({"poses", double(poses_), "", "static poses held between turns"});
    s.figures.push_back({"duration_s", s.t_end_s - s.t_begin_s, "s", "length of the capture"});
    if (!gain_) s.warnings.push_back(calibration::datasheet_unknown_warning(ctx.device, SensorKind::Gyro));
    s.message = fmt::format("multi-pose: {} poses in {:.0f} s", poses_, s.t_end_s - s.t_begin_s);
    r.capture = std::move(capture_);
    return r;
  }

  static constexpr std::string_view step_ = "multi-pose";
  std::optional<calibration::Calibrator> gain_;
  OffsetEstimate offset_;
  StillStretch still_;  // every still reading of the step (the offset without a stationary step)
  RateIntegral since_pose_;
  std::optional<double> still_since_s_;
  std::optional<double> t_begin_s_;
  bool in_pose_ = false;
  int poses_ = 0;
  calibration::StepCapture capture_;
};

}  // namespace

std::unique_ptr<StepRunner> make_turn_step(int axis) { return std::make_unique<TurnStep>(axis); }
std::unique_ptr<StepRunner> make_multi_pose_step() { return std::make_unique<MultiPoseStep>(); }

}  // namespace shimmercal::procedure
