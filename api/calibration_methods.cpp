#include "api/calibration_methods.hpp"

#include "api/device_methods.hpp"
#include "api/result_schemas.hpp"

#include <fmt/format.h>

#include <memory>

#include "core/calibration/errors.hpp"
#include "core/calibration/run.hpp"
#include "core/formats/parameter_units.hpp"
#include "core/formats/solution_json.hpp"
#include "core/protocol/device_representation.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;

Schema device_schema() { return device_id_schema(); }
Schema sensor_schema() { return api::sensor_schema("the sensor being calibrated (accel means lnAccel)"); }
Schema step_schema() {
  std::vector<std::string> names(std::begin(calibration::kStepNames), std::end(calibration::kStepNames));
  names.emplace_back(calibration::kAnyFaceStep);
  return Schema::string().one_of(std::move(names)).describe(
      "x+ x- y+ y- z+ z- pose face (accelerometers), stationary rotate-x rotate-y rotate-z multi-pose (gyro), "
      "rotate-xyz pose (mag)");
}
Schema faces_schema() {
  std::vector<std::string> names;
  for (const auto f : calibration::kAllFaces) names.emplace_back(calibration::face_name(f));
  return Schema::array(Schema::string().one_of(std::move(names)))
      .max_items(6)
      .describe("step face: the faces it accepts (absent or empty: any face)");
}

SensorKind sensor_of(const json& p) { return *sensors::parse_sensor_kind(p["sensor"].get<std::string>()); }

void reply(const Responder& respond, Result<json> r) {
  if (r) respond.result(std::move(*r));
  else respond.error(r.error());
}

// Errors every calibration method may return, besides those of its own.
std::vector<std::string> run_errors(std::vector<std::string> more) {
  std::vector<std::string> e = {"deviceNotFound", "deviceBusy", "runNotFound"};
  e.insert(e.end(), more.begin(), more.end());
  return e;
}

const sensors::SensorChip* chip_of(const DeviceSnapshot& s, SensorKind sensor) {
  if (!s.description) return nullptr;
  const auto chip = s.description->chips.of(sensor);
  return chip ? sensors::find_sensor_chip(sensor, *chip) : nullptr;
}

json range_json(const sensors::SensorChip* chip, uint8_t code) {
  json r = {{"code", code}};
  if (const auto* spec = chip ? chip->find_code(code) : nullptr) {
    r["full_scale"] = spec->full_scale;
    r["label"] = chip->range_label(*spec);
  }
  return r;
}

std::optional<RangeRequest> range_request(const json& p) {
  if (p.contains("range")) return RangeRequest{p["range"].get<double>(), std::nullopt};
  if (p.contains("range_code")) return RangeRequest{std::nullopt, p["range_code"].get<int>()};
  return std::nullopt;
}

const protocol::StoredCalibration* stored(const DeviceSnapshot& s, SensorKind sensor, uint8_t code) {
  for (const auto& c : s.calibration)
    if (c.sensor == sensor && c.range_code == code) return &c;
  return nullptr;
}

// The device holds what params.writeToDevice stores for the app parameters (the same chooser),
// so a successful write reads as the same and anything else, per-number rounding included, as
// different.
bool same_on_device(const AppParameters& app, const calibration::CalibrationParameters& device, sensors::Hardware hw) {
  const auto stored = protocol::as_stored_on_device(app.parameters, app.sensor, hw, app.output_unit);
  return stored && *stored == device;  // values the device cannot hold differ
}

// The solution's own predicted errors among the app parameters' quality figures: what a
// write's storage cost is compared with (empty for manual entry and the Shimmer method).
std::vector<calibration::QualityFigure> predicted_figures(const AppParameters& a) {
  std::vector<calibration::QualityFigure> out;
  for (const auto& f : a.quality)
    if (f.name.starts_with("predicted_")) out.push_back(f);
  return out;
}

}  // namespace

