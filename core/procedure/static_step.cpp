#include "core/procedure/static_step.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/errors.hpp"
#include "core/procedure/step_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using calibration::Face;
using State = calibration::StillnessDetector::State;

// "x+, y-" or "any face".
std::string faces_text(const std::vector<Face>& faces) {
  std::string out;
  for (const Face f : faces) out += (out.empty() ? "" : ", ") + std::string(calibration::face_name(f));
  return out;
}

class StaticStep final : public StepRunner {
 public:
  StaticStep(std::string step, StaticStepSpec spec) : step_(std::move(step)), spec_(spec), face_(spec.face) {}
  // The "face" step: any face of `accept` (empty: any), chosen once the device is still on it.
  StaticStep(std::string step, double window_s, std::vector<Face> accept)
      : step_(std::move(step)), spec_{window_s, std::nullopt}, any_face_(true), accept_(std::move(accept)) {}

  void begin(std::span<const ImuSample> recent, const StepContext& ctx) override {
    if (face_step()) judge_ = datasheet_calibrator(ctx.device, ctx.sensor);
    // The face already up, for the first progress event.
    if (judge_ && !recent.empty())
      if (const auto& own = recent.back().of(ctx.sensor)) up_ = judge_->apply(*own);
  }

  std::string instruction() const override {
    const std::string hold = fmt::format("hold it still for {:g} s", spec_.window_s);
    if (any_face_)
      return accept_.empty() ? fmt::format("lay the device flat with any face up and {}", hold)
                             : fmt::format("lay the device flat with one of {} up and {}", faces_text(accept_), hold);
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
    if (any_face_ && !judge_) return no_datasheet(ctx);
    if (judge_) up_ = judge_->apply(*own);

    const State state = ctx.stillness->state();
    if (capturing_) {
      if (state == State::Moving) {
        capturing_ = false;
        ++restarts_;
        capture_ = {};
        if (any_face_) face_.reset();  // chosen again once still
      } else {
        capture_.push(s);
        if (s.t_s - capture_t0_s_ >= spec_.window_s - 1e-9) return complete(ctx);
        return {};
      }
    }
    waiting_ = Waiting::ForStillness;
    if (state == State::Still) {
      if (any_face_) {
        face_ = face_up_now();
        if (!face_) return timed_out(s, ctx) ? StepOutcome{settle_failure(ctx)} : StepOutcome{};
      } else if (auto wrong = wrong_face(up_)) {
        return *wrong;
      }
      capturing_ = true;
      capture_t0_s_ = s.t_s;
      capture_ = {};
      capture_.push(s);
      return {};
    }
    if (timed_out(s, ctx)) return settle_failure(ctx);
    return {};
  }

  StepOutcome end(const StepContext&) override { return {}; }  // static steps end by themselves

  StepStatus status(const StepContext&) const override {
    StepStatus st;
    if (capturing_) {
      st.fraction = (t_s_ - capture_t0_s_) / spec_.window_s;
      st.message = "hold still: capturing";
      st.live.still_s = t_s_ - capture_t0_s_;
    } else if (waiting_ == Waiting::OffFace) {
      st.message = "lay the device flat on one face";
    } else if (waiting_ == Waiting::FaceNotAccepted) {
      st.message = fmt::format("{} is up: lay the device with one of {} up", calibration::face_name(*seen_),
                               faces_text(accept_));
    } else if (restarts_ > 0) {
      st.message = "the device moved: hold it still";
    } else if (any_face_) {
      st.message = "hold the device still with one face up";
    } else {
      st.message = spec_.face ? fmt::format("hold the device still with its {}", face_posture(*spec_.face))
                              : "hold the device still";
    }
    if (up_) {
      const Face closest = calibration::closest_face(*up_);
      st.live.face_up = std::string(calibration::face_name(closest));
      if (face_step()) st.live.tilt_deg = angle_between_deg(*up_, calibration::face_up_vector(face_.value_or(closest)));
    }
    return st;
  }

 private:
  enum class Waiting : uint8_t { ForStillness, OffFace, FaceNotAccepted };

  bool face_step() const { return any_face_ || spec_.face.has_value(); }
  // The name the capture is recorded and reported as: the face for a "face" step.
  std::string name() const { return any_face_ && face_ ? std::string(calibration::face_name(*face_)) : step_; }
  bool accepted(Face f) const { return accept_.empty() || std::find(accept_.begin(), accept_.end(), f) != accept_.end(); }
  bool timed_out(const ImuSample& s, const StepContext& ctx) const {
    return s.t_s - *t_begin_s_ > ctx.options.settle_timeout_s;
  }

  // "face": the face up when gravity is within the face tolerance of its axis and it is
  // accepted; otherwise why not (waiting_, kept for the settle failure in last_off_face_).
  std::optional<Face> face_up_now() {
    if (!up_ || up_->norm() <= 0) return std::nullopt;
    const Face seen = calibration::closest_face(*up_);
    const double off = angle_between_deg(*up_, calibration::face_up_vector(seen));
    seen_ = seen;
    if (off > calibration::kFaceAxisToleranceDeg) {
      waiting_ = last_off_face_ = Waiting::OffFace;
      off_deg_ = off;
      return std::nullopt;
    }
    if (!accepted(seen)) {
      waiting_ = last_off_face_ = Waiting::FaceNotAccepted;
      return std::nullopt;
    }
    return seen;
  }

