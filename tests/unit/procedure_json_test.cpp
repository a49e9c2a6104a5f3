// The JSON form of procedure events (core/formats/procedure_json.hpp) on the events of real
// steps: every kind, the fields the API documents, and no number that is not finite.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <nlohmann/json.hpp>

#include "core/formats/procedure_json.hpp"
#include "tests/unit/procedure_test_support.hpp"

namespace shimmercal::procedure {
namespace {

using nlohmann::json;
using testing::SimSession;

bool all_finite(const json& j) {
  if (j.is_number_float()) return std::isfinite(j.get<double>());
  if (j.is_structured())
    for (const auto& e : j)
      if (!all_finite(e)) return false;
  return true;
}

TEST(ProcedureJson, EveryEventKindWithItsFields) {
  SimSession s(sim::make_shimmer3_model(3), sensors::Hardware::Shimmer3, SensorKind::Mag, 51.2, 4);
  s.place(s.rng().rotation());
  s.begin("rotate-xyz");
  s.motion().tumble(60.0, 5, 90.0);
  ASSERT_TRUE(s.run_until_step_ends(60.0).has_value());
  s.motion().clear();
  s.place(s.rng().rotation());
  s.begin("pose");
  s.motion().tumble(40.0, 6, 90.0);
  ASSERT_TRUE(s.run_until_step_ends(40.0).has_value());  // deviceMoved
  ASSERT_TRUE(s.proc().solve(calibration::Method::Shimmer).ok());
  for (auto& e : s.proc().take_events()) s.events().push_back(std::move(e));

  std::map<std::string, int> kinds;
  for (const auto& e : s.events()) {
    const json j = formats::event_to_json(e);
    ASSERT_TRUE(all_finite(j)) << j.dump();
    const std::string type = j.at("type");
    ++kinds[type];
    if (type == "stepStarted") {
      EXPECT_FALSE(j.at("instruction").get<std::string>().empty());
    }
    if (type == "stepProgress") {
      EXPECT_GE(j.at("fraction").get<double>(), 0.0);
      EXPECT_LE(j.at("fraction").get<double>(), 1.0);
      EXPECT_TRUE(j.at("still").is_boolean());
      if (j.at("step") == "rotate-xyz" && j.at("live").contains("coverage_pct")) {
        EXPECT_EQ(j.at("live").at("coverage_bins").size(), 100u);
        EXPECT_EQ(j.at("live").at("pole_gap_deg").size(), 6u);
        EXPECT_TRUE(j.at("live").at("missing_regions").is_array());
      }
    }
    if (type == "stepCompleted") {
      EXPECT_EQ(j.at("summary").at("step"), "rotate-xyz");
      EXPECT_FALSE(j.at("summary").at("figures").empty());
    }
    if (type == "stepFailed") {
      EXPECT_EQ(j.at("error").at("code"), "deviceMoved");
    }
    if (type == "solutionReady") {
      EXPECT_EQ(j.at("solution").at("sensor"), "mag");
    }
  }
  EXPECT_EQ(kinds["stepStarted"], 2);
  EXPECT_EQ(kinds["stepCompleted"], 1);
  EXPECT_EQ(kinds["stepFailed"], 1);
  EXPECT_EQ(kinds["solutionReady"], 1);
  EXPECT_GT(kinds["stepProgress"], 20);
}

}  // namespace
}  // namespace shimmercal::procedure