std::optional<AppParameterView> app_parameter_view(const DeviceSnapshot& snap, const std::vector<AppParameters>& app,
                                                   SensorKind sensor, uint8_t code) {
  const auto* chip = chip_of(snap, sensor);
  const auto* spec = chip ? chip->find_code(code) : nullptr;
  if (!spec) return std::nullopt;
  AppParameterView v;
  v.on_device = stored(snap, sensor, code);
  for (const auto& a : app)
    if (a.sensor == sensor && a.range_code == code) v.in_app = &a;
  if (v.in_app) {
    v.parameters = v.in_app->parameters;
    v.origin = v.in_app->origin;
    v.output_unit = v.in_app->output_unit;
    // The device holds whole counts and hundredths: the app values are compared with their
    // best representation there (what a write stores), so after a write they are the same.
    v.differs_from_device = !v.on_device || !same_on_device(*v.in_app, v.on_device->parameters, snap.description->hardware);
  } else if (v.on_device) {
    v.parameters = v.on_device->parameters;
    v.origin = "device";
  } else {
    v.parameters = spec->defaults;
    v.origin = "datasheet";
  }
  return v;
}

namespace {

// params.get: one entry per sensor of the device (or the one asked for) at the asked or
// current range.
Result<json> parameters_document(const DeviceSnapshot& snap, const std::vector<AppParameters>& app,
                                 const std::string& source, const json& p) {
  if (source != "app") return device_parameters_document(snap, source, p);
  if (!snap.description) {
    return make_error("notConnected", fmt::format("the hardware of {} is not known yet", snap.record.id),
                      "connect the device once (device.connect)");
  }
  std::optional<SensorKind> only;
  if (p.contains("sensor")) only = sensor_of(p);
  const auto request = range_request(p);
  json entries = json::array();
  for (const SensorKind sensor : {SensorKind::LnAccel, SensorKind::WrAccel, SensorKind::Gyro, SensorKind::Mag}) {
    if (only && *only != sensor) continue;
    const auto* chip = chip_of(snap, sensor);
    if (!chip) {
      if (only) {
        return make_error("sensorNotAvailable",
                          fmt::format("{} has no {}", snap.record.id, sensors::sensor_display_name(sensor)));
      }
      continue;
    }
    uint8_t code = snap.ranges[std::size_t(sensor)].value_or(chip->default_code);
    if (request) {
      auto spec = chip->select_range(request->full_scale, request->code);
      if (!spec) return spec.error();
      code = (*spec)->code;
    }
    if (!chip->find_code(code)) {
      return make_error("invalidRange",
                        fmt::format("{} reports range code {} for the {} ({}), which that chip does not have",
                                    snap.record.id, code, sensors::sensor_display_name(sensor),
                                    sensors::chip_name(chip->chip)),
                        fmt::format("set the range with device.configure; the chip has {}", chip->allowed_ranges()));
    }
    const auto view = *app_parameter_view(snap, app, sensor, code);
    json e = {{"sensor", sensors::sensor_api_name(sensor)},
              {"chip", sensors::chip_name(chip->chip)},
              {"range", range_json(chip, code)},
              {"parameters", formats::parameters_to_json(view.parameters)},
              {"origin", view.origin}};
    const std::string& output_unit = view.output_unit;  // the app's may be a magnetometer's local unit
    if (const AppParameters* in_app = view.in_app) {
      e["output_unit"] = in_app->output_unit;
      e["set_at"] = in_app->set_at;
      if (!in_app->run.empty()) e["run"] = in_app->run;
      if (in_app->history_id) e["history_id"] = *in_app->history_id;
      if (!in_app->method.empty()) e["method"] = in_app->method;
      if (!in_app->solved_at.empty()) e["solved_at"] = in_app->solved_at;
    }
    // The manual's blue display: app and device differ (unknown device values differ).
    e["differs_from_device"] = view.differs_from_device;
    // Stored values shown in the application column carry the device's plausibility check.
    e["warnings"] = !view.in_app && view.on_device ? stored_parameter_warnings(*view.on_device, chip->chip)
                                                    : json::array();
    if (e["parameters"].is_object()) e["units"] = formats::parameter_units_json(sensor, output_unit);
    entries.push_back(std::move(e));
  }
  return json{{"device", snap.record.id}, {"source", source}, {"sensors", std::move(entries)}};
}

// params.writeToDevice: one write after the other (the device takes one command at a time).
struct WriteChain {
  WriteChain(DeviceService& d, std::string dev, Caller c, Responder r)
      : devices(d), device(std::move(dev)), caller(std::move(c)), respond(std::move(r)) {}
  DeviceService& devices;
  std::string device;
  Caller caller;
  Responder respond;
  std::vector<AppParameters> writes;
  json written = json::array();
  json skipped = json::array();

