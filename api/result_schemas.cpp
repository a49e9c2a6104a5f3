#include "api/result_schemas.hpp"

#include <vector>

namespace shimmercal::api {
namespace {

Schema text(std::string description = {}) { return Schema::string().describe(std::move(description)); }
Schema sensor_name() { return Schema::string().one_of({"lnAccel", "wrAccel", "gyro", "mag"}); }
// At most three: the parameter methods refuse shorter arrays in a check of their own.
Schema vec3(std::string what) { return Schema::array(Schema::number()).max_items(3).describe(std::move(what)); }
Schema iso_time(std::string what) { return Schema::string().describe(std::move(what) + ", ISO 8601 UTC"); }

Schema exceeds_schema(const char* what) {
  return Schema::boolean().nullable().describe(
      std::string(what) + " larger than the solution's own standard deviation (1 sd) on some axis; null when an "
      "uncertainty is missing (the Shimmer method estimates none)");
}

Schema counters_schema() {
  std::vector<Field> fields;
  for (const char* name : {"packets", "bytes", "crc_errors", "garbage_bytes", "garbage_runs", "gaps", "lost_packets",
                           "reconnects", "commands", "timeouts", "nacks"}) {
    fields.push_back(required_field(name, Schema::integer().minimum(0)));
  }
  return Schema::object(std::move(fields)).describe("link and protocol counters since the device was added");
}

Schema lease_schema() {
  return Schema::object({
                            required_field("client_id", Schema::integer()),
                            required_field("peer", text("the holder's address")),
                            required_field("since", iso_time("taken at")),
                        })
      .nullable()
      .describe("the client holding the device; null when free");
}

// One entry of a parameters document: the shape every source shares, and the fields only some
// sources have.
Schema parameter_entry_schema() {
  return Schema::object({
      required_field("sensor", sensor_name()),
      required_field("chip", text()),
      required_field("range", range_schema()),
      required_field("parameters", Schema{parameters_schema()}.nullable().describe(
                                       "null when source device did not read this range (origin unknown)")),
      required_field("origin", Schema::string()
                                   .one_of({"stored", "datasheet", "unknown", "device", "shimmer", "best", "manual",
                                            "file"})
                                   .describe("where the values come from: the device's memory (stored), the "
                                             "chip's datasheet, a range not read (unknown); for source app also "
                                             "the device's values (device), a solved run (shimmer, best), manual "
                                             "entry or a parameter file")),
      optional_field("units", parameter_units_schema()),
      optional_field("warnings", warnings_schema("implausibleStoredParameters for stored values")),
      optional_field("note", text("origin unknown: how to read the range")),
      optional_field("block_state", text("source device: the calibration block's state")),
      optional_field("calibrated_at", iso_time("source device: when the device's calibration was written")),
      optional_field("differs_from_device",
                     Schema::boolean().describe("source app: the device does not hold what a write would store")),
      optional_field("output_unit", text("source app: the unit the parameters calibrate to")),
      optional_field("set_at", iso_time("source app: when the application took the values")),
      optional_field("run", text("source app: the calibration run they were solved from")),
      optional_field("history_id", Schema::integer()),
      optional_field("method", text("the method of the solution or file")),
      optional_field("solved_at", iso_time("when they were solved")),
  });
}

Schema live_values_schema() {
  return Schema::object({
      optional_field("face_up", text("the case face up now (x+ .. z-)")),
      optional_field("tilt_deg", Schema::number()),
      optional_field("still_s", Schema::number()),
      optional_field("rotation_deg", vec3("rotation so far about x, y, z")),
      optional_field("turn_deg", Schema::number()),
      optional_field("poses", Schema::integer()),
      optional_field("coverage_pct", Schema::number()),
      optional_field("coverage_bins", Schema::array(Schema::integer()).describe("samples per equal-area region")),
      optional_field("pole_gap_deg", Schema::array(Schema::number()).max_items(6).describe(
                                         "closest approach of the field to each case axis: +x, -x, +y, -y, +z, -z")),
      optional_field("missing_regions", Schema::array(Schema::string())),
      optional_field("fit_error_pct", Schema::number()),
      optional_field("overflow_samples", Schema::integer()),
  }).describe("what the step in progress measures now");
}

// The application's parameters of one sensor and range (calibration.solve `app`).
Schema app_parameters_schema() {
  return Schema::object({
      required_field("sensor", sensor_name()),
      required_field("range_code", Schema::integer()),
      required_field("full_scale", Schema::number()),
      required_field("parameters", parameters_schema()),
      required_field("units", parameter_units_schema()),
      required_field("origin", text("shimmer, best, manual, file")),
      required_field("output_unit", text()),
      required_field("set_at", iso_time("when the application took them")),
      optional_field("run", text()),
      optional_field("history_id", Schema::integer()),
      optional_field("method", text()),
      optional_field("solved_at", iso_time("when they were solved")),
      optional_field("quality", quality_figures_schema()),
  });
}

}  // namespace

Schema error_object_schema(std::string description) {
  return Schema::object({
                            required_field("code", text("a stable camelCase name")),
                            required_field("message", text()),
                            optional_field("hint", text("what to do about it")),
                        })
      .describe(std::move(description));
}

Schema warnings_schema(std::string description) {
  return Schema::array(Schema::object({
                           required_field("code", text()),
                           required_field("message", text()),
                           required_field("hint", text()),
                       }))
      .describe(std::move(description));
}

Schema range_schema() {
  return Schema::object({
      required_field("code", Schema::integer().minimum(0).maximum(255).describe("the chip's range code")),
      optional_field("full_scale", Schema::number().describe("in natural units: g, deg/s or Ga")),
      optional_field("unit", text("g, deg/s or Ga")),
      optional_field("label", text("for people: \"±2 g\"")),
  });
}

Schema parameters_schema() {
  return Schema::object({
      required_field("offset", vec3("counts, per axis")),
      required_field("sensitivity", vec3("counts per m/s^2, deg/s or Ga, per axis")),
      required_field("alignment",
                     Schema::array(vec3("a row")).max_items(3).describe("3x3, row i = sensor axis i in the case frame")),
  });
}

Schema parameter_units_schema() {
  return Schema::object({
      required_field("offset", text()),
      required_field("sensitivity", text()),
      required_field("alignment", text()),
  });
}

Schema quality_figures_schema() {
  return Schema::array(Schema::object({
      required_field("name", text()),
      required_field("value", Schema::number()),
      required_field("unit", text()),
      required_field("description", text()),
  }));
}

Schema as_stored_schema() {
  return Schema::object({
             required_field("error_rms_pct", Schema::number()),
             required_field("error_max_pct", Schema::number()),
             required_field("norm_error_rms_pct", Schema::number()),
             required_field("norm_error_max_pct", Schema::number()),
             required_field("direction_error_rms_deg", Schema::number()),
         })
      .describe("the stored values against the parameters: % of |g|, of the field or of 100 deg/s");
}

Schema solution_schema() {
  return Schema::object({
                            required_field("method", Schema::string().one_of({"shimmer", "best"})),
                            required_field("sensor", sensor_name()),
                            required_field("output_unit", text("m/s^2, deg/s, Ga or local")),
                            required_field("parameters", parameters_schema()),
                            required_field("parameter_units", parameter_units_schema()),
                            required_field("quality", quality_figures_schema()),
                            required_field("warnings", warnings_schema()),
                            optional_field("uncertainty", Schema::object({
                                                              required_field("offset_sd", vec3("counts")),
                                                              required_field("sensitivity_sd", vec3("")),
                                                              required_field("alignment_sd",
                                                                             Schema::array(vec3("a row")).max_items(3)),
                                                          }).describe("1 sd (the best method)")),
                            optional_field("notes", Schema::array(Schema::string())),
                        })
      .describe("docs/formats.md, \"Solutions\"");
}

Schema method_outcome_schema() {
  // A solution's fields, or method and error: one object schema with the solution's fields
  // optional, since a schema here has no alternatives.
  const Schema solution = solution_schema();
  std::vector<Field> fields;
  for (Field f : solution.fields()) {
    f.required = f.name == "method";
    fields.push_back(std::move(f));
  }
  fields.push_back(optional_field("error", error_object_schema("why this method could not solve the run")));
  return Schema::object(std::move(fields)).describe("a solution, or {method, error}");
}

Schema drift_schema() {
  const auto per_axis = [](const char* what) { return vec3(what); };
  return Schema::object({
             required_field("previous", Schema::object({
                                            required_field("history_id", Schema::integer()),
                                            required_field("solved_at", Schema::string()),
                                            required_field("method", Schema::string()),
                                        }).describe("the history entry compared with")),
             required_field("offset",
                            Schema::object({
                                required_field("per_axis", per_axis("(b - b_prev) / K per sensor axis")),
                                required_field("norm", Schema::number()),
                                required_field("unit", Schema::string().describe("m/s^2, deg/s, Ga or local")),
                                required_field("exceeds_uncertainty", exceeds_schema("a change")),
                            })),
             required_field("sensitivity_percent",
                            Schema::object({
                                required_field("per_axis", per_axis("100 (K - K_prev) / K_prev")),
                                required_field("max_abs", Schema::number()),
                                required_field("exceeds_uncertainty", exceeds_schema("a change")),
                            })),
             required_field("alignment_deg",
                            Schema::object({
                                required_field("per_axis", per_axis("angle between the rows of the alignments")),
                                required_field("rotation", Schema::number().describe(
                                                               "angle of the rotation between the alignments made "
                                                               "orthonormal")),
                                required_field("exceeds_uncertainty", exceeds_schema("a row's angle")),
                            })),
             required_field("exceeds_uncertainty",
                            Schema::boolean().nullable().describe("any part exceeds; null when none does and one "
                                                                  "is unknown")),
         })
      .nullable()
      .describe("the change against the previous calibration of the same device, sensor and range "
                "(docs/formats.md, \"Drift\"); null when the history holds none");
}

Schema device_snapshot_schema() {
  return Schema::object({
             required_field("id", text()),
             required_field("uri", text()),
             required_field("name", text("for people")),
             required_field("added_at", iso_time("registered at")),
             required_field("ephemeral", Schema::boolean().describe("not kept in the registry (emulated devices)")),
             required_field("state", Schema::string().one_of(
                                         {"disconnected", "connecting", "connected", "streaming", "reconnecting"})),
             required_field("reason", text("why it is in this state")),
             required_field("last_error", Schema{error_object_schema()}.nullable().describe(
                                              "of the last failed connect, command or link; null when none")),
             required_field("link", text("\"tty /dev/pts/3\" while a link is open")),
             required_field("crc", Schema::string().one_of({"off", "oneByte", "twoByte"})),
             required_field("streaming_wanted", Schema::boolean()),
             required_field("accel_option", Schema::string().one_of({"lowNoise", "wideRange"})),
             required_field("calibration_per_range", Schema::boolean().describe(
                                                         "the calibration of every range was read (calibration "
                                                         "dump), not only the current range's slot")),
             required_field("lease", lease_schema()),
             required_field("counters", counters_schema()),
             optional_field("status_byte", Schema::integer()),
             optional_field("battery_volts", Schema::number()),
             // Known once the device has been connected:
             optional_field("hardware", text()),
             optional_field("firmware", text()),
             optional_field("daughter_card", Schema::object({
                                                 required_field("board_id", Schema::integer()),
                                                 required_field("revision", Schema::integer()),
                                                 required_field("special_revision", Schema::integer()),
                                             })),
             optional_field("chips", Schema::map(Schema::string()).describe("chip per sensor")),
             optional_field("ranges", Schema::map(range_schema()).describe("current range per sensor")),
             optional_field("range_options", Schema::map(Schema::array(range_schema()))
                                                 .describe("per sensor, every range its chip has")),
             optional_field("capabilities", Schema::object({
                                                required_field("crc", Schema::boolean()),
                                                required_field("three_byte_timestamp", Schema::boolean()),
                                                required_field("calib_dump", Schema::boolean()),
                                                required_field("nack_while_streaming", Schema::boolean()),
                                                required_field("reset_calibration", Schema::boolean()),
                                            }).describe("of the firmware")),
             optional_field("calibration", Schema::array(stored_calibration_schema())
                                               .describe("what was read from the device's calibration memory")),
             optional_field("rate_hz", Schema::number()),
             optional_field("enabled_sensors", Schema::array(sensor_name())),
         })
      .describe("identity, configuration, ranges, chips, firmware, stored parameters with their source, counters, "
                "lease; the fields after counters once the device has been connected");
}

Schema stored_calibration_schema() {
  return Schema::object({
      required_field("sensor", sensor_name()),
      required_field("range", range_schema()),
      required_field("parameters", parameters_schema()),
      required_field("units", parameter_units_schema()),
      required_field("source", Schema::string().one_of({"stored", "datasheetDefault"}).describe(
                                   "stored: the device's own values; datasheetDefault: the firmware's fallback")),
      required_field("block_state", Schema::string().one_of({"valid", "blankFF", "blankZero", "sentinelMinusOne",
                                                             "invalid", "missing", "unknown"})),
      optional_field("calibrated_at", iso_time("when the device's calibration of the range was written")),
  });
}

Schema parameters_document_schema() {
  return Schema::object({
      required_field("device", text()),
      required_field("source", Schema::string().one_of({"app", "device", "defaults"}).describe("as asked")),
      required_field("sensors", Schema::array(parameter_entry_schema())
                                    .describe("one entry per sensor, or the one asked for")),
  });
}

Schema step_summary_schema() {
  return Schema::object({
      required_field("step", text("the step captured (a face for step face)")),
      required_field("t_begin_s", Schema::number().describe("device time")),
      required_field("t_end_s", Schema::number().describe("device time")),
      required_field("samples", Schema::integer()),
      required_field("message", text()),
      required_field("figures", quality_figures_schema()),
      required_field("warnings", warnings_schema()),
      optional_field("requested", text("the step asked for (face) when another was recorded")),
  });
}

Schema run_status_schema() {
  const auto step_names = [](std::string what) { return Schema::array(Schema::string()).describe(std::move(what)); };
  return Schema::object({
      required_field("run", text("the run's id")),
      required_field("device", text()),
      required_field("sensor", sensor_name()),
      required_field("range", Schema::object({required_field("code", Schema::integer()),
                                              required_field("label", text())})
                                  .describe("the range the run calibrates")),
      required_field("started_at", iso_time("started at")),
      required_field("link", text()),
      required_field("steps", step_names("every step of the procedure")),
      required_field("required_steps", step_names("those a solve needs")),
      required_field("pending_steps", step_names("required steps not done yet")),
      required_field("completed_steps", Schema::array(step_summary_schema())),
      required_field("device_time_s", Schema::number().describe("device time of the last sample seen (0 before)")),
      required_field("motion", Schema::object({
                                   required_field("still", Schema::boolean()),
                                   required_field("judged", Schema::boolean()),
                                   optional_field("still_since_s", Schema::number()),
                                   optional_field("last_moved_s", Schema::number()),
                               })),
      required_field("dropped_samples", Schema::integer()),
      optional_field("active_step", Schema::object({
                                        required_field("step", text()),
                                        required_field("instruction", text()),
                                        optional_field("fraction", Schema::number()),
                                        optional_field("message", text()),
                                        optional_field("live", live_values_schema()),
                                    }).describe("the step in progress; absent between steps")),
      optional_field("solution", solution_schema()),
      optional_field("solutions", Schema::map(solve_result_schema())
                                      .describe("the last calibration.solve result of each method (shimmer, best)")),
      optional_field("history_id", Schema::integer()),
      optional_field("recording", text("the run recording's path")),
      optional_field("aborted", error_object_schema("why the run ended")),
  });
}

Schema step_result_schema() {
  return Schema::object({
      required_field("step", text("the step (for step face, the face captured)")),
      required_field("completed", Schema::boolean().describe("false when the step goes on (rotations, wait false)")),
      optional_field("summary", step_summary_schema()),
      optional_field("requested", text("face, when step face captured a face")),
      optional_field("kind", Schema::string().one_of({"static", "rotation"}).describe("a step still going on")),
      optional_field("instruction", text("a step still going on: what to do")),
  });
}

Schema solve_result_schema() {
  return Schema::object({
      required_field("run", text()),
      required_field("device", text()),
      required_field("sensor", sensor_name()),
      required_field("method", Schema::string().one_of({"shimmer", "best"})),
      required_field("range_code", Schema::integer()),
      required_field("solution", solution_schema()),
      required_field("drift", drift_schema()),
      required_field("app", app_parameters_schema().describe("the application's parameters it became")),
      optional_field("drift_error", error_object_schema("the previous calibration could not be looked up")),
      optional_field("recording", text("the run recording's path")),
      optional_field("history_id", Schema::integer()),
      optional_field("history_error", error_object_schema("the run could not be kept in the history")),
  });
}

}  // namespace shimmercal::api
