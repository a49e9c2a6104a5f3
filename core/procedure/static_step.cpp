#include "core/procedure/static_step.hpp"

#include <cmath>
#include <fmt/format.h>

#include "core/calibration/errors.hpp"
#include "core/procedure/step_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using calibration::Face;
using State = calibration::StillnessDetector::State;

class StaticStep final : public StepRunner {
 public:
  StaticStep(std::string step, StaticStepSpec spec) : step_(std::move(step)), spec_(spec) {}

  void begin(std::span<const ImuSample> recent, const StepContext& ctx) override {
    if (spec_.face) judge_ = datasheet_calibrator(ctx.device, ctx.sensor);
    // The face already up, for the first progress event.
    if (judge_ && !recent.empty())
      if (const auto& own = recent.back().of(ctx.sensor)) up_ = judge_->apply(*own);
  }

  std::string instruction() const override {
    const std::string hold = fmt::format("hold it still for {:g} s", spec_.window_s);
    if (spec_.face) return fmt::format("place the device with its {} and {}", face_posture(*spec_.face), hold);
    if (step_ == "stationary") return fmt::format("place the device on a steady surface and {}", hold);
    return fmt::format("put the device in a new attitude and {}", hold);
  }

  StepOutcome feed(const ImuSample& s, const StepContext& ctx) override {
    if (!t_begin_s_) t_begin_s_ = s.t_s;
    t_s_ = s.t_s;
    if (!ctx.stillness) return no_stillness_sensor(step_);
    const auto& own = s.of(ctx.sensor);
    if (!own) return not_streaming(ctx.sensor, step_);
    if (judge_) up_ = judge_->apply(*own);

    const State state = ctx.stillness->state();
    if (capturing_) {
      if (state == State::Moving) {
        capturing_ = false;
        ++restarts_;
        capture_ = {};
      } else {
        capture_.push(s);
        if (s.t_s - capture_t0_s_ >= spec_.window_s - 1e-9) return complete(ctx);
        return {};
      }
    }
    if (state == State::Still) {
      if (auto wrong = wrong_face(up_)) return *wrong;
      capturing_ = true;
      capture_t0_s_ = s.t_s;
      capture_ = {};
      capture_.push(s);
      return {};
    }
    if (s.t_s - *t_begin_s_ > ctx.options.settle_timeout_s) return settle_failure(ctx);
    return {};
  }

  StepOutcome end(const StepContext&) override { return {}; }  // static steps end by themselves

  StepStatus status(const StepContext&) const override {
    StepStatus st;
    if (capturing_) {
      st.fraction = (t_s_ - capture_t0_s_) / spec_.window_s;
      st.message = "hold still: capturing";
      st.live.still_s = t_s_ - capture_t0_s_;
    } else if (restarts_ > 0) {
      st.message = "the device moved: hold it still";
    } else {
      st.message = spec_.face ? fmt::format("hold the device still with its {}", face_posture(*spec_.face))
                              : "hold the device still";
    }
    if (up_) {
      st.live.face_up = std::string(calibration::face_name(calibration::closest_face(*up_)));
      if (spec_.face) st.live.tilt_deg = angle_between_deg(*up_, calibration::face_up_vector(*spec_.face));
    }
    return st;
  }

 private:
  // A face step refuses another face up. Judged with datasheet values, which are good to a
  // few degrees; a wrong face is 90 deg or more off.
  std::optional<Error> wrong_face(const std::optional<Vec3>& up) const {
    if (!spec_.face || !up || up->norm() <= 0) return std::nullopt;
    const Face want = *spec_.face;
    const double off = angle_between_deg(*up, calibration::face_up_vector(want));
    if (off <= calibration::kFaceAxisToleranceDeg) return std::nullopt;
    const Face seen = calibration::closest_face(*up);
    const std::string_view w = calibration::face_name(want);
    if (seen == want)
      return make_error(codes::kWrongFace,
                        fmt::format("the device is tilted {:.0f} deg away from {} up", off, w),
                        fmt::format("lay the device flat with its {}, then begin {} again", face_posture(want), w));
    return make_error(codes::kWrongFace,
                      fmt::format("{} is up, not {} (gravity is {:.0f} deg from the {} axis)",
                                  calibration::face_name(seen), w, off, w),
                      fmt::format("turn the device so that its {}, then begin {} again", face_posture(want), w));
  }

