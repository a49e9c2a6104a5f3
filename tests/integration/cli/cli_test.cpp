// The real `shimmercal` binary: solve the shipped samples (JSON output checked against the
// truth sidecars), simulate-then-solve, and the exit codes of failures and usage errors.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/formats/solution_json.hpp"
#include "core/sim/metrics.hpp"

namespace {

namespace fs = std::filesystem;
using nlohmann::json;

const fs::path kBinary = fs::path(SHIMMERCAL_BINARY_DIR) / "cli" / "shimmercal";
const fs::path kData = fs::path(SHIMMERCAL_SOURCE_DIR) / "tests" / "data";

struct Output {
  int status = -1;
  std::string out;
};

// Runs the binary with `args` (already shell-quoted where needed), stdout captured.
Output run(const std::string& args) {
  const std::string cmd = kBinary.string() + " " + args + " 2>/dev/null";
  Output o;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return o;
  std::array<char, 4096> buf;
  std::size_t n;
  while ((n = fread(buf.data(), 1, buf.size(), p)) > 0) o.out.append(buf.data(), n);
  const int st = pclose(p);
  o.status = WIFEXITED(st) ? WEXITSTATUS(st) : -1;
  return o;
}

std::string sample(const std::string& name) { return (kData / ("sample-" + name + ".jsonl")).string(); }

shimmercal::calibration::CalibrationParameters truth_of(const std::string& name) {
  std::ifstream in(kData / ("sample-" + name + ".truth.json"));
  return *shimmercal::formats::parameters_from_json(json::parse(in).at("parameters"));
}

TEST(Cli, SolvesEverySampleAsJson) {
  for (const char* name : {"lnaccel", "wraccel", "gyro", "mag"}) {
    const std::string extra = std::string(name) == "mag" ? " --with " + sample("wraccel") : "";
    const Output o = run("solve " + sample(name) + " --json" + extra);
    ASSERT_EQ(o.status, 0) << name << "\n" << o.out;
    const json j = json::parse(o.out);
    ASSERT_EQ(j["solutions"].size(), 1u);
    const json& s = j["solutions"][0];
    ASSERT_EQ(s["method"], "shimmer") << s.dump();
    auto p = shimmercal::formats::parameters_from_json(s["parameters"]);
    ASSERT_TRUE(p.ok());
    const auto truth = truth_of(name);
    shimmercal::sim::Rng rng(3);
    if (j["sensor"] == "gyro") {
      EXPECT_LT(shimmercal::sim::gyro_errors(*p, truth, 300, rng).scale_rms_pct, 1.0);
    } else if (j["sensor"] == "mag") {
      EXPECT_LT(shimmercal::sim::vector_errors(*p, truth, 0.49, 300, rng, true).norm_pct.rms, 4.0);
      EXPECT_TRUE(s["warnings"].empty()) << s["warnings"].dump();  // alignment came from --with
    } else {
      EXPECT_LT(shimmercal::sim::vector_errors(*p, truth, 9.81, 300, rng).norm_pct.rms, 1.0);
    }
  }
}

TEST(Cli, HumanTableAndBothMethods) {
  const Output o = run("solve " + sample("gyro") + " --method both");
  EXPECT_EQ(o.status, 0);  // the shimmer method solved it
  EXPECT_NE(o.out.find("shimmer method (calibrated output in deg/s)"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("sensitivity"), std::string::npos);
  EXPECT_NE(o.out.find("turn_x_angle_deg"), std::string::npos);
  EXPECT_NE(o.out.find("best method"), std::string::npos);
}

TEST(Cli, BestAloneGoesThroughTheDispatch) {
  const Output o = run("solve " + sample("lnaccel") + " --method best --json");
  const json j = json::parse(o.out);
  const json& s = j["solutions"][0];
  EXPECT_EQ(s["method"], "best");
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_TRUE(s.contains("parameters"));
}

TEST(Cli, SensorOverrideUsesTheSameFaces) {
  const Output o = run("solve " + sample("lnaccel") + " --sensor wrAccel --json");
  ASSERT_EQ(o.status, 0);
  const json j = json::parse(o.out);
  EXPECT_EQ(j["sensor"], "wrAccel");
  EXPECT_EQ(j["device"]["chip"], "LSM303DLHC");
}

TEST(Cli, SimulateThenSolve) {
  const fs::path dir = fs::temp_directory_path() / ("shimmercal-cli-" + std::to_string(getpid()));
  fs::create_directories(dir);
  const fs::path rec = dir / "run.jsonl", truth = dir / "run.truth.json";
  const Output sim = run("simulate --sensor gyro --seed 42 --hardware shimmer2r --truth " + truth.string() + " > " +
                         rec.string());
  ASSERT_EQ(sim.status, 0);
  const Output o = run("solve " + rec.string() + " --json");
  ASSERT_EQ(o.status, 0) << o.out;
  auto p = shimmercal::formats::parameters_from_json(json::parse(o.out)["solutions"][0]["parameters"]);
  ASSERT_TRUE(p.ok());
  std::ifstream in(truth);
  const auto t = shimmercal::formats::parameters_from_json(json::parse(in).at("parameters"));
  ASSERT_TRUE(t.ok());
  shimmercal::sim::Rng rng(4);
  EXPECT_LT(shimmercal::sim::gyro_errors(*p, *t, 300, rng).scale_rms_pct, 0.1);  // perfect turns
  // Same seed, same recording.
  const Output again = run("simulate --sensor gyro --seed 42 --hardware shimmer2r");
  std::ifstream first(rec);
  EXPECT_EQ(again.out, std::string(std::istreambuf_iterator<char>(first), {}));
  fs::remove_all(dir);
}

TEST(Cli, FailuresAndUsageErrors) {
  const fs::path bad = fs::temp_directory_path() / ("shimmercal-bad-" + std::to_string(getpid()) + ".jsonl");
  std::ofstream(bad) << "{\"format\":\"shimmercal-recording/1\",\"sensor\":\"gyro\"}\n";
  Output o = run("solve " + bad.string() + " --json");
  EXPECT_EQ(o.status, 1);
  EXPECT_EQ(json::parse(o.out)["error"]["code"], "invalidRecording");
  fs::remove(bad);

  o = run("solve " + sample("lnaccel") + " --sensor gyro --json");  // faces are no gyro run
  EXPECT_EQ(o.status, 1);
  EXPECT_EQ(json::parse(o.out)["solutions"][0]["error"]["code"], "missingStep");

  EXPECT_EQ(run("solve").status, 2);
  EXPECT_EQ(run("solve " + sample("gyro") + " --method fastest").status, 2);
  EXPECT_EQ(run("solve " + sample("gyro") + " --frobnicate").status, 2);
  EXPECT_EQ(run("simulate --sensor mag").status, 2);
  EXPECT_EQ(run("simulate --sensor mag --seed 1 --placement-deg lots").status, 2);
  EXPECT_EQ(run("launch").status, 2);
  o = run("--help");
  EXPECT_EQ(o.status, 0);
  EXPECT_NE(o.out.find("shimmercal solve RECORDING"), std::string::npos);
  EXPECT_NE(o.out.find("shimmercal simulate"), std::string::npos);
  EXPECT_NE(o.out.find("shimmercal --version"), std::string::npos);
}

// As shimmercald --version: the program, its version and what it reads.
TEST(Cli, VersionNamesTheProgramAndTheRecordingFormat) {
  for (const char* flag : {"--version", "version"}) {
    const Output o = run(flag);
    EXPECT_EQ(o.status, 0) << flag;
    EXPECT_EQ(o.out.rfind("shimmercal ", 0), 0u) << o.out;
    EXPECT_NE(o.out.find("(recordings shimmercal-recording/1)"), std::string::npos) << o.out;
  }
}

}  // namespace
