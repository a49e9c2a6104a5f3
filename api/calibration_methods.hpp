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
void register_calibration_methods(MethodTable& table, CalibrationService& calibration, BlockingRunner run = {});
// params.set.
void register_parameter_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration);
// The "app" source of params.get and the app-parameter form of params.writeToDevice.
std::unique_ptr<AppParameterSource> make_app_parameter_source(DeviceService& devices, CalibrationService& calibration);

}  // namespace shimmercal::api
