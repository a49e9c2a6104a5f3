#pragma once
// The device registry file: `devices.json` in the state directory, the devices that
// devices.add registered (emulated devices of --simulate are not written).
//
//   {"format": "shimmercal-devices/1",
//    "devices": [{"id": "...", "uri": "...", "name": "...", "added_at": "..."}]}
//
// Writes are atomic: a temporary file in the same directory, fsync, rename over the old
// file, fsync of the directory; a crash leaves either the old or the new registry. A file
// that cannot be read is never overwritten: it is renamed aside
// (devices.json.unreadable-<UTC time>) and the problem reported, and so is a temporary file
// left by an interrupted write.
#include <string>
#include <vector>

#include "api/device_service.hpp"
#include "core/util/error.hpp"

namespace shimmercal::devices {

inline constexpr const char* kRegistryFormat = "shimmercal-devices/1";
inline constexpr const char* kRegistryFileName = "devices.json";

// Pure conversions (tests and the file below).
std::string registry_to_json(const std::vector<api::DeviceRecord>& records);
// Error "invalidRegistry" naming what is wrong (format, a field, a duplicate id).
Result<std::vector<api::DeviceRecord>> registry_from_json(const std::string& text);

class RegistryFile {
 public:
  // `state_dir` empty: nothing is read or written (the registry lives in memory).
  explicit RegistryFile(std::string state_dir);

  struct Loaded {
    std::vector<api::DeviceRecord> records;
    std::vector<std::string> problems;  // what was wrong and where the file was kept
  };
  Loaded load() const;
  // Writes the non-ephemeral records. Error "registryWriteFailed" with the reason.
  Result<void> save(const std::vector<api::DeviceRecord>& records) const;

  bool persistent() const { return !path_.empty(); }
  const std::string& path() const { return path_; }

 private:
  std::string dir_;
  std::string path_;
};

}  // namespace shimmercal::devices
