// Parameter files (core/formats/parameter_ini): exact round trips, several ranges, every
// validation error with its line, warnings for unknown keys, comments kept by a
// read-modify-write, truncated files, the C locale, the datasheet default files, and the
// checks against a device before loading.
#include <gtest/gtest.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <clocale>
#include <cstdint>
#include <locale>
#include <random>
#include <sstream>
#include <stdexcept>
#include <string>
#include <vector>

#include "core/calibration/solution.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/sensors/sensors.hpp"

namespace shimmercal::formats {
namespace {

using calibration::CalibrationParameters;
using sensors::Chip;
using sensors::ChipSet;
using sensors::Hardware;
using sensors::SensorKind;

ChipSet new_imu() { return sensors::identify_chips(Hardware::Shimmer3, sensors::DaughterCard{31, 6, 0}); }
ChipSet old_imu() { return sensors::identify_chips(Hardware::Shimmer3, std::nullopt); }

bool same_bits(double a, double b) { return std::bit_cast<uint64_t>(a) == std::bit_cast<uint64_t>(b); }

void expect_same_parameters(const CalibrationParameters& a, const CalibrationParameters& b) {
  for (int i = 0; i < 3; ++i) {
    EXPECT_TRUE(same_bits(a.offset[i], b.offset[i])) << a.offset[i] << " vs " << b.offset[i];
    EXPECT_TRUE(same_bits(a.sensitivity[i], b.sensitivity[i])) << a.sensitivity[i] << " vs " << b.sensitivity[i];
    for (int j = 0; j < 3; ++j)
      EXPECT_TRUE(same_bits(a.alignment(i, j), b.alignment(i, j))) << a.alignment(i, j) << " vs " << b.alignment(i, j);
  }
}

void expect_same_file(const ParameterFile& a, const ParameterFile& b) {
  EXPECT_EQ(a.device.name, b.device.name);
  EXPECT_EQ(a.device.address, b.device.address);
  EXPECT_EQ(a.device.uri, b.device.uri);
  EXPECT_EQ(a.device.hardware, b.device.hardware);
  EXPECT_EQ(a.device.firmware, b.device.firmware);
  for (SensorKind s : sensors::kAllSensorKinds) EXPECT_EQ(a.device.chips.of(s), b.device.chips.of(s));
  ASSERT_EQ(a.sets.size(), b.sets.size());
  for (std::size_t i = 0; i < a.sets.size(); ++i) {
    const ParameterSet& x = a.sets[i];
    const ParameterSet& y = b.sets[i];
    EXPECT_EQ(x.sensor, y.sensor);
    EXPECT_EQ(x.full_scale, y.full_scale);
    EXPECT_EQ(x.range_code, y.range_code);
    expect_same_parameters(x.parameters, y.parameters);
    EXPECT_EQ(x.output_unit, y.output_unit);
    EXPECT_EQ(x.provenance.solved_at, y.provenance.solved_at);
    EXPECT_EQ(x.provenance.method, y.provenance.method);
    EXPECT_EQ(x.provenance.history_id, y.provenance.history_id);
    ASSERT_EQ(x.provenance.quality.size(), y.provenance.quality.size());
    for (std::size_t q = 0; q < x.provenance.quality.size(); ++q) {
      EXPECT_EQ(x.provenance.quality[q].name, y.provenance.quality[q].name);
      EXPECT_TRUE(same_bits(x.provenance.quality[q].value, y.provenance.quality[q].value));
      EXPECT_EQ(x.provenance.quality[q].unit, y.provenance.quality[q].unit);
    }
  }
}

ParameterFile read_ok(std::string_view text) {
  auto r = read_parameter_file(text);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message) << "\n" << text;
  return r.ok() ? r->file : ParameterFile{};
}

// Every range of every sensor of the new-IMU Shimmer3, with random parameters.
ParameterFile random_file(std::mt19937_64& rng) {
  std::uniform_real_distribution<double> offset(-40000, 40000), sens(0.5, 3000), align(-1, 1), figure(0, 100);
  ParameterFile f;
  f.device.name = "Shimmer-3A1F";
  f.device.address = "00:06:66:00:3A:1F";
  f.device.uri = "bt://00:06:66:00:3A:1F";
  f.device.hardware = Hardware::Shimmer3;
  f.device.firmware = "LogAndStream 0.16.0";
  f.device.chips = new_imu();
  int64_t id = 1;
  for (SensorKind s : sensors::kAllSensorKinds) {
    const auto* sc = sensors::find_sensor_chip(s, *f.device.chips.of(s));
    for (const auto& r : sc->ranges) {
      ParameterSet set;
      set.sensor = s;
      set.full_scale = r.full_scale;
      set.range_code = r.code;
      for (int i = 0; i < 3; ++i) {
        set.parameters.offset[i] = offset(rng);
        set.parameters.sensitivity[i] = sens(rng);
        for (int j = 0; j < 3; ++j) set.parameters.alignment(i, j) = align(rng) + (i == j ? 2.0 : 0.0);
      }
      set.output_unit = s == SensorKind::Mag ? "local" : std::string(sensors::unit_symbol(sc->unit));
      set.provenance.method = "best";
      set.provenance.solved_at = "2026-03-01T12:34:56.789Z";
      set.provenance.history_id = id++;
      set.provenance.quality = {{"norm_error_rms_pct", figure(rng), "%", {}}, {"face_x+_angle_deg", figure(rng), "deg", {}},
                                {"samples", 154, "", {}}};
      f.sets.push_back(set);
    }
  }
  return f;
}

TEST(IniNumbers, ShortestFormReadsBackExactlyForRandomBitPatterns) {
  std::mt19937_64 rng(13);
  int checked = 0;
  for (int i = 0; i < 200000; ++i) {
    const double v = std::bit_cast<double>(rng());
    if (!std::isfinite(v)) continue;
    const std::string text = format_parameter_number(v);
    double back = 0;
    const auto [p, ec] = std::from_chars(text.data(), text.data() + text.size(), back);
    ASSERT_EQ(ec, std::errc()) << text;
    ASSERT_EQ(p, text.data() + text.size()) << text;
    ASSERT_TRUE(same_bits(v, back)) << text;
    ++checked;
  }
  EXPECT_GT(checked, 190000);
  EXPECT_EQ(format_parameter_number(2047), "2047");
  EXPECT_EQ(format_parameter_number(65.5), "65.5");
  EXPECT_EQ(format_parameter_number(0.1), "0.1");
}

TEST(IniRoundTrip, RandomParametersOfEveryRangeAreBitExact) {
  std::mt19937_64 rng(42);
  for (int round = 0; round < 20; ++round) {
    const ParameterFile f = random_file(rng);
    const std::string text = write_parameter_file(f);
    auto r = read_parameter_file(text);
    ASSERT_TRUE(r.ok()) << r.error().message << "\n" << text;
    EXPECT_TRUE(r->warnings.empty()) << r->warnings.front().message;
    expect_same_file(f, r->file);
    EXPECT_EQ(write_parameter_file(r->file), text);  // and the text is stable
  }
}

// A small valid file; the validation tests replace one line of it at a time.
constexpr std::string_view kFile =
    "# test file\n"                                 // 1
    "[device]\n"                                    // 2
    "format = shimmercal-parameters/1\n"            // 3
    "name = Lab #3\n"                               // 4
    "hardware = Shimmer3\n"                         // 5
    "lnAccel_chip = KXTC9-2050\n"                   // 6
    "gyro_chip = MPU9250\n"                         // 7
    "\n"                                            // 8
    "[lnAccel ±2 g]\n"                              // 9
    "offset = 2253 2253 2253\n"                     // 10
    "sensitivity = 92 92 92\n"                      // 11
    "alignment = 0 -1 0; -1 0 0; 0 0 -1\n"          // 12
    "history_id = 42\n"                             // 13
    "quality.norm_error_rms_pct = 0.25 %\n"         // 14
    "\n"                                            // 15
    "[gyro ±500 deg/s]\n"                           // 16
    "offset = 0 0 0\n"                              // 17
    "sensitivity = 65.5 65.5 65.5\n"                // 18
    "alignment = 0 -1 0; -1 0 0; 0 0 -1\n"          // 19
    "output_unit = deg/s\n";                        // 20

std::string with_line(std::string_view text, int line_no, std::string_view replacement) {
  std::istringstream in{std::string(text)};
  std::string out, line;
  for (int i = 1; std::getline(in, line); ++i) out += std::string(i == line_no ? replacement : line) + "\n";
  return out;
}

TEST(IniFile, ReadsDeviceSetsLinesAndProvenance) {
  auto r = read_parameter_file(kFile);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->warnings.empty());
  const ParameterFile& f = r->file;
  EXPECT_EQ(f.device.name, "Lab #3");  // '#' inside a value is not a comment
  EXPECT_EQ(f.device.hardware, Hardware::Shimmer3);
  EXPECT_EQ(f.device.chips.ln_accel, Chip::KXTC9_2050);
  EXPECT_EQ(f.device.chips.gyro, Chip::MPU9250);
  EXPECT_FALSE(f.device.chips.mag.has_value());
  EXPECT_EQ(f.hardware_line, 5u);
  EXPECT_EQ(f.chip_lines[std::size_t(SensorKind::Gyro)], 7u);
  ASSERT_EQ(f.sets.size(), 2u);
  const ParameterSet& ln = f.sets[0];
  EXPECT_EQ(ln.sensor, SensorKind::LnAccel);
  EXPECT_EQ(ln.range_code, 0);
  EXPECT_EQ(ln.parameters, *sensors::default_parameters(SensorKind::LnAccel, Chip::KXTC9_2050, 0));
  EXPECT_EQ(ln.provenance.history_id, 42);
  ASSERT_EQ(ln.provenance.quality.size(), 1u);
  EXPECT_EQ(ln.provenance.quality[0].name, "norm_error_rms_pct");
  EXPECT_EQ(ln.provenance.quality[0].value, 0.25);
  EXPECT_EQ(ln.provenance.quality[0].unit, "%");
  EXPECT_EQ(ln.lines.section, 9u);
  EXPECT_EQ(ln.lines.offset, 10u);
  EXPECT_EQ(ln.lines.sensitivity, 11u);
  EXPECT_EQ(ln.lines.alignment, 12u);
  EXPECT_EQ(f.sets[1].range_code, 1);  // ±500 deg/s
  EXPECT_EQ(f.sets[1].output_unit, "deg/s");
  EXPECT_EQ(f.find(SensorKind::Gyro, 1), &f.sets[1]);
  EXPECT_EQ(f.find(SensorKind::Gyro, 2), nullptr);
}

