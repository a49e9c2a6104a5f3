// Run recordings (core/formats/recording): exact round trip of a CalibrationRun, and every
// malformed input refused with an error that names the line and the field.
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <sstream>

#include "core/calibration/solver.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/parameter_units.hpp"
#include "core/formats/solution_json.hpp"
#include "core/sim/procedures.hpp"

namespace shimmercal::formats {
namespace {

using calibration::CalibrationRun;
using sensors::SensorKind;

CalibrationRun sample_run(SensorKind sensor = SensorKind::Gyro) {
  sim::ProcedureOptions o;
  o.stationary_s = 1.0;
  o.turn_s = 2.0;  // faster would exceed the ±500 deg/s range
  o.face_s = 0.5;
  o.tumble_s = 2.0;
  return sim::shimmer_procedure(sim::make_shimmer3_model(1), sensors::Hardware::Shimmer3, sensor, 2, o).take_run();
}

void expect_same(const CalibrationRun& a, const CalibrationRun& b) {
  EXPECT_EQ(a.sensor, b.sensor);
  EXPECT_EQ(a.device.id, b.device.id);
  EXPECT_EQ(a.device.hardware, b.device.hardware);
  EXPECT_EQ(a.device.firmware, b.device.firmware);
  EXPECT_EQ(a.device.rate_hz, b.device.rate_hz);
  for (SensorKind s : sensors::kAllSensorKinds) {
    EXPECT_EQ(a.device.chips.of(s), b.device.chips.of(s));
    EXPECT_EQ(a.device.range_of(s), b.device.range_of(s));
  }
  ASSERT_EQ(a.steps.size(), b.steps.size());
  for (std::size_t i = 0; i < a.steps.size(); ++i) {
    EXPECT_EQ(a.steps[i].step, b.steps[i].step);
    for (SensorKind s : sensors::kAllSensorKinds) {
      EXPECT_EQ(a.steps[i].of(s).t_s, b.steps[i].of(s).t_s);  // bit-exact doubles
      EXPECT_EQ(a.steps[i].of(s).raw, b.steps[i].of(s).raw);
    }
  }
}

// A valid recording with `line` (1-based) replaced, and the error it must give.
Error read_with_line(int line_no, const std::string& replacement) {
  std::istringstream in(write_recording(sample_run()));
  std::string out, line;
  for (int i = 1; std::getline(in, line); ++i) out += (i == line_no ? replacement : line) + "\n";
  auto r = read_recording(out);
  EXPECT_FALSE(r.ok()) << replacement;
  return r.ok() ? Error{} : r.error();
}

TEST(Recording, RoundTripIsExact) {
  for (SensorKind s : sensors::kAllSensorKinds) {
    const CalibrationRun run = sample_run(s);
    const std::string text = write_recording(run, {.comment = "test run", .samples_per_line = 7});
    auto back = read_recording(text);
    ASSERT_TRUE(back.ok()) << back.error().message;
    expect_same(run, *back);
    EXPECT_EQ(write_recording(*back, {.comment = "test run", .samples_per_line = 7}), text);
  }
}

TEST(Recording, StreamsAndLineEndings) {
  const CalibrationRun run = sample_run(SensorKind::Mag);
  std::ostringstream out;
  write_recording(out, run);
  std::istringstream in(out.str());
  auto back = read_recording(in);
  ASSERT_TRUE(back.ok()) << back.error().message;
  expect_same(run, *back);

  std::string crlf;
  for (char c : out.str()) crlf += c == '\n' ? std::string("\r\n\r\n") : std::string(1, c);  // CRLF, blank lines
  auto again = read_recording(crlf);
  ASSERT_TRUE(again.ok()) << again.error().message;
  expect_same(run, *again);
}

TEST(Recording, HeaderDescribesTheDevice) {
  const std::string text = write_recording(sample_run(SensorKind::WrAccel), {.comment = "hello"});
  const auto header = nlohmann::json::parse(text.substr(0, text.find('\n')));
  EXPECT_EQ(header["format"], "shimmercal-recording/1");
  EXPECT_EQ(header["sensor"], "wrAccel");
  EXPECT_EQ(header["comment"], "hello");
  EXPECT_EQ(header["device"]["hardware"], "Shimmer3");
  EXPECT_EQ(header["device"]["chips"]["wrAccel"], "LSM303DLHC");
  EXPECT_EQ(header["device"]["ranges"]["gyro"], 1);
  EXPECT_EQ(header["device"]["rate_hz"], 51.2);
}

TEST(Recording, SolvesTheSameAfterARoundTrip) {
  const CalibrationRun run = sample_run(SensorKind::Gyro);
  auto back = read_recording(write_recording(run));
  ASSERT_TRUE(back.ok());
  auto a = calibration::solve(run, calibration::Method::Shimmer);
  auto b = calibration::solve(*back, calibration::Method::Shimmer);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(a->parameters, b->parameters);
}

TEST(Recording, RefusesMalformedHeaders) {
  EXPECT_EQ(read_recording("").error().code, kInvalidRecording);
  Error e = read_with_line(1, "{\"sensor\":\"gyro\"}");
  EXPECT_EQ(e.code, kInvalidRecording);
  EXPECT_NE(e.message.find("line 1"), std::string::npos) << e.message;
  EXPECT_NE(e.message.find("\"format\""), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/2","sensor":"gyro","device":{}})");
  EXPECT_EQ(e.code, kUnsupportedRecording);

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"compass","device":{"id":"a","hardware":"Shimmer3","rate_hz":51.2}})");
  EXPECT_NE(e.message.find("unknown sensor \"compass\""), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"gyro","device":{"id":"a","hardware":"Shimmer9","rate_hz":51.2}})");
  EXPECT_NE(e.message.find("device.hardware"), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"gyro","device":{"id":"a","hardware":"Shimmer3","rate_hz":-5}})");
  EXPECT_NE(e.message.find("device.rate_hz"), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"gyro","device":{"id":"a","hardware":"Shimmer3","rate_hz":51.2,"ranges":{"gyro":300}}})");
  EXPECT_NE(e.message.find("device.ranges.gyro"), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"gyro","device":{"id":"a","hardware":"Shimmer3","rate_hz":51.2,"chips":{"gyro":"L3G4200"}}})");
  EXPECT_NE(e.message.find("device.chips.gyro"), std::string::npos) << e.message;

  e = read_with_line(1, R"({"format":"shimmercal-recording/1","sensor":"gyro","extra":1,"device":{"id":"a","hardware":"Shimmer3","rate_hz":51.2}})");
  EXPECT_NE(e.message.find("unknown field \"extra\""), std::string::npos) << e.message;
}

