// shimmercal params: parameter files (docs/formats.md, "Parameter files"). Offline: the
// datasheet default files, a history entry's parameters (the history opened read-only) and
// checking a file; through a running shimmercald: export and import a connected device's
// parameters, and show them (params.get).
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "api/history_methods.hpp"
#include "cli/commands.hpp"
#include "cli/rpc_client.hpp"
#include "core/formats/parameter_ini.hpp"
#include "core/sensors/sensors.hpp"
#include "daemon/storage/history_store.hpp"

namespace shimmercal::cli {
namespace {

using nlohmann::json;
namespace fs = std::filesystem;

int fail(const Error& e) {
  std::fprintf(stderr, "shimmercal params: %s\n", e.message.c_str());
  if (!e.hint.empty()) std::fprintf(stderr, "  hint: %s\n", e.hint.c_str());
  return kExitFailed;
}

int usage(const std::string& why) {
  std::fprintf(stderr, "shimmercal params: %s (see shimmercal help params)\n", why.c_str());
  return kExitUsage;
}

// The --hardware names of the default files (one per chip set the project knows).
struct HardwareOption {
  const char* name;
  const char* file_name;  // default_parameter_files()
};
constexpr HardwareOption kHardwareOptions[] = {
    {"shimmer2", "Shimmer2_default.ini"},
    {"shimmer2r", "Shimmer2r_default.ini"},
    {"shimmer3", "Shimmer3_oldIMU_default.ini"},
    {"shimmer3-newimu", "Shimmer3_newIMU_default.ini"},
};

std::string hardware_option_names() {
  std::string names;
  for (const auto& h : kHardwareOptions) names += (names.empty() ? "" : ", ") + std::string(h.name);
  return names;
}

// The default file of a --hardware name (`shimmer3-new`, simulate's spelling, is accepted too).
const formats::DefaultParameterFile* default_file_for(const std::vector<formats::DefaultParameterFile>& files,
                                                      std::string name) {
  if (name == "shimmer3-new") name = "shimmer3-newimu";
  for (const auto& h : kHardwareOptions) {
    if (name != h.name) continue;
    for (const auto& f : files)
      if (f.file_name == h.file_name) return &f;
  }
  return nullptr;
}

Result<std::string> read_text_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in)
    return make_error("fileNotReadable", fmt::format("cannot open {}: {}", path, std::strerror(errno)),
                      "check the path and the permissions");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

Result<void> write_text_file(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (out) out << text;
  if (out) out.close();
  if (!out)
    return make_error("fileNotWritable", fmt::format("cannot write {}: {}", path, std::strerror(errno)),
                      "check the directory exists and is writable");
  return {};
}

// The text to standard output, or into --out FILE.
int emit(const std::string& text, const std::optional<std::string>& out) {
  if (!out) {
    std::fwrite(text.data(), 1, text.size(), stdout);
    return kExitOk;
  }
  if (auto w = write_text_file(*out, text); !w) return fail(w.error());
  return kExitOk;
}

std::optional<std::vector<std::string>> sensor_names(const std::vector<std::string>& given, std::string& bad) {
  std::vector<std::string> out;
  for (const auto& s : given) {
    const auto kind = sensors::parse_sensor_kind(s);
    if (!kind) {
      bad = s;
      return std::nullopt;
    }
    out.emplace_back(sensors::sensor_api_name(*kind));
  }
  return out;
}

// "lnAccel ±2 g (code 0)"; the range code alone when the chip is not known.
std::string set_label(const formats::ParameterFile& file, const formats::ParameterSet& set) {
  const auto chip = file.device.chips.of(set.sensor);
  const auto* table = chip ? sensors::find_sensor_chip(set.sensor, *chip) : nullptr;
  const auto* range = table ? table->find_code(set.range_code) : nullptr;
  return fmt::format("{} {} (code {})", sensors::sensor_api_name(set.sensor),
                     range ? table->range_label(*range) : fmt::format("{}", set.full_scale), set.range_code);
}

void print_vec(const char* name, const Vec3& v) {
  std::printf("  %-12s %s %s %s\n", name, formats::format_parameter_number(v[0]).c_str(),
              formats::format_parameter_number(v[1]).c_str(), formats::format_parameter_number(v[2]).c_str());
}

int run_defaults(Args& args) {
  const auto hardware = args.take_all("hardware");
  const auto out_dir = args.take("out");
  const auto rest = args.rest();
  if (!args.error().empty()) return usage(args.error());
  if (!rest.empty()) return usage("defaults takes no positional arguments");
  const auto files = formats::default_parameter_files();
  std::vector<const formats::DefaultParameterFile*> chosen;
  for (const auto& h : hardware) {
    const auto* f = default_file_for(files, h);
    if (!f) return usage(fmt::format("unknown hardware \"{}\" ({})", h, hardware_option_names()));
    chosen.push_back(f);
  }
  if (!out_dir) {
    if (chosen.size() != 1) return usage("give one --hardware H for standard output, or --out DIR for the files");
    return emit(formats::write_parameter_file(chosen[0]->file), std::nullopt);
  }
  if (chosen.empty())
    for (const auto& f : files) chosen.push_back(&f);
  std::error_code ec;
  fs::create_directories(*out_dir, ec);
  if (ec) return fail(make_error("fileNotWritable", fmt::format("cannot create {}: {}", *out_dir, ec.message())));
  for (const auto* f : chosen) {
    const std::string path = (fs::path(*out_dir) / f->file_name).string();
    if (auto w = write_text_file(path, formats::write_parameter_file(f->file)); !w) return fail(w.error());
    std::printf("%s\n", path.c_str());
  }
  return kExitOk;
}

int run_check(Args& args) {
  const auto hardware = args.take("hardware");
  const auto rest = args.rest();
  if (!args.error().empty()) return usage(args.error());
  if (rest.size() != 1) return usage("check takes one FILE");
  const std::string& path = rest[0];
  const auto files = formats::default_parameter_files();
  const formats::DefaultParameterFile* target = nullptr;
  if (hardware) {
    target = default_file_for(files, *hardware);
    if (!target) return usage(fmt::format("unknown hardware \"{}\" ({})", *hardware, hardware_option_names()));
  }
  auto text = read_text_file(path);
  if (!text) return fail(text.error());
  auto read = formats::read_parameter_file(*text);
  if (!read) {
    Error e = read.error();
    e.message = path + ": " + e.message;
    return fail(e);
  }
  const auto& file = read->file;
  std::printf("%s: %s, %zu set%s\n", path.c_str(), std::string(sensors::hardware_name(file.device.hardware)).c_str(),
              file.sets.size(), file.sets.size() == 1 ? "" : "s");
  for (const auto s : sensors::kAllSensorKinds)
    if (const auto c = file.device.chips.of(s))
      std::printf("  %-8s %s\n", std::string(sensors::sensor_api_name(s)).c_str(),
                  std::string(sensors::chip_name(*c)).c_str());
  for (const auto& set : file.sets) {
    std::printf("[%s]%s%s\n", set_label(file, set).c_str(),
                set.provenance.method.empty() ? "" : (" method " + set.provenance.method).c_str(),
                set.provenance.history_id ? fmt::format(", history {}", *set.provenance.history_id).c_str() : "");
    print_vec("offset", set.parameters.offset);
    print_vec("sensitivity", set.parameters.sensitivity);
    for (int i = 0; i < 3; ++i)
      print_vec(i == 0 ? "alignment" : "", set.parameters.alignment.row(i).transpose());
  }
  for (const auto& w : read->warnings) std::printf("warning %s: %s\n", w.code.c_str(), w.message.c_str());
  if (target) {
    auto checked = formats::check_parameter_file(file, {target->file.device.hardware, target->file.device.chips});
    if (!checked) {
      Error e = checked.error();
      e.message = path + ": " + e.message;
      return fail(e);
    }
    for (const auto& w : checked->warnings) std::printf("warning %s: %s\n", w.code.c_str(), w.message.c_str());
    std::printf("loads into %s\n", target->file_name.c_str());
  }
  return kExitOk;
}

int run_export_history(const std::string& id_text, const std::string& history_file,
                       const std::optional<std::string>& out) {
  int64_t id = 0;
  try {
    std::size_t end = 0;
    id = std::stoll(id_text, &end);
    if (end != id_text.size() || id < 1) id = 0;
  } catch (const std::exception&) {
    id = 0;
  }
  if (id == 0) return usage("\"" + id_text + "\" is not a history id");
  storage::HistoryOpenOptions options;
  options.read_only = true;
  auto store = storage::HistoryStore::open(history_file, options);
  if (!store) return fail(store.error());
  auto record = (*store)->get(id, false);
  if (!record) return fail(record.error());
  auto file = api::history_parameter_file(*record);
  if (!file) return fail(file.error());
  return emit(formats::write_parameter_file(*file), out);
}

// A daemon call's failure; an address that is no address is a usage error.
int daemon_fail(const Error& e) {
  if (e.code == "invalidUrl") return usage(e.message);
  return fail(e);
}

int print_import(const json& r) {
  for (const auto& l : r.value("loaded", json::array())) {
    const json range = l.value("range", json::object());
    std::string full_scale = range.contains("full_scale") ? range["full_scale"].dump() : "?";
    std::printf("loaded %s ±%s %s (code %s)%s%s\n", l.value("sensor", "?").c_str(), full_scale.c_str(),
                range.value("unit", "").c_str(), range.contains("code") ? range["code"].dump().c_str() : "?",
                l.value("active", false) ? ", active" : "",
                l.value("differs_from_device", false) ? ", differs from the device until params.writeToDevice" : "");
  }
  for (const auto& w : r.value("warnings", json::array())) {
    const std::string line = w.contains("line") ? fmt::format(" (line {})", w["line"].dump()) : "";
    std::printf("warning %s%s: %s\n", w.value("code", "").c_str(), line.c_str(), w.value("message", "").c_str());
  }
  return kExitOk;
}

}  // namespace

