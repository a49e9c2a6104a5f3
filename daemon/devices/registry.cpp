#include "daemon/devices/registry.hpp"

#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "core/protocol/device_uri.hpp"
#include "daemon/devices/state_files.hpp"

namespace shimmercal::devices {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

Error invalid(std::string what) {
  return make_error("invalidRegistry", std::move(what), "the file was kept aside; add the devices again");
}

// Renames `file` to `file.<tag>-<time>` (with a counter if that exists) and says where.
std::string keep_aside(const fs::path& file, const std::string& tag) {
  fs::path target = file.string() + "." + tag + "-" + compact_utc_now();
  for (int i = 1; fs::exists(target) && i < 100; ++i)
    target = file.string() + "." + tag + "-" + compact_utc_now() + "-" + std::to_string(i);
  std::error_code ec;
  fs::rename(file, target, ec);
  if (ec) return fmt::format("it could not be moved aside ({}); it stays as {}", ec.message(), file.string());
  return fmt::format("kept as {}", target.string());
}

}  // namespace

std::string registry_to_json(const std::vector<api::DeviceRecord>& records) {
  json devices = json::array();
  for (const auto& r : records) {
    if (r.ephemeral) continue;
    devices.push_back(json{{"id", r.id}, {"uri", r.uri}, {"name", r.name}, {"added_at", r.added_at}});
  }
  return json{{"format", kRegistryFormat}, {"devices", devices}}.dump(2) + "\n";
}

Result<std::vector<api::DeviceRecord>> registry_from_json(const std::string& text) {
  const json j = json::parse(text, nullptr, false);
  if (j.is_discarded()) return invalid("the registry is not valid JSON (a half-written or damaged file)");
  if (!j.is_object() || j.value("format", "") != kRegistryFormat)
    return invalid(fmt::format("the registry does not say \"format\": \"{}\"", kRegistryFormat));
  const auto devices = j.find("devices");
  if (devices == j.end() || !devices->is_array()) return invalid("the registry has no \"devices\" array");
  std::vector<api::DeviceRecord> out;
  std::set<std::string> ids;
  for (std::size_t i = 0; i < devices->size(); ++i) {
    const json& d = (*devices)[i];
    const auto text_field = [&](const char* key, bool required) -> Result<std::string> {
      const auto it = d.is_object() ? d.find(key) : d.end();
      if (it == d.end()) {
        if (required) return invalid(fmt::format("device {} has no \"{}\"", i, key));
        return std::string();
      }
      if (!it->is_string()) return invalid(fmt::format("device {}: \"{}\" must be a string", i, key));
      return it->get<std::string>();
    };
    api::DeviceRecord r;
    auto id = text_field("id", true);
    if (!id) return id.error();
    auto uri = text_field("uri", true);
    if (!uri) return uri.error();
    auto name = text_field("name", false);
    if (!name) return name.error();
    auto added = text_field("added_at", false);
    if (!added) return added.error();
    if (id->empty()) return invalid(fmt::format("device {} has an empty id", i));
    if (auto valid = api::check_device_id(*id); !valid)
      return invalid(fmt::format("device {}: {}", i, valid.error().message));
    auto parsed = protocol::parse_device_uri(*uri);
    if (!parsed) return invalid(fmt::format("device {} ({}): {}", i, *id, parsed.error().message));
    if (!ids.insert(*id).second) return invalid(fmt::format("device id {} appears twice", *id));
    r.id = std::move(*id);
    r.uri = protocol::to_string(*parsed);
    r.name = std::move(*name);
    r.added_at = std::move(*added);
    out.push_back(std::move(r));
  }
  return out;
}

RegistryFile::RegistryFile(std::string state_dir) : dir_(std::move(state_dir)) {
  if (!dir_.empty()) path_ = (fs::path(dir_) / kRegistryFileName).string();
}

RegistryFile::Loaded RegistryFile::load() const {
  Loaded out;
  if (path_.empty()) return out;
  const fs::path tmp = path_ + ".tmp";
  std::error_code ec;
  if (fs::exists(tmp, ec)) {
    // An interrupted write: the registry itself is the previous complete version.
    out.problems.push_back(fmt::format("an interrupted registry write was found; {}", keep_aside(tmp, "interrupted")));
  }
  if (!fs::exists(path_, ec)) return out;
  std::ifstream in(path_, std::ios::binary);
  std::ostringstream text;
  text << in.rdbuf();
  if (!in && !in.eof()) {
    out.problems.push_back(fmt::format("the registry {} cannot be read", path_));
    return out;
  }
  auto records = registry_from_json(text.str());
  if (!records) {
    out.problems.push_back(fmt::format("{}: {}; {}", path_, records.error().message, keep_aside(path_, "unreadable")));
    return out;
  }
  out.records = std::move(*records);
  return out;
}

Result<void> RegistryFile::save(const std::vector<api::DeviceRecord>& records) const {
  if (path_.empty()) return {};
  return write_file_atomically(path_, registry_to_json(records), "registryWriteFailed");
}

}  // namespace shimmercal::devices
