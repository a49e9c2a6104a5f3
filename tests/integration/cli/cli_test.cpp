// The real `shimmercal` binary: solve the shipped samples (JSON output checked against the
// truth sidecars), simulate-then-solve, and the exit codes of failures and usage errors.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "core/formats/parameter_ini.hpp"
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

// Runs the binary with `args` (already shell-quoted where needed), stdout captured (and
// stderr with it when `with_stderr`).
Output run(const std::string& args, bool with_stderr = false) {
  const std::string cmd = kBinary.string() + " " + args + (with_stderr ? " 2>&1" : " 2>/dev/null");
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

// A magnetometer recording given with --with calibrates the magnetometer the best gyroscope
// solve measures the turn about the vertical through; without it the turn's own circle is used.
TEST(Cli, AMagnetometerRecordingWithAGyroscopeRunMeasuresTheVerticalTurn) {
  const auto dir = std::filesystem::temp_directory_path() / ("shimmercal-cli-mag-" + std::to_string(::getpid()));
  std::filesystem::create_directories(dir);
  const std::string gyro = (dir / "gyro.jsonl").string(), mag = (dir / "mag.jsonl").string();
  ASSERT_EQ(run("simulate --sensor gyro --seed 7 --closure-deg 2 > " + gyro).status, 0);
  ASSERT_EQ(run("simulate --sensor mag --seed 7 > " + mag).status, 0);
  auto figure = [](const Output& o, const std::string& name) {
    const json j = json::parse(o.out);
    for (const auto& q : j["solutions"][0]["quality"])
      if (q["name"] == name) return q["value"].get<double>();
    return -1.0;
  };
  const Output alone = run("solve " + gyro + " --method best --json");
  ASSERT_EQ(alone.status, 0) << alone.out;
  EXPECT_EQ(figure(alone, "closure_source_rotate-z"), 2.0);
  EXPECT_EQ(figure(alone, "mag_through_calibration_rotate-z"), 0.0);
  const Output with = run("solve " + gyro + " --method best --json --with " + mag);
  ASSERT_EQ(with.status, 0) << with.out;
  EXPECT_EQ(figure(with, "closure_source_rotate-z"), 2.0);
  EXPECT_EQ(figure(with, "mag_through_calibration_rotate-z"), 1.0);
  std::filesystem::remove_all(dir);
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

// ---- shimmercal params: the offline subcommands ----

namespace formats = shimmercal::formats;

struct TempDir {
  TempDir() : path(fs::temp_directory_path() / ("shimmercal-params-" + std::to_string(getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  fs::path path;
};

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// Every set of `a` equal to `b`'s, bit for bit (no golden files: the library's own defaults).
void expect_same_sets(const formats::ParameterFile& a, const formats::ParameterFile& b) {
  EXPECT_EQ(a.device.hardware, b.device.hardware);
  ASSERT_EQ(a.sets.size(), b.sets.size());
  for (std::size_t i = 0; i < a.sets.size(); ++i) {
    EXPECT_EQ(a.sets[i].sensor, b.sets[i].sensor) << i;
    EXPECT_EQ(a.sets[i].range_code, b.sets[i].range_code) << i;
    EXPECT_EQ(a.sets[i].parameters, b.sets[i].parameters) << i;
    EXPECT_EQ(a.sets[i].provenance.method, b.sets[i].provenance.method) << i;
  }
}

const char* const kHardwareNames[][2] = {{"shimmer2", "Shimmer2_default.ini"},
                                         {"shimmer2r", "Shimmer2r_default.ini"},
                                         {"shimmer3", "Shimmer3_oldIMU_default.ini"},
                                         {"shimmer3-newimu", "Shimmer3_newIMU_default.ini"}};

const formats::DefaultParameterFile& library_default(const std::string& file_name) {
  static const auto files = formats::default_parameter_files();
  for (const auto& f : files)
    if (f.file_name == file_name) return f;
  throw std::runtime_error("no default file " + file_name);
}

TEST(CliParams, DefaultsOfOneHardwareToStandardOutput) {
  for (const auto& [name, file_name] : kHardwareNames) {
    const Output o = run(std::string("params defaults --hardware ") + name);
    ASSERT_EQ(o.status, 0) << name;
    auto read = formats::read_parameter_file(o.out);
    ASSERT_TRUE(read.ok()) << name << ": " << read.error().message;
    EXPECT_TRUE(read->warnings.empty()) << name;
    expect_same_sets(read->file, library_default(file_name).file);
    EXPECT_EQ(o.out, formats::write_parameter_file(library_default(file_name).file)) << name;
  }
}

TEST(CliParams, DefaultsIntoADirectory) {
  TempDir dir;
  const fs::path out = dir.path / "defaults";  // created when missing
  Output o = run("params defaults --out " + out.string());
  ASSERT_EQ(o.status, 0) << o.out;
  for (const auto& [name, file_name] : kHardwareNames) {
    ASSERT_TRUE(fs::exists(out / file_name)) << file_name;
    auto read = formats::read_parameter_file(slurp(out / file_name));
    ASSERT_TRUE(read.ok()) << file_name;
    expect_same_sets(read->file, library_default(file_name).file);
    EXPECT_NE(o.out.find((out / file_name).string()), std::string::npos) << o.out;
  }
  // Only the hardware named.
  const fs::path two = dir.path / "two";
  o = run("params defaults --hardware shimmer2r --hardware shimmer3-newimu --out " + two.string());
  ASSERT_EQ(o.status, 0);
  std::size_t files = 0;
  for (const auto& e : fs::directory_iterator(two)) files += e.is_regular_file() ? 1 : 0;
  EXPECT_EQ(files, 2u);
  EXPECT_TRUE(fs::exists(two / "Shimmer2r_default.ini"));
}

TEST(CliParams, CheckPrintsTheSetsAndRefusesAnInvalidFileNamingTheLine) {
  TempDir dir;
  const fs::path good = dir.path / "good.ini";
  std::ofstream(good) << formats::write_parameter_file(library_default("Shimmer3_newIMU_default.ini").file);
  Output o = run("params check " + good.string());
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("[lnAccel ±2 g (code 0)] method datasheet"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("LSM303AHTR"), std::string::npos) << o.out;
  o = run("params check " + good.string() + " --hardware shimmer3-newimu");
  EXPECT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("loads into Shimmer3_newIMU_default.ini"), std::string::npos) << o.out;
  // The new IMU's chips are not the old one's.
  o = run("params check " + good.string() + " --hardware shimmer3", true);
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("hint:"), std::string::npos) << o.out;

  // A zero sensitivity: line, key and what is wrong.
  std::string text = slurp(good);
  const auto at = text.find("sensitivity = ");
  ASSERT_NE(at, std::string::npos);
  const auto line = std::size_t(std::count(text.begin(), text.begin() + long(at), '\n')) + 1;
  text.replace(at, text.find('\n', at) - at, "sensitivity = 0 1 1");
  const fs::path bad = dir.path / "bad.ini";
  std::ofstream(bad) << text;
  o = run("params check " + bad.string(), true);
  EXPECT_EQ(o.status, 1);
  EXPECT_NE(o.out.find("line " + std::to_string(line) + ":"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("sensitivity"), std::string::npos) << o.out;

  // An unknown key is a warning, not an error.
  std::ofstream(bad) << slurp(good) << "[lnAccel ±2 g]\n";  // a section given twice: an error
  EXPECT_EQ(run("params check " + bad.string()).status, 1);
  text = slurp(good);
  text.insert(text.find("[device]\n") + 9, "colour = blue\n");
  std::ofstream(bad, std::ios::trunc) << text;
  o = run("params check " + bad.string());
  EXPECT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("warning unknownParameterKey"), std::string::npos) << o.out;
  EXPECT_EQ(run("params check " + (dir.path / "missing.ini").string()).status, 1);
}

TEST(CliParams, UsageErrors) {
  EXPECT_EQ(run("params").status, 2);
  EXPECT_EQ(run("params frobnicate").status, 2);
  EXPECT_EQ(run("params defaults").status, 2);  // neither one hardware nor a directory
  EXPECT_EQ(run("params defaults --hardware shimmer2 --hardware shimmer3").status, 2);
  EXPECT_EQ(run("params defaults --hardware shimmer9").status, 2);
  EXPECT_EQ(run("params defaults --hardware shimmer2 extra").status, 2);
  EXPECT_EQ(run("params check").status, 2);
  EXPECT_EQ(run("params check a.ini --hardware shimmer9").status, 2);
  EXPECT_EQ(run("params export").status, 2);
  EXPECT_EQ(run("params export --history seven --db /nonexistent").status, 2);
  EXPECT_EQ(run("params export --history 1 --device sim-1 --db /nonexistent").status, 2);
  EXPECT_EQ(run("params export --device sim-1 --ranges some").status, 2);
  EXPECT_EQ(run("params import --device sim-1").status, 2);
  EXPECT_EQ(run("params import a.ini").status, 2);
  EXPECT_EQ(run("params get --device sim-1 --sensor thermometer").status, 2);
  EXPECT_EQ(run("params get --device sim-1 --frobnicate").status, 2);
  // A history file that does not exist is a failure, not a usage error.
  EXPECT_EQ(run("params export --history 1 --db /nonexistent/history.sqlite").status, 1);
  const Output help = run("params --help");
  EXPECT_EQ(help.status, 0);
  EXPECT_NE(help.out.find("shimmercal params defaults"), std::string::npos);
  EXPECT_NE(help.out.find("--token-file"), std::string::npos);
  EXPECT_EQ(help.out.find("shimmercal solve RECORDING"), std::string::npos);  // the topic only
  EXPECT_NE(run("--help").out.find("shimmercal params import"), std::string::npos);
}

TEST(CliParams, ADaemonThatIsNotThereIsAFailureThatSaysSo) {
  // Port 9 (discard) on loopback: nobody listens in a test environment.
  const Output o = run("params get --device sim-1 --url http://127.0.0.1:9", true);
  EXPECT_EQ(o.status, 1) << o.out;
  EXPECT_NE(o.out.find("shimmercald at http://127.0.0.1:9"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("hint:"), std::string::npos) << o.out;
  EXPECT_EQ(run("params get --device sim-1 --url ftp://x").status, 2);
}

}  // namespace
