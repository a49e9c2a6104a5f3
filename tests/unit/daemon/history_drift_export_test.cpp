// The history's drift against the previous calibration (which entry is "previous": same
// device, sensor and range, another recording, the same method preferred) and history.export
// (the recording as kept, the solution as a parameter file that reads back bit-exact), on a
// real history in memory.
#include <gtest/gtest.h>

#include <fstream>

#include "api/history_methods.hpp"
#include "core/calibration/solver.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/solution_json.hpp"
#include "daemon/storage/history_store.hpp"

namespace shimmercal::storage {
namespace {

using calibration::CalibrationRun;
using calibration::Method;
using nlohmann::json;
namespace fs = std::filesystem;

const fs::path kData = SHIMMERCAL_TEST_DATA_DIR;

CalibrationRun load_run(const std::string& name) {
  std::ifstream in(kData / ("sample-" + name + ".jsonl"));
  auto run = formats::read_recording(in);
  if (!run) throw std::runtime_error(run.error().message);
  return *run;
}

// The same run with one raw count changed by one: another recording of the same length.
CalibrationRun another_take(CalibrationRun run, int32_t delta = 1) {
  auto& series = run.steps.front().of(run.sensor);
  series.raw.front()[0] += delta;
  return run;
}

class HistoryDrift : public ::testing::Test {
 protected:
  void SetUp() override {
    auto s = HistoryStore::open(":memory:");
    ASSERT_TRUE(s.ok()) << s.error().message;
    store_ = std::move(*s);
  }
  int64_t record(const CalibrationRun& run, Method method, std::string created_at = "2026-03-01T12:34:56.789Z") {
    api::HistoryEntry e;
    e.run = run;
    e.device_name = "bench";
    e.client = "test";
    e.method = std::string(calibration::method_name(method));
    auto sol = calibration::solve(run, method);
    e.solution = sol ? formats::solution_to_json(*sol)
                     : json{{"method", e.method}, {"error", formats::error_to_json(sol.error())}};
    e.created_at = std::move(created_at);
    auto id = store_->record(e);
    EXPECT_TRUE(id.ok());
    return id.ok() ? *id : 0;
  }
  json get(int64_t id) {
    auto r = store_->get(id, false);
    EXPECT_TRUE(r.ok());
    return api::history_entry_to_json(*store_, *r);
  }
  std::unique_ptr<HistoryStore> store_;
};

TEST_F(HistoryDrift, PreviousIsAnotherRecordingOfTheSameMethodWhenThereIsOne) {
  const auto first = load_run("lnaccel");
  const auto second = another_take(first);
  const int64_t a = record(first, Method::Shimmer);
  const int64_t b = record(first, Method::Best);  // the same run solved again: no calibration of its own
  const int64_t c = record(second, Method::Shimmer);
  const int64_t d = record(second, Method::Best);

  EXPECT_TRUE(get(a)["drift"].is_null());
  EXPECT_TRUE(get(b)["drift"].is_null()) << get(b)["drift"].dump();  // only the same recording before it
  const json dc = get(c)["drift"];
  ASSERT_TRUE(dc.is_object()) << get(c).dump().substr(0, 400);
  EXPECT_EQ(dc["previous"]["history_id"], a);
  EXPECT_EQ(dc["previous"]["method"], "shimmer");
  EXPECT_EQ(dc["previous"]["solved_at"], "2026-03-01T12:34:56.789Z");
  const json dd = get(d)["drift"];
  ASSERT_TRUE(dd.is_object());
  EXPECT_EQ(dd["previous"]["history_id"], b);  // best against best, though the shimmer entry c is newer

  // One count in one sample of one face: a tiny offset change, far below a count per unit.
  EXPECT_LT(dc["offset"]["norm"].get<double>(), 0.01);
  EXPECT_EQ(dc["offset"]["unit"], "m/s^2");
  EXPECT_LT(dc["sensitivity_percent"]["max_abs"].get<double>(), 0.1);
  EXPECT_LT(dc["alignment_deg"]["rotation"].get<double>(), 0.1);
  // The Shimmer method has no uncertainty: unknown, not false.
  EXPECT_TRUE(dc["exceeds_uncertainty"].is_null());
  EXPECT_TRUE(dc["offset"]["exceeds_uncertainty"].is_null());
  // The best method has one.
  EXPECT_TRUE(dd["exceeds_uncertainty"].is_boolean()) << dd.dump();
  EXPECT_TRUE(dd["offset"]["exceeds_uncertainty"].is_boolean()) << dd.dump();
}

TEST_F(HistoryDrift, AnotherMethodWhenNoneOfTheSameAndNothingAcrossRangesOrDevices) {
  const auto gyro = load_run("gyro");
  const int64_t shimmer = record(gyro, Method::Shimmer);
  const int64_t best = record(another_take(gyro), Method::Best);
  EXPECT_EQ(get(best)["drift"]["previous"]["history_id"], shimmer);

  auto other_range = another_take(gyro, 2);
  other_range.device.range_code[std::size_t(sensors::SensorKind::Gyro)] = 0;
  EXPECT_TRUE(get(record(other_range, Method::Shimmer))["drift"].is_null());
  auto other_device = another_take(gyro, 3);
  other_device.device.id = "somebody-else";
  EXPECT_TRUE(get(record(other_device, Method::Shimmer))["drift"].is_null());
}

TEST_F(HistoryDrift, DriftBeforeRecordingFindsTheNewestEntry) {
  // calibration.solve asks before it records its own run: no `before`, the run's own text.
  const auto mag = load_run("mag");
  const int64_t first = record(mag, Method::Shimmer);
  const auto next = another_take(mag);
  auto sol = calibration::solve(next, Method::Shimmer);
  ASSERT_TRUE(sol.ok()) << sol.error().message;
  const std::string text = formats::write_recording(next);
  api::PreviousCalibrationQuery q;
  q.device_id = next.device.id;
  q.sensor = "mag";
  q.range_code = next.device.range_of(next.sensor);
  q.method = "shimmer";
  q.output_unit = sol->output_unit;
  q.recording = &text;
  auto drift = api::drift_against_previous(*store_, *sol, q);
  ASSERT_TRUE(drift.ok());
  EXPECT_EQ((*drift)["previous"]["history_id"], first);
  EXPECT_EQ((*drift)["offset"]["unit"], sol->output_unit);
  // Solving the same recording again is not a calibration of its own.
  const std::string same = formats::write_recording(mag);
  q.recording = &same;
  drift = api::drift_against_previous(*store_, *sol, q);
  ASSERT_TRUE(drift.ok());
  EXPECT_TRUE(drift->is_null());
}

TEST_F(HistoryDrift, ExportGivesTheRecordingAndAParameterFileThatReadsBackExactly) {
  const auto run = load_run("wraccel");
  const int64_t id = record(run, Method::Best);
  auto exported = api::export_history_entry(*store_, id);
  ASSERT_TRUE(exported.ok()) << exported.error().message;
  const json& x = *exported;
  EXPECT_EQ(x["id"], id);
  EXPECT_EQ(x["recording"]["text"], formats::write_recording(run));
  const std::string stem = x["recording"]["filename"].get<std::string>();
  EXPECT_EQ(stem.substr(stem.size() - 6), ".jsonl");
  EXPECT_EQ(x["ini"]["filename"], stem.substr(0, stem.size() - 6) + ".ini");
  // device, sensor, range, date, id; nothing a shell or a file system would trip on.
  EXPECT_NE(stem.find("_wrAccel_"), std::string::npos) << stem;
  EXPECT_NE(stem.find("_20260301T123456Z_h" + std::to_string(id)), std::string::npos) << stem;
  EXPECT_EQ(stem.find_first_not_of("ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789-._"),
            std::string::npos)
      << stem;

  auto read = formats::read_parameter_file(x["ini"]["text"].get<std::string>());
  ASSERT_TRUE(read.ok()) << read.error().message;
  EXPECT_TRUE(read->warnings.empty());
  ASSERT_EQ(read->file.sets.size(), 1u);
  const auto& set = read->file.sets[0];
  auto stored = formats::solution_from_json(store_->get(id, false)->solution);
  ASSERT_TRUE(stored.ok());
  EXPECT_EQ(set.sensor, sensors::SensorKind::WrAccel);
  EXPECT_EQ(set.range_code, *run.device.range_of(sensors::SensorKind::WrAccel));
  EXPECT_EQ(set.parameters, stored->parameters);  // bit-exact
  EXPECT_EQ(set.output_unit, stored->output_unit);
  EXPECT_EQ(set.provenance.method, "best");
  EXPECT_EQ(set.provenance.history_id, id);
  EXPECT_EQ(set.provenance.solved_at, "2026-03-01T12:34:56.789Z");
  EXPECT_EQ(set.provenance.quality.size(), stored->quality.size());
  EXPECT_EQ(read->file.device.hardware, run.device.hardware);
  EXPECT_EQ(read->file.device.chips.of(sensors::SensorKind::WrAccel), run.device.chips.of(sensors::SensorKind::WrAccel));
  EXPECT_EQ(read->file.device.name, "bench");
  // The device's file is one it can be loaded into.
  EXPECT_TRUE(formats::check_parameter_file(read->file, {run.device.hardware, run.device.chips}).ok());
}

TEST_F(HistoryDrift, ExportErrors) {
  auto missing = api::export_history_entry(*store_, 77);
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.error().code, "historyNotFound");
  EXPECT_FALSE(missing.error().hint.empty());

  // A failed solve keeps its recording, but there are no parameters to write.
  auto faces = load_run("lnaccel");
  faces.sensor = sensors::SensorKind::Gyro;
  const int64_t failed = record(faces, Method::Shimmer);
  auto x = api::export_history_entry(*store_, failed);
  ASSERT_TRUE(x.ok()) << x.error().message;
  EXPECT_FALSE((*x)["recording"]["text"].get<std::string>().empty());
  EXPECT_TRUE((*x)["ini"].is_null());
  EXPECT_EQ((*x)["ini_error"]["code"], "parameterSourceUnavailable") << x->dump().substr(0, 300);
  EXPECT_TRUE(get(failed)["drift"].is_null());
}

}  // namespace
}  // namespace shimmercal::storage