  // A face step refuses another face up. Judged with datasheet values, which are good to a
  // few degrees; a wrong face is 90 deg or more off.
  std::optional<Error> wrong_face(const std::optional<Vec3>& up) const {
    if (!face_ || !up || up->norm() <= 0) return std::nullopt;
    const Face want = *face_;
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
                      fmt::format("turn the device so that its {}, then begin {} again", face_direction(want), w));
  }

  Error no_datasheet(const StepContext& ctx) const {
    return make_error(codes::kUnknownStep,
                      fmt::format("{} cannot tell which face is up: the datasheet values of the {} at its range "
                                  "are not known",
                                  step_, sensors::sensor_display_name(ctx.sensor)),
                      "begin the step of the face that is up (x+, x-, y+, y-, z+ or z-) instead");
  }

  Error settle_failure(const StepContext& ctx) const {
    const double timeout = ctx.options.settle_timeout_s;
    if (any_face_ && restarts_ == 0 && last_off_face_ == Waiting::FaceNotAccepted)
      return make_error(codes::kWrongFace,
                        fmt::format("{} is up, and {} accepts only {}: nothing was captured within {:.0f} s",
                                    calibration::face_name(*seen_), step_, faces_text(accept_), timeout),
                        fmt::format("turn the device so that one of {} is up, then begin {} again",
                                    faces_text(accept_), step_));
    if (any_face_ && restarts_ == 0 && last_off_face_ == Waiting::OffFace)
      return make_error(codes::kDeviceMoved,
                        fmt::format("the device was not lying flat on a face within {:.0f} s of beginning {} "
                                    "(gravity was {:.0f} deg from the nearest axis, {})",
                                    timeout, step_, off_deg_, calibration::face_name(*seen_)),
                        fmt::format("lay the device flat on one face, keep your hands off it for {:g} s and begin "
                                    "{} again",
                                    spec_.window_s, step_));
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
    if (auto wrong = wrong_face(up)) {
      if (!any_face_) return *wrong;
      // "face": the window averaged off the face it began on (a slow slide the detector did
      // not call motion); wait for a face again rather than fail.
      capturing_ = false;
      capture_ = {};
      face_.reset();
      return {};
    }

    const std::string step = name();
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
    if (face_ && up) {
      const double tilt = angle_between_deg(*up, calibration::face_up_vector(*face_));
      s.figures.push_back({"tilt_deg", tilt, "deg", "angle of gravity from the face's axis (datasheet values)"});
      where = fmt::format(", {:.1f} deg from level", tilt);
      if (tilt > ctx.options.tilt_warning_deg)
        s.warnings.push_back({codes::kFaceTilted,
                              fmt::format("{} was captured {:.1f} deg from level (datasheet judgement)", step, tilt),
                              fmt::format("the Shimmer method's |g| error grows by about 0.65 % per degree of tilt: "
                                          "lay the device flat and repeat {}",
                                          step)});
    }
    if (face_ && !judge_) s.warnings.push_back(calibration::datasheet_unknown_warning(ctx.device, ctx.sensor));
    s.message = fmt::format("{} captured: {:.1f} s still{}", step, t_s_ - capture_t0_s_, where);
    if (any_face_) r.recorded_as = step;
    r.capture = std::move(capture_);
    return r;
  }

  std::string step_;
  StaticStepSpec spec_;
  bool any_face_ = false;
  std::vector<Face> accept_;       // "face": the faces accepted (empty: any)
  std::optional<Face> face_;       // the face being captured: the named one, or the one chosen
  std::optional<calibration::Calibrator> judge_;
  std::optional<double> t_begin_s_;
  double t_s_ = 0;
  std::optional<Vec3> up_;  // datasheet-calibrated accelerometer reading of the last sample
  bool capturing_ = false;
  double capture_t0_s_ = 0;
  int restarts_ = 0;
  calibration::StepCapture capture_;
  // "face" while it waits: why, the face seen last and how far gravity was from its axis.
  Waiting waiting_ = Waiting::ForStillness;
  Waiting last_off_face_ = Waiting::ForStillness;
  std::optional<Face> seen_;
  double off_deg_ = 0;
};

}  // namespace

std::string face_posture(Face face) {
  const auto i = static_cast<int>(face);
  return fmt::format("+{} axis pointing {}", "xyz"[i / 2], i % 2 == 0 ? "up" : "down");
}

std::string face_direction(Face face) {
  const auto i = static_cast<int>(face);
  return fmt::format("+{} axis points {}", "xyz"[i / 2], i % 2 == 0 ? "up" : "down");
}

std::unique_ptr<StepRunner> make_static_step(std::string step, StaticStepSpec spec) {
  return std::make_unique<StaticStep>(std::move(step), spec);
}

std::unique_ptr<StepRunner> make_any_face_step(double window_s, std::vector<Face> accept) {
  return std::make_unique<StaticStep>(std::string(calibration::kAnyFaceStep), window_s, std::move(accept));
}

}  // namespace shimmercal::procedure
