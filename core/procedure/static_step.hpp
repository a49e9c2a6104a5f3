#pragma once
// A static step (accelerometer face, "pose", gyroscope "stationary"): wait until the
// stillness detector says still, capture `window_s` of samples, complete. Motion during the
// capture (the detector says moving) throws the capture away and waits again; a step that has
// not completed `settle_timeout_s` after it began fails with deviceMoved. A face step also
// refuses another face up (wrongFace, naming the face that is up, judged with the datasheet
// defaults of the accelerometer's chip and range) as soon as the device is still, and checks
// the average again at the end.
//
// The "face" step (make_any_face_step) is a face step whose face is the one up: it waits until
// the device is still with gravity within kFaceAxisToleranceDeg of a case axis (datasheet
// judgement, as the named steps) whose face it accepts, then captures that face as the named
// step would, and the capture is recorded under the face's name. A device lying between faces
// or on a face not accepted keeps it waiting (the progress message says why) until the settle
// timeout: deviceMoved, or wrongFace when the device lay still on a face not accepted.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/calibration/run.hpp"
#include "core/procedure/procedure.hpp"

namespace shimmercal::procedure {

struct StaticStepSpec {
  double window_s = 2.0;
  std::optional<calibration::Face> face;  // face steps: the face that must be up
};

std::unique_ptr<StepRunner> make_static_step(std::string step, StaticStepSpec spec);
// `accept`: the faces it may capture (empty: any).
std::unique_ptr<StepRunner> make_any_face_step(double window_s, std::vector<calibration::Face> accept);

// "+x axis pointing up" for x+, "+x axis pointing down" for x-, ... (after "with its")
std::string face_posture(calibration::Face face);
// "+x axis points up", ... (after "so that its")
std::string face_direction(calibration::Face face);

}  // namespace shimmercal::procedure
