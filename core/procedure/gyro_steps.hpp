#pragma once
// The gyroscope's rotation steps.
//
// A turn (rotate-x|y|z) captures everything from its begin (plus the still samples just
// before) to its end, integrates the rate live with the datasheet gain (offset from the
// stationary step, else from the still samples at the start of the turn, else the
// datasheet's) and ends by endStep, or by itself once the device is still again for
// turn_end_still_s after at least turn_auto_end_deg of rotation. At the end the turn must be
// one clockwise turn about its axis (the Shimmer solver's check: 300..420 deg, within 45 deg
// of the axis), and the accelerometer's gravity before and after the turn gives the closure
// error (how far from where it began the device stopped).
//
// multi-pose (best estimate): alternating static poses and turns, captured as one step. A
// pose counts once the device has been still for pose_still_s after turning at least
// pose_turn_deg since the last pose; the step ends by endStep or after multi_pose_target poses.
#include <memory>

#include "core/procedure/procedure.hpp"

namespace shimmercal::procedure {

std::unique_ptr<StepRunner> make_turn_step(int axis);  // 0..2 = rotate-x|y|z
std::unique_ptr<StepRunner> make_multi_pose_step();

}  // namespace shimmercal::procedure
