#pragma once
// params.exportIni and params.importIni: a device's calibration parameters as a parameter
// file (core/formats/parameter_ini.hpp, docs/formats.md "Parameter files") and back, the
// manual's save/load workflow (§7.7). Text travels in and out over the API, so a browser or a
// remote script never needs a path on the daemon's host; a `path` names a file in the state
// directory's `parameters/` folder only (api::ParameterFolder, implemented by the daemon).
//
// An import is checked as a whole (the file's syntax and values, its hardware and chips
// against the device's) before anything changes; then every selected set becomes the
// application's parameters of its (sensor, range) in one step (origin "file"). It never
// writes the device: params.writeToDevice does, as after a solved run.
#include <chrono>
#include <optional>
#include <string>
#include <string_view>

#include "api/calibration_service.hpp"
#include "api/device_service.hpp"
#include "api/dispatcher.hpp"

namespace shimmercal::api {

// The `parameters/` folder of the daemon's state directory. Every path is relative to it; one
// that resolves outside it (absolute, `..`, a symbolic link anywhere, not `.ini`, control
// characters) is refused with invalidParams naming params.path. Without a state directory
// every call fails with parameterFolderUnavailable. Thread-safe.
class ParameterFolder {
 public:
  virtual ~ParameterFolder() = default;
  // Writes `text` atomically (temporary file, fsync, rename, fsync of the directory),
  // creating the folders on the way. Returns the path relative to the folder.
  virtual Result<std::string> write(const std::string& relative_path, const std::string& text) = 0;
  virtual Result<std::string> read(const std::string& relative_path) const = 0;
};

// `folder` may be null: a path is then refused (parameterFolderUnavailable). File work and the
// import run through `run` (the daemon's blocking worker) so no I/O thread waits for a disk.
void register_parameter_file_methods(MethodTable& table, DeviceService& devices, CalibrationService& calibration,
                                     ParameterFolder* folder, BlockingRunner run = {});

// The file name params.exportIni suggests: the device's name (its id when it has none), the
// sensor when only one is exported, and the UTC date, made file-name safe:
// "Shimmer-A1B2_2026-12-20.ini", "Shimmer-A1B2_gyro_2026-12-20.ini".
std::string suggested_parameter_file_name(std::string_view device_name, std::optional<SensorKind> only_sensor,
                                          std::chrono::system_clock::time_point now);

// Where a parameter file error or warning message ("line 11: [lnAccel ±2 g] sensitivity: ...")
// points: line 0 and empty names when it says nothing.
struct ParameterFileLocation {
  std::size_t line = 0;
  std::string section, key;
};
ParameterFileLocation parameter_file_location(std::string_view message);

}  // namespace shimmercal::api
