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

// The application side of params.* (the manual's "in application" column): what the
// calibration service holds for a device (solved or entered, not necessarily written to it).
// The calibration service provides it; without one, params.get {source: "app"} answers
// parameterSourceUnavailable and params.writeToDevice needs explicit parameters.
class AppParameterSource {
 public:
  virtual ~AppParameterSource() = default;
  // params.get in its every-sensor form (no `sensor`, or source "app"): per sensor the
  // parameters of the source, and for "app" whether they differ from the device's.
  virtual Result<nlohmann::json> parameters_document(const DeviceSnapshot& snapshot, const std::string& source,
                                                     const nlohmann::json& query) const = 0;
  // params.writeToDevice without `parameters`: writes the app parameters of the sensors
  // named in `query` (all by default), each with read-back, and replies.
  virtual void write_app_parameters(const std::string& device, const nlohmann::json& query, Caller caller,
                                    Responder respond) const = 0;
};

// `app` may be null, and may be set later through the pointer it points to (it is read at
// each call), so the calibration service can be attached after the table is built.
void register_device_methods(MethodTable& table, DeviceService& devices,
                             const AppParameterSource* const* app = nullptr);

// params.get for sources device and defaults: {device, source, sensors: [...]} (the app
// source's document has the same shape and comes from the AppParameterSource).
Result<nlohmann::json> device_parameters_document(const DeviceSnapshot& snapshot, const std::string& source,
                                                  const nlohmann::json& query);

// The schemas every method uses for a device id (check_device_id's rule) and a sensor name
// (sensors::kSensorNames, aliases included).
Schema device_id_schema();
Schema sensor_schema(std::string description);

// The caller of a request: its client id, peer and a lifetime tied to its connection.
Caller caller_of(const std::shared_ptr<ClientSession>& client);

nlohmann::json parameters_json(const calibration::CalibrationParameters& p);
// The plausibility warnings of a set the device holds (sensors::check_stored_plausibility),
// [{code, message, hint}], empty when plausible or when it is the firmware's datasheet fallback.
nlohmann::json stored_parameter_warnings(const protocol::StoredCalibration& stored, sensors::Chip chip);
// When the device's calibration of a range was written (its dump timestamp), ISO 8601 UTC;
// empty when unknown.
std::string stored_calibrated_at(const protocol::StoredCalibration& stored);
// What a params.writeToDevice entry says about storing: `as_stored` (the StorageError's JSON
// form) and `warnings` (storageCostsAccuracy against `predicted`, the solution's predicted_*
// figures, or the fixed bounds without them). Adds nothing when the report has no figures.
void add_storage_report(nlohmann::json& entry, SensorKind sensor, const WriteReport& report,
                        std::span<const calibration::QualityFigure> predicted);
// Replies with `e`; invalidParams errors carry the offending parameter in data.field (their
// message starts with it: "params.path: ...").
void reply_error(const Responder& respond, const Error& e);
nlohmann::json snapshot_json(const DeviceSnapshot& s);
// The payload of an `event` notification (without time, which the hub adds).
nlohmann::json device_event_json(const DeviceEvent& e);

}  // namespace shimmercal::api
