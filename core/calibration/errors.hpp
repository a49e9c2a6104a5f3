#pragma once
// The stable codes of calibration errors and warnings, in one place so the solvers, the
// procedures, the API and the docs use the same names. An Error carries one of these in
// `code` (core/util/error.hpp); a Warning in a Solution carries one of the warning codes.
namespace shimmercal::calibration::codes {

// ---- errors: the run cannot be solved ----

// A required accelerometer face (x+ .. z-) was not captured.
inline constexpr const char* kMissingFace = "missingFace";
// Two different faces were captured in (nearly) the same orientation.
inline constexpr const char* kDuplicateFace = "duplicateFace";
// A face capture has another axis up than its name says (checked with datasheet values).
inline constexpr const char* kWrongFaceAxis = "wrongFaceAxis";
// A gyroscope turn (rotate-x|y|z) was not captured.
inline constexpr const char* kMissingTurn = "missingTurn";
// A gyroscope turn was about another axis, or in the wrong direction (anticlockwise).
inline constexpr const char* kWrongTurnAxis = "wrongTurnAxis";
// Another required step (gyro "stationary", magnetometer "rotate-xyz") was not captured.
inline constexpr const char* kMissingStep = "missingStep";
// Too little rotation: a turn well short of 360 deg, or a magnetometer rotation that left
// an axis nearly unexplored.
inline constexpr const char* kInsufficientRotation = "insufficientRotation";
// A turn well beyond 360 deg (e.g. two full turns).
inline constexpr const char* kExcessiveRotation = "excessiveRotation";
// Samples at the chip's output limit: the mean or integral would be wrong.
inline constexpr const char* kSaturated = "saturated";
// A matrix that must be inverted is singular or nearly so.
inline constexpr const char* kSingularMatrix = "singularMatrix";
// A NaN or infinity appeared in the input or the result.
inline constexpr const char* kNonFinite = "nonFinite";
// Too few samples in a step to average or integrate.
inline constexpr const char* kInsufficientData = "insufficientData";
// Sample timestamps that go backwards or are not finite.
inline constexpr const char* kInvalidTimestamps = "invalidTimestamps";
// Parameters that cannot calibrate (zero sensitivity and the like).
inline constexpr const char* kInvalidParameters = "invalidParameters";
// The requested method is not available in this build.
inline constexpr const char* kMethodUnavailable = "methodUnavailable";
// The run is for a sensor this solver or this hardware does not have.
inline constexpr const char* kUnsupportedSensor = "unsupportedSensor";

// ---- errors of a guided step (core/procedure): the step failed, the run keeps its other steps ----

// A static step could not settle: the device never held still for the capture window
// within the step's timeout (also a best-solver warning: a static capture was not still).
inline constexpr const char* kDeviceMoved = "deviceMoved";
// A face step found another face up than requested (judged with the datasheet defaults).
inline constexpr const char* kWrongFace = "wrongFace";
// A command that does not fit the state: endStep without that step in progress, endStep of a
// step that ends by itself.
inline constexpr const char* kStepOutOfOrder = "stepOutOfOrder";
// beginStep while another step is in progress.
inline constexpr const char* kStepInProgress = "stepInProgress";
// A step name this sensor's procedure does not have.
inline constexpr const char* kUnknownStep = "unknownStep";
// A sensor the step needs is not in the stream.
inline constexpr const char* kSensorNotStreaming = "sensorNotStreaming";
// A rotation step that did not end within its time limit.
inline constexpr const char* kStepTimeout = "stepTimeout";
// A magnetometer rotation that covered too little of the sphere (e.g. only yawing on a table);
// also the best solver's refusal and warning.
inline constexpr const char* kPoorCoverage = "poorCoverage";
// Too few static poses (multi-pose step; the best accelerometer solver's refusal).
inline constexpr const char* kTooFewPoses = "tooFewPoses";

// ---- warnings: the run was solved, but the user should know ----

// The chip or range of the sensor is unknown, so the datasheet-based plausibility checks
// (face axis, turn angle and direction, saturation) were skipped.
inline constexpr const char* kDatasheetUnknown = "datasheetUnknown";
// No calibrated accelerometer alignment was given; the magnetometer alignment is the
// datasheet one.
inline constexpr const char* kAlignmentFromDatasheet = "alignmentFromDatasheet";
// Magnetometer samples overflowed (-4096) and were left out.
inline constexpr const char* kMagOverflow = "magOverflow";
// Storing the parameters on the device (its whole counts and hundredths) costs more accuracy
// than the solution's own predicted error (core/protocol/device_representation.hpp).
inline constexpr const char* kStorageCostsAccuracy = "storageCostsAccuracy";
// The device's calibration block cannot hold the parameters at all (a value outside its fields).
inline constexpr const char* kNotStorable = "notStorable";
// A face was captured tilted (datasheet judgement); a turn did not come back to where it
// started (closure measured by the accelerometer); the field missed some case axes.
inline constexpr const char* kFaceTilted = "faceTilted";
inline constexpr const char* kClosureError = "closureError";
inline constexpr const char* kPoleGap = "poleGap";
// A turn without still moments before or after it, or about the vertical: its closure error
// cannot be measured (also the best gyroscope solver's warnings).
inline constexpr const char* kNoStillMargin = "noStillMargin";
inline constexpr const char* kClosureUnobservable = "closureUnobservable";

}  // namespace shimmercal::calibration::codes