TEST(Recording, RefusesMalformedBodyLinesNamingLineAndField) {
  struct Case {
    std::string line;
    std::string expect;
  };
  const Case cases[] = {
      {"{\"type\":\"samples\",", "line 3: not valid JSON"},
      {"[1,2,3]", "line 3: every line must be a JSON object"},
      {R"({"step":"x+"})", "line 3: field \"type\" is missing"},
      {R"({"type":"note"})", "unknown line type \"note\""},
      {R"({"type":"step","step":"rotate-w"})", "line 3: field \"step\": unknown step \"rotate-w\""},
      {R"({"type":"samples","sensor":"gyro","t_s":[1,2],"raw":[[1,2,3]]})", "line 3: fields \"t_s\" and \"raw\" differ"},
      {R"({"type":"samples","sensor":"gyro","t_s":[1,2],"raw":[[1,2,3],[1,2]]})", "line 3: field \"raw\"[1] must be 3 integer counts"},
      {R"({"type":"samples","sensor":"gyro","t_s":[1],"raw":[[1,2.5,3]]})", "field \"raw\"[0] must be 3 integer counts"},
      {R"({"type":"samples","sensor":"gyro","t_s":[1],"raw":[[1,2,4294967296]]})", "field \"raw\"[0] must be 3 integer counts"},
      {R"({"type":"samples","sensor":"gyro","t_s":["x"],"raw":[[1,2,3]]})", "field \"t_s\"[0] must be a finite number"},
      {R"({"type":"samples","sensor":"gyro","t_s":[1],"raw":[[1,2,3]],"temp":20})", "unknown field \"temp\""},
  };
  for (const auto& c : cases) {
    const Error e = read_with_line(3, c.line);
    EXPECT_EQ(e.code, kInvalidRecording);
    EXPECT_NE(e.message.find(c.expect), std::string::npos) << c.line << " -> " << e.message;
    EXPECT_FALSE(e.hint.empty());
  }
  // Time must not go backwards within a step's series, across sample lines too.
  const std::string text = write_recording(sample_run(), {.comment = {}, .samples_per_line = 5});
  std::string spoiled = text;
  const std::string key = "\"t_s\":[";
  const std::size_t first = spoiled.find(key, spoiled.find(key) + 1);  // second block of the first series
  spoiled.insert(first + key.size(), "-1,");
  spoiled.insert(spoiled.find("\"raw\":[", first) + 7, "[0,0,0],");
  auto r = read_recording(spoiled);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("time goes backwards"), std::string::npos) << r.error().message;
}

