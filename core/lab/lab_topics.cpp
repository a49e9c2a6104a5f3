#include "core/lab/lab_topics.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <charconv>
#include <cctype>

namespace shimmercal::lab {

using nlohmann::json;

std::string MqttUrl::to_string() const {
  const bool v6 = host.find(':') != std::string::npos;
  return fmt::format("{}://{}{}{}:{}", tls ? "mqtts" : "mqtt", v6 ? "[" : "", host, v6 ? "]" : "", port);
}

Result<MqttUrl> parse_mqtt_url(std::string_view url) {
  const auto bad = [&](std::string_view why) {
    return make_error("invalidConfig", fmt::format("\"{}\" is not a broker address: {}", url, why),
                      "give it as mqtt://HOST:PORT (or mqtts://HOST:PORT with a CA file for TLS)");
  };
  MqttUrl u;
  std::string_view rest;
  if (url.starts_with("mqtt://")) {
    rest = url.substr(7);
  } else if (url.starts_with("mqtts://")) {
    rest = url.substr(8);
    u.tls = true;
    u.port = kDefaultMqttsPort;
  } else {
    return bad("it must start with mqtt:// or mqtts://");
  }
  std::string_view port_text;
  if (rest.starts_with("[")) {
    const auto close = rest.find(']');
    if (close == std::string_view::npos) return bad("an IPv6 address needs its closing ]");
    u.host = std::string(rest.substr(1, close - 1));
    rest = rest.substr(close + 1);
    if (!rest.empty() && rest.front() != ':') return bad("only :PORT may follow the address");
    if (!rest.empty()) port_text = rest.substr(1);
  } else {
    const auto colon = rest.find(':');
    u.host = std::string(rest.substr(0, colon));
    if (colon != std::string_view::npos) port_text = rest.substr(colon + 1);
    if (u.host.find_first_of("/?#@") != std::string::npos) return bad("nothing but HOST:PORT may follow the scheme");
  }
  if (u.host.empty()) return bad("no host");
  if (!port_text.empty() || rest.ends_with(":")) {
    unsigned p = 0;
    const auto [end, ec] = std::from_chars(port_text.data(), port_text.data() + port_text.size(), p);
    if (ec != std::errc() || end != port_text.data() + port_text.size() || p == 0 || p > 65535)
      return bad("the port is not a number in 1..65535");
    u.port = static_cast<uint16_t>(p);
  }
  return u;
}

Result<void> check_host_name(std::string_view host) {
  const auto bad = [&](std::string_view why) {
    return make_error("invalidConfig", fmt::format("host_name \"{}\" {}", host, why),
                      "use letters, digits, '-' and '.' (a DNS host name), at most 63 characters");
  };
  if (host.empty()) return bad("is empty");
  if (host.size() > 63) return bad("is longer than 63 characters");
  if (host.front() == '-' || host.front() == '.') return bad("starts with '-' or '.'");
  for (char c : host) {
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '.')) return bad("has a character other than letters, digits, '-' and '.'");
  }
  return {};
}

Result<void> check_topic_prefix(std::string_view prefix) {
  const auto bad = [&](std::string_view why) {
    return make_error("invalidConfig", fmt::format("mqtt_topic_prefix \"{}\" {}", prefix, why),
                      "use one or more topic levels such as shimmercal or lab/shimmercal");
  };
  if (prefix.empty()) return bad("is empty");
  if (prefix.front() == '/' || prefix.back() == '/') return bad("starts or ends with '/'");
  if (prefix.find("//") != std::string_view::npos) return bad("has an empty level");
  if (prefix.find_first_of("+#") != std::string_view::npos) return bad("has a wildcard (+ or #)");
  for (char c : prefix) {
    if (static_cast<unsigned char>(c) < 0x20) return bad("has a control character");
  }
  return {};
}

std::string encode_level(std::string_view text) {
  std::string out;
  out.reserve(text.size());
  for (char c : text) {
    const auto u = static_cast<unsigned char>(c);
    if (c == '%' || c == '/' || c == '+' || c == '#' || u < 0x20) out += fmt::format("%{:02X}", u);
    else out += c;
  }
  return out;
}

std::string decode_level(std::string_view level) {
  std::string out;
  out.reserve(level.size());
  for (std::size_t i = 0; i < level.size(); ++i) {
    unsigned v = 0;
    if (level[i] == '%' && i + 2 < level.size()) {
      const auto [end, ec] = std::from_chars(level.data() + i + 1, level.data() + i + 3, v, 16);
      if (ec == std::errc() && end == level.data() + i + 3) {
        out += static_cast<char>(v);
        i += 2;
        continue;
      }
    }
    out += level[i];
  }
  return out;
}

