#pragma once
// The calibration service: guided calibration runs (core/procedure) on live devices, and the
// "in application" parameters they produce. The calibration.* and params.* methods call it;
// the daemon implements it (daemon/calibration) on the DeviceService's sample sink.
//
// One run per (device, sensor), any number of devices at once. A run is bound to the range
// the sensor had when it started (a range change aborts it) and holds the device's lease: a
// call from another client gets deviceBusy while the holder is connected. Results are the
// JSON documents of the methods (api/calibration_methods.cpp describes them), built with
// core/formats so the API, the history and the recordings say the same thing.
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "api/device_service.hpp"
#include "core/calibration/parameters.hpp"
#include "core/calibration/run.hpp"
#include "core/calibration/solution.hpp"

namespace shimmercal::api {

// How beginStep of a static step replies: when the step ends (wait), bounded by timeout_s of
// wall-clock time, after which the step fails with stepTimeout; or at once.
struct StepWait {
  bool wait = true;
  double timeout_s = 120;
};

// The step calibration.beginStep asks for.
struct StepRequest {
  std::string step;
  std::vector<calibration::Face> faces;  // step "face": the faces it accepts (empty: any)
};

// Parameters held by the application for one sensor at one range (the manual's "in
// application" column), in the manual's units.
struct AppParameters {
  SensorKind sensor = SensorKind::LnAccel;
  uint8_t range_code = 0;
  double full_scale = 0;  // natural units (g, deg/s, Ga)
  calibration::CalibrationParameters parameters;
  std::string origin;       // "shimmer" or "best" (a solved run), "manual" (params.set)
  std::string output_unit;  // of the calibrated output: "m/s^2", "deg/s", "Ga", "local"
  std::string set_at;       // ISO 8601 UTC
  std::string run;          // the run that produced them (empty for manual entry)
  std::optional<int64_t> history_id;
  // The solution's predicted_* figures (its own uncertainty), which a write's storage cost is
  // compared with (storageCostsAccuracy); empty for manual entry and the Shimmer method.
  std::vector<calibration::QualityFigure> predicted = {};
};

class CalibrationService {
 public:
  using Reply = std::function<void(Result<nlohmann::json>)>;
  virtual ~CalibrationService() = default;

  // calibration.start: a new run (replacing the caller's previous run of that sensor);
  // starts streaming when the device is connected but not streaming. Replies with the status.
  virtual void start(const std::string& device, SensorKind sensor, const Caller& caller, Reply done) = 0;
  // calibration.beginStep: static steps reply when they end (see StepWait), rotations at once.
  // "face" replies with the face captured as `step` and `requested: "face"`.
  virtual void begin_step(const std::string& device, SensorKind sensor, const StepRequest& step, StepWait wait,
                          const Caller& caller, Reply done) = 0;
  // calibration.endStep (rotations): the step's summary, or the error that failed it.
  virtual Result<nlohmann::json> end_step(const std::string& device, SensorKind sensor, const std::string& step,
                                          const Caller& caller) = 0;
  virtual Result<nlohmann::json> status(const std::string& device, SensorKind sensor) const = 0;
  // calibration.solve: the solution becomes the app parameters of (sensor, run range); the
  // run is recorded and handed to the history.
  virtual Result<nlohmann::json> solve(const std::string& device, SensorKind sensor, calibration::Method method,
                                       const Caller& caller) = 0;
  virtual Result<nlohmann::json> abort(const std::string& device, SensorKind sensor, const Caller& caller) = 0;

  // App parameters of a device (every sensor and range set so far).
  virtual std::vector<AppParameters> app_parameters(const std::string& device) const = 0;
  // params.set: manual entry (the manual's Appendix IV route) at `range` (the current one
  // when absent), validated against the device's chip and ranges.
  virtual Result<AppParameters> set_app_parameters(const std::string& device, SensorKind sensor,
                                                   const std::optional<RangeRequest>& range,
                                                   const calibration::CalibrationParameters& parameters,
                                                   const Caller& caller) = 0;
};

}  // namespace shimmercal::api
