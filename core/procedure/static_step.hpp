#pragma once
// A static step (accelerometer face, "pose", gyroscope "stationary"): wait until the
// stillness detector says still, capture `window_s` of samples, complete. Motion during the
// capture (the detector says moving) throws the capture away and waits again; a step that has
// not completed `settle_timeout_s` after it began fails with deviceMoved. A face step also
// refuses another face up (wrongFace, naming the face that is up, judged with the datasheet
// defaults of the accelerometer's chip and range) as soon as the device is still, and checks
// the average again at the end.
#include <memory>
#include <optional>
#include <string>

#include "core/calibration/run.hpp"
#include "core/procedure/procedure.hpp"

namespace shimmercal::procedure {

struct StaticStepSpec {
  double window_s = 2.0;
  std::optional<calibration::Face> face;  // face steps: the face that must be up
};

std::unique_ptr<StepRunner> make_static_step(std::string step, StaticStepSpec spec);

// "+x axis pointing up" for x+, "+x axis pointing down" for x-, ...
std::string face_posture(calibration::Face face);

}  // namespace shimmercal::procedure