std::string reply_topic(std::string_view prefix, std::string_view client) {
  return std::string(prefix) + "/_reply/" + encode_level(client);
}

namespace {
std::vector<std::string_view> split_levels(std::string_view s) {
  std::vector<std::string_view> out;
  while (true) {
    const auto slash = s.find('/');
    out.push_back(s.substr(0, slash));
    if (slash == std::string_view::npos) break;
    s.remove_prefix(slash + 1);
  }
  return out;
}
}  // namespace

std::optional<ParsedTopic> parse_topic(std::string_view prefix, std::string_view topic) {
  if (topic.size() <= prefix.size() + 1 || !topic.starts_with(prefix) || topic[prefix.size()] != '/') return std::nullopt;
  const auto levels = split_levels(topic.substr(prefix.size() + 1));
  if (levels.size() < 2 || levels[0].empty() || levels[0].front() == '_') return std::nullopt;
  ParsedTopic p;
  p.host = std::string(levels[0]);
  const std::string_view what = levels[1];
  if (levels.size() == 2) {
    if (what == "status") p.kind = ParsedTopic::Kind::Status;
    else if (what == "events") p.kind = ParsedTopic::Kind::Events;
    else if (what == "rpc") p.kind = ParsedTopic::Kind::Rpc;
    else return std::nullopt;
    return p;
  }
  if (levels.size() == 3 && (what == "devices" || what == "data") && !levels[2].empty()) {
    p.kind = what == "devices" ? ParsedTopic::Kind::Device : ParsedTopic::Kind::Data;
    p.device = decode_level(levels[2]);
    return p;
  }
  if (levels.size() == 4 && what == "solutions" && !levels[2].empty() && !levels[3].empty()) {
    p.kind = ParsedTopic::Kind::Solution;
    p.device = decode_level(levels[2]);
    p.sensor = std::string(levels[3]);
    return p;
  }
  return std::nullopt;
}

json status_payload(const StatusInfo& s, bool online, std::string_view reason) {
  json j = {{"host", s.host},
            {"online", online},
            {"version", s.version},
            {"api_version", s.api_version},
            {"dashboard_url", s.dashboard_url},
            {"started_at", s.started_at},
            {"rpc", s.rpc}};
  if (!reason.empty()) j["reason"] = std::string(reason);
  return j;
}

bool CalibrationProgress::apply(const json& event) {
  if (!event.is_object()) return false;
  const std::string type = event.value("type", "");
  const auto sensor_it = event.find("sensor");
  if (sensor_it == event.end() || !sensor_it->is_string()) return false;
  const std::string sensor = sensor_it->get<std::string>();
  const std::string run = event.value("run", "");
  json& r = runs_[sensor];
  if (type == "runStarted" || !r.is_object() || (!run.empty() && r.value("run", "") != run)) {
    if (type != "runStarted" && type != "stepStarted" && type != "stepProgress" && type != "stepCompleted" &&
        type != "stepFailed" && type != "solutionReady" && type != "appParameters" && type != "runAborted") {
      if (!r.is_object()) runs_.erase(sensor);
      return false;
    }
    r = {{"run", run}, {"state", "running"}, {"completed_steps", json::array()}};
  }
  if (type == "runStarted") {
    r["state"] = "running";
  } else if (type == "stepStarted") {
    r["state"] = "inStep";
    r["step"] = event.value("step", "");
    r["fraction"] = 0.0;
    if (event.contains("instruction")) r["message"] = event["instruction"];
  } else if (type == "stepProgress") {
    r["state"] = "inStep";
    r["step"] = event.value("step", "");
    if (event.contains("fraction")) r["fraction"] = event["fraction"];
    if (event.contains("message")) r["message"] = event["message"];
  } else if (type == "stepCompleted") {
    r["state"] = "running";
    auto& done = r["completed_steps"];
    const std::string step = event.value("step", "");
    if (std::find(done.begin(), done.end(), json(step)) == done.end()) done.push_back(step);
    r.erase("step");
    r.erase("fraction");
    r.erase("message");
  } else if (type == "stepFailed") {
    r["state"] = "running";
    r["last_error"] = event.value("error", json::object());
    r.erase("step");
    r.erase("fraction");
  } else if (type == "solutionReady" || type == "appParameters") {
    if (type == "appParameters" && event.value("origin", "") != "shimmer" && event.value("origin", "") != "best")
      return false;
    r["state"] = "solved";
    if (type == "appParameters") r["method"] = event.value("origin", "");
    r.erase("step");
    r.erase("fraction");
  } else if (type == "runAborted") {
    r["state"] = "aborted";
    if (event.contains("error")) r["last_error"] = event["error"];
    r.erase("step");
    r.erase("fraction");
  } else {
    return false;
  }
  return true;
}

