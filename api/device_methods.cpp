#include "api/device_methods.hpp"

#include "api/result_schemas.hpp"

#include <fmt/format.h>

#include <cmath>

#include "core/formats/parameter_units.hpp"
#include "core/sensors/plausibility.hpp"
#include "core/formats/solution_json.hpp"
#include "core/protocol/device_representation.hpp"
#include "core/sensors/sensor_names.hpp"
#include "core/util/iso_time.hpp"

namespace shimmercal::api {

using nlohmann::json;

namespace {

json error_json(const Error& e) {
  json j = {{"code", e.code}, {"message", e.message}};
  if (!e.hint.empty()) j["hint"] = e.hint;
  return j;
}

json vec_json(const Vec3& v) { return json::array({v[0], v[1], v[2]}); }

std::string_view crc_name(protocol::CrcMode m) {
  switch (m) {
    case protocol::CrcMode::Off: return "off";
    case protocol::CrcMode::OneByte: return "oneByte";
    case protocol::CrcMode::TwoByte: return "twoByte";
  }
  return "off";
}

std::string_view candidate_kind_name(protocol::CandidateKind k) {
  switch (k) {
    case protocol::CandidateKind::SerialPort: return "serialPort";
    case protocol::CandidateKind::Rfcomm: return "rfcomm";
    case protocol::CandidateKind::Bluetooth: return "bluetooth";
  }
  return "serialPort";
}

// {code, full_scale, unit, label} of a range code of a chip's sensor.
json range_json(SensorKind sensor, std::optional<sensors::Chip> chip, uint8_t code) {
  json j = {{"code", code}};
  if (!chip) return j;
  const auto* sc = sensors::find_sensor_chip(sensor, *chip);
  if (!sc) return j;
  if (const auto* r = sc->find_code(code)) {
    j["full_scale"] = r->full_scale;
    j["unit"] = sc->full_scale_unit;
    j["label"] = sc->range_label(*r);
  }
  return j;
}

json lease_json(const std::optional<LeaseHolder>& l) {
  if (!l) return nullptr;
  return {{"client_id", l->client_id}, {"peer", l->peer}, {"since", l->since}};
}

json counters_json(const DeviceCounters& c) {
  return {{"packets", c.packets},        {"bytes", c.bytes},
          {"crc_errors", c.crc_errors},  {"garbage_bytes", c.garbage_bytes},
          {"garbage_runs", c.garbage_runs}, {"gaps", c.gaps},
          {"lost_packets", c.lost_packets}, {"reconnects", c.reconnects},
          {"commands", c.commands},      {"timeouts", c.timeouts},
          {"nacks", c.nacks}};
}

}  // namespace

void reply_error(const Responder& respond, const Error& e) {
  if (e.code == "invalidParams") {
    RpcError r = to_rpc_error(e);
    r.field = e.message.substr(0, e.message.find(':'));
    return respond.error(std::move(r));
  }
  respond.error(e);
}

void add_storage_report(json& entry, SensorKind sensor, const WriteReport& report,
                        std::span<const calibration::QualityFigure> predicted) {
  if (!report.storage) return;
  entry["as_stored"] = formats::storage_error_to_json(*report.storage);
  std::vector<calibration::Warning> warnings;
  if (auto w = protocol::storage_cost_warning(sensor, *report.storage, predicted)) warnings.push_back(std::move(*w));
  entry["warnings"] = formats::warnings_to_json(warnings);
}

namespace {

json stored_json(const protocol::StoredCalibration& c, std::optional<sensors::Chip> chip) {
  json j = {{"sensor", sensors::sensor_api_name(c.sensor)},
            {"range", range_json(c.sensor, chip, c.range_code)},
            {"parameters", parameters_json(c.parameters)},
            {"units", formats::parameter_units_json(c.sensor)},
            {"source", protocol::parameter_source_name(c.source)},
            {"block_state", protocol::block_state_name(c.block_state)}};
  if (c.calibrated_at_ticks != 0) j["calibrated_at"] = stored_calibrated_at(c);
  return j;
}

json record_json(const DeviceRecord& r) {
  return {{"id", r.id}, {"uri", r.uri}, {"name", r.name}, {"added_at", r.added_at}, {"ephemeral", r.ephemeral}};
}

json scan_json(const protocol::ScanResult& s) {
  json ports = json::array();
  for (const auto& c : s.ports) {
    json p = {{"uri", c.uri},
              {"kind", candidate_kind_name(c.kind)},
              {"description", c.description},
              {"paired", c.paired},
              {"likely_shimmer", c.likely_shimmer}};
    if (!c.bt_address.empty()) p["bt_address"] = c.bt_address;
    if (!c.name.empty()) p["name"] = c.name;
    ports.push_back(std::move(p));
  }
  json j = {{"ports", std::move(ports)}, {"bluez_available", s.bluez_available}};
  if (!s.bluez_message.empty()) j["bluez_message"] = s.bluez_message;
  if (!s.serial_message.empty()) j["serial_message"] = s.serial_message;
  return j;
}

// ---- Parameters from JSON (validated by the schema: shapes and types are right here)

Result<calibration::CalibrationParameters> parameters_from_json(const json& j) {
  calibration::CalibrationParameters p;
  for (int i = 0; i < 3; ++i) {
    p.offset[i] = j["offset"][i].get<double>();
    p.sensitivity[i] = j["sensitivity"][i].get<double>();
    for (int k = 0; k < 3; ++k) p.alignment(i, k) = j["alignment"][i][k].get<double>();
  }
  if (auto v = calibration::validate(p); !v) return v.error();
  return p;
}

Error field_error(std::string field, std::string message, std::string hint = {}) {
  // The shape of a schema error: the message starts with the path.
  return make_error("invalidParams", field + ": " + message, std::move(hint));
}

Result<SensorKind> sensor_param(const json& params) {
  const auto name = params["sensor"].get<std::string>();
  if (auto s = sensors::parse_sensor_kind(name)) return *s;
  return field_error("params.sensor", fmt::format("\"{}\" is not a sensor", name),
                     "use lnAccel, wrAccel, gyro or mag (accel means lnAccel)");
}

// `range` (full scale in natural units) or `range_code` in an object, at most one of them.
Result<std::optional<RangeRequest>> range_param(const json& obj, const std::string& path) {
  const bool by_scale = obj.contains("range"), by_code = obj.contains("range_code");
  if (by_scale && by_code) {
    return field_error(path + ".range_code", "give the range by full scale (range) or by code (range_code), not both");
  }
  if (by_scale) return std::optional<RangeRequest>(RangeRequest{obj["range"].get<double>(), std::nullopt});
  if (by_code) return std::optional<RangeRequest>(RangeRequest{std::nullopt, obj["range_code"].get<int>()});
  return std::optional<RangeRequest>();
}

// The range code a params request names, or the sensor's current one.
Result<uint8_t> resolve_range(const DeviceSnapshot& s, SensorKind sensor, const std::optional<RangeRequest>& range) {
  const auto chip = s.description ? s.description->chips.of(sensor) : std::nullopt;
  if (!s.description) {
    return make_error("notConnected", fmt::format("device {} has not been connected yet, so its sensors are unknown", s.record.id),
                      "connect it once (device.connect); its identity is kept afterwards");
  }
  if (!chip) {
    return make_error("sensorNotAvailable",
                      fmt::format("device {} has no {}", s.record.id, sensors::sensor_display_name(sensor)),
                      "device.get lists its sensors under chips");
  }
  const auto* sc = sensors::find_sensor_chip(sensor, *chip);
  if (!sc) {
    return make_error("sensorNotAvailable", fmt::format("the {} ({}) is not calibrated here",
                                                        sensors::sensor_display_name(sensor), sensors::chip_name(*chip)));
  }
  if (range) {
    auto r = sc->select_range(range->full_scale, range->code);
    if (!r) return r.error();
    return (*r)->code;
  }
  if (const auto current = s.ranges[static_cast<std::size_t>(sensor)]) return *current;
  return sc->default_code;
}

// ---- Schemas

Schema device_id() { return device_id_schema(); }
Schema device_params() { return Schema::object({required_field("device", device_id())}); }
Schema sensor_name() { return sensor_schema("lnAccel, wrAccel, gyro, mag; accel means lnAccel"); }
Schema range_scale() {
  return Schema::number().exclusive_minimum(0).describe("full scale in natural units: g, deg/s or Ga");
}
Schema range_code() { return Schema::integer().minimum(0).maximum(255).describe("the chip's range code"); }
// Arrays of exactly three (the schema caps the length; this checks the lower bound).
Result<void> check_parameter_shape(const json& p, const std::string& path) {
  const auto three = [](const json& a) { return a.is_array() && a.size() == 3; };
  for (const char* f : {"offset", "sensitivity"}) {
    if (!three(p[f])) return field_error(path + "." + f, "expected 3 numbers (x, y, z)");
  }
  if (!three(p["alignment"])) return field_error(path + ".alignment", "expected 3 rows of 3 numbers");
  for (int i = 0; i < 3; ++i) {
    if (!three(p["alignment"][i])) return field_error(fmt::format("{}.alignment[{}]", path, i), "expected 3 numbers");
  }
  return {};
}


DeviceService::Done<DeviceSnapshot> reply_snapshot(const Responder& respond) {
  return [respond](Result<DeviceSnapshot> r) {
    if (!r) return reply_error(respond, r.error());
    respond.result(snapshot_json(*r));
  };
}

}  // namespace

Result<json> device_parameters_document(const DeviceSnapshot& s, const std::string& source, const json& p) {
  if (!s.description) {
    return make_error("notConnected", fmt::format("device {} has not been connected yet, so its sensors are unknown",
                                                  s.record.id),
                      "connect it once (device.connect); its identity is kept afterwards");
  }
  std::optional<SensorKind> only;
  if (p.contains("sensor")) {
    auto sensor = sensor_param(p);
    if (!sensor) return sensor.error();
    only = *sensor;
  }
  auto range = range_param(p, "params");
  if (!range) return range.error();
  json entries = json::array();
  for (const SensorKind sensor : sensors::kAllSensorKinds) {
    if (only && *only != sensor) continue;
    const auto chip = s.description->chips.of(sensor);
    if (!only && !chip) continue;
    auto code = resolve_range(s, sensor, *range);
    if (!code) {
      if (only) return code.error();
      continue;  // a sensor without datasheet values here
    }
    json e;
    if (source == "defaults") {
      const auto d = sensors::default_parameters(sensor, *chip, *code);
      if (!d) return make_error("sensorNotAvailable", "no datasheet defaults for this sensor");
      e = {{"sensor", sensors::sensor_api_name(sensor)},
           {"range", range_json(sensor, chip, *code)},
           {"parameters", parameters_json(*d)},
           {"units", formats::parameter_units_json(sensor)},
           {"origin", "datasheet"}};
    } else {
      const auto it = std::find_if(s.calibration.begin(), s.calibration.end(),
                                   [&](const auto& c) { return c.sensor == sensor && c.range_code == *code; });
      if (it == s.calibration.end()) {
        const std::string label = range_json(sensor, chip, *code).value("label", "this range");
        const std::string hint = s.calibration_per_range ? "read it again with params.readFromDevice"
                                                         : "this firmware keeps one slot per sensor: configure the "
                                                           "range and call params.readFromDevice";
        if (only) {
          return make_error("parameterSourceUnavailable",
                            fmt::format("the {} calibration at {} was not read from device {}",
                                        sensors::sensor_display_name(sensor), label, s.record.id),
                            hint);
        }
        e = {{"sensor", sensors::sensor_api_name(sensor)},
             {"range", range_json(sensor, chip, *code)},
             {"parameters", nullptr},
             {"origin", "unknown"},
             {"note", hint}};
      } else {
        e = stored_json(*it, chip);  // with block_state and calibrated_at
        e["origin"] = it->source == protocol::ParameterSource::Stored ? "stored" : "datasheet";
        e.erase("source");
        e["warnings"] = stored_parameter_warnings(*it, *chip);
      }
    }
    e["chip"] = sensors::chip_name(*chip);
    entries.push_back(std::move(e));
  }
  return json{{"device", s.record.id}, {"source", source}, {"sensors", std::move(entries)}};
}

std::string stored_calibrated_at(const protocol::StoredCalibration& c) {
  if (c.calibrated_at_ticks == 0) return {};
  // 32768 Hz ticks since the Unix epoch.
  const auto t = std::chrono::system_clock::time_point(std::chrono::duration_cast<std::chrono::system_clock::duration>(
      std::chrono::duration<double>(double(c.calibrated_at_ticks) / 32768.0)));
  return iso8601_utc(t);
}

json stored_parameter_warnings(const protocol::StoredCalibration& c, sensors::Chip chip) {
  json out = json::array();
  // Only values the device holds are checked: its datasheet fallbacks are plausible by definition.
  if (c.source != protocol::ParameterSource::Stored) return out;
  if (const auto w = sensors::check_stored_plausibility(c.sensor, chip, c.range_code, c.parameters))
    out.push_back({{"code", w->code}, {"message", w->message}, {"hint", w->hint}});
  return out;
}

Schema device_id_schema() {
  return Schema::string().min_length(1).max_length(kMaxDeviceIdLength).describe("device id (devices.list)");
}

Schema sensor_schema(std::string description) {
  return Schema::string()
      .one_of(std::vector<std::string>(std::begin(sensors::kSensorNames), std::end(sensors::kSensorNames)))
      .describe(std::move(description));
}

Caller caller_of(const std::shared_ptr<ClientSession>& client) {
  return Caller{client->client_id(), client->peer(), client->lease_token()};
}

json parameters_json(const calibration::CalibrationParameters& p) {
  json rows = json::array();
  for (int i = 0; i < 3; ++i) rows.push_back({p.alignment(i, 0), p.alignment(i, 1), p.alignment(i, 2)});
  return {{"offset", vec_json(p.offset)}, {"sensitivity", vec_json(p.sensitivity)}, {"alignment", std::move(rows)}};
}

json snapshot_json(const DeviceSnapshot& s) {
  json j = record_json(s.record);
  j["state"] = device_state_name(s.state);
  j["reason"] = s.reason;
  j["last_error"] = s.last_error ? error_json(*s.last_error) : json(nullptr);
  j["link"] = s.link;
  j["crc"] = crc_name(s.crc);
  j["streaming_wanted"] = s.streaming_wanted;
  j["accel_option"] = accel_option_name(s.accel_option);
  j["calibration_per_range"] = s.calibration_per_range;
  j["lease"] = lease_json(s.lease);
  j["counters"] = counters_json(s.counters);
  if (s.status_byte) j["status_byte"] = *s.status_byte;
  if (s.battery_volts) j["battery_volts"] = *s.battery_volts;
  if (s.description) {
    const auto& d = *s.description;
    j["hardware"] = sensors::hardware_name(d.hardware);
    j["firmware"] = d.firmware_label();
    if (d.daughter_card) {
      j["daughter_card"] = {{"board_id", d.daughter_card->board_id},
                            {"revision", d.daughter_card->revision},
                            {"special_revision", d.daughter_card->special_revision}};
    }
    json chips = json::object();
    json ranges = json::object();
    json range_options = json::object();
    for (const auto k : sensors::kAllSensorKinds) {
      const auto chip = d.chips.of(k);
      if (!chip) continue;
      chips[std::string(sensors::sensor_api_name(k))] = sensors::chip_name(*chip);
      if (const auto code = s.ranges[static_cast<std::size_t>(k)]) {
        ranges[std::string(sensors::sensor_api_name(k))] = range_json(k, chip, *code);
      }
      // Every range the chip has, so a client can offer the choice without a table of its own.
      if (const auto* sc = sensors::find_sensor_chip(k, *chip)) {
        json options = json::array();
        for (const auto& r : sc->ranges) options.push_back(range_json(k, chip, r.code));
        range_options[std::string(sensors::sensor_api_name(k))] = std::move(options);
      }
    }
    j["chips"] = std::move(chips);
    j["ranges"] = std::move(ranges);
    j["range_options"] = std::move(range_options);
    const auto& c = d.capabilities;
    j["capabilities"] = {{"crc", c.crc},
                         {"three_byte_timestamp", c.three_byte_timestamp},
                         {"calib_dump", c.calib_dump},
                         {"nack_while_streaming", c.nack_while_streaming},
                         {"reset_calibration", c.reset_calibration}};
    json cal = json::array();
    for (const auto& sc : s.calibration) cal.push_back(stored_json(sc, d.chips.of(sc.sensor)));
    j["calibration"] = std::move(cal);
  }
  if (s.inquiry) {
    j["rate_hz"] = s.inquiry->rate_hz();
    json enabled = json::array();
    for (const auto k : sensors::kAllSensorKinds) {
      if (s.inquiry->layout.has(k)) enabled.push_back(sensors::sensor_api_name(k));
    }
    j["enabled_sensors"] = std::move(enabled);
  }
  return j;
}

json device_event_json(const DeviceEvent& e) {
  json j = {{"type", device_event_name(e.type)}, {"device", e.device}};
  switch (e.type) {
    case DeviceEventType::State:
      j["state"] = device_state_name(e.state);
      j["previous"] = device_state_name(e.previous);
      j["reason"] = e.reason;
      if (e.error) j["error"] = error_json(*e.error);
      j["counters"] = counters_json(e.counters);
      break;
    case DeviceEventType::Counters: j["counters"] = counters_json(e.counters); break;
    case DeviceEventType::Lease: j["lease"] = lease_json(e.lease); break;
    default:
      if (!e.reason.empty()) j["reason"] = e.reason;
      break;
  }
  return j;
}

void register_device_methods(MethodTable& table, DeviceService& devices, const AppParameterSource* const* app) {
  DeviceService* svc = &devices;
  const std::vector<std::string> device_errors = {"deviceNotFound", "deviceBusy"};
  const auto with = [](std::vector<std::string> base, std::initializer_list<std::string> more) {
    base.insert(base.end(), more);
    return base;
  };
  const std::vector<std::string> io_errors = {"deviceNotFound", "deviceBusy",   "notConnected", "deviceTimeout",
                                              "deviceRefused",  "linkClosed",   "ioError",      "invalidResponse",
                                              "cancelled"};

  table.add(MethodSpec{
      .name = "devices.scan",
      .summary = "Lists serial ports, /dev/rfcomm* and Shimmers paired in BlueZ, as URIs devices.add takes.",
      .description = "Never fails: what could not be asked (no BlueZ, no libserialport) is a message in the result.",
      .params = Schema::object({}),
      .result = Schema::object({
          required_field("ports", Schema::array(Schema::object({
                                      required_field("uri", Schema::string().describe("for devices.add")),
                                      required_field("kind", Schema::string().one_of({"serialPort", "rfcomm", "bluetooth"})),
                                      required_field("description", Schema::string()),
                                      required_field("paired", Schema::boolean()),
                                      required_field("likely_shimmer", Schema::boolean()),
                                      optional_field("bt_address", Schema::string()),
                                      optional_field("name", Schema::string()),
                                  }))),
          required_field("bluez_available", Schema::boolean()),
          optional_field("bluez_message", Schema::string().describe("why BlueZ could not be asked")),
          optional_field("serial_message", Schema::string().describe("why serial ports could not be listed")),
      }),
      .errors = {},
      .handler = [svc](const json&, const std::shared_ptr<ClientSession>&,
                       Responder respond) { svc->scan([respond](protocol::ScanResult r) { respond.result(scan_json(r)); }); },
  });
  table.add(MethodSpec{
      .name = "devices.add",
      .summary = "Registers a device by URI (/dev/rfcomm0, bt://00:06:66:..., tcp://127.0.0.1:5000); persisted.",
      .description = "Adding a URI that is already registered returns its record. The id is the Bluetooth address "
                     "when the URI has one, else the canonical URI, and follows the one rule of device ids (at most "
                     "256 characters): a URI whose id would be longer is refused (invalidUri). A device path is "
                     "checked at once: one that does not exist is noSuchDevice, one that is not a character device "
                     "(a file, directory, FIFO, socket) notASerialPort; what only a connect can tell is in "
                     "`warnings` ({code, message, hint}: a character device that is not a terminal, one the daemon "
                     "may not open). TCP and Bluetooth URIs are checked when they connect.",
      .params = Schema::object({
          required_field("uri", Schema::string().min_length(1).max_length(512)),
          optional_field("name", Schema::string().max_length(128).describe("for people")),
      }),
      .result = Schema::object({
          required_field("id", Schema::string()),
          required_field("uri", Schema::string().describe("canonical")),
          required_field("name", Schema::string()),
          required_field("added_at", Schema::string().describe("ISO 8601 UTC")),
          required_field("ephemeral", Schema::boolean()),
          required_field("warnings", Schema::array(error_object_schema()).describe("what only a connect can tell")),
      }),
      .errors = {"invalidUri", "noSuchDevice", "notASerialPort", "registryWriteFailed"},
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            std::vector<Error> warnings;
            auto r = svc->add(p["uri"].get<std::string>(), p.value("name", ""), &warnings);
            if (!r) return respond.error(r.error());
            json result = record_json(*r);
            result["warnings"] = json::array();
            for (const auto& w : warnings) result["warnings"].push_back(error_json(w));
            respond.result(std::move(result));
          },
  });
  table.add(MethodSpec{
      .name = "devices.remove",
      .summary = "Disconnects and unregisters a device.",
      .description = {},
      .params = device_params(),
      .result = Schema::object({required_field("removed", Schema::boolean())}),
      .errors = with(device_errors, {"registryWriteFailed"}),
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->remove(p["device"].get<std::string>(), caller_of(client), [respond](Result<void> r) {
              if (!r) return respond.error(r.error());
              respond.result({{"removed", true}});
            });
          },
  });
  table.add(MethodSpec{
      .name = "devices.list",
      .summary = "Every registered device with its state (the device.get form of each), and the registry's status.",
      .description = {},
      .params = Schema::object({}),
      .result = Schema::object({required_field("devices", Schema::array(device_snapshot_schema())),
                                required_field("registry", Schema::object({
                                                               required_field("path", Schema::string()),
                                                               optional_field("problem", Schema::string().describe(
                                                                                             "why the file was not used")),
                                                           }))}),
      .errors = {},
      .handler =
          [svc](const json&, const std::shared_ptr<ClientSession>&, Responder respond) {
            json list = json::array();
            for (const auto& s : svc->list()) list.push_back(snapshot_json(s));
            const auto reg = svc->registry_status();
            json registry = {{"path", reg.path}};
            if (!reg.problem.empty()) registry["problem"] = reg.problem;
            respond.result({{"devices", std::move(list)}, {"registry", std::move(registry)}});
          },
  });
  table.add(MethodSpec{
      .name = "device.get",
      .summary = "Full state of one device: configuration, ranges, chips, firmware, stored parameters with their "
                 "source, counters, lease.",
      .description = "calibration_per_range says whether the calibration of every range was read (calibration "
                     "dump) or only the slot of the range current at the read.",
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = {"deviceNotFound"},
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            auto s = svc->get(p["device"].get<std::string>());
            if (!s) return respond.error(s.error());
            respond.result(snapshot_json(*s));
          },
  });
  table.add(MethodSpec{
      .name = "device.connect",
      .summary = "Opens the link and runs the connect sequence (identity, CRC, configuration, stored calibration).",
      .description = "Takes the device's lease. Replies once connected; a device already connected replies at once.",
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = with(io_errors, {"connectionRefused", "noSuchDevice", "permissionDenied", "linkTimeout",
                                 "unsupportedHardware"}),
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->connect(p["device"].get<std::string>(), caller_of(client), reply_snapshot(respond));
          },
  });
  table.add(MethodSpec{
      .name = "device.disconnect",
      .summary = "Stops streaming and closes the link (no automatic reconnection afterwards).",
      .description = {},
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = device_errors,
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->disconnect(p["device"].get<std::string>(), caller_of(client), reply_snapshot(respond));
          },
  });
  table.add(MethodSpec{
      .name = "device.release",
      .summary = "Gives up this connection's lease on a device (a lease also ends when the connection closes).",
      .description = {},
      .params = device_params(),
      .result = Schema::object({required_field("released", Schema::boolean())}),
      .errors = device_errors,
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            auto r = svc->release(p["device"].get<std::string>(), caller_of(client));
            if (!r) return respond.error(r.error());
            respond.result({{"released", true}});
          },
  });
  const auto accel_schema = Schema::object({
      optional_field("option", Schema::string().one_of({"lowNoise", "wideRange"}).describe(
                                   "which accelerometer `range` and later calibration steps refer to")),
      optional_field("range", range_scale()),
      optional_field("range_code", range_code()),
  });
  const auto sensor_range_schema = Schema::object({
      optional_field("range", range_scale()),
      optional_field("range_code", range_code()),
  });
  table.add(MethodSpec{
      .name = "device.configure",
      .summary = "Sets the sampling rate, the accelerometer option and sensor ranges (by full scale or chip code).",
      .description = "Connected or streaming: firmware that refuses configuration while streaming (LogAndStream "
                     "1.x) is stopped, configured and restarted. Errors name the allowed values. The chips' own "
                     "output rates follow the sampling rate.",
      .params = Schema::object({
          required_field("device", device_id()),
          optional_field("rate_hz", Schema::number().exclusive_minimum(0).maximum(2048)),
          optional_field("accel", accel_schema),
          optional_field("wrAccel", Schema{sensor_range_schema}.describe(
                                        "the wide-range accelerometer's range whatever the option selects (Shimmer3)")),
          optional_field("gyro", sensor_range_schema),
          optional_field("mag", sensor_range_schema),
      }),
      .result = device_snapshot_schema(),
      .errors = with(io_errors, {"invalidRange", "fixedRange", "unsupportedRate", "sensorNotAvailable"}),
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            ConfigureRequest req;
            if (p.contains("rate_hz")) req.rate_hz = p["rate_hz"].get<double>();
            if (p.contains("accel")) {
              const auto& a = p["accel"];
              if (a.contains("option")) req.accel_option = parse_accel_option(a["option"].get<std::string>());
              auto r = range_param(a, "params.accel");
              if (!r) return reply_error(respond, r.error());
              req.accel_range = *r;
            }
            for (const auto& [key, slot] : {std::pair{"wrAccel", &req.wr_accel_range}, std::pair{"gyro", &req.gyro_range},
                                            std::pair{"mag", &req.mag_range}}) {
              if (!p.contains(key)) continue;
              auto r = range_param(p[key], std::string("params.") + key);
              if (!r) return reply_error(respond, r.error());
              *slot = *r;
            }
            svc->configure(p["device"].get<std::string>(), req, caller_of(client), reply_snapshot(respond));
          },
  });
  table.add(MethodSpec{
      .name = "device.startStreaming",
      .summary = "Starts sampling; stream.subscribe then delivers the samples.",
      .description = "Streaming resumes by itself after a link loss and reconnection.",
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = io_errors,
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->start_streaming(p["device"].get<std::string>(), caller_of(client), reply_snapshot(respond));
          },
  });
  table.add(MethodSpec{
      .name = "device.stopStreaming",
      .summary = "Stops sampling.",
      .description = {},
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = with(io_errors, {"notStreaming"}),
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->stop_streaming(p["device"].get<std::string>(), caller_of(client), reply_snapshot(respond));
          },
  });

  table.add(MethodSpec{
      .name = "params.get",
      .summary = "Calibration parameters (one sensor or all) at a range (the current range when absent): app, device or defaults.",
      .description = "{device, source, sensors: [...]} for every source and query: one entry per sensor of the "
                     "device (or a single entry for the sensor asked) with sensor, chip, range, parameters, units "
                     "and origin, built the same way for every source; source is the one asked (app, device, "
                     "defaults) and each entry's origin says where its values come from. (Until API 0.2.0 a call "
                     "with a sensor and source device or defaults returned that entry itself, with source stored, "
                     "datasheetDefault or defaults; read sensors[0] instead.) Source "
                     "device: what the device holds (origin stored, or datasheet for the defaults it falls back "
                     "to; block_state, calibrated_at); a range not read is origin unknown with a note, or "
                     "parameterSourceUnavailable when that sensor was asked for. Stored entries carry warnings "
                     "[{code, message, hint}]: implausibleStoredParameters when a stored sensitivity is more than "
                     "1.5 times off the chip's datasheet value for that range (another range's number in this "
                     "range's slot; magnetometers down to 0.15 times, for counts per local field unit), so it is "
                     "never taken for a calibration. Source defaults: the chip's "
                     "datasheet values. Source app (what the application holds: a solved run, manual entry, "
                     "else the device's values, with the device's warnings) also differs_from_device: false only "
                     "when the device holds the values params.writeToDevice would store for the application's "
                     "parameters (their best representation in whole counts and hundredths), so values written "
                     "read as the same: the manual's blue display. Units as in the manual: "
                     "offset counts, sensitivity counts per m/s^2, deg/s or Ga, alignment 3x3.",
      .params = Schema::object({
          required_field("device", device_id()),
          optional_field("sensor", sensor_name()),
          optional_field("range", range_scale()),
          optional_field("range_code", range_code()),
          optional_field("source", Schema::string().one_of({"device", "defaults", "app"}), "device"),
      }),
      .result = parameters_document_schema(),
      .errors = {"deviceNotFound", "notConnected", "sensorNotAvailable", "invalidRange", "parameterSourceUnavailable"},
      .handler =
          [svc, app](const json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            auto s = svc->get(p["device"].get<std::string>());
            if (!s) return respond.error(s.error());
            if (p["source"] != "app") {
              auto doc = device_parameters_document(*s, p["source"].get<std::string>(), p);
              if (!doc) return reply_error(respond, doc.error());
              return respond.result(std::move(*doc));
            }
            const AppParameterSource* a = app ? *app : nullptr;
            if (!a) {
              return respond.error(make_error("parameterSourceUnavailable",
                                              "no calibration service runs in this daemon, so there are no app parameters",
                                              "use source \"device\" or \"defaults\""));
            }
            auto doc = a->parameters_document(*s, "app", p);
            if (!doc) return reply_error(respond, doc.error());
            respond.result(std::move(*doc));
          },
  });
  table.add(MethodSpec{
      .name = "params.readFromDevice",
      .summary = "Reads the device's calibration memory again (every range when the firmware has the dump).",
      .description = {},
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = io_errors,
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            svc->read_parameters(p["device"].get<std::string>(), reply_snapshot(respond));
          },
  });
  table.add(MethodSpec{
      .name = "params.writeToDevice",
      .summary = "Writes parameters to the device, reads them back and compares (writeVerifyFailed on a mismatch).",
      .description = "With sensor and parameters: those, at the current range or another range on firmware with the "
                     "calibration dump; result {stored, method}. Without parameters: the application's parameters "
                     "of the sensors named (all by default), each at the sensor's current range (every range on "
                     "firmware with a calibration dump), one after the other, stopping at the first failure; "
                     "sensors without app parameters are skipped and listed; result {device, written, skipped}. "
                     "The device stores whole counts (hundredths of a count per deg/s for the gyroscope) and "
                     "alignment entries in hundredths up to 1.27: what is written is the representation whose "
                     "calibrated output is closest to the parameters' over every direction (a row's length traded "
                     "against its sensitivity), not each number rounded alone. Each written sensor reports as_stored "
                     "{error_rms_pct, error_max_pct, norm_error_rms_pct, norm_error_max_pct, "
                     "direction_error_rms_deg}: the stored values against the parameters, in % of |g|, of the field or "
                     "of 100 deg/s, and warnings (storageCostsAccuracy when that is more than the solution's own "
                     "predicted error, or, without one, 0.2 % |g|, 0.3 % of rate, 0.5 % |m|). Out-of-format values "
                     "are refused (parameterOutOfRange).",
      .params = Schema::object({
          required_field("device", device_id()),
          optional_field("sensor", sensor_name()),
          optional_field("sensors", Schema::array(sensor_name()).max_items(4)),
          optional_field("range", range_scale()),
          optional_field("range_code", range_code()),
          optional_field("parameters", parameters_schema()),
      }),
      .result = Schema::object({
                                   optional_field("stored", stored_calibration_schema().describe(
                                                                "explicit parameters: what the device holds now")),
                                   optional_field("method", Schema::string().describe("how it was written")),
                                   optional_field("as_stored", as_stored_schema()),
                                   optional_field("warnings", warnings_schema()),
                                   optional_field("device", Schema::string()),
                                   optional_field("written", Schema::array(Schema::object({
                                                                 required_field("sensor", Schema::string()),
                                                                 required_field("range_code", Schema::integer()),
                                                                 required_field("method", Schema::string()),
                                                                 required_field("parameters", parameters_schema()),
                                                                 required_field("units", parameter_units_schema()),
                                                                 optional_field("as_stored", as_stored_schema()),
                                                                 optional_field("warnings", warnings_schema()),
                                                             })).describe("the app's parameters: each set written")),
                                   optional_field("skipped", Schema::array(Schema::object({
                                                                 required_field("sensor", Schema::string()),
                                                                 optional_field("range", range_schema()),
                                                                 required_field("reason", Schema::string()),
                                                             }))),
                               })
                    .describe("{stored, method, as_stored?, warnings?} for explicit parameters; {device, written, "
                              "skipped} for the application's"),
      .errors = with(io_errors, {"writeVerifyFailed", "parameterOutOfRange", "invalidParameters", "sensorNotAvailable",
                                 "invalidRange", "nonFinite"}),
      .handler =
          [svc, app](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            if (!p.contains("parameters")) {
              const AppParameterSource* a = app ? *app : nullptr;
              if (!a) {
                return reply_error(respond, field_error("params.parameters", "give the parameters to write",
                                                        "offset, sensitivity and alignment"));
              }
              return a->write_app_parameters(p["device"].get<std::string>(), p, caller_of(client), respond);
            }
            if (!p.contains("sensor"))
              return reply_error(respond, field_error("params.sensor", "name the sensor these parameters are for",
                                                      "lnAccel, wrAccel, gyro or mag"));
            if (auto shape = check_parameter_shape(p["parameters"], "params.parameters"); !shape)
              return reply_error(respond, shape.error());
            auto sensor = sensor_param(p);
            if (!sensor) return reply_error(respond, sensor.error());
            auto range = range_param(p, "params");
            if (!range) return reply_error(respond, range.error());
            auto params = parameters_from_json(p["parameters"]);
            if (!params) return respond.error(params.error());
            ParameterWrite w{*sensor, *range, *params};
            const auto device = p["device"].get<std::string>();
            svc->write_parameters(device, w, caller_of(client), [respond, svc, device](Result<WriteReport> r) {
              if (!r) return reply_error(respond, r.error());
              std::optional<sensors::Chip> chip;
              if (auto s = svc->get(device); s && s->description) chip = s->description->chips.of(r->stored.sensor);
              json result = {{"stored", stored_json(r->stored, chip)}, {"method", r->method}};
              add_storage_report(result, r->stored.sensor, *r, {});
              respond.result(std::move(result));
            });
          },
  });
  table.add(MethodSpec{
      .name = "params.resetDevice",
      .summary = "Resets the device's calibration memory to the firmware defaults and reads it back.",
      .description = {},
      .params = device_params(),
      .result = device_snapshot_schema(),
      .errors = with(io_errors, {"commandNotSupported"}),
      .handler =
          [svc](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            svc->reset_parameters(p["device"].get<std::string>(), caller_of(client), reply_snapshot(respond));
          },
  });
}

}  // namespace shimmercal::api
