#pragma once
// calibration.start / beginStep / endStep / status / solve / abort, params.set (manual entry
// into the application's parameters), and the application side of params.get and
// params.writeToDevice (registered with the device methods, api/device_methods.hpp, which
// call the AppParameterSource made here). Progress of the runs goes out as `event`
// notifications (the events.subscribe topics), published by the service.
#include <memory>

#include "api/calibration_service.hpp"
#include "api/device_methods.hpp"
#include "api/device_service.hpp"
#include "api/dispatcher.hpp"

namespace shimmercal::api {

// calibration.solve runs the solver and records the run in the history (an fsync): it works
// through `run` (BlockingRunner, api/dispatcher.hpp) and replies from there.
// The JSON form of one set of application parameters (calibration.status, calibration.solve's
// `app`, the lab's solutions topic).
nlohmann::json app_parameters_json(const AppParameters& a);

void register_calibration_methods(MethodTable& table, CalibrationService& calibration, BlockingRunner run = {});
// params.set.
void register_parameter_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration);
// The "app" source of params.get and the app-parameter form of params.writeToDevice.
std::unique_ptr<AppParameterSource> make_app_parameter_source(DeviceService& devices, CalibrationService& calibration);

// What the application column holds for one (sensor, range), as params.get source app shows
// it: the app's set when it has one, else the device's stored values, else the chip's
// datasheet values (the manual's application column starts with what the device holds).
// The pointers point into the arguments.
struct AppParameterView {
  calibration::CalibrationParameters parameters;
  std::string origin;       // the app set's origin, "device" or "datasheet"
  std::string output_unit;  // empty: the sensor's natural unit
  const AppParameters* in_app = nullptr;
  const protocol::StoredCalibration* on_device = nullptr;
  // App values that differ from the device's at the device's resolution (whole counts,
  // hundredths); false without app values.
  bool differs_from_device = false;
};
// nullopt when the device's hardware is not known yet or the chip has no such range.
std::optional<AppParameterView> app_parameter_view(const DeviceSnapshot& snapshot, const std::vector<AppParameters>& app,
                                                   SensorKind sensor, uint8_t range_code);

}  // namespace shimmercal::api
