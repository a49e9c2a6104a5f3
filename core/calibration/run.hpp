#pragma once
// A calibration run as captured: which device, which sensor, and the raw samples of each
// step. It is the one input of every solver, the content of a run recording, and what the
// history keeps, so any run can be solved again later with any method.
#include <array>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/sensors/sensors.hpp"
#include "core/util/math.hpp"

namespace shimmercal::calibration {

using sensors::SensorKind;

// Accelerometer faces; +g means that case axis points up (gravity vector taken to point
// up, manual §7.4), so the accelerometer reads +g on it.
enum class Face : uint8_t { XPlus, XMinus, YPlus, YMinus, ZPlus, ZMinus };
inline constexpr Face kAllFaces[] = {Face::XPlus, Face::XMinus, Face::YPlus,
                                     Face::YMinus, Face::ZPlus, Face::ZMinus};
std::string_view face_name(Face f);  // "x+", "x-", ...
std::optional<Face> parse_face(std::string_view step);
Vec3 face_up_vector(Face f);         // case-frame unit vector that points up, e.g. x+ -> (1,0,0)
// The face whose up vector is closest to the direction `up` (any length > 0).
Face closest_face(const Vec3& up);
// A face capture whose gravity direction, calibrated with datasheet parameters, is further
// than this from the face's axis was taken with another side up (datasheet sensitivities and
// alignments are good to a few degrees, a wrong face is at least 90 deg off).
inline constexpr double kFaceAxisToleranceDeg = 30.0;

// Every step name of the API: accelerometer faces and "pose" (any static attitude);
// gyroscope "stationary", the turns and "multi-pose"; magnetometer "rotate-xyz" (and "pose").
inline constexpr std::string_view kStepNames[] = {"x+",       "x-",       "y+",       "y-",         "z+",
                                                  "z-",       "pose",     "stationary", "rotate-x", "rotate-y",
                                                  "rotate-z", "multi-pose", "rotate-xyz"};
bool is_step_name(std::string_view step);
// A request, not a recorded step: beginStep "face" (accelerometers) captures whichever face is
// up, and the capture is recorded under that face's name (x+ .. z-).
inline constexpr std::string_view kAnyFaceStep = "face";

// Timestamped raw samples of one sensor.
struct SensorSeries {
  std::vector<double> t_s;  // device time in seconds (unwrapped), non-decreasing
  std::vector<Raw3> raw;    // ADC counts

  std::size_t size() const { return raw.size(); }
  bool empty() const { return raw.empty(); }
  void push(double t, const Raw3& r) {
    t_s.push_back(t);
    raw.push_back(r);
  }
  Vec3 mean() const;  // zero vector when empty
};

// One reading of every streamed sensor at one device time, as a procedure is fed them.
struct ImuSample {
  double t_s = 0;                            // device time in seconds (unwrapped)
  std::array<std::optional<Raw3>, 4> raw;    // indexed by SensorKind; empty when not streamed

  const std::optional<Raw3>& of(SensorKind s) const { return raw[static_cast<std::size_t>(s)]; }
  std::optional<Raw3>& of(SensorKind s) { return raw[static_cast<std::size_t>(s)]; }
};

// One step as captured. For a static step the series hold the still window that was
// averaged; for a rotation everything between its begin and end.
struct StepCapture {
  std::string step;  // "x+".."z-", "pose", "stationary", "rotate-x|y|z", "rotate-xyz"
  std::array<SensorSeries, 4> series;  // indexed by SensorKind

  SensorSeries& of(SensorKind s) { return series[static_cast<std::size_t>(s)]; }
  const SensorSeries& of(SensorKind s) const { return series[static_cast<std::size_t>(s)]; }
  // Appends the readings of every sensor present in the sample.
  void push(const ImuSample& sample);
};

struct DeviceInfo {
  std::string id;  // Bluetooth MAC when known, else the URI
  sensors::Hardware hardware = sensors::Hardware::Shimmer3;
  std::string firmware;  // e.g. "LogAndStream 0.16.0"
  sensors::ChipSet chips;
  std::array<std::optional<uint8_t>, 4> range_code;  // per SensorKind
  double rate_hz = 51.2;

  std::optional<uint8_t> range_of(SensorKind s) const { return range_code[static_cast<std::size_t>(s)]; }
};

struct CalibrationRun {
  DeviceInfo device;
  SensorKind sensor = SensorKind::LnAccel;  // the sensor being calibrated
  std::vector<StepCapture> steps;           // in the order they were done

  // The most recent capture of a step: re-done steps replace earlier ones.
  const StepCapture* latest(std::string_view step) const {
    for (auto it = steps.rbegin(); it != steps.rend(); ++it)
      if (it->step == step) return &*it;
    return nullptr;
  }
};

}  // namespace shimmercal::calibration