// --url / $SHIMMERCAL_URL, --token-file / $SHIMMERCAL_TOKEN.
Result<DaemonEndpoint> endpoint_from(const std::optional<std::string>& url, const std::optional<std::string>& token_file) {
  DaemonEndpoint d;
  if (url) d.url = *url;
  else if (const char* env = std::getenv("SHIMMERCAL_URL"); env && *env) d.url = env;
  if (token_file) {
    auto text = read_text_file(*token_file);
    if (!text) return text.error();
    const auto first = text->find_first_not_of(" \t\r\n");
    const auto last = text->find_last_not_of(" \t\r\n");
    d.token = first == std::string::npos ? std::string() : text->substr(first, last - first + 1);
    if (d.token.empty()) return make_error("invalidToken", fmt::format("the token file {} is empty", *token_file));
  } else if (const char* env = std::getenv("SHIMMERCAL_TOKEN")) {
    d.token = env;
  }
  return d;
}

int run_params(Args& args) {
  const std::string sub = args.take_subcommand();
  if (sub == "defaults") return run_defaults(args);
  if (sub == "check") return run_check(args);
  if (sub != "export" && sub != "import" && sub != "get") {
    return usage(sub.empty() ? "give a subcommand first: defaults, check, export, import or get"
                             : "unknown subcommand \"" + sub + "\" (defaults, check, export, import, get)");
  }

  const auto history = args.take("history");
  const auto device = args.take("device");
  const auto out = args.take("out");
  const auto url = args.take("url");
  const auto token_file = args.take("token-file");
  std::string location_error;
  std::string history_file;
  if (history) history_file = history_file_from_args(args, location_error);
  const auto sensors_given = args.take_all("sensor");
  const auto ranges = args.take("ranges");
  const auto source = args.take("source");
  const bool override_hardware = args.take_flag("override-hardware");
  const auto rest = args.rest();
  if (!args.error().empty()) return usage(args.error());

  if (sub == "export" && history) {
    if (device || url || token_file || !sensors_given.empty() || ranges || source)
      return usage("export --history reads the history file; --device, --url, --sensor, --ranges and --source "
                   "are for a running daemon");
    if (!rest.empty()) return usage("export takes no positional arguments");
    if (history_file.empty()) return usage(location_error);
    return run_export_history(*history, history_file, out);
  }
  if (history) return usage("--history is for export");
  if (!device) return usage(sub == "export" ? "give --history ID (offline) or --device ID (a running daemon)"
                                            : "give --device ID (a device of the running daemon)");
  std::string bad_sensor;
  const auto sensor_list = sensor_names(sensors_given, bad_sensor);
  if (!sensor_list) return usage("unknown sensor \"" + bad_sensor + "\" (lnAccel, wrAccel, gyro, mag)");
  auto endpoint = endpoint_from(url, token_file);
  if (!endpoint) return fail(endpoint.error());

  if (sub == "export") {
    if (!rest.empty()) return usage("export takes no positional arguments");
    if (override_hardware) return usage("--override-hardware is for import");
    if (ranges && *ranges != "current" && *ranges != "all") return usage("--ranges takes current or all");
    if (source && *source != "app" && *source != "device") return usage("--source takes app or device");
    json params = {{"device", *device}};
    if (!sensor_list->empty()) params["sensors"] = *sensor_list;
    if (ranges) params["ranges"] = *ranges;
    if (source) params["source"] = *source;
    auto r = call_daemon(*endpoint, "params.exportIni", params);
    if (!r) return daemon_fail(r.error());
    if (!r->contains("text") || !(*r)["text"].is_string())
      return fail(make_error("invalidResponse", "params.exportIni answered without the file's text",
                             "the daemon and this shimmercal may be of different versions"));
    const int status = emit((*r)["text"].get<std::string>(), out);
    if (status == kExitOk && out) {
      const json& sets = (*r).value("sets", json());
      const std::size_t n = sets.is_array() ? sets.size() : sets.is_number_unsigned() ? sets.get<std::size_t>() : 0;
      std::fprintf(stderr, "wrote %s (%zu set%s; the daemon suggests %s)\n", out->c_str(), n, n == 1 ? "" : "s",
                   (*r).value("filename", "").c_str());
    }
    return status;
  }
  if (sub == "import") {
    if (rest.size() != 1) return usage("import takes one FILE");
    if (out || ranges || source) return usage("--out, --ranges and --source are for export");
    auto text = read_text_file(rest[0]);
    if (!text) return fail(text.error());
    json params = {{"device", *device}, {"text", *text}};
    if (!sensor_list->empty()) params["sensors"] = *sensor_list;
    if (override_hardware) params["override_hardware"] = true;
    auto r = call_daemon(*endpoint, "params.importIni", params);
    if (!r) return daemon_fail(r.error());
    return print_import(*r);
  }
  // get
  if (!rest.empty()) return usage("get takes no positional arguments");
  if (out || ranges || override_hardware) return usage("--out, --ranges and --override-hardware are not for get");
  if (sensor_list->size() > 1) return usage("get takes one --sensor (or none: every sensor)");
  if (source && *source != "app" && *source != "device" && *source != "defaults")
    return usage("--source takes app, device or defaults");
  json params = {{"device", *device}};
  if (!sensor_list->empty()) params["sensor"] = sensor_list->front();
  if (source) params["source"] = *source;
  auto r = call_daemon(*endpoint, "params.get", params);
  if (!r) return daemon_fail(r.error());
  std::cout << r->dump(2) << '\n';
  return kExitOk;
}

}  // namespace shimmercal::cli
