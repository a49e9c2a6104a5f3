#pragma once
// A simulated device streaming into a procedure sample by sample, as a connection would: the
// test moves the device with the motion model (place a face, turn, tumble), lets time pass
// and gives commands; the procedure sees only the samples. The truth stays in the model.
#include <gtest/gtest.h>

#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/procedure/procedures.hpp"
#include "core/sim/imu_model.hpp"
#include "core/sim/motion.hpp"
#include "core/sim/sampler.hpp"
#include "core/sim/scenario.hpp"

namespace shimmercal::procedure::testing {

class SimSession {
 public:
  SimSession(sim::ImuModel model, sensors::Hardware hw, SensorKind sensor, double rate_hz, uint64_t seed,
             ProcedureOptions options = {})
      : model_(std::move(model)), rng_(seed), sampler_(rate_hz) {
    auto p = make_procedure(sensor, sim::device_info_for(model_, hw, rate_hz), std::move(options));
    EXPECT_TRUE(p.ok()) << (p.ok() ? "" : p.error().message);
    if (p.ok()) proc_ = std::move(p.value());
  }

  Procedure& proc() { return *proc_; }
  sim::MotionModel& motion() { return motion_; }
  sim::ImuModel& model() { return model_; }
  sim::Rng& rng() { return rng_; }
  double rate_hz() const { return sampler_.rate_hz(); }
  std::vector<Event>& events() { return events_; }
  // Changes every sample before the procedure sees it (fault injection).
  std::function<void(calibration::ImuSample&)> tamper;

  void run(double seconds) {
    const auto n = static_cast<long>(std::llround(seconds * sampler_.rate_hz()));
    for (long i = 0; i < n; ++i) feed_one();
  }
  // Feeds samples until the step in progress ends; returns its stepCompleted or stepFailed.
  std::optional<Event> run_until_step_ends(double max_s = 120.0) {
    const auto n = static_cast<long>(std::llround(max_s * sampler_.rate_hz()));
    for (long i = 0; i < n; ++i)
      if (auto e = feed_one()) return e;
    return std::nullopt;
  }

  // The user places the device with a face up (optionally tilted about a horizontal axis),
  // and it settles.
  void place(calibration::Face face, double tilt_deg = 0.0, double yaw_deg = 0.0) {
    place(sim::face_up_attitude(face, yaw_deg), tilt_deg);
  }
  void place(const Mat3& world_from_case, double tilt_deg = 0.0) {
    Mat3 target = world_from_case;
    if (tilt_deg != 0.0) target = Eigen::AngleAxisd(tilt_deg * kRadPerDeg, Vec3::UnitX()).toRotationMatrix() * target;
    motion_.move_to(target, 1.5);
    run(2.0);
  }

  // beginStep, expecting it to be accepted.
  void begin(const std::string& step) {
    auto r = proc_->begin_step(step);
    ASSERT_TRUE(r.ok()) << r.error().message;
    take_events();
  }
  // A static step: begin it and run until it ends.
  std::optional<Event> static_step(const std::string& step, double max_s = 60.0) {
    begin(step);
    return run_until_step_ends(max_s);
  }
  std::optional<Event> end(const std::string& step) {
    auto r = proc_->end_step(step);
    EXPECT_TRUE(r.ok()) << r.error().message;
    return take_events();
  }

  // Every event of a kind seen so far.
  template <class E>
  std::vector<const E*> all() const {
    std::vector<const E*> out;
    for (const auto& e : events_)
      if (const auto* p = std::get_if<E>(&e)) out.push_back(p);
    return out;
  }

 private:
  std::optional<Event> feed_one() {
    auto s = sampler_.next(motion_, model_, rng_);
    if (tamper) tamper(s);
    proc_->feed(s);
    return take_events();
  }
  // Moves the procedure's events into events_; returns the last step end among them.
  std::optional<Event> take_events() {
    std::optional<Event> ended;
    for (auto& e : proc_->take_events()) {
      if (std::holds_alternative<StepCompleted>(e) || std::holds_alternative<StepFailed>(e)) ended = e;
      events_.push_back(std::move(e));
    }
    return ended;
  }

  sim::ImuModel model_;
  sim::MotionModel motion_;
  sim::Rng rng_;
  sim::ImuSampler sampler_;
  std::unique_ptr<Procedure> proc_;
  std::vector<Event> events_;
};

inline const StepCompleted* completed(const std::optional<Event>& e) {
  return e ? std::get_if<StepCompleted>(&*e) : nullptr;
}
inline const StepFailed* failed(const std::optional<Event>& e) { return e ? std::get_if<StepFailed>(&*e) : nullptr; }

// "completed" / "failed: code: message" for assertion messages.
inline std::string describe(const std::optional<Event>& e) {
  if (!e) return "the step did not end";
  if (const auto* f = failed(e)) return "failed: " + f->error.code + ": " + f->error.message;
  if (const auto* c = completed(e)) return "completed: " + c->summary.message;
  return std::string(event_name(*e));
}

}  // namespace shimmercal::procedure::testing