TEST(IniFile, SeveralRangesMapToTheChipsCodes) {
  // The LSM303AHTR numbers its ranges 0 = 2 g, 2 = 4 g, 3 = 8 g, 1 = 16 g; the section names
  // the full scale, with or without ± and unit.
  const std::string text =
      "[device]\nhardware = Shimmer3\nwrAccel_chip = LSM303AHTR\nmag_chip = LSM303AHTR\n"
      "[wrAccel ±16 g]\noffset = 1 2 3\nsensitivity = 209 209 209\nalignment = 0 -1 0; 1 0 0; 0 0 -1\n"
      "[wrAccel 4]\noffset = 4 5 6\nsensitivity = 836 836 836\nalignment = 0 -1 0; 1 0 0; 0 0 -1\n"
      "[wrAccel +-8 G]\noffset = 7 8 9\nsensitivity = 418 418 418\nalignment = 0 -1 0; 1 0 0; 0 0 -1\n"
      "[wrAccel ±2 g]\noffset = 0 0 0\nsensitivity = 1671 1671 1671\nalignment = 0 -1 0; 1 0 0; 0 0 -1\n"
      "[mag ±49.152 Ga]\noffset = 0 0 0\nsensitivity = 1 1 1\nalignment = 1 0 0; 0 1 0; 0 0 1\noutput_unit = local\n";
  const ParameterFile f = read_ok(text);
  ASSERT_EQ(f.sets.size(), 5u);
  const int codes[] = {1, 2, 3, 0, 0};
  const double scales[] = {16, 4, 8, 2, 49.152};
  for (std::size_t i = 0; i < 5; ++i) {
    EXPECT_EQ(f.sets[i].range_code, codes[i]) << i;
    EXPECT_EQ(f.sets[i].full_scale, scales[i]) << i;
  }
  EXPECT_EQ(f.sets[2].parameters.offset, Vec3(7, 8, 9));
  EXPECT_EQ(f.sets[4].output_unit, "local");
  // Written back, every section has its canonical name.
  const std::string out = write_parameter_file(f);
  for (const char* name : {"[wrAccel ±16 g]", "[wrAccel ±4 g]", "[wrAccel ±8 g]", "[wrAccel ±2 g]", "[mag ±49.152 Ga]"})
    EXPECT_NE(out.find(name), std::string::npos) << name;
  EXPECT_NE(out.find("# LSM303AHTR magnetometer, range code 0: offset in counts, sensitivity in counts per local "
                     "field unit"),
            std::string::npos)
      << out;
  EXPECT_NE(out.find("sensitivity in counts per m/s^2"), std::string::npos);
  expect_same_file(f, read_ok(out));
}