  static void step(const std::shared_ptr<WriteChain>& self, std::size_t i) {
    if (i == self->writes.size()) {
      self->respond.result({{"device", self->device}, {"written", self->written}, {"skipped", self->skipped}});
      return;
    }
    const AppParameters& a = self->writes[i];
    ParameterWrite w{a.sensor, RangeRequest{std::nullopt, a.range_code}, a.parameters, a.output_unit};
    self->devices.write_parameters(self->device, w, self->caller, [self, i](Result<WriteReport> r) {
      if (!r) {
        Error e = r.error();
        if (!self->written.empty()) e.message += fmt::format(" ({} written before the failure)", self->written.size());
        self->respond.error(e);
        return;
      }
      json entry = {{"sensor", sensors::sensor_api_name(r->stored.sensor)},
                    {"range_code", r->stored.range_code},
                    {"method", r->method},
                    {"parameters", formats::parameters_to_json(r->stored.parameters)},
                    {"units", formats::parameter_units_json(r->stored.sensor)}};
      add_storage_report(entry, r->stored.sensor, *r, predicted_figures(self->writes[i]));
      self->written.push_back(std::move(entry));
      step(self, i + 1);
    });
  }
};

}  // namespace


void register_calibration_methods(MethodTable& table, CalibrationService& calibration, BlockingRunner run) {
  const auto device_and_sensor = [] {
    return std::vector<Field>{required_field("device", device_schema()), required_field("sensor", sensor_schema())};
  };
  const auto with = [&](std::vector<Field> more) {
    auto f = device_and_sensor();
    f.insert(f.end(), more.begin(), more.end());
    return Schema::object(std::move(f));
  };

  table.add(MethodSpec{
      .name = "calibration.start",
      .summary = "Starts a calibration run of one sensor of a device, at the sensor's current range.",
      .description =
          "The device must be connected; streaming is started if it is not. The run holds the device for this "
          "client (others get deviceBusy) and is bound to the current range: a range change aborts it "
          "(rangeChanged). Starting again replaces the previous run of that sensor. Progress goes out as `event` "
          "notifications (stepStarted, stepProgress, stepCompleted, stepFailed, solutionReady, runAborted) on the "
          "events topics. Returns the run's status (as calibration.status).",
      .params = Schema::object(device_and_sensor()),
      .result = run_status_schema(),
      .errors = run_errors({"notConnected", "sensorNotAvailable", "unsupportedSensor", "linkFailed"}),
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            calibration.start(p["device"].get<std::string>(), sensor_of(p), caller_of(client),
                              [respond](Result<json> r) { reply(respond, std::move(r)); });
          },
  });
  table.add(MethodSpec{
      .name = "calibration.beginStep",
      .summary = "Begins a step. A static step replies when it ends (bounded by timeout_s); a rotation at once.",
      .description =
          "Static steps (faces, pose, stationary) wait until the device is still, capture their window and reply "
          "{step, completed: true, summary}; a failure is the error of the step (wrongFace naming the face up, "
          "deviceMoved, linkLost, ...). With wait=false the reply comes at once and the outcome arrives as an "
          "event. Rotations (rotate-x|y|z, multi-pose, rotate-xyz) reply {step, completed: false, instruction}; "
          "they end with calibration.endStep or by themselves (stepCompleted event). Step `face` (accelerometers) "
          "captures whichever face is up, or one of `faces`: it waits until the device lies still within 30 deg "
          "of a case axis whose face it accepts, captures it as the named step would and records it under the "
          "face's name, so the reply (and the stepCompleted event) has `step` the face captured (x+ .. z-) and "
          "`requested: \"face\"`; its stepStarted and stepProgress events say step face, with the face up in "
          "live.face_up. A device lying between faces, or on a face not in `faces`, keeps it waiting (the "
          "progress message says so) until the settle timeout of 30 s: deviceMoved, or wrongFace when it lay "
          "still on a face not accepted. A face in `faces` that was captured before is captured again (a repeat "
          "replaces it, as for the named step); for \"any face not captured yet\" give the run's pending_steps.",
      .params = with({
          required_field("step", step_schema()),
          optional_field("faces", faces_schema()),
          optional_field("wait", Schema::boolean().describe("static steps: reply when the step ends"), true),
          optional_field("timeout_s",
                         Schema::number().minimum(1).maximum(3600).describe(
                             "static steps with wait: wall-clock bound, then the step fails with stepTimeout"),
                         120),
      }),
      .result = step_result_schema(),
      .errors = run_errors({"unknownStep", "stepInProgress", "notStreaming", "linkLost", "wrongFace", "deviceMoved",
                            "stepTimeout", "sensorNotStreaming", "rangeChanged", "runAborted"}),
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            StepWait wait{p["wait"].get<bool>(), p["timeout_s"].get<double>()};
            StepRequest request{p["step"].get<std::string>(), {}};
            if (p.contains("faces")) {
              for (const auto& f : p["faces"]) request.faces.push_back(*calibration::parse_face(f.get<std::string>()));
              if (!request.faces.empty() && request.step != calibration::kAnyFaceStep) {
                return respond.error(Error{"invalidParams",
                                           fmt::format("params.faces: only step {} takes faces, not {}",
                                                       calibration::kAnyFaceStep, request.step),
                                           "leave faces out, or begin step face"});
              }
            }
            calibration.begin_step(p["device"].get<std::string>(), sensor_of(p), request, wait, caller_of(client),
                                   [respond](Result<json> r) { reply(respond, std::move(r)); });
          },
  });
  table.add(MethodSpec{
      .name = "calibration.endStep",
      .summary = "Ends the rotation in progress; replies with its summary or the error that failed it.",
      .description = "A turn of less than the full circle fails with insufficientRotation, a magnetometer rotation "
                     "that did not cover the sphere with poorCoverage; the run keeps its completed steps.",
      .params = with({required_field("step", step_schema())}),
      .result = step_result_schema(),
      .errors = run_errors({"stepOutOfOrder", "insufficientRotation", "excessiveRotation", "poorCoverage", "magOverflow",
                            "tooFewPoses", "insufficientData"}),
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            reply(respond, calibration.end_step(p["device"].get<std::string>(), sensor_of(p),
                                                p["step"].get<std::string>(), caller_of(client)));
          },
  });
  table.add(MethodSpec{
      .name = "calibration.status",
      .summary = "The run of (device, sensor): range, steps done and pending, the step in progress, the solution.",
      .description =
          "Anyone may read it; it does not take the device. device_time_s is the device time (s) of the last "
          "sample the run has seen (0 before the first; the device's clock, not the emulator's time_s nor the "
          "host's); motion {still, judged, still_since_s, last_moved_s} is what the stillness detector saw, "
          "between steps too, in the same device time. judged is false until the detector has seen its first "
          "window (about a second of samples): still says nothing before. To capture a face after moving the "
          "device, begin step face with faces [that face]: it waits until the device lies still on it. For other "
          "static steps, a script waits until judged and still are true and last_moved_s is later than "
          "device_time_s was when the motion started; a motion that does not move the device (the face already "
          "up) never changes last_moved_s, so compare the attitude first. solutions: the last "
          "calibration.solve result of each method of this run ({shimmer, best}), as it was replied, so a "
          "client that comes back finds them.",
      .params = Schema::object(device_and_sensor()),
      .result = run_status_schema(),
      .errors = {"deviceNotFound", "runNotFound"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration](const json& p, const std::shared_ptr<ClientSession>&, Responder respond) {
            reply(respond, calibration.status(p["device"].get<std::string>(), sensor_of(p)));
          },
  });
  table.add(MethodSpec{
      .name = "calibration.solve",
      .summary = "Solves the run: parameters (manual units), quality figures and warnings.",
      .description =
          "method: `shimmer` (the manual's procedure) or `best` (best estimate, the default). The parameters "
          "become the application's parameters of that sensor at the run's range (params.get source app); "
          "params.writeToDevice stores them. The run is kept as a recording in the state directory and in the "
          "history (`history_id`; `history_error` when it could not be kept). `drift` compares the solution with "
          "the previous calibration of the same device, sensor and range in the history, as history.get does: "
          "{previous: {history_id, solved_at, method}, offset: {per_axis, norm, unit, exceeds_uncertainty}, "
          "sensitivity_percent: {per_axis, max_abs, exceeds_uncertainty}, alignment_deg: {per_axis, rotation, "
          "exceeds_uncertainty}, exceeds_uncertainty}, null when there is none (`drift_error` when the history "
          "could not be read); docs/formats.md, \"Drift\". Every solution's quality includes what storing it on the device costs: as_stored_error_rms_pct "
          "and as_stored_error_max_pct (the calibrated vector error of the values the device will hold against the "
          "solved ones, over every direction of g, of the local field or of 100 deg/s, in %), "
          "as_stored_norm_error_rms_pct and as_stored_norm_error_max_pct (its |g|, |m| or rate part) and "
          "as_stored_direction_error_rms_deg; the warning storageCostsAccuracy says when that is more than the "
          "solution's own predicted error (without one: more than 0.2 % |g|, 0.3 % of rate, 0.5 % |m|), and "
          "notStorable when the device cannot hold the values at all. The application keeps the full precision.",
      .params = with({optional_field("method", Schema::string().one_of({"shimmer", "best"}), "best")}),
      .result = solve_result_schema(),
      .errors = run_errors({"stepInProgress", "missingFace", "missingTurn", "missingStep", "insufficientData",
                            "degenerateData", "singularMatrix", "saturated", "methodUnavailable"}),
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration, run](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            const auto method = *calibration::parse_method(p["method"].get<std::string>());
            run_and_reply(run, std::move(respond),
                          [&calibration, device = p["device"].get<std::string>(), sensor = sensor_of(p), method,
                           caller = caller_of(client)] { return calibration.solve(device, sensor, method, caller); });
          },
  });
  table.add(MethodSpec{
      .name = "calibration.abort",
      .summary = "Ends the run (the step in progress fails with runAborted); its recording is kept.",
      .description = {},
      .params = Schema::object(device_and_sensor()),
      .result = Schema::object({
          required_field("run", Schema::string()),
          required_field("aborted", Schema::boolean().describe("always true")),
          required_field("completed_steps", Schema::integer().describe("how many steps the run had completed")),
          optional_field("recording", Schema::string().describe("the run recording's path, when a step was captured")),
      }),
      .errors = run_errors({}),
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&calibration](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            reply(respond, calibration.abort(p["device"].get<std::string>(), sensor_of(p), caller_of(client)));
          },
  });
}

