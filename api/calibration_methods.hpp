#pragma once
// calibration.start / beginStep / endStep / status / solve / abort, and the parameter
// methods that involve the application's parameters: params.get (source app, device or
// defaults, with the "differs from device" flag), params.set (manual entry) and
// params.writeToDevice. Progress of the runs goes out as `event` notifications (the
// events.subscribe topics), published by the service.
#include "api/calibration_service.hpp"
#include "api/device_service.hpp"
#include "api/dispatcher.hpp"

namespace shimmercal::api {

void register_calibration_methods(MethodTable& table, CalibrationService& calibration);
void register_parameter_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration);

// The device service's view of an API client: its id, peer and liveness (the session).
Caller caller_of(const std::shared_ptr<ClientSession>& client);

}  // namespace shimmercal::api