struct BadLine {
  int replace;            // line of kFile to replace
  std::string text;       // its replacement
  std::size_t line;       // line the error must name (0: none)
  std::string key;        // key the error must name (may be empty)
  std::string what;       // part of the message
};

TEST(IniValidation, EveryErrorNamesTheLineTheKeyAndWhatIsWrong) {
  const std::vector<BadLine> cases = {
      {10, "offset = 2253 abc 2253", 10, "offset", "\"abc\" is not a number"},
      {10, "offset = 2253,5 2253 2253", 10, "offset", "\"2253,5\" is not a number"},
      {11, "sensitivity = 92 nan 92", 11, "sensitivity", "\"nan\" is not a finite number"},
      {11, "sensitivity = 92 -inf 92", 11, "sensitivity", "\"-inf\" is not a finite number"},
      {10, "offset = 1e999 0 0", 10, "offset", "out of the range of a double"},
      {11, "sensitivity = 92 92", 11, "sensitivity", "expected 3 numbers (x y z), found 2"},
      {11, "sensitivity =", 11, "sensitivity", "expected 3 numbers (x y z), found 0"},
      {11, "sensitivity = 92 0 92", 11, "sensitivity", "the sensitivity of axis y is zero"},
      {12, "alignment = 1 0 0; 1 0 0; 0 0 1", 12, "alignment", "cannot be inverted"},
      {12, "alignment = 1 0 0; 0 1 0", 12, "alignment", "expected 3 rows separated by ';', found 2"},
      {12, "alignment = 1 0 0; 0 1; 0 0 1", 12, "alignment", "row 2 has 2 numbers"},
      {5, "hardware = Shimmer9", 5, "hardware", "unknown hardware \"Shimmer9\""},
      {6, "lnAccel_chip = KX", 6, "lnAccel_chip", "unknown chip \"KX\""},
      {7, "gyro_chip = KXTC9-2050", 7, "gyro_chip", "KXTC9-2050 is not a gyroscope chip"},
      {5, "hardware = Shimmer2r", 6, "lnAccel_chip", "a Shimmer2r has no KXTC9-2050"},
      {9, "[lnAccel ±4 g]", 9, "lnAccel ±4 g", "the KXTC9-2050 low-noise accelerometer has no ±4 g range"},
      {9, "[lnAccel ±2 deg/s]", 9, "", "the range of a low-noise accelerometer is in g, not deg/s"},
      {9, "[lnAccel]", 9, "lnAccel", "the section names no range"},
      {16, "[gyro fast]", 16, "gyro fast", "\"fast\" is not a range"},
      {14, "history_id = 7", 14, "history_id", "given a second time (first on line 13)"},
      {16, "[lnAccel 2]", 16, "lnAccel 2", "a second section for the ±2 g range (the first is on line 9)"},
      {16, "[lnAccel ±2 g]", 16, "", "a second [lnAccel ±2 g] section (the first is on line 9)"},
      {13, "history_id = -3", 13, "history_id", "\"-3\" is not a history id"},
      {20, "output_unit = furlong", 20, "output_unit", "unknown output unit \"furlong\""},
      {15, "just some words", 15, "", "is neither a [section], a key = value line nor a comment"},
      {15, "= 3", 15, "", "has no key before '='"},
      {16, "[gyro ±500 deg/s", 16, "", "is not closed with ']'"},
      {1, "key = value", 1, "key", "comes before any section"},
      {3, "format = shimmercal-parameters/2", 3, "format", "is not shimmercal-parameters/1"},
      {5, "# no hardware", 2, "", "[device] has no hardware key"},
      {14, "quality.norm_error_rms_pct = lots", 14, "quality.norm_error_rms_pct", "\"lots\" is not a number"},
      {7, "# no gyro chip", 16, "gyro ±500 deg/s", "[device] names no chip for the gyroscope"},
      {12, "# no alignment", 9, "lnAccel ±2 g", "no alignment (each section needs offset, sensitivity and alignment)"},
      {19, "# no alignment", 16, "gyro ±500 deg/s", "the file ends here, it may have been cut short"},
      {2, "[devices]", 0, "", "the parameter file has no [device] section"},
  };
  for (const BadLine& c : cases) {
    const std::string text = with_line(kFile, c.replace, c.text);
    auto r = read_parameter_file(text);
    ASSERT_FALSE(r.ok()) << c.text;
    const Error& e = r.error();
    EXPECT_EQ(e.code, kInvalidParameterFile) << c.text;
    if (c.line) {
      EXPECT_EQ(e.message.rfind("line " + std::to_string(c.line) + ": ", 0), 0u) << e.message;
    } else {
      EXPECT_EQ(e.message.rfind("line ", 0), std::string::npos) << e.message;
    }
    if (!c.key.empty()) {
      EXPECT_NE(e.message.find(c.key), std::string::npos) << e.message;
    }
    EXPECT_NE(e.message.find(c.what), std::string::npos) << e.message;
    EXPECT_FALSE(e.hint.empty()) << e.message;
  }
}