void register_parameter_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration) {
  const auto range_fields = [] {
    return std::vector<Field>{
        optional_field("range", Schema::number().exclusive_minimum(0).describe("full scale: 2 (g), 500 (deg/s), 1.3 (Ga)")),
        optional_field("range_code", Schema::integer().minimum(0).maximum(255).describe("or the chip's range code")),
    };
  };
  auto set_fields = std::vector<Field>{
      required_field("device", device_schema()),
      required_field("sensor", sensor_schema()),
      required_field("parameters",
                     Schema::object({
                         required_field("offset", Schema::array(Schema::number()).max_items(3).describe("counts")),
                         required_field("sensitivity",
                                        Schema::array(Schema::number()).max_items(3).describe("counts per unit")),
                         required_field("alignment",
                                        Schema::array(Schema::array(Schema::number()).max_items(3)).max_items(3)
                                            .describe("rows: sensor axes in the case frame")),
                     })),
  };
  for (auto& f : range_fields()) set_fields.push_back(std::move(f));
  table.add(MethodSpec{
      .name = "params.set",
      .summary = "Manual entry of one sensor's parameters at a range (the current one by default) into the app.",
      .description = "The manual's Appendix IV route. Values are validated (finite, non-zero sensitivities, an "
                     "invertible alignment, a range the chip has); nothing is written to the device until "
                     "params.writeToDevice.",
      .params = Schema::object(std::move(set_fields)),
      .result = parameters_document_schema(),
      .errors = {"deviceNotFound", "deviceBusy", "notConnected", "sensorNotAvailable", "invalidRange",
                 "invalidParameters"},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&devices, &calibration](const json& p, const std::shared_ptr<ClientSession>& client, Responder respond) {
            const std::string device = p["device"].get<std::string>();
            auto parameters = formats::parameters_from_json(p["parameters"]);
            if (!parameters) {
              return respond.error(Error{calibration::codes::kInvalidParameters, parameters.error().message,
                                         "give offset [x,y,z], sensitivity [x,y,z] (non-zero) and a 3x3 alignment"});
            }
            auto set = calibration.set_app_parameters(device, sensor_of(p), range_request(p), *parameters,
                                                      caller_of(client));
            if (!set) return respond.error(set.error());
            auto snap = devices.get(device);
            if (!snap) return respond.error(snap.error());
            json q = {{"sensor", p["sensor"]}, {"range_code", set->range_code}};
            reply(respond, parameters_document(*snap, calibration.app_parameters(device), "app", q));
          },
  });
}

