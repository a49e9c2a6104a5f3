#pragma once
// devices.*, device.*, params.*: the device methods of the API over api::DeviceService,
// and the JSON forms of device state and events shared with the event publisher.
//
// Parameters travel in the manual's units (design.md §5): offset in counts, sensitivity in
// counts per m/s^2, per deg/s (65.5, not the x100 wire value) or per gauss, alignment 3x3
// with row i the sensor axis i in the case frame.
#include <nlohmann/json.hpp>
#include <string>

#include "api/device_service.hpp"
#include "api/dispatcher.hpp"

namespace shimmercal::api {

// The "app" source of params.get: parameters the calibration service holds for a device
// (solved or loaded, not necessarily written to it). The calibration service implements it;
// without one, params.get {source: "app"} answers parameterSourceUnavailable.
class AppParameterSource {
 public:
  virtual ~AppParameterSource() = default;
  virtual Result<calibration::CalibrationParameters> app_parameters(const std::string& device, SensorKind sensor,
                                                                    uint8_t range_code) const = 0;
};

// `app` may be null, and may be set later through the pointer it points to (it is read at
// each call), so the calibration service can be attached after the table is built.
void register_device_methods(MethodTable& table, DeviceService& devices,
                             const AppParameterSource* const* app = nullptr);

// The caller of a request: its client id, peer and a lifetime tied to its connection.
Caller caller_of(const std::shared_ptr<ClientSession>& client);

nlohmann::json parameters_json(const calibration::CalibrationParameters& p);
nlohmann::json snapshot_json(const DeviceSnapshot& s);
// The payload of an `event` notification (without time, which the hub adds).
nlohmann::json device_event_json(const DeviceEvent& e);

}  // namespace shimmercal::api