TEST(IniValidation, HintsSayWhatToDo) {
  auto r = read_parameter_file(with_line(kFile, 9, "[lnAccel ±4 g]"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().hint.find("±2 g (code 0)"), std::string::npos) << r.error().hint;
  r = read_parameter_file(with_line(kFile, 10, "offset = 2253,5 2253 2253"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().hint.find("decimal point"), std::string::npos) << r.error().hint;
  r = read_parameter_file(with_line(kFile, 5, "hardware = Shimmer2r"));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().hint.find("MMA7361"), std::string::npos) << r.error().hint;
}

TEST(IniWarnings, UnknownKeysAndSectionsAreWarningsWithTheirLine) {
  std::string text = with_line(kFile, 8, "colour = blue");
  text = with_line(text, 15, "operator = ada");
  text += "\n[notes]\ntext = anything\n";
  auto r = read_parameter_file(text);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->warnings.size(), 3u);
  EXPECT_EQ(r->warnings[0].code, kUnknownParameterKey);
  EXPECT_EQ(r->warnings[0].message, "line 8: unknown key \"colour\" in [device], ignored");
  EXPECT_EQ(r->warnings[1].code, kUnknownParameterKey);
  EXPECT_EQ(r->warnings[1].message, "line 15: unknown key \"operator\" in [lnAccel ±2 g], ignored");
  EXPECT_EQ(r->warnings[2].code, kUnknownParameterSection);
  EXPECT_EQ(r->warnings[2].message, "line 22: unknown section [notes], ignored");
  EXPECT_EQ(r->file.sets.size(), 2u);
}

