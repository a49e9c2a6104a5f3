#include "core/sim/motion.hpp"

#include <algorithm>

namespace shimmercal::sim {
namespace {

constexpr double kMaxTumbleStep_s = 1e-3;

// Smooth 0 -> 1 profile with zero rate at both ends: s - sin(2 pi s) / (2 pi).
double profile(double s) { return s - std::sin(2.0 * kPi * s) / (2.0 * kPi); }
double profile_rate(double s) { return 1.0 - std::cos(2.0 * kPi * s); }

}  // namespace

Mat3 face_up_attitude(calibration::Face face, double yaw_deg) {
  // world_from_case maps the face's case axis onto world +z.
  const Vec3 up_case = calibration::face_up_vector(face);
  const Mat3 tilt = Eigen::Quaterniond::FromTwoVectors(up_case, Vec3::UnitZ()).toRotationMatrix();
  const Mat3 yaw = Eigen::AngleAxisd(yaw_deg * kRadPerDeg, Vec3::UnitZ()).toRotationMatrix();
  return yaw * tilt;
}

MotionModel::MotionModel(const Mat3& initial) : seg_start_(initial) { state_.world_from_case = initial; }

void MotionModel::hold(double seconds) {
  if (seconds > 0) queue_.push_back(Hold{seconds});
}

void MotionModel::turn(const Vec3& axis_case, double angle_deg, double seconds) {
  if (seconds <= 0 || axis_case.norm() < 1e-12) return;
  queue_.push_back(Turn{axis_case.normalized(), angle_deg, seconds});
}

void MotionModel::move_to(const Mat3& world_from_case, double seconds) {
  queue_.push_back(MoveTo{world_from_case, std::max(seconds, 1e-3)});
}

void MotionModel::tumble(double seconds, uint64_t seed, double rate_dps) {
  if (seconds <= 0) return;
  Rng rng(seed);
  Tumble t{};
  t.duration_s = seconds;
  t.rate_dps = rate_dps;
  for (int k = 0; k < 3; ++k)
    for (int j = 0; j < 3; ++j) {
      t.a[k][j] = rate_dps * std::sqrt(2.0 / 3.0) * std::clamp(1.0 + rng.normal(0.3), 0.3, 1.7);
      t.f[k][j] = rng.uniform(0.05, 0.45);
      t.p[k][j] = rng.uniform(0.0, 2.0 * kPi);
    }
  queue_.push_back(t);
}

void MotionModel::sway(double seconds, uint64_t seed, double max_tilt_deg, double yaw_rate_dps) {
  if (seconds <= 0) return;
  Rng rng(seed);
  Sway s{};
  s.duration_s = seconds;
  s.max_tilt_rad = max_tilt_deg * kRadPerDeg;
  for (int j = 0; j < 3; ++j) {
    s.a[0][j] = yaw_rate_dps * kRadPerDeg * std::sqrt(2.0 / 3.0) * std::clamp(1.0 + rng.normal(0.3), 0.3, 1.7);
    s.f[0][j] = rng.uniform(0.05, 0.3);
    s.p[0][j] = rng.uniform(0.0, 2.0 * kPi);
    for (int k = 1; k < 3; ++k) {
      s.a[k][j] = 1.0 / 3.0;  // the tilt components stay within [-1, 1] x max_tilt
      s.f[k][j] = rng.uniform(0.05, 0.4);
      s.p[k][j] = rng.uniform(0.0, 2.0 * kPi);
    }
  }
  queue_.push_back(s);
}

void MotionModel::clear() {
  queue_.clear();
  seg_started_ = false;
  seg_t_ = 0;
  state_.omega_case_dps = Vec3::Zero();
}

double MotionModel::duration(const Segment& s) const {
  return std::visit([](const auto& x) { return x.duration_s; }, s);
}

double MotionModel::queued_seconds() const {
  double total = 0;
  for (const auto& s : queue_) total += duration(s);
  return std::max(0.0, total - seg_t_);
}

void MotionModel::advance(double dt_s) {
  while (dt_s > 0) {
    if (queue_.empty()) {
      state_.t_s += dt_s;
      state_.omega_case_dps = Vec3::Zero();
      return;
    }
    Segment& seg = queue_.front();
    if (!seg_started_) {
      seg_started_ = true;
      seg_t_ = 0;
      seg_start_ = state_.world_from_case;
      if (auto* m = std::get_if<MoveTo>(&seg)) {
        const Eigen::AngleAxisd aa(Mat3(seg_start_.transpose() * m->target));
        active_turn_ = Turn{aa.angle() > 1e-12 ? aa.axis() : Vec3::UnitX(), aa.angle() * kDegPerRad, m->duration_s};
      } else if (auto* t = std::get_if<Turn>(&seg)) {
        active_turn_ = *t;
      }
    }
    const double remaining = duration(seg) - seg_t_;
    double h = std::min(dt_s, remaining);
    if (std::holds_alternative<Tumble>(seg) || std::holds_alternative<Sway>(seg)) h = std::min(h, kMaxTumbleStep_s);
    step(h);
    dt_s -= h;
    if (seg_t_ >= duration(seg) - 1e-12) {
      if (!std::holds_alternative<Hold>(seg) && !std::holds_alternative<Tumble>(seg) &&
          !std::holds_alternative<Sway>(seg))
        state_.world_from_case =
            seg_start_ * Eigen::AngleAxisd(active_turn_.angle_deg * kRadPerDeg, active_turn_.axis).toRotationMatrix();
      if (std::holds_alternative<MoveTo>(seg)) state_.world_from_case = std::get<MoveTo>(seg).target;
      state_.omega_case_dps = Vec3::Zero();
      queue_.pop_front();
      seg_started_ = false;
      seg_t_ = 0;
    }
  }
}

void MotionModel::step(double h) {
  Segment& seg = queue_.front();
  const double t1 = seg_t_ + h;
  state_.t_s += h;
  if (std::holds_alternative<Hold>(seg)) {
    state_.omega_case_dps = Vec3::Zero();
  } else if (auto* tm = std::get_if<Tumble>(&seg)) {
    auto omega_at = [tm](double t) {
      Vec3 w;
      for (int k = 0; k < 3; ++k) {
        double s = 0;
        for (int j = 0; j < 3; ++j) s += tm->a[k][j] * std::sin(2.0 * kPi * tm->f[k][j] * t + tm->p[k][j]);
        w[k] = s;
      }
      // Fade in and out over 0.5 s so the tumble starts and ends at rest.
      const double ramp = std::clamp(std::min(t, tm->duration_s - t) / 0.5, 0.0, 1.0);
      return Vec3(w * ramp);
    };
    const Vec3 w_mid = omega_at(seg_t_ + h / 2);
    state_.world_from_case = state_.world_from_case * rotation_from_vector(w_mid * kRadPerDeg * h);
    state_.omega_case_dps = omega_at(t1);
  } else if (auto* sw = std::get_if<Sway>(&seg)) {
    // Attitude = yaw about world z, then a tilt about a horizontal world axis, applied to the
    // attitude at the start; both fade in and out over 0.5 s so the sway starts and ends still.
    auto comp = [sw](int k, double t) {
      double v = 0;
      for (int j = 0; j < 3; ++j) v += sw->a[k][j] * std::sin(2.0 * kPi * sw->f[k][j] * t + sw->p[k][j]);
      return v;
    };
    auto ramp = [sw](double t) { return std::clamp(std::min(t, sw->duration_s - t) / 0.5, 0.0, 1.0); };
    auto attitude = [&](double t, double yaw) {
      Vec3 tilt(comp(1, t), comp(2, t), 0.0);
      if (tilt.norm() > 1.0) tilt.normalize();  // tilt never exceeds the limit
      tilt *= sw->max_tilt_rad * ramp(t);
      return Mat3(Eigen::AngleAxisd(yaw, Vec3::UnitZ()).toRotationMatrix() * rotation_from_vector(tilt) * seg_start_);
    };
    sw->yaw_rad += comp(0, seg_t_ + h / 2) * ramp(seg_t_ + h / 2) * h;
    state_.world_from_case = attitude(t1, sw->yaw_rad);
    // Body rate from the attitude a moment later.
    const double d = 1e-5;
    const Mat3 next = attitude(t1 + d, sw->yaw_rad + comp(0, t1) * ramp(t1) * d);
    const Eigen::AngleAxisd rel(Mat3(state_.world_from_case.transpose() * next));
    state_.omega_case_dps = rel.axis() * (rel.angle() / d * kDegPerRad);
  } else {
    const Turn& t = active_turn_;
    const double s = std::clamp(t1 / t.duration_s, 0.0, 1.0);
    const double angle = t.angle_deg * profile(s);
    state_.world_from_case = seg_start_ * Eigen::AngleAxisd(angle * kRadPerDeg, t.axis).toRotationMatrix();
    state_.omega_case_dps = t.axis * (t.angle_deg / t.duration_s * profile_rate(s));
  }
  seg_t_ = t1;
}

}  // namespace shimmercal::sim