  Error settle_failure(const StepContext& ctx) const {
    const double timeout = ctx.options.settle_timeout_s;
    return make_error(codes::kDeviceMoved,
                      restarts_ > 0
                          ? fmt::format("the device moved during {} ({} time{}) and was not held still for {:g} s "
                                        "within {:.0f} s",
                                        step_, restarts_, restarts_ > 1 ? "s" : "", spec_.window_s, timeout)
                          : fmt::format("the device was not still at any time within {:.0f} s of beginning {}",
                                        timeout, step_),
                      fmt::format("rest the device on a steady surface, keep your hands off it for {:g} s and begin "
                                  "{} again",
                                  spec_.window_s, step_));
  }

  StepOutcome complete(const StepContext& ctx) {
    StepResult r;
    const calibration::SensorSeries& own = capture_.of(ctx.sensor);
    const Vec3 mean = own.mean();
    std::optional<Vec3> up;
    if (judge_ && !own.empty()) up = judge_->apply(mean);
    if (auto wrong = wrong_face(up)) return *wrong;

    auto& s = r.summary;
    s.t_begin_s = capture_t0_s_;
    s.t_end_s = t_s_;
    s.samples = own.size();
    s.figures.push_back({"duration_s", t_s_ - capture_t0_s_, "s", "length of the still window averaged"});
    s.figures.push_back({"restarts", double(restarts_), "", "captures restarted because the device moved"});
    if (own.size() >= 2) {
      Vec3 var = Vec3::Zero();
      for (const auto& raw : own.raw) var += (to_vec3(raw) - mean).cwiseAbs2();
      const double sd = std::sqrt((var / double(own.size() - 1)).maxCoeff());
      s.figures.push_back({"noise_sd_counts", sd, "LSB",
                           fmt::format("standard deviation of the {} over the window (largest axis)",
                                       sensors::sensor_display_name(ctx.sensor))});
    }
    std::string where;
    if (spec_.face && up) {
      const double tilt = angle_between_deg(*up, calibration::face_up_vector(*spec_.face));
      s.figures.push_back({"tilt_deg", tilt, "deg", "angle of gravity from the face's axis (datasheet values)"});
      where = fmt::format(", {:.1f} deg from level", tilt);
      if (tilt > ctx.options.tilt_warning_deg)
        s.warnings.push_back({codes::kFaceTilted,
                              fmt::format("{} was captured {:.1f} deg from level (datasheet judgement)", step_, tilt),
                              fmt::format("the Shimmer method's |g| error grows by about 0.65 % per degree of tilt: "
                                          "lay the device flat and repeat {}",
                                          step_)});
    }
    if (spec_.face && !judge_) s.warnings.push_back(calibration::datasheet_unknown_warning(ctx.device, ctx.sensor));
    s.message = fmt::format("{} captured: {:.1f} s still{}", step_, t_s_ - capture_t0_s_, where);
    r.capture = std::move(capture_);
    return r;
  }

  std::string step_;
  StaticStepSpec spec_;
  std::optional<calibration::Calibrator> judge_;
  std::optional<double> t_begin_s_;
  double t_s_ = 0;
  std::optional<Vec3> up_;  // datasheet-calibrated accelerometer reading of the last sample
  bool capturing_ = false;
  double capture_t0_s_ = 0;
  int restarts_ = 0;
  calibration::StepCapture capture_;
};

}  // namespace

std::string face_posture(Face face) {
  const auto i = static_cast<int>(face);
  return fmt::format("+{} axis pointing {}", "xyz"[i / 2], i % 2 == 0 ? "up" : "down");
}

std::unique_ptr<StepRunner> make_static_step(std::string step, StaticStepSpec spec) {
  return std::make_unique<StaticStep>(std::move(step), spec);
}

}  // namespace shimmercal::procedure