TEST(IniComments, HashAndSemicolonCommentsBlankLinesCrLfAndByteOrderMark) {
  std::string text = "\xEF\xBB\xBF; written by hand\r\n";
  for (char c : with_line(with_line(kFile, 8, "   # indented comment"), 15, ";; another")) {
    if (c == '\n') text += '\r';
    text += c;
  }
  const ParameterFile f = read_ok(text);
  ASSERT_EQ(f.sets.size(), 2u);
  EXPECT_EQ(f.sets[0].lines.section, 10u);  // one line more than kFile
  EXPECT_EQ(f.device.name, "Lab #3");
  expect_same_file(f, read_ok(kFile));
}

// A hand-edited file: comments, an unknown key, an unknown section.
constexpr std::string_view kEdited =
    "# Lab 3, bench calibration\n"
    "[device]\n"
    "format = shimmercal-parameters/1\n"
    "name = Lab #3\n"
    "hardware = Shimmer3\n"
    "lnAccel_chip = KXTC9-2050\n"
    "gyro_chip = MPU9250\n"
    "mag_chip = LSM303AHTR\n"
    "colour = blue\n"
    "\n"
    "; low-noise accelerometer, calibrated on the jig\n"
    "[lnAccel ±2 g]\n"
    "offset = 2253 2253 2253\n"
    "# keep this comment\n"
    "sensitivity = 92 92 92\n"
    "alignment = 0 -1 0; -1 0 0; 0 0 -1\n"
    "operator = ada\n"
    "\n"
    "# the gyro was done twice\n"
    "[gyro ±500 deg/s]\n"
    "offset = 0 0 0\n"
    "sensitivity = 65.5 65.5 65.5\n"
    "alignment = 0 -1 0; -1 0 0; 0 0 -1\n"
    "\n"
    "[notes]\n"
    "text = anything\n"
    "\n"
    "[mag ±49.152 Ga]\n"
    "offset = 1 2 3\n"
    "sensitivity = 667 667 667\n"
    "alignment = 0 -1 0; 1 0 0; 0 0 -1\n";

TEST(IniComments, ReadModifyWriteKeepsCommentsUnknownKeysAndOrder) {
  auto r = read_parameter_file(kEdited);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->warnings.size(), 3u);  // colour, operator, [notes]

  // Unchanged, the text is the same byte for byte.
  auto same = update_parameter_file(kEdited, r->file);
  ASSERT_TRUE(same.ok()) << same.error().message;
  EXPECT_EQ(*same, kEdited);

  // New values for one set, one set dropped, one added.
  ParameterFile f = r->file;
  f.sets[0].parameters.sensitivity = Vec3(91.5, 92.25, 93);
  f.sets[0].provenance.method = "best";
  f.sets[0].provenance.history_id = 7;
  f.sets.erase(f.sets.begin() + 1);  // gyro ±500
  ParameterSet gyro;
  gyro.sensor = SensorKind::Gyro;
  gyro.full_scale = 2000;
  gyro.range_code = 3;
  gyro.parameters = *sensors::default_parameters(SensorKind::Gyro, Chip::MPU9250, 3);
  f.sets.push_back(gyro);
  auto updated = update_parameter_file(kEdited, f);
  ASSERT_TRUE(updated.ok()) << updated.error().message;
  const std::string& out = *updated;
  for (const char* kept : {"# Lab 3, bench calibration\n", "colour = blue\n",
                           "; low-noise accelerometer, calibrated on the jig\n[lnAccel ±2 g]\n",
                           "offset = 2253 2253 2253\n# keep this comment\nsensitivity = 91.5 92.25 93\n",
                           "operator = ada\nmethod = best\nhistory_id = 7\n", "[notes]\ntext = anything\n",
                           "[gyro ±2000 deg/s]\n# MPU9250 gyroscope, range code 3"})
    EXPECT_NE(out.find(kept), std::string::npos) << kept << "\n---\n" << out;
  for (const char* dropped : {"# the gyro was done twice", "[gyro ±500 deg/s]", "65.5"})
    EXPECT_EQ(out.find(dropped), std::string::npos) << dropped << "\n---\n" << out;
  EXPECT_LT(out.find("[notes]"), out.find("[mag ±49.152 Ga]"));
  auto back = read_parameter_file(out);
  ASSERT_TRUE(back.ok()) << back.error().message << "\n" << out;
  EXPECT_EQ(back->warnings.size(), 3u);
  expect_same_file(f, back->file);
}