TEST(Recording, RefusesSamplesBeforeAnyStep) {
  const std::string header = write_recording(CalibrationRun{});
  auto r = read_recording(header + R"({"type":"samples","sensor":"gyro","t_s":[0],"raw":[[1,2,3]]})" + "\n");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("line 2: samples before the first step line"), std::string::npos);
}

TEST(SolutionJson, ParametersRoundTripAndValidation) {
  calibration::CalibrationParameters p;
  p.offset = Vec3(1.5, -2, 2047);
  p.sensitivity = Vec3(83, 84, 85);
  p.alignment << 0, -1, 0, -1, 0, 0, 0, 0, -1;
  auto back = parameters_from_json(parameters_to_json(p));
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(*back, p);

  auto j = parameters_to_json(p);
  j["alignment"][1] = j["alignment"][0];
  EXPECT_EQ(parameters_from_json(j).error().code, "singularMatrix");
  j = parameters_to_json(p);
  j["sensitivity"] = {1, 2};
  auto r = parameters_from_json(j);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("\"sensitivity\""), std::string::npos);
}

TEST(SolutionJson, SolutionCarriesEverything) {
  auto sol = calibration::solve(sample_run(SensorKind::Gyro), calibration::Method::Shimmer);
  ASSERT_TRUE(sol.ok());
  const auto j = solution_to_json(*sol);
  EXPECT_EQ(j["method"], "shimmer");
  EXPECT_EQ(j["sensor"], "gyro");
  EXPECT_EQ(j["output_unit"], "deg/s");
  EXPECT_EQ(j["quality"].size(), sol->quality.size());
  EXPECT_EQ(j["quality"][0]["name"], sol->quality[0].name);
  auto params = parameters_from_json(j["parameters"]);
  ASSERT_TRUE(params.ok());
  EXPECT_EQ(*params, sol->parameters);
  // The parameters name their units, as the ranges do.
  EXPECT_EQ(j["parameter_units"]["offset"], "counts");
  EXPECT_EQ(j["parameter_units"]["sensitivity"], "counts per deg/s");
  EXPECT_EQ(error_to_json(make_error("x", "y", "z")), (nlohmann::json{{"code", "x"}, {"message", "y"}, {"hint", "z"}}));
}

TEST(SolutionJson, ParameterUnitsFollowTheOutputUnit) {
  EXPECT_EQ(parameter_units_json(SensorKind::WrAccel)["sensitivity"], "counts per m/s^2");
  EXPECT_EQ(parameter_units_json(SensorKind::Mag)["sensitivity"], "counts per Ga");
  EXPECT_EQ(parameter_units_json(SensorKind::Mag, "local")["sensitivity"],
            "counts per local unit (the field's magnitude taken as 1)");
  EXPECT_NE(parameter_units_json(SensorKind::Gyro)["alignment"].get<std::string>().find("unitless"), std::string::npos);
}

}  // namespace
}  // namespace shimmercal::formats
