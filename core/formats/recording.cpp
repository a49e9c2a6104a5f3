#include "core/formats/recording.hpp"

#include <cmath>
#include <fmt/format.h>
#include <istream>
#include <iterator>
#include <limits>
#include <nlohmann/json.hpp>
#include <ostream>
#include <sstream>

namespace shimmercal::formats {
namespace {

using calibration::CalibrationRun;
using calibration::DeviceInfo;
using calibration::SensorSeries;
using calibration::StepCapture;
using nlohmann::json;
using sensors::SensorKind;

// ---------------------------------------------------------------------------- writing

// Written with insertion order kept, so every line reads in the documented field order.
using ojson = nlohmann::ordered_json;

ojson device_json(const DeviceInfo& d) {
  ojson chips = ojson::object(), ranges = ojson::object();
  for (SensorKind s : sensors::kAllSensorKinds) {
    const std::string key(sensors::sensor_api_name(s));
    if (auto c = d.chips.of(s)) chips[key] = std::string(sensors::chip_name(*c));
    if (auto r = d.range_of(s)) ranges[key] = int(*r);
  }
  return ojson{{"id", d.id},         {"hardware", std::string(sensors::hardware_name(d.hardware))},
               {"firmware", d.firmware}, {"chips", chips},
               {"ranges", ranges},   {"rate_hz", d.rate_hz}};
}

// ---------------------------------------------------------------------------- reading

// One error per malformed thing, naming the line and the field.
Error bad(std::size_t line, std::string what) {
  return make_error(kInvalidRecording, fmt::format("line {}: {}", line, what),
                    "the recording is damaged or was not written by shimmercal; record the run again or fix the "
                    "named line");
}

Result<void> only_fields(const json& obj, std::size_t line, std::initializer_list<std::string_view> allowed,
                         std::string_view where) {
  for (auto it = obj.begin(); it != obj.end(); ++it) {
    bool ok = false;
    for (auto a : allowed) ok = ok || it.key() == a;
    if (!ok) return bad(line, fmt::format("unknown field \"{}\" in {}", it.key(), where));
  }
  return {};
}

Result<std::string> string_field(const json& obj, std::size_t line, const char* key, bool required = true) {
  const auto it = obj.find(key);
  if (it == obj.end()) {
    if (required) return bad(line, fmt::format("field \"{}\" is missing", key));
    return std::string();
  }
  if (!it->is_string()) return bad(line, fmt::format("field \"{}\" must be a string", key));
  return it->get<std::string>();
}

std::optional<int64_t> as_integer(const json& v) {
  if (v.is_number_unsigned()) {
    const auto u = v.get<uint64_t>();
    if (u > uint64_t(std::numeric_limits<int64_t>::max())) return std::nullopt;
    return int64_t(u);
  }
  if (v.is_number_integer()) return v.get<int64_t>();
  return std::nullopt;
}

Result<SensorKind> sensor_field(const json& obj, std::size_t line) {
  auto name = string_field(obj, line, "sensor");
  if (!name) return name.error();
  const auto s = sensors::parse_sensor_kind(*name);
  if (!s) return bad(line, fmt::format("field \"sensor\": unknown sensor \"{}\" (lnAccel, wrAccel, gyro, mag)", *name));
  return *s;
}

Result<DeviceInfo> parse_device(const json& d, std::size_t line) {
  if (!d.is_object()) return bad(line, "field \"device\" must be an object");
  if (auto r = only_fields(d, line, {"id", "hardware", "firmware", "chips", "ranges", "rate_hz"}, "\"device\""); !r)
    return r.error();
  DeviceInfo info;
  auto id = string_field(d, line, "id");
  if (!id) return id.error();
  info.id = *id;
  auto hw = string_field(d, line, "hardware");
  if (!hw) return hw.error();
  const auto hardware = sensors::parse_hardware(*hw);
  if (!hardware) return bad(line, fmt::format("field \"device.hardware\": unknown hardware \"{}\"", *hw));
  info.hardware = *hardware;
  auto fw = string_field(d, line, "firmware", false);
  if (!fw) return fw.error();
  info.firmware = *fw;

  if (const auto it = d.find("chips"); it != d.end()) {
    if (!it->is_object()) return bad(line, "field \"device.chips\" must be an object");
    for (auto c = it->begin(); c != it->end(); ++c) {
      const auto s = sensors::parse_sensor_kind(c.key());
      if (!s) return bad(line, fmt::format("field \"device.chips\": unknown sensor \"{}\"", c.key()));
      const auto chip = c->is_string() ? sensors::parse_chip(c->get<std::string>()) : std::nullopt;
      if (!chip) return bad(line, fmt::format("field \"device.chips.{}\": unknown chip {}", c.key(), c->dump()));
      switch (*s) {
        case SensorKind::LnAccel: info.chips.ln_accel = chip; break;
        case SensorKind::WrAccel: info.chips.wr_accel = chip; break;
        case SensorKind::Gyro: info.chips.gyro = chip; break;
        case SensorKind::Mag: info.chips.mag = chip; break;
      }
    }
  }
  if (const auto it = d.find("ranges"); it != d.end()) {
    if (!it->is_object()) return bad(line, "field \"device.ranges\" must be an object");
    for (auto r = it->begin(); r != it->end(); ++r) {
      const auto s = sensors::parse_sensor_kind(r.key());
      if (!s) return bad(line, fmt::format("field \"device.ranges\": unknown sensor \"{}\"", r.key()));
      const auto code = as_integer(*r);
      if (!code || *code < 0 || *code > 255)
        return bad(line, fmt::format("field \"device.ranges.{}\" must be a range code 0..255, not {}", r.key(), r->dump()));
      info.range_code[static_cast<std::size_t>(*s)] = uint8_t(*code);
    }
  }
  const auto rate = d.find("rate_hz");
  if (rate == d.end()) return bad(line, "field \"device.rate_hz\" is missing");
  if (!rate->is_number() || !(rate->get<double>() > 0) || !std::isfinite(rate->get<double>()))
    return bad(line, fmt::format("field \"device.rate_hz\" must be a positive number, not {}", rate->dump()));
  info.rate_hz = rate->get<double>();
  return info;
}

Result<void> parse_header(const json& h, std::size_t line, CalibrationRun& run) {
  const auto fmt_it = h.find("format");
  if (fmt_it == h.end() || !fmt_it->is_string())
    return bad(line, "not a shimmercal recording: the first line has no \"format\" field");
  const std::string format = fmt_it->get<std::string>();
  if (format != kRecordingFormat) {
    const std::string_view family = kRecordingFormat.substr(0, kRecordingFormat.find('/') + 1);
    if (format.rfind(family, 0) == 0)
      return make_error(kUnsupportedRecording,
                        fmt::format("line {}: recording format \"{}\" is not supported; this build reads \"{}\"", line,
                                    format, kRecordingFormat),
                        "use the shimmercal version that wrote the recording");
    return bad(line, fmt::format("unknown format \"{}\" (expected \"{}\")", format, kRecordingFormat));
  }
  if (auto r = only_fields(h, line, {"format", "sensor", "device", "comment"}, "the header"); !r) return r.error();
  if (const auto c = h.find("comment"); c != h.end() && !c->is_string())
    return bad(line, "field \"comment\" must be a string");
  auto sensor = sensor_field(h, line);
  if (!sensor) return sensor.error();
  run.sensor = *sensor;
  const auto dev = h.find("device");
  if (dev == h.end()) return bad(line, "field \"device\" is missing");
  auto device = parse_device(*dev, line);
  if (!device) return device.error();
  run.device = *device;
  return {};
}

Result<void> parse_samples(const json& b, std::size_t line, StepCapture& step) {
  if (auto r = only_fields(b, line, {"type", "sensor", "t_s", "raw"}, "a samples line"); !r) return r.error();
  auto sensor = sensor_field(b, line);
  if (!sensor) return sensor.error();
  const auto t = b.find("t_s");
  const auto raw = b.find("raw");
  if (t == b.end() || !t->is_array()) return bad(line, "field \"t_s\" must be an array of timestamps in seconds");
  if (raw == b.end() || !raw->is_array()) return bad(line, "field \"raw\" must be an array of [x, y, z] counts");
  if (t->size() != raw->size())
    return bad(line, fmt::format("fields \"t_s\" and \"raw\" differ in length ({} and {})", t->size(), raw->size()));
  SensorSeries& series = step.of(*sensor);
  for (std::size_t i = 0; i < t->size(); ++i) {
    const json& ti = (*t)[i];
    if (!ti.is_number() || !std::isfinite(ti.get<double>()))
      return bad(line, fmt::format("field \"t_s\"[{}] must be a finite number, not {}", i, ti.dump()));
    const double ts = ti.get<double>();
    if (!series.t_s.empty() && ts < series.t_s.back())
      return bad(line, fmt::format("field \"t_s\"[{}]: time goes backwards ({} s after {} s)", i, ts, series.t_s.back()));
    const json& ri = (*raw)[i];
    Raw3 r{};
    bool ok = ri.is_array() && ri.size() == 3;
    for (std::size_t k = 0; ok && k < 3; ++k) {
      const auto v = as_integer(ri[k]);
      ok = v && *v >= std::numeric_limits<int32_t>::min() && *v <= std::numeric_limits<int32_t>::max();
      if (ok) r[k] = int32_t(*v);
    }
    if (!ok) return bad(line, fmt::format("field \"raw\"[{}] must be 3 integer counts, not {}", i, ri.dump()));
    series.push(ts, r);
  }
  return {};
}

}  // namespace

void write_recording(std::ostream& out, const CalibrationRun& run, const RecordingOptions& options) {
  ojson header{{"format", std::string(kRecordingFormat)},
              {"sensor", std::string(sensors::sensor_api_name(run.sensor))},
              {"device", device_json(run.device)}};
  if (!options.comment.empty()) header["comment"] = options.comment;
  out << header.dump() << '\n';
  const std::size_t block = std::max<std::size_t>(1, options.samples_per_line);
  for (const StepCapture& step : run.steps) {
    out << ojson{{"type", "step"}, {"step", step.step}}.dump() << '\n';
    for (SensorKind s : sensors::kAllSensorKinds) {
      const SensorSeries& series = step.of(s);
      for (std::size_t begin = 0; begin < series.size(); begin += block) {
        const std::size_t end = std::min(series.size(), begin + block);
        ojson t = ojson::array(), raw = ojson::array();
        for (std::size_t i = begin; i < end; ++i) {
          t.push_back(series.t_s[i]);
          raw.push_back(ojson::array({series.raw[i][0], series.raw[i][1], series.raw[i][2]}));
        }
        out << ojson{{"type", "samples"}, {"sensor", std::string(sensors::sensor_api_name(s))}, {"t_s", t}, {"raw", raw}}
                   .dump()
            << '\n';
      }
    }
  }
}

std::string write_recording(const CalibrationRun& run, const RecordingOptions& options) {
  std::ostringstream out;
  write_recording(out, run, options);
  return out.str();
}

Result<CalibrationRun> read_recording(std::string_view text) {
  CalibrationRun run;
  bool have_header = false;
  std::size_t line_no = 0;
  std::size_t pos = 0;
  while (pos < text.size()) {
    std::size_t end = text.find('\n', pos);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = text.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (!line.empty() && line.back() == '\r') line.remove_suffix(1);
    if (line.find_first_not_of(" \t") == std::string_view::npos) continue;

    json obj;
    try {
      obj = json::parse(line);
    } catch (const json::parse_error& e) {
      return bad(line_no, fmt::format("not valid JSON (column {})", e.byte));
    } catch (const json::out_of_range&) {
      // A number beyond double's range ("1E400"); found by tests/fuzz/recording_fuzz.
      return bad(line_no, "a number is out of range");
    }
    if (!obj.is_object()) return bad(line_no, "every line must be a JSON object");

    if (!have_header) {
      if (auto r = parse_header(obj, line_no, run); !r) return r.error();
      have_header = true;
      continue;
    }
    auto type = string_field(obj, line_no, "type");
    if (!type) return type.error();
    if (*type == "step") {
      if (auto r = only_fields(obj, line_no, {"type", "step"}, "a step line"); !r) return r.error();
      auto name = string_field(obj, line_no, "step");
      if (!name) return name.error();
      if (!calibration::is_step_name(*name)) return bad(line_no, fmt::format("field \"step\": unknown step \"{}\"", *name));
      run.steps.push_back(StepCapture{});
      run.steps.back().step = *name;
    } else if (*type == "samples") {
      if (run.steps.empty()) return bad(line_no, "samples before the first step line");
      if (auto r = parse_samples(obj, line_no, run.steps.back()); !r) return r.error();
    } else {
      return bad(line_no, fmt::format("field \"type\": unknown line type \"{}\" (step or samples)", *type));
    }
  }
  if (!have_header) return make_error(kInvalidRecording, "the recording is empty", "record the run again");
  return run;
}

Result<CalibrationRun> read_recording(std::istream& in) {
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  if (in.bad()) return make_error(kInvalidRecording, "the recording could not be read", "check the file");
  return read_recording(std::string_view(text));
}

}  // namespace shimmercal::formats