TEST(IniComments, UpdateRefusesABaseThatIsNoIniFile) {
  auto r = update_parameter_file("[device\n", ParameterFile{});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, kInvalidParameterFile);
}

TEST(IniTruncated, AFileCutShortGivesAClearErrorOrAWarning) {
  std::mt19937_64 rng(7);
  const ParameterFile f = random_file(rng);
  const std::string text = write_parameter_file(f);
  // A file cut in the middle of its last section, after a whole line.
  const auto last = text.rfind('[');
  const auto cut = text.find("\nsensitivity =", last) + 1;
  auto r = read_parameter_file(std::string_view(text).substr(0, cut));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("no sensitivity, alignment"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("cut short"), std::string::npos) << r.error().message;
  // In the middle of an alignment, of a section header.
  const auto align = text.find("\nalignment =", last) + 1;
  r = read_parameter_file(std::string_view(text).substr(0, align + 25));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("alignment: "), std::string::npos) << r.error().message;
  r = read_parameter_file(std::string_view(text).substr(0, last + 6));
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("not closed with ']'"), std::string::npos) << r.error().message;
  // Every cut: an error that names a line, or a file whose sets are a prefix of the whole,
  // with a warning when the cut is not at a line end.
  for (std::size_t n = 0; n < text.size(); n += 7) {
    const std::string_view part = std::string_view(text).substr(0, n);
    auto p = read_parameter_file(part);
    if (!p.ok()) {
      EXPECT_EQ(p.error().code, kInvalidParameterFile);
      EXPECT_FALSE(p.error().message.empty());
      continue;
    }
    ASSERT_LE(p->file.sets.size(), f.sets.size());
    const bool at_line_end = part.empty() || part.back() == '\n';
    bool warned = false;
    for (const auto& w : p->warnings) warned = warned || w.code == kNoFinalLineEnd;
    EXPECT_EQ(warned, !at_line_end) << n;
  }
}

// Restores the global locale (and the C locale) when it goes out of scope.
struct LocaleGuard {
  std::locale saved = std::locale();
  std::string saved_c = std::setlocale(LC_ALL, nullptr);
  ~LocaleGuard() {
    std::locale::global(saved);
    std::setlocale(LC_ALL, saved_c.c_str());
  }
};

struct CommaDecimal : std::numpunct<char> {
  char do_decimal_point() const override { return ','; }
  char do_thousands_sep() const override { return '.'; }
  std::string do_grouping() const override { return "\3"; }
};

TEST(IniLocale, ACommaDecimalStreamLocaleChangesNothing) {
  LocaleGuard guard;
  std::locale::global(std::locale(std::locale::classic(), new CommaDecimal));
  std::ostringstream probe;
  probe << 2.5;
  ASSERT_EQ(probe.str(), "2,5");  // the global locale is in effect
  std::mt19937_64 rng(99);
  const ParameterFile f = random_file(rng);
  expect_same_file(f, read_ok(write_parameter_file(f)));
  const ParameterFile g = read_ok(kFile);
  EXPECT_EQ(g.sets[1].parameters.sensitivity, Vec3(65.5, 65.5, 65.5));
  EXPECT_NE(write_parameter_file(g).find("sensitivity = 65.5 65.5 65.5"), std::string::npos);
}

