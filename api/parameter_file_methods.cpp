#include "api/parameter_file_methods.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <ctime>

#include "api/calibration_methods.hpp"
#include "api/device_methods.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/protocol/device_uri.hpp"
#include "core/sensors/sensor_names.hpp"

namespace shimmercal::api {

using nlohmann::json;

namespace {

const sensors::SensorChip* chip_of(const DeviceSnapshot& s, SensorKind sensor) {
  if (!s.description) return nullptr;
  const auto chip = s.description->chips.of(sensor);
  return chip ? sensors::find_sensor_chip(sensor, *chip) : nullptr;
}

// {code, full_scale, unit} of a range of the device's chip.
json range_json(const sensors::SensorChip& chip, uint8_t code) {
  json r = {{"code", code}};
  if (const auto* spec = chip.find_code(code)) {
    r["full_scale"] = spec->full_scale;
    r["unit"] = chip.full_scale_unit;
  }
  return r;
}

uint8_t current_range(const DeviceSnapshot& s, const sensors::SensorChip& chip, SensorKind sensor) {
  return s.ranges[std::size_t(sensor)].value_or(chip.default_code);
}

Error not_connected_yet(const DeviceSnapshot& s) {
  return make_error("notConnected",
                    fmt::format("device {} has not been connected yet, so its hardware and chips are unknown",
                                s.record.id),
                    "connect it first (device.connect); its identity is kept afterwards");
}

Error no_parameter_folder() {
  return make_error("parameterFolderUnavailable", "this daemon has no parameters folder",
                    "start shimmercald with --state-dir, or send the file's text instead of a path");
}


// The sensors a request selects: those named (each one the device must have) or every
// sensor the device has that is calibrated here.
Result<std::vector<SensorKind>> selected_sensors(const DeviceSnapshot& s, const json& p) {
  std::vector<SensorKind> out;
  if (p.contains("sensors") && !p["sensors"].empty()) {
    for (const auto& name : p["sensors"]) {
      const auto sensor = *sensors::parse_sensor_kind(name.get<std::string>());
      if (!chip_of(s, sensor)) {
        return make_error("sensorNotAvailable",
                          fmt::format("device {} has no {}", s.record.id, sensors::sensor_display_name(sensor)),
                          "device.get lists its sensors under chips");
      }
      if (std::find(out.begin(), out.end(), sensor) == out.end()) out.push_back(sensor);
    }
    return out;
  }
  for (const SensorKind sensor : sensors::kAllSensorKinds)
    if (chip_of(s, sensor)) out.push_back(sensor);
  return out;
}

formats::ParameterFileDevice file_device(const DeviceSnapshot& s) {
  formats::ParameterFileDevice d;
  d.name = s.record.name;
  d.uri = s.record.uri;
  if (auto uri = protocol::parse_device_uri(s.record.uri); uri && uri->scheme == protocol::UriScheme::Bluetooth)
    d.address = uri->bt_address.to_string();
  else if (auto id = protocol::parse_bt_address(s.record.id))
    d.address = id->to_string();
  d.hardware = s.description->hardware;
  d.firmware = s.description->firmware_label();
  d.chips = s.description->chips;
  return d;
}

// A set as the device holds it (its stored values, or the firmware's datasheet fallback).
formats::ParameterSet set_from_device(const protocol::StoredCalibration& c, const sensors::SensorChip& chip) {
  formats::ParameterSet set;
  set.sensor = c.sensor;
  set.range_code = c.range_code;
  set.full_scale = chip.find_code(c.range_code)->full_scale;
  set.parameters = c.parameters;
  set.output_unit = std::string(sensors::unit_symbol(chip.unit));
  if (c.source != protocol::ParameterSource::Stored) set.provenance.method = "datasheet";
  set.provenance.solved_at = stored_calibrated_at(c);
  return set;
}

struct ExportedSet {
  formats::ParameterSet set;
  std::string origin;
};

// source "app": the application column (app_parameter_view, as params.get shows it) at the
// current range, and with ranges "all" every range the application holds parameters for.
std::vector<ExportedSet> app_sets(const DeviceSnapshot& s, const std::vector<AppParameters>& app,
                                  const std::vector<SensorKind>& selected, bool all_ranges) {
  std::vector<ExportedSet> out;
  for (const SensorKind sensor : selected) {
    const auto* chip = chip_of(s, sensor);
    std::vector<uint8_t> codes = {current_range(s, *chip, sensor)};
    if (all_ranges) {
      for (const auto& a : app)
        if (a.sensor == sensor && std::find(codes.begin(), codes.end(), a.range_code) == codes.end())
          codes.push_back(a.range_code);
    }
    std::erase_if(codes, [&](uint8_t c) { return !chip->find_code(c); });
    std::sort(codes.begin(), codes.end(),
              [&](uint8_t a, uint8_t b) { return chip->find_code(a)->full_scale < chip->find_code(b)->full_scale; });
    for (const uint8_t code : codes) {
      const auto view = app_parameter_view(s, app, sensor, code);
      if (!view) continue;
      ExportedSet e;
      if (const AppParameters* a = view->in_app) {
        e.set.sensor = sensor;
        e.set.range_code = code;
        e.set.full_scale = chip->find_code(code)->full_scale;
        e.set.parameters = a->parameters;
        e.set.output_unit = a->output_unit;
        e.set.provenance.method = a->method.empty() ? a->origin : a->method;
        e.set.provenance.solved_at = a->solved_at;
        e.set.provenance.history_id = a->history_id;
        e.set.provenance.quality = a->quality;
      } else if (view->on_device) {
        e.set = set_from_device(*view->on_device, *chip);
      } else {
        e.set.sensor = sensor;
        e.set.range_code = code;
        e.set.full_scale = chip->find_code(code)->full_scale;
        e.set.parameters = view->parameters;
        e.set.output_unit = std::string(sensors::unit_symbol(chip->unit));
        e.set.provenance.method = "datasheet";
      }
      e.origin = view->origin;
      out.push_back(std::move(e));
    }
  }
  return out;
}

// source "device": every range the device's calibration was read for (the current one only
// on firmware without the calibration dump).
std::vector<ExportedSet> device_sets(const DeviceSnapshot& s, const std::vector<SensorKind>& selected) {
  std::vector<ExportedSet> out;
  for (const SensorKind sensor : selected) {
    const auto* chip = chip_of(s, sensor);
    std::vector<const protocol::StoredCalibration*> stored;
    for (const auto& c : s.calibration)
      if (c.sensor == sensor && chip->find_code(c.range_code)) stored.push_back(&c);
    std::sort(stored.begin(), stored.end(), [&](const auto* a, const auto* b) {
      return chip->find_code(a->range_code)->full_scale < chip->find_code(b->range_code)->full_scale;
    });
    for (const auto* c : stored) {
      out.push_back({set_from_device(*c, *chip), c->source == protocol::ParameterSource::Stored ? "stored" : "datasheet"});
    }
  }
  return out;
}

json warning_json(const calibration::Warning& w) {
  json j = {{"code", w.code}, {"message", w.message}};
  if (const auto at = parameter_file_location(w.message); at.line) j["line"] = at.line;
  return j;
}

json chips_json(const sensors::ChipSet& chips) {
  json j = json::object();
  for (const SensorKind s : sensors::kAllSensorKinds)
    if (const auto c = chips.of(s)) j[std::string(sensors::sensor_api_name(s))] = sensors::chip_name(*c);
  return j;
}

// invalidParameterFile with {line, section, key} in data; hardwareMismatch with both sides.
RpcError file_rpc_error(const Error& e, const formats::ParameterFile* file, const DeviceSnapshot& s) {
  RpcError r = to_rpc_error(e);
  const auto at = parameter_file_location(e.message);
  if (at.line) r.details["line"] = at.line;
  if (!at.section.empty()) r.details["section"] = at.section;
  if (!at.key.empty()) r.details["key"] = at.key;
  if (e.code == formats::kHardwareMismatch && file) {
    r.details["file"] = {{"hardware", sensors::hardware_name(file->device.hardware)},
                         {"chips", chips_json(file->device.chips)}};
    r.details["device"] = {{"hardware", sensors::hardware_name(s.description->hardware)},
                           {"chips", chips_json(s.description->chips)}};
    r.hint = "check that the file belongs to this device; pass override_hardware: true to load it anyway";
  }
  return r;
}

Schema sensors_schema() {
  return Schema::array(sensor_schema("lnAccel, wrAccel, gyro, mag; accel means lnAccel"))
      .max_items(4)
      .describe("the sensors to export or load (absent or empty: every sensor)");
}
Schema path_schema(std::string what) {
  return Schema::string().min_length(1).max_length(1024).describe(std::move(what));
}
Schema file_range_schema() {
  return Schema::object({required_field("code", Schema::integer().describe("the chip's range code")),
                         required_field("full_scale", Schema::number().describe("natural units")),
                         required_field("unit", Schema::string().describe("g, deg/s or Ga"))});
}

void export_ini(DeviceService& devices, CalibrationService& calibration, ParameterFolder* folder, const json& p,
                const Responder& respond) {
  auto snap = devices.get(p["device"].get<std::string>());
  if (!snap) return respond.error(snap.error());
  if (!snap->description) return respond.error(not_connected_yet(*snap));
  auto selected = selected_sensors(*snap, p);
  if (!selected) return respond.error(selected.error());
  const bool from_device = p["source"] == "device";
  const auto app = calibration.app_parameters(snap->record.id);
  const auto sets = from_device ? device_sets(*snap, *selected) : app_sets(*snap, app, *selected, p["ranges"] == "all");
  if (sets.empty()) {
    return respond.error(make_error("parameterSourceUnavailable",
                                    fmt::format("no calibration of the selected sensors was read from device {}",
                                                snap->record.id),
                                    "read it with params.readFromDevice, or export source \"app\""));
  }
  formats::ParameterFile file;
  file.device = file_device(*snap);
  json sets_json = json::array();
  for (const auto& e : sets) {
    file.sets.push_back(e.set);
    sets_json.push_back({{"sensor", sensors::sensor_api_name(e.set.sensor)},
                         {"range", range_json(*chip_of(*snap, e.set.sensor), e.set.range_code)},
                         {"origin", e.origin}});
  }
  const std::optional<SensorKind> only = selected->size() == 1 ? std::optional(selected->front()) : std::nullopt;
  json result = {{"text", formats::write_parameter_file(file)},
                 {"filename", suggested_parameter_file_name(
                                  snap->record.name.empty() ? snap->record.id : snap->record.name, only,
                                  std::chrono::system_clock::now())},
                 {"sets", std::move(sets_json)}};
  if (p.contains("path")) {
    if (!folder) return respond.error(no_parameter_folder());
    auto written = folder->write(p["path"].get<std::string>(), result["text"].get<std::string>());
    if (!written) return reply_error(respond, written.error());
    result["path"] = *written;
  }
  respond.result(std::move(result));
}

void import_ini(DeviceService& devices, CalibrationService& calibration, ParameterFolder* folder, const json& p,
                const Caller& caller, const Responder& respond) {
  if (p.contains("text") == p.contains("path")) {
    return reply_error(respond, make_error("invalidParams",
                                           "params.text: give the file's text or a path in the parameters folder, "
                                           "exactly one of them"));
  }
  const std::string device = p["device"].get<std::string>();
  auto snap = devices.get(device);
  if (!snap) return respond.error(snap.error());
  if (!snap->description) return respond.error(not_connected_yet(*snap));
  std::string text;
  if (p.contains("text")) {
    text = p["text"].get<std::string>();
  } else {
    if (!folder) return respond.error(no_parameter_folder());
    auto read = folder->read(p["path"].get<std::string>());
    if (!read) return reply_error(respond, read.error());
    text = std::move(*read);
  }
  auto parsed = formats::read_parameter_file(text);
  if (!parsed) return respond.error(file_rpc_error(parsed.error(), nullptr, *snap));
  formats::ParameterImportOptions options;
  options.override_hardware = p["override_hardware"].get<bool>();
  if (p.contains("sensors"))
    for (const auto& s : p["sensors"]) options.sensors.push_back(*sensors::parse_sensor_kind(s.get<std::string>()));
  auto checked = formats::check_parameter_file(parsed->file, {snap->description->hardware, snap->description->chips},
                                               options);
  if (!checked) return respond.error(file_rpc_error(checked.error(), &parsed->file, *snap));

  std::vector<AppParameters> sets;
  for (const auto& set : checked->sets) {
    AppParameters a;
    a.sensor = set.sensor;
    a.range_code = set.range_code;
    a.full_scale = set.full_scale;
    a.parameters = set.parameters;
    a.output_unit = set.output_unit;
    a.method = set.provenance.method;
    a.solved_at = set.provenance.solved_at;
    a.history_id = set.provenance.history_id;
    a.quality = set.provenance.quality;
    sets.push_back(std::move(a));
  }
  auto loaded = calibration.import_app_parameters(device, std::move(sets), caller);
  if (!loaded) return respond.error(loaded.error());

  const auto app = calibration.app_parameters(device);
  json loaded_json = json::array();
  for (const auto& a : *loaded) {
    const auto* chip = chip_of(*snap, a.sensor);
    const auto view = app_parameter_view(*snap, app, a.sensor, a.range_code);
    loaded_json.push_back({{"sensor", sensors::sensor_api_name(a.sensor)},
                           {"range", range_json(*chip, a.range_code)},
                           {"active", a.range_code == current_range(*snap, *chip, a.sensor)},
                           {"differs_from_device", view ? view->differs_from_device : true}});
  }
  json warnings = json::array();
  for (const auto& w : parsed->warnings) warnings.push_back(warning_json(w));
  for (const auto& w : checked->warnings) warnings.push_back(warning_json(w));
  const auto& d = parsed->file.device;
  respond.result({{"loaded", std::move(loaded_json)},
                  {"warnings", std::move(warnings)},
                  {"file", {{"hardware", sensors::hardware_name(d.hardware)}, {"name", d.name}, {"firmware", d.firmware}}}});
}

}  // namespace

std::string suggested_parameter_file_name(std::string_view device_name, std::optional<SensorKind> only_sensor,
                                          std::chrono::system_clock::time_point now) {
  std::string name;
  for (const char c : device_name) {
    const bool safe = std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.';
    if (safe) name += c;
    else if (!name.empty() && name.back() != '_') name += '_';  // one '_' for a run of others
  }
  while (!name.empty() && (name.front() == '.' || name.front() == '_')) name.erase(0, 1);  // never hidden
  while (!name.empty() && name.back() == '_') name.pop_back();
  if (name.empty()) name = "shimmer";
  if (only_sensor) name += "_" + std::string(sensors::sensor_api_name(*only_sensor));
  const std::time_t t = std::chrono::system_clock::to_time_t(now);
  std::tm tm{};
  gmtime_r(&t, &tm);
  return fmt::format("{}_{:04}-{:02}-{:02}.ini", name, tm.tm_year + 1900, tm.tm_mon + 1, tm.tm_mday);
}

ParameterFileLocation parameter_file_location(std::string_view message) {
  ParameterFileLocation at;
  if (!message.starts_with("line ")) return at;
  message.remove_prefix(5);
  const auto [end, ec] = std::from_chars(message.data(), message.data() + message.size(), at.line);
  if (ec != std::errc() || !std::string_view(end, message.data() + message.size()).starts_with(": ")) return {};
  message.remove_prefix(std::size_t(end - message.data()) + 2);
  if (!message.starts_with('[')) return at;
  const auto close = message.find(']');
  if (close == std::string_view::npos) return at;
  at.section = std::string(message.substr(1, close - 1));
  message.remove_prefix(close + 1);
  // "[section] key: what" (a key has no blanks), or "[section]: what".
  if (message.starts_with(' ')) {
    const auto colon = message.find(':');
    const auto key = message.substr(1, colon == std::string_view::npos ? 0 : colon - 1);
    if (!key.empty() && key.find(' ') == std::string_view::npos) at.key = std::string(key);
  }
  return at;
}

void register_parameter_file_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration,
                                     ParameterFolder* folder, BlockingRunner run) {
  const auto on_worker = [run](std::function<void()> job) {
    if (run) run(std::move(job));
    else job();
  };
  table.add(MethodSpec{
      .name = "params.exportIni",
      .summary = "A device's calibration parameters as a parameter file (.ini text), optionally also saved in the "
                 "state directory's parameters/ folder.",
      .description =
          "The manual's save (§7.7). source app (default): what the application holds per sensor and range (a "
          "solved run, manual entry, an imported file), and for a sensor's current range without app parameters "
          "the device's stored values, as params.get source app shows them; ranges current (default) gives each "
          "selected sensor's current range, all also every other range the application holds parameters for. "
          "source device: the device's stored calibration, every range read (the current one only on firmware "
          "without the calibration dump). sets says what went into the file, each with its origin (shimmer, "
          "best, manual, file, device, datasheet; stored for source device). The [device] section names the "
          "device, its hardware, firmware and chips; provenance keys (method, solved_at, history_id, quality) are "
          "written when known. filename is a suggestion: device name (or id), the sensor when only one is "
          "exported, the UTC date. With path the text is also written atomically to parameters/<path> in the "
          "state directory (folders created); a path that resolves outside that folder (absolute, a .. or . "
          "component, a symbolic link anywhere, a name not ending .ini or starting with a dot, control "
          "characters) is refused with invalidParams naming params.path.",
      .params = Schema::object({
          required_field("device", device_id_schema()),
          optional_field("sensors", sensors_schema()),
          optional_field("ranges", Schema::string().one_of({"current", "all"}).describe(
                                       "current: each sensor's current range; all: also every range the "
                                       "application holds parameters for (source app)"),
                         "current"),
          optional_field("source", Schema::string().one_of({"app", "device"}).describe(
                                       "app: the application's parameters (falling back to the device's); "
                                       "device: the device's stored calibration"),
                         "app"),
          optional_field("path", path_schema("also write the file to parameters/<path> in the state directory "
                                             "(relative, ending .ini)")),
      }),
      .result = Schema::object({
          required_field("text", Schema::string().describe("the whole parameter file (docs/formats.md)")),
          required_field("filename", Schema::string().describe("a suggested file name")),
          required_field("sets", Schema::array(Schema::object({
                                                   required_field("sensor", Schema::string()),
                                                   required_field("range", file_range_schema()),
                                                   required_field("origin", Schema::string()),
                                               }))
                                     .describe("what the file holds, in file order")),
          optional_field("path", Schema::string().describe("where it was written, relative to parameters/")),
      }),
      .errors = {"deviceNotFound", "notConnected", "sensorNotAvailable", "parameterSourceUnavailable",
                 "parameterFolderUnavailable"},
      .handler =
          [&devices, &calibration, folder, on_worker](const json& p, const std::shared_ptr<ClientSession>&,
                                                      Responder respond) {
            // A path means a write with fsyncs: never on an I/O thread.
            if (!p.contains("path")) return export_ini(devices, calibration, folder, p, respond);
            on_worker([&devices, &calibration, folder, p, respond] { export_ini(devices, calibration, folder, p, respond); });
          },
  });
  table.add(MethodSpec{
      .name = "params.importIni",
      .summary = "Loads a parameter file (text or a file of parameters/) into the application's parameters; never "
                 "writes the device.",
      .description =
          "The manual's load (§7.7). Exactly one of text and path (a file of the state directory's parameters/ "
          "folder, the rules of params.exportIni). The file is read and checked as a whole before anything "
          "changes: its syntax, finite numbers, non-zero sensitivities, invertible alignments, every section a "
          "sensor and range the device's chips have, and the file's hardware and chips the device's. The first "
          "problem is invalidParameterFile (data.line, data.section, data.key when known) or hardwareMismatch "
          "(data.file and data.device: hardware and chips; override_hardware: true loads it anyway, with a "
          "hardwareOverridden warning); a file with any error changes nothing. Then every set of the selected "
          "sensors (all by default) becomes the application's parameters of its (sensor, range) in one step, "
          "origin file, keeping the file's provenance (method, solved_at, history_id, quality): loaded lists "
          "them, active for the set of the sensor's current range (the others apply when the range changes), "
          "differs_from_device compared at the device's resolution. Unknown keys and sections are warnings "
          "({code, message, line}). Write the sets to the device with params.writeToDevice. Needs a device "
          "connected once (hardware and chips known). Takes the device's lease like params.set (kept only when "
          "the import succeeds).",
      .params = Schema::object({
          required_field("device", device_id_schema()),
          optional_field("text", Schema::string().max_length(1 << 20).describe("the whole parameter file")),
          optional_field("path", path_schema("a file in parameters/ of the state directory (relative, ending .ini)")),
          optional_field("sensors", sensors_schema()),
          optional_field("override_hardware",
                         Schema::boolean().describe("load a file of other hardware or chips (a warning says so)"),
                         false),
      }),
      .result = Schema::object({
          required_field("loaded", Schema::array(Schema::object({
                                                     required_field("sensor", Schema::string()),
                                                     required_field("range", file_range_schema()),
                                                     required_field("active", Schema::boolean().describe(
                                                                                  "the sensor's current range")),
                                                     required_field("differs_from_device", Schema::boolean()),
                                                 }))),
          required_field("warnings", Schema::array(Schema::object({
                                                       required_field("code", Schema::string()),
                                                       required_field("message", Schema::string()),
                                                       optional_field("line", Schema::integer()),
                                                   }))),
          required_field("file", Schema::object({required_field("hardware", Schema::string()),
                                                 required_field("name", Schema::string()),
                                                 required_field("firmware", Schema::string())})
                                     .describe("the file's [device] section")),
      }),
      .errors = {"deviceNotFound", "deviceBusy", "notConnected", "sensorNotAvailable", "invalidRange",
                 "invalidParameters", "invalidParameterFile", "hardwareMismatch", "parameterFolderUnavailable"},
      .handler =
          [&devices, &calibration, folder, on_worker](const json& p, const std::shared_ptr<ClientSession>& client,
                                                      Responder respond) {
            // Reading a file, and the import's durable write of the app parameters.
            on_worker([&devices, &calibration, folder, p, caller = caller_of(client), respond] {
              import_ini(devices, calibration, folder, p, caller, respond);
            });
          },
  });
}

}  // namespace shimmercal::api
