#pragma once
// Parameter files (docs/formats.md, "Parameter files"): the calibration parameters of one
// device as plain INI a person can read and edit, one section per (sensor, range), as the
// manual's save/load workflow keeps them (§7.7). Core does no file I/O: text in, text out.
//
//   [device]                      name, address, uri, hardware, firmware, <sensor>_chip
//   [lnAccel ±2 g]                offset, sensitivity, alignment, output_unit,
//                                 solved_at, method, history_id, quality.<figure>
//
// Numbers are written with the shortest representation that reads back to the same double
// (std::to_chars) and read with std::from_chars: exact round trips in the C locale whatever
// the process locale is. `#` and `;` start a comment at the beginning of a line only (`;`
// separates the rows of an alignment). Unknown keys and sections are warnings, not errors.
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/calibration/parameters.hpp"
#include "core/calibration/solution.hpp"
#include "core/sensors/sensors.hpp"
#include "core/util/error.hpp"

namespace shimmercal::formats {

// The [device] key `format` this build writes and reads.
inline constexpr std::string_view kParameterFileFormat = "shimmercal-parameters/1";
// Error codes.
inline constexpr const char* kInvalidParameterFile = "invalidParameterFile";  // malformed or implausible file
inline constexpr const char* kHardwareMismatch = "hardwareMismatch";          // file for other hardware or chips
// Warning codes of the reader.
inline constexpr const char* kUnknownParameterKey = "unknownParameterKey";
inline constexpr const char* kUnknownParameterSection = "unknownParameterSection";
inline constexpr const char* kNoFinalLineEnd = "noFinalLineEnd";

// The [device] section.
struct ParameterFileDevice {
  std::string name;      // the registry's name, may be empty
  std::string address;   // Bluetooth MAC, may be empty
  std::string uri;       // device URI, may be empty
  sensors::Hardware hardware = sensors::Hardware::Shimmer3;
  std::string firmware;  // free text, may be empty
  sensors::ChipSet chips;  // the chip of every sensor that has a section (more allowed)
};

// Where a set of parameters came from. Every field is optional.
struct ParameterProvenance {
  std::string solved_at;  // ISO 8601 UTC, as the history writes it
  std::string method;     // "shimmer", "best", "datasheet" or free text
  std::optional<int64_t> history_id;
  std::vector<calibration::QualityFigure> quality;  // name, value, unit (description not stored)
};

// Line numbers (1-based) of a set's section and keys in the text it was read from; 0 when
// not read from text. Used to name the line in errors found after reading.
struct ParameterSetLines {
  std::size_t section = 0, offset = 0, sensitivity = 0, alignment = 0;
};

// One (sensor, range) section.
struct ParameterSet {
  sensors::SensorKind sensor = sensors::SensorKind::LnAccel;
  double full_scale = 0;   // natural units (g, deg/s, Ga): the range as the section names it
  uint8_t range_code = 0;  // the range's code on the file's chip (filled by the reader)
  calibration::CalibrationParameters parameters;
  // Unit of the calibrated output; empty means the sensor's natural unit (m/s^2, deg/s, Ga).
  // A magnetometer calibrated on a sphere has "local" (counts per local field unit).
  std::string output_unit;
  ParameterProvenance provenance;
  ParameterSetLines lines;
};

// A set from a solved run for one range of a chip: the solution's parameters, output unit,
// method and quality figures, with when it was solved and its history id when known.
ParameterSet parameter_set_from_solution(const calibration::Solution& solution, const sensors::RangeSpec& range,
                                         std::string solved_at = {}, std::optional<int64_t> history_id = {});

struct ParameterFile {
  ParameterFileDevice device;
  std::vector<ParameterSet> sets;  // in file order
  // Lines of the [device] hardware key and of each <sensor>_chip key (by SensorKind); 0 when
  // not read from text.
  std::size_t hardware_line = 0;
  std::array<std::size_t, 4> chip_lines{};

  const ParameterSet* find(sensors::SensorKind sensor, uint8_t range_code) const;
};

struct ParameterFileRead {
  ParameterFile file;
  std::vector<calibration::Warning> warnings;  // unknown keys and sections, a missing final line end
};

// Reads and validates a whole file: syntax, the [device] section (hardware and chips known,
// each chip one that hardware has), every section naming a sensor with a chip and a range
// that chip has, offset/sensitivity/alignment present with finite numbers, non-zero
// sensitivities and an invertible alignment. The first error (`invalidParameterFile`) names
// the line, the key and what is wrong; unknown keys are warnings.
Result<ParameterFileRead> read_parameter_file(std::string_view text);

// Writes the file: a header comment, [device], then one section per set in order, with a
// comment naming the chip, the range code and the units. Doubles use the shortest
// representation that round-trips. Does not validate (the reader does).
std::string write_parameter_file(const ParameterFile& file);

// Read-modify-write: the text of `file` laid out like `base` (a file read earlier, possibly
// edited by a person). Comments, blank lines, unknown keys and unknown sections of `base`
// are kept where they were, and so is the order of its sections and keys; known keys get
// the values of `file`; sections of `base` that `file` no longer has are dropped with the
// comment lines just above them; new sets are appended as write_parameter_file writes them.
// Fails only when `base` is not syntactically an INI file.
Result<std::string> update_parameter_file(std::string_view base, const ParameterFile& file);

// The device a file is about to be loaded into.
struct ParameterTarget {
  sensors::Hardware hardware = sensors::Hardware::Shimmer3;
  sensors::ChipSet chips;
};
struct ParameterImportOptions {
  std::vector<sensors::SensorKind> sensors;  // the sensors to load; empty: every sensor of the file
  bool override_hardware = false;            // accept a file of other hardware or chips
};
struct ParameterImport {
  std::vector<ParameterSet> sets;  // range_code of the device's chip
  std::vector<calibration::Warning> warnings;
};

// Checks a file read by read_parameter_file against a device before anything changes: the
// file's hardware and chips must be the device's (`hardwareMismatch`, unless
// override_hardware), every selected sensor must be one the device has and every range one
// its chip has (`invalidParameterFile`, naming the line). Returns the selected sets with
// their range codes on the device's chips.
Result<ParameterImport> check_parameter_file(const ParameterFile& file, const ParameterTarget& target,
                                             const ParameterImportOptions& options = {});

// The datasheet defaults (manual Appendix I) of every range of every sensor of `chips`, as a
// file for `hardware` (method "datasheet"). Error `unsupportedHardware` when `chips` is empty.
Result<ParameterFile> default_parameter_file(sensors::Hardware hardware, const sensors::ChipSet& chips);

// One default file per chip set the project knows (the manual's `ShimmerX_default.ini`):
// Shimmer2 (HMC5843), Shimmer2r (HMC5883L), Shimmer3 with the old and with the new IMU chips.
struct DefaultParameterFile {
  std::string file_name;  // "Shimmer2r_default.ini", "Shimmer3_newIMU_default.ini"
  ParameterFile file;
};
std::vector<DefaultParameterFile> default_parameter_files();

// The text of a number as the writer puts it: the shortest form that reads back exactly.
std::string format_parameter_number(double v);

}  // namespace shimmercal::formats