TEST(IniLocale, AnInstalledCommaDecimalLocaleChangesNothing) {
  LocaleGuard guard;
  std::string used;
  for (const char* name : {"de_DE.UTF-8", "de_DE.utf8", "de_DE", "fr_FR.UTF-8", "fr_FR.utf8", "nl_NL.UTF-8",
                           "it_IT.UTF-8", "es_ES.UTF-8", "ru_RU.UTF-8"}) {
    try {
      std::locale::global(std::locale(name));  // also sets the C locale
      used = name;
      break;
    } catch (const std::runtime_error&) {
    }
  }
  if (used.empty())
    GTEST_SKIP() << "no comma-decimal locale is installed (tried de_DE, fr_FR, nl_NL, it_IT, es_ES, ru_RU); "
                    "install one (e.g. de_DE.UTF-8) to run this check";
  ASSERT_EQ(std::use_facet<std::numpunct<char>>(std::locale()).decimal_point(), ',') << used;
  ASSERT_EQ(std::string(std::localeconv()->decimal_point), ",") << used;
  std::mt19937_64 rng(99);
  const ParameterFile f = random_file(rng);
  expect_same_file(f, read_ok(write_parameter_file(f)));
  const ParameterFile g = read_ok(kFile);
  EXPECT_EQ(g.sets[1].parameters.sensitivity, Vec3(65.5, 65.5, 65.5));
  EXPECT_NE(write_parameter_file(g).find("sensitivity = 65.5 65.5 65.5"), std::string::npos);
}

TEST(IniFile, ASolvedRunBecomesASetThatRoundTrips) {
  calibration::Solution s;
  s.sensor = SensorKind::Mag;
  s.method = calibration::Method::Best;
  s.parameters.offset = Vec3(-112.25, 87.5, 301.125);
  s.parameters.sensitivity = Vec3(331.5, 327.0, 340.5) / 3.0;
  s.output_unit = "local";
  s.add_figure("norm_error_rms_pct", 1.0 / 3.0, "%", "RMS of |m| - 1");
  s.add_figure("samples_overflowed", 0, "", "samples left out");
  const auto* sc = sensors::find_sensor_chip(SensorKind::Mag, Chip::LSM303DLHC);
  ParameterFile f;
  f.device.hardware = Hardware::Shimmer3;
  f.device.chips = old_imu();
  f.sets.push_back(parameter_set_from_solution(s, *sc->find_code(3), "2026-03-01T12:34:56.789Z", 17));
  EXPECT_EQ(f.sets[0].full_scale, 2.5);
  EXPECT_EQ(f.sets[0].provenance.method, "best");
  const std::string text = write_parameter_file(f);
  EXPECT_NE(text.find("[mag ±2.5 Ga]\n"), std::string::npos) << text;
  EXPECT_NE(text.find("quality.norm_error_rms_pct = 0.3333333333333333 %\n"), std::string::npos) << text;
  EXPECT_NE(text.find("quality.samples_overflowed = 0\n"), std::string::npos) << text;
  expect_same_file(f, read_ok(text));
}

TEST(IniDefaults, EveryDefaultFileParsesBackToTheChipTables) {
  const auto files = default_parameter_files();
  ASSERT_EQ(files.size(), 4u);
  EXPECT_EQ(files[0].file_name, "Shimmer2_default.ini");
  EXPECT_EQ(files[1].file_name, "Shimmer2r_default.ini");
  EXPECT_EQ(files[2].file_name, "Shimmer3_oldIMU_default.ini");
  EXPECT_EQ(files[3].file_name, "Shimmer3_newIMU_default.ini");
  for (const auto& d : files) {
    SCOPED_TRACE(d.file_name);
    auto r = read_parameter_file(write_parameter_file(d.file));
    ASSERT_TRUE(r.ok()) << r.error().message;
    EXPECT_TRUE(r->warnings.empty());
    const ParameterFile& f = r->file;
    EXPECT_EQ(f.device.hardware, d.file.device.hardware);
    std::size_t expected_sets = 0;
    for (SensorKind s : sensors::kAllSensorKinds) {
      EXPECT_EQ(f.device.chips.of(s), d.file.device.chips.of(s));
      const auto chip = f.device.chips.of(s);
      if (!chip) continue;
      const auto* sc = sensors::find_sensor_chip(s, *chip);
      ASSERT_NE(sc, nullptr);
      for (const auto& range : sc->ranges) {
        ++expected_sets;
        const ParameterSet* set = f.find(s, range.code);
        ASSERT_NE(set, nullptr) << sensors::sensor_api_name(s) << " " << sc->range_label(range);
        expect_same_parameters(set->parameters, *sensors::default_parameters(s, *chip, range.code));
        EXPECT_EQ(set->full_scale, range.full_scale);
        EXPECT_EQ(set->provenance.method, "datasheet");
        EXPECT_EQ(set->output_unit, sensors::unit_symbol(sc->unit));
      }
    }
    EXPECT_EQ(f.sets.size(), expected_sets);
  }
  EXPECT_EQ(files[1].file.device.chips.ln_accel, Chip::MMA7361);
  EXPECT_EQ(files[1].file.sets.size(), 2u + 1u + 8u);  // MMA7361 1.5/6 g, gyro, HMC5883L
  EXPECT_EQ(files[3].file.device.chips.gyro, Chip::MPU9250);
}

