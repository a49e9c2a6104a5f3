// shimmercal solve: read a recording, solve it with one or both methods, print the result.
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "core/calibration/captures.hpp"
#include "core/calibration/side_by_side.hpp"
#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"

namespace shimmercal::cli {
namespace {

using calibration::CalibrationRun;
using calibration::Method;
using calibration::Solution;
using sensors::SensorKind;

Result<CalibrationRun> load(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return make_error("fileNotReadable", fmt::format("cannot open {}: {}", path, std::strerror(errno)),
                      "check the path and the permissions");
  auto run = formats::read_recording(in);
  if (!run) {
    Error e = run.error();
    e.message = path + ": " + e.message;
    return e;
  }
  return run;
}

std::string sensitivity_unit(const Solution& s) {
  return s.output_unit == "local" ? "counts per local unit" : "counts per " + s.output_unit;
}

void print_error(const std::string& what, const Error& e) {
  std::printf("%s: error %s\n  %s\n", what.c_str(), e.code.c_str(), e.message.c_str());
  if (!e.hint.empty()) std::printf("  hint: %s\n", e.hint.c_str());
}

void print_solution(const Solution& s) {
  std::printf("%s method (calibrated output in %s)\n", std::string(calibration::method_name(s.method)).c_str(),
              s.output_unit.c_str());
  const auto& p = s.parameters;
  std::printf("  %-12s %12s %12s %12s\n", "", "x", "y", "z");
  std::printf("  %-12s %12.3f %12.3f %12.3f   counts\n", "offset", p.offset[0], p.offset[1], p.offset[2]);
  std::printf("  %-12s %12.3f %12.3f %12.3f   %s\n", "sensitivity", p.sensitivity[0], p.sensitivity[1],
              p.sensitivity[2], sensitivity_unit(s).c_str());
  for (int i = 0; i < 3; ++i)
    std::printf("  %-12s %12.5f %12.5f %12.5f\n", i == 0 ? "alignment" : "", p.alignment(i, 0), p.alignment(i, 1),
                p.alignment(i, 2));
  if (s.uncertainty) {
    const auto& u = *s.uncertainty;
    std::printf("  %-12s %12.3f %12.3f %12.3f   counts (1 sd)\n", "offset sd", u.offset_sd[0], u.offset_sd[1],
                u.offset_sd[2]);
    std::printf("  %-12s %12.3f %12.3f %12.3f   (1 sd)\n", "sens. sd", u.sensitivity_sd[0], u.sensitivity_sd[1],
                u.sensitivity_sd[2]);
  }
  if (!s.quality.empty()) {
    std::printf("  quality\n");
    for (const auto& q : s.quality)
      std::printf("    %-34s %12.4g %-5s %s\n", q.name.c_str(), q.value, q.unit.c_str(), q.description.c_str());
  }
  if (!s.warnings.empty()) {
    std::printf("  warnings\n");
    for (const auto& w : s.warnings) {
      std::printf("    %s: %s\n", w.code.c_str(), w.message.c_str());
      if (!w.hint.empty()) std::printf("      hint: %s\n", w.hint.c_str());
    }
  }
}

void print_header(const std::string& path, const CalibrationRun& run) {
  std::printf("recording  %s\n", path.c_str());
  std::printf("device     %s  %s  %s  %g Hz\n", run.device.id.c_str(),
              std::string(sensors::hardware_name(run.device.hardware)).c_str(), run.device.firmware.c_str(),
              run.device.rate_hz);
  const auto ds = calibration::datasheet_for(run.device, run.sensor);
  std::printf("sensor     %s (%s)%s\n", std::string(sensors::sensor_display_name(run.sensor)).c_str(),
              std::string(sensors::sensor_api_name(run.sensor)).c_str(),
              ds ? fmt::format("  {}  {}", sensors::chip_name(ds->chip), ds->range_label()).c_str() : "");
  std::string steps;
  for (const auto& s : run.steps) steps += fmt::format("{}{} ({})", steps.empty() ? "" : ", ", s.step, s.of(run.sensor).size());
  std::printf("steps      %s\n\n", steps.empty() ? "none" : steps.c_str());
}

}  // namespace

int run_solve(Args& args) {
  const auto sensor_name = args.take("sensor");
  const std::string method_name = args.take("method").value_or("shimmer");
  const bool json_out = args.take_flag("json");
  const auto with = args.take_all("with");
  const auto positional = args.rest();
  if (!args.error().empty() || positional.size() != 1) {
    std::fprintf(stderr, "shimmercal solve: %s\n",
                 !args.error().empty() ? args.error().c_str() : "give exactly one RECORDING (see shimmercal help solve)");
    return kExitUsage;
  }
  std::vector<Method> methods;
  if (method_name == "both") {
    methods = {Method::Shimmer, Method::Best};
  } else if (auto m = calibration::parse_method(method_name)) {
    methods = {*m};
  } else {
    std::fprintf(stderr, "shimmercal solve: unknown method \"%s\" (shimmer, best, both)\n", method_name.c_str());
    return kExitUsage;
  }
  std::optional<SensorKind> sensor;
  if (sensor_name) {
    sensor = sensors::parse_sensor_kind(*sensor_name);
    if (!sensor) {
      std::fprintf(stderr, "shimmercal solve: unknown sensor \"%s\" (lnAccel, wrAccel, gyro, mag)\n",
                   sensor_name->c_str());
      return kExitUsage;
    }
  }

  const std::string& path = positional[0];
  auto loaded = load(path);
  if (!loaded) {
    if (json_out)
      std::cout << nlohmann::json{{"recording", path}, {"error", formats::error_to_json(loaded.error())}}.dump(2) << '\n';
    else
      print_error("shimmercal", loaded.error());
    return kExitFailed;
  }
  CalibrationRun run = std::move(*loaded);
  if (sensor) run.sensor = *sensor;
  std::vector<CalibrationRun> others;
  for (const auto& w : with) {
    auto o = load(w);
    if (!o) {
      print_error("shimmercal", o.error());
      return kExitFailed;
    }
    others.push_back(std::move(*o));
  }

  const auto outcomes = calibration::solve_side_by_side(run, methods, others);
  int solved = 0;
  for (const auto& o : outcomes) solved += o.solution ? 1 : 0;
  if (json_out) {
    nlohmann::json report = formats::side_by_side_to_json(run, outcomes);
    report["recording"] = path;
    std::cout << report.dump(2) << '\n';
  } else {
    print_header(path, run);
    for (const auto& o : outcomes) {
      for (const auto& n : o.notes) std::printf("note: %s\n", n.c_str());
      if (o.solution)
        print_solution(*o.solution);
      else
        print_error(std::string(calibration::method_name(o.method)) + " method", o.solution.error());
      std::printf("\n");
    }
  }
  return solved > 0 ? kExitOk : kExitFailed;
}

}  // namespace shimmercal::cli