namespace {

class CalibrationParameterSource final : public AppParameterSource {
 public:
  CalibrationParameterSource(DeviceService& devices, CalibrationService& calibration)
      : devices_(devices), calibration_(calibration) {}

  Result<json> parameters_document(const DeviceSnapshot& snapshot, const std::string& source,
                                   const json& query) const override {
    return api::parameters_document(snapshot, calibration_.app_parameters(snapshot.record.id), source, query);
  }

  // Every app parameter set at the sensor's current range (every range on firmware with a
  // calibration dump), one write after the other, stopping at the first failure.
  void write_app_parameters(const std::string& device, const json& p, Caller caller,
                            Responder respond) const override {
    auto snap = devices_.get(device);
    if (!snap) return respond.error(snap.error());
    std::vector<SensorKind> wanted;
    if (p.contains("sensors")) {
      for (const auto& s : p["sensors"]) wanted.push_back(*sensors::parse_sensor_kind(s.get<std::string>()));
    } else if (p.contains("sensor")) {
      wanted.push_back(*sensors::parse_sensor_kind(p["sensor"].get<std::string>()));
    } else {
      wanted = {SensorKind::LnAccel, SensorKind::WrAccel, SensorKind::Gyro, SensorKind::Mag};
    }
    auto plan = std::make_shared<WriteChain>(devices_, device, std::move(caller), std::move(respond));
    const auto app = calibration_.app_parameters(device);
    for (const SensorKind sensor : wanted) {
      const auto current = snap->ranges[std::size_t(sensor)];
      bool any = false;
      for (const auto& a : app) {
        if (a.sensor != sensor) continue;
        if (!snap->calibration_per_range && current && a.range_code != *current) {
          plan->skipped.push_back({{"sensor", sensors::sensor_api_name(sensor)},
                                   {"range", range_json(chip_of(*snap, sensor), a.range_code)},
                                   {"reason", "this firmware stores the current range only; select the "
                                              "range (device.configure) and write again"}});
          continue;
        }
        plan->writes.push_back(a);
        any = true;
      }
      if (!any && chip_of(*snap, sensor)) {
        plan->skipped.push_back({{"sensor", sensors::sensor_api_name(sensor)},
                                 {"reason", "no application parameters (calibrate or params.set first)"}});
      }
    }
    WriteChain::step(plan, 0);
  }

 private:
  DeviceService& devices_;
  CalibrationService& calibration_;
};

}  // namespace

std::unique_ptr<AppParameterSource> make_app_parameter_source(DeviceService& devices, CalibrationService& calibration) {
  return std::make_unique<CalibrationParameterSource>(devices, calibration);
}

json app_parameters_json(const AppParameters& a) {
  json j = {{"sensor", sensors::sensor_api_name(a.sensor)},
            {"range_code", a.range_code},
            {"full_scale", a.full_scale},
            {"parameters", formats::parameters_to_json(a.parameters)},
            {"units", formats::parameter_units_json(a.sensor, a.output_unit)},
            {"origin", a.origin},
            {"output_unit", a.output_unit},
            {"set_at", a.set_at}};
  if (!a.run.empty()) j["run"] = a.run;
  if (a.history_id) j["history_id"] = *a.history_id;
  if (!a.method.empty()) j["method"] = a.method;
  if (!a.solved_at.empty()) j["solved_at"] = a.solved_at;
  if (!a.quality.empty()) j["quality"] = formats::figures_to_json(a.quality);
  return j;
}

}  // namespace shimmercal::api