TEST(IniDefaults, HardwareWithoutCalibratedSensorsHasNoDefaultFile) {
  for (Hardware hw : {Hardware::Shimmer1, Hardware::Sr30, Hardware::Shimmer3R}) {
    auto r = default_parameter_file(hw, sensors::identify_chips(hw, std::nullopt));
    ASSERT_FALSE(r.ok());
    EXPECT_EQ(r.error().code, "unsupportedHardware");
  }
}

TEST(IniCheck, TheSameHardwareLoadsEverySet) {
  const ParameterFile f = read_ok(kFile);
  auto r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()});
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_TRUE(r->warnings.empty());
  ASSERT_EQ(r->sets.size(), 2u);
  EXPECT_EQ(r->sets[1].range_code, 1);
  // One sensor out of a file with several.
  r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()}, {{SensorKind::Gyro}, false});
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->sets.size(), 1u);
  EXPECT_EQ(r->sets[0].sensor, SensorKind::Gyro);
  // A sensor the file does not have.
  r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()}, {{SensorKind::Mag}, false});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, kInvalidParameterFile);
  EXPECT_NE(r.error().message.find("no parameters for the magnetometer"), std::string::npos);
}

TEST(IniCheck, AnotherHardwareIsRefusedUnlessOverriddenAndThenNeedsRangesTheDeviceHas) {
  const ParameterFile f = read_ok(kFile);
  const ParameterTarget s2r{Hardware::Shimmer2r, sensors::identify_chips(Hardware::Shimmer2r, std::nullopt)};
  auto r = check_parameter_file(f, s2r);
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, kHardwareMismatch);
  EXPECT_EQ(r.error().message, "line 5: [device] hardware: the file is for a Shimmer3, the device is a Shimmer2r");
  EXPECT_NE(r.error().hint.find("override"), std::string::npos);
  // With the override the ±2 g set still needs a ±2 g range: the MMA7361 has 1.5 and 6 g.
  r = check_parameter_file(f, s2r, {{}, true});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, kInvalidParameterFile);
  EXPECT_EQ(r.error().message.rfind("line 9: [lnAccel ±2 g]: the device's MMA7361 low-noise accelerometer has no "
                                    "±2 g range",
                                    0),
            0u)
      << r.error().message;
  // The gyroscope alone loads (both have ±500 deg/s), with a warning.
  r = check_parameter_file(f, s2r, {{SensorKind::Gyro}, true});
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->sets.size(), 1u);
  EXPECT_EQ(r->sets[0].range_code, 0);  // the Shimmer2r gyroscope's code
  ASSERT_FALSE(r->warnings.empty());
  EXPECT_EQ(r->warnings[0].code, "hardwareOverridden");
}

TEST(IniCheck, OtherChipsAreRefusedUnlessOverriddenAndRangesMoveToTheDevicesCodes) {
  ParameterFile f = read_ok(
      "[device]\nhardware = Shimmer3\nwrAccel_chip = LSM303DLHC\nmag_chip = LSM303DLHC\n"
      "[wrAccel ±4 g]\noffset = 0 0 0\nsensitivity = 815 815 815\nalignment = -1 0 0; 0 1 0; 0 0 -1\n"
      "[mag ±1.3 Ga]\noffset = 0 0 0\nsensitivity = 1100 1100 980\nalignment = -1 0 0; 0 1 0; 0 0 -1\n");
  ASSERT_EQ(f.sets.size(), 2u);
  EXPECT_EQ(f.sets[0].range_code, 1);  // LSM303DLHC ±4 g
  auto r = check_parameter_file(f, {Hardware::Shimmer3, old_imu()});
  ASSERT_TRUE(r.ok()) << r.error().message;
  r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, kHardwareMismatch);
  EXPECT_EQ(r.error().message,
            "line 3: [device] wrAccel_chip: the file's wide-range accelerometer is a LSM303DLHC, the device's a "
            "LSM303AHTR");
  r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()}, {{SensorKind::WrAccel}, true});
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->sets.size(), 1u);
  EXPECT_EQ(r->sets[0].range_code, 2);  // LSM303AHTR ±4 g
  EXPECT_EQ(r->warnings.size(), 1u);
  // The LSM303AHTR magnetometer has one range (±49.152 Ga): the ±1.3 Ga set cannot load.
  r = check_parameter_file(f, {Hardware::Shimmer3, new_imu()}, {{}, true});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message.rfind("line 9: [mag ±1.3 Ga]: the device's LSM303AHTR magnetometer has no ±1.3 Ga", 0),
            0u)
      << r.error().message;
  // A sensor the device lacks.
  ChipSet no_mag = old_imu();
  no_mag.mag.reset();
  r = check_parameter_file(f, {Hardware::Shimmer3, no_mag});
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message, "line 9: [mag ±1.3 Ga]: the device has no magnetometer");
}

}  // namespace
}  // namespace shimmercal::formats