json CalibrationProgress::to_json() const {
  json out = json::object();
  for (const auto& [sensor, r] : runs_) out[sensor] = r;
  return out;
}

json device_payload(std::string_view host, json entry, const CalibrationProgress& progress) {
  entry["host"] = std::string(host);
  entry["calibration_progress"] = progress.to_json();
  return entry;
}

bool LabView::add(std::string_view topic, std::string_view payload) {
  const auto t = parse_topic(prefix_, topic);
  if (!t) return false;
  if (t->kind != ParsedTopic::Kind::Status && t->kind != ParsedTopic::Kind::Device &&
      t->kind != ParsedTopic::Kind::Solution)
    return false;
  LabHost& h = hosts_[t->host];
  if (payload.empty()) {  // a cleared retained message
    if (t->kind == ParsedTopic::Kind::Device) h.devices.erase(t->device);
    else if (t->kind == ParsedTopic::Kind::Solution) h.solutions.erase(t->device + "/" + t->sensor);
    else h.status = nullptr;
    if (h.status.is_null() && h.devices.empty() && h.solutions.empty()) hosts_.erase(t->host);
    return true;
  }
  json j = json::parse(payload, nullptr, false);
  if (!j.is_object()) return false;
  if (t->kind == ParsedTopic::Kind::Status) h.status = std::move(j);
  else if (t->kind == ParsedTopic::Kind::Device) h.devices[t->device] = std::move(j);
  else h.solutions[t->device + "/" + t->sensor] = std::move(j);
  return true;
}

json LabView::to_json() const {
  json hosts = json::array();
  for (const auto& [name, h] : hosts_) {
    json devices = json::array();
    for (const auto& [id, d] : h.devices) {
      json entry = d;
      entry["reachable"] = h.online();
      devices.push_back(std::move(entry));
    }
    json solutions = json::array();
    for (const auto& [key, s] : h.solutions) solutions.push_back(s);
    hosts.push_back({{"host", name}, {"online", h.online()}, {"status", h.status}, {"devices", devices},
                     {"solutions", solutions}});
  }
  return {{"hosts", hosts}};
}

namespace {
std::string progress_text(const json& progress) {
  std::string out;
  if (!progress.is_object()) return out;
  for (const auto& [sensor, r] : progress.items()) {
    std::string part = sensor + " " + r.value("state", "");
    if (r.contains("step")) {
      part += " " + r.value("step", "");
      if (r.contains("fraction") && r["fraction"].is_number())
        part += fmt::format(" {:.0f}%", 100.0 * r["fraction"].get<double>());
    }
    const auto n = r.contains("completed_steps") ? r["completed_steps"].size() : 0;
    if (n > 0) part += fmt::format(" ({} steps done)", n);
    out += (out.empty() ? "" : "; ") + part;
  }
  return out;
}
}  // namespace

std::string lab_table(const LabView& view) {
  std::string out;
  if (view.hosts().empty()) return "no shimmercald host has published on this broker\n";
  for (const auto& [name, h] : view.hosts()) {
    const json& s = h.status;
    if (s.is_object()) {
      out += fmt::format("{}  {}  shimmercald {} (API {})  {}{}\n", name, h.online() ? "online" : "OFFLINE",
                         s.value("version", "?"), s.value("api_version", "?"), s.value("dashboard_url", ""),
                         h.online() ? "" : (s.contains("reason") ? "  (" + s.value("reason", "") + ")" : ""));
    } else {
      out += fmt::format("{}  unknown (no status)\n", name);
    }
    if (h.devices.empty()) out += "  (no devices)\n";
    for (const auto& [id, d] : h.devices) {
      const std::string state = h.online() ? d.value("state", "?") : "unreachable (last " + d.value("state", "?") + ")";
      std::string line = fmt::format("  {:<12} {:<14}", id, state);
      if (d.contains("hardware")) line += " " + d.value("hardware", "");
      if (d.contains("firmware")) line += " " + d.value("firmware", "");
      if (d.contains("battery_volts") && d["battery_volts"].is_number())
        line += fmt::format("  {:.2f} V", d["battery_volts"].get<double>());
      if (d.contains("lease") && d["lease"].is_object()) line += "  held by " + d["lease"].value("peer", "?");
      const std::string progress = progress_text(d.value("calibration_progress", json::object()));
      if (!progress.empty()) line += "  calibration: " + progress;
      out += line + "\n";
    }
  }
  return out;
}

}  // namespace shimmercal::lab
