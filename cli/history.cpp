// shimmercal history: the daemon's calibration history, read offline from its SQLite file
// (opened read-only; the daemon may be running and writing meanwhile).
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "api/history_methods.hpp"
#include "cli/commands.hpp"
#include "core/formats/solution_json.hpp"
#include "core/sensors/sensors.hpp"
#include "daemon/storage/history_store.hpp"

namespace shimmercal::cli {
namespace {

int fail(const Error& e) {
  std::fprintf(stderr, "shimmercal history: %s\n", e.message.c_str());
  if (!e.hint.empty()) std::fprintf(stderr, "  hint: %s\n", e.hint.c_str());
  return kExitFailed;
}

int usage(const std::string& why) {
  std::fprintf(stderr, "shimmercal history: %s (see shimmercal help history)\n", why.c_str());
  return kExitUsage;
}

std::optional<int64_t> parse_id(const std::string& text) {
  try {
    std::size_t end = 0;
    const long long v = std::stoll(text, &end);
    if (end == text.size() && v > 0) return v;
  } catch (const std::exception&) {
  }
  return std::nullopt;
}

void print_list(const api::HistoryPage& page) {
  std::printf("%6s  %-24s  %-20s  %-8s  %-9s  %-8s  %s\n", "id", "created_at", "device", "sensor", "range", "method",
              "warnings");
  for (const auto& e : page.entries) {
    std::string warnings;
    for (const auto& w : e.quality.value("warnings", nlohmann::json::array()))
      warnings += (warnings.empty() ? "" : ",") + w.get<std::string>();
    if (e.quality.contains("error")) warnings = "error " + e.quality["error"].get<std::string>();
    std::printf("%6lld  %-24s  %-20s  %-8s  %-9s  %-8s  %s\n", static_cast<long long>(e.id), e.created_at.c_str(),
                e.device_id.c_str(), e.sensor.c_str(), e.range_label.c_str(), e.method.c_str(), warnings.c_str());
  }
  if (page.next_before) std::printf("(more: --before %lld)\n", static_cast<long long>(*page.next_before));
}

}  // namespace

std::string history_file_from_args(Args& args, std::string& usage_error) {
  const auto state_dir = args.take("state-dir");
  auto file = args.take("db");
  if (const auto older = args.take("file")) {
    if (file) {
      usage_error = "give --db FILE once (--file is its older spelling)";
      return {};
    }
    file = older;
  }
  if (state_dir && file) {
    usage_error = "give either --state-dir DIR or --db FILE";
    return {};
  }
  if (file) return *file;
  if (state_dir) return storage::history_path(*state_dir);
  if (const std::string from_env = storage::state_dir_from_environment(); !from_env.empty())
    return storage::history_path(from_env);
  usage_error = "give --state-dir DIR (shimmercald's --state-dir) or --db FILE";
  return {};
}

int run_history(Args& args) {
  std::string location_error;
  const std::string history_file = history_file_from_args(args, location_error);
  const auto device = args.take("device");
  const auto sensor = args.take("sensor");
  const auto limit = args.take("limit");
  const auto before = args.take("before");
  const std::string method = args.take("method").value_or("both");
  const bool json_out = args.take_flag("json");
  const bool recording_only = args.take_flag("recording");
  const auto rest = args.rest();
  if (!args.error().empty()) return usage(args.error());
  if (rest.empty()) return usage("give a subcommand: list, show ID or resolve ID");
  if (history_file.empty()) return usage(location_error);
  const std::string& sub = rest[0];

  storage::HistoryOpenOptions options;
  options.read_only = true;
  auto store = storage::HistoryStore::open(history_file, options);
  if (!store) return fail(store.error());

  if (sub == "list") {
    if (rest.size() != 1) return usage("list takes no positional arguments");
    api::HistoryQuery q;
    q.device = device;
    if (sensor) {
      const auto kind = sensors::parse_sensor_kind(*sensor);
      if (!kind) return usage("unknown sensor \"" + *sensor + "\" (lnAccel, wrAccel, gyro, mag)");
      q.sensor = std::string(sensors::sensor_api_name(*kind));
    }
    if (limit) {
      const auto n = parse_id(*limit);
      if (!n || *n > 1000) return usage("--limit takes 1 to 1000");
      q.limit = int(*n);
    }
    if (before) {
      q.before = parse_id(*before);
      if (!q.before) return usage("--before takes an id");
    }
    auto page = (*store)->list(q);
    if (!page) return fail(page.error());
    if (!json_out) {
      print_list(*page);
      return kExitOk;
    }
    nlohmann::json entries = nlohmann::json::array();
    for (const auto& e : page->entries) entries.push_back(api::history_summary_to_json(e));
    nlohmann::json out{{"entries", entries}};
    if (page->next_before) out["next_before"] = *page->next_before;
    std::cout << out.dump(2) << '\n';
    return kExitOk;
  }
  if (sub != "show" && sub != "resolve") return usage("unknown subcommand \"" + sub + "\" (list, show, resolve)");
  if (rest.size() != 2) return usage(sub + " takes one ID");
  const auto id = parse_id(rest[1]);
  if (!id) return usage("\"" + rest[1] + "\" is not an id");
  if (sub == "show") {
    auto r = (*store)->get(*id, recording_only);
    if (!r) return fail(r.error());
    if (recording_only) std::cout << *r->recording;
    else std::cout << api::history_entry_to_json(**store, *r).dump(2) << '\n';
    return kExitOk;
  }
  if (method != "shimmer" && method != "best" && method != "both")
    return usage("unknown method \"" + method + "\" (shimmer, best, both)");
  auto r = api::resolve_history_entry(**store, *id, method);
  if (!r) return fail(r.error());
  std::cout << r->dump(2) << '\n';
  return kExitOk;
}

}  // namespace shimmercal::cli
