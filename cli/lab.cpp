// shimmercal lab: every host and device of a lab from the retained topics of its MQTT broker,
// and JSON-RPC calls to any host through it (docs/lab.md).
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "cli/mqtt_client.hpp"
#include "core/lab/lab_topics.hpp"

namespace shimmercal::cli {
namespace {

using nlohmann::json;

int usage(const std::string& message) {
  std::fprintf(stderr, "shimmercal lab: %s (shimmercal help lab)\n", message.c_str());
  return kExitUsage;
}

int fail(const Error& e) {
  std::fprintf(stderr, "shimmercal lab: %s\n", e.message.c_str());
  if (!e.hint.empty()) std::fprintf(stderr, "  %s\n", e.hint.c_str());
  return kExitFailed;
}

std::optional<int> number(const std::optional<std::string>& text) {
  if (!text) return std::nullopt;
  char* end = nullptr;
  const long v = std::strtol(text->c_str(), &end, 10);
  if (end == text->c_str() || *end != '\0' || v < 0 || v > 3600000) return -1;
  return int(v);
}

}  // namespace

int run_lab(Args& args) {
  const std::string sub = args.take_subcommand();
  std::optional<std::string> url = args.take("mqtt");
  if (!url) {
    if (const char* env = std::getenv("SHIMMERCAL_MQTT")) url = env;
  }
  const auto ca_file = args.take("ca-file");
  const auto credentials = args.take("credentials-file");
  const std::string prefix = args.take("prefix").value_or(std::string(lab::kDefaultTopicPrefix));
  const auto token_file = args.take("token-file");
  const bool as_json = args.take_flag("json");
  const auto wait_ms = number(args.take("wait-ms"));
  const auto timeout_ms = number(args.take("timeout-ms"));
  const auto rest = args.rest();
  if (!args.error().empty()) return usage(args.error());
  if (!url) return usage("--mqtt mqtt://HOST:PORT is required (or $SHIMMERCAL_MQTT)");
  if ((wait_ms && *wait_ms < 0) || (timeout_ms && *timeout_ms < 0)) return usage("--wait-ms and --timeout-ms take milliseconds");
  if (auto p = lab::check_topic_prefix(prefix); !p) return usage(p.error().message);
  auto options = broker_options(*url, ca_file, credentials);
  if (!options) return options.error().code == "invalidConfig" || options.error().code == "invalidUrl"
                          ? usage(options.error().message)
                          : fail(options.error());

  if (sub.empty() || sub == "list") {
    if (!rest.empty()) return usage("unexpected argument " + rest.front());
    auto client = BrokerClient::connect(*options);
    if (!client) return fail(client.error());
    for (const std::string& filter : {prefix + "/+/status", prefix + "/+/devices/+", prefix + "/+/solutions/+/+"}) {
      if (auto r = (*client)->subscribe(filter); !r) return fail(r.error());
    }
    // The broker sends the retained messages right after each SUBACK; what comes within the
    // wait after the last one is the lab's state.
    (*client)->run_until([] { return false; }, std::chrono::milliseconds(wait_ms.value_or(500)));
    lab::LabView view(prefix);
    for (const auto& m : (*client)->messages()) view.add(m.topic, m.payload);
    if (as_json) std::printf("%s\n", view.to_json().dump(2).c_str());
    else std::fputs(lab::lab_table(view).c_str(), stdout);
    return kExitOk;
  }
  if (sub == "call") {
    if (rest.size() < 2 || rest.size() > 3) return usage("call HOST METHOD [PARAMS-JSON]");
    json params = json::object();
    if (rest.size() == 3) {
      params = json::parse(rest[2], nullptr, false);
      if (!params.is_object() && !params.is_array()) return usage("PARAMS-JSON must be a JSON object or array");
    }
    auto endpoint = endpoint_from(std::nullopt, token_file);
    if (!endpoint) return fail(endpoint.error());
    auto client = BrokerClient::connect(*options);
    if (!client) return fail(client.error());
    auto response = (*client)->call(prefix, rest[0], rest[1], params, endpoint->token,
                                    std::chrono::milliseconds(timeout_ms.value_or(60000)));
    if (!response) return fail(response.error());
    if (response->contains("error")) {
      const json& e = (*response)["error"];
      const json data = e.value("data", json::object());
      std::fprintf(stderr, "shimmercal lab: %s refused %s: %s (%s)\n", rest[0].c_str(), rest[1].c_str(),
                   e.value("message", "").c_str(), data.is_object() ? data.value("code", "").c_str() : "");
      if (data.is_object() && data.contains("hint")) std::fprintf(stderr, "  %s\n", data.value("hint", "").c_str());
      return kExitFailed;
    }
    std::printf("%s\n", response->value("result", json()).dump(2).c_str());
    return kExitOk;
  }
  return usage("unknown subcommand \"" + sub + "\" (list, call)");
}

}  // namespace shimmercal::cli
