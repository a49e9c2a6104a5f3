#pragma once
// The emulator's motion model: the orientation of the case in the world over time, driven
// by a queue of segments (hold still, turn about a case axis, move to an attitude, tumble).
// World frame: z up, x magnetic north. Rotations are right-handed: a positive turn about
// +x is clockwise when looking along +x (the manual's gyro convention, §7.5).
#include <deque>
#include <variant>

#include "core/calibration/run.hpp"
#include "core/sim/random.hpp"

namespace shimmercal::sim {

struct MotionState {
  double t_s = 0;                               // time since the model started
  Mat3 world_from_case = Mat3::Identity();      // columns: case axes in world coordinates
  Vec3 omega_case_dps = Vec3::Zero();           // angular velocity in the case frame, deg/s
};

// Attitude with the given face up; `yaw_deg` turns it about the vertical.
Mat3 face_up_attitude(calibration::Face face, double yaw_deg = 0.0);

class MotionModel {
 public:
  explicit MotionModel(const Mat3& initial = Mat3::Identity());

  // Queue segments; they run one after the other, then the case stays still.
  void hold(double seconds);
  // Turn by angle_deg about a case-frame axis (right-handed), smooth start and stop.
  void turn(const Vec3& axis_case, double angle_deg, double seconds);
  // Move smoothly (shortest rotation) to an attitude.
  void move_to(const Mat3& world_from_case, double seconds);
  // Random hand rotation: smooth random angular velocity of about rate_dps per axis.
  void tumble(double seconds, uint64_t seed, double rate_dps = 90.0);
  // Tilt-limited hand rotation: free turning about the vertical (random smooth rate of about
  // yaw_rate_dps) while the tilt from the starting attitude stays within max_tilt_deg. A
  // small max_tilt_deg gives a "yaw-only" rotation; 45 deg the tilt-limited case of
  // calibration.md §7.1.
  void sway(double seconds, uint64_t seed, double max_tilt_deg, double yaw_rate_dps = 90.0);
  // Abandon queued segments (the state stays where it is).
  void clear();

  // Advance by dt seconds (any size: integrated internally in steps of at most 1 ms).
  void advance(double dt_s);
  const MotionState& state() const { return state_; }
  bool idle() const { return queue_.empty(); }
  double queued_seconds() const;

 private:
  struct Turn {
    Vec3 axis;  // unit, case frame
    double angle_deg;
    double duration_s;
  };
  struct MoveTo {
    Mat3 target;
    double duration_s;
  };
  struct Tumble {
    double duration_s;
    double rate_dps;
    // omega_k(t) = sum_j a[k][j] sin(2 pi f[k][j] t + p[k][j])
    double a[3][3], f[3][3], p[3][3];
  };
  struct Sway {
    double duration_s;
    double max_tilt_rad;
    // yaw rate and the two tilt components: sum_j a[k][j] sin(2 pi f[k][j] t + p[k][j])
    double a[3][3], f[3][3], p[3][3];
    double yaw_rad = 0;  // integrated yaw
  };
  struct Hold {
    double duration_s;
  };
  using Segment = std::variant<Hold, Turn, MoveTo, Tumble, Sway>;

  void step(double dt);
  double duration(const Segment& s) const;

  MotionState state_;
  std::deque<Segment> queue_;
  double seg_t_ = 0;        // time into the current segment
  Mat3 seg_start_;          // attitude when the current segment began
  bool seg_started_ = false;
  Turn active_turn_{};      // MoveTo is executed as a turn computed when it starts
};

}  // namespace shimmercal::sim
