#include "daemon/config.hpp"

#include <fmt/format.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <charconv>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <set>
#include <sstream>

#include "core/lab/lab_topics.hpp"

namespace shimmercal::daemon {
namespace {

std::string trim(std::string_view s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.remove_suffix(1);
  return std::string(s);
}

std::vector<std::string> split_list(std::string_view s) {
  std::vector<std::string> out;
  while (true) {
    const auto comma = s.find(',');
    std::string item = trim(s.substr(0, comma));
    if (!item.empty()) out.push_back(std::move(item));
    if (comma == std::string_view::npos) break;
    s.remove_prefix(comma + 1);
  }
  return out;
}

// How one key reads its value; the error text completes "KEY: ...".
using Setter = std::function<Result<void>(Config&, const std::string&)>;

struct Key {
  std::string name;
  std::string value_hint;  // for --help: "ADDR:PORT,...", "N", "FILE"
  std::string help;
  std::function<std::string(const Config&)> show;  // the default, for the docs
  Setter set;
  bool is_flag = false;  // a boolean that --key alone turns on
};

Error bad_value(std::string what, std::string hint = {}) { return make_error("invalidConfig", std::move(what), std::move(hint)); }

Key int_key(std::string name, int Config::*member, int min, int max, std::string help) {
  return Key{name, "N", std::move(help), [member](const Config& c) { return std::to_string(c.*member); },
             [member, min, max](Config& c, const std::string& v) -> Result<void> {
               int x = 0;
               const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), x);
               if (ec != std::errc() || end != v.data() + v.size()) return bad_value(fmt::format("\"{}\" is not an integer", v));
               if (x < min || x > max) return bad_value(fmt::format("{} is outside {}..{}", x, min, max));
               c.*member = x;
               return {};
             }};
}

Key number_key(std::string name, double Config::*member, double min, double max, std::string help) {
  return Key{name, "X", std::move(help), [member](const Config& c) { return fmt::format("{}", c.*member); },
             [member, min, max](Config& c, const std::string& v) -> Result<void> {
               double x = 0;
               const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), x);
               if (ec != std::errc() || end != v.data() + v.size()) return bad_value(fmt::format("\"{}\" is not a number", v));
               if (!(x >= min && x <= max)) return bad_value(fmt::format("{} is outside {}..{}", x, min, max));
               c.*member = x;
               return {};
             }};
}

Key string_key(std::string name, std::string hint, std::string Config::*member, std::string help,
               std::vector<std::string> allowed = {}) {
  return Key{name, std::move(hint), std::move(help),
             [member](const Config& c) { return c.*member; },
             [member, allowed](Config& c, const std::string& v) -> Result<void> {
               if (!allowed.empty() && std::find(allowed.begin(), allowed.end(), v) == allowed.end()) {
                 std::string list;
                 for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
                 return bad_value(fmt::format("\"{}\" is not one of {}", v, list));
               }
               c.*member = v;
               return {};
             }};
}

Key list_key(std::string name, std::string hint, std::vector<std::string> Config::*member, std::string help) {
  return Key{name, std::move(hint), std::move(help),
             [member](const Config& c) {
               std::string out;
               for (const auto& v : c.*member) out += (out.empty() ? "" : ",") + v;
               return out;
             },
             [member](Config& c, const std::string& v) -> Result<void> {
               c.*member = split_list(v);
               return {};
             }};
}

Key bool_key(std::string name, bool Config::*member, std::string help) {
  return Key{name, "", std::move(help),
             [member](const Config& c) { return c.*member ? std::string("true") : std::string("false"); },
             [member](Config& c, const std::string& v) -> Result<void> {
               if (v == "true" || v == "1" || v == "yes") c.*member = true;
               else if (v == "false" || v == "0" || v == "no") c.*member = false;
               else return bad_value(fmt::format("\"{}\" is not true or false", v));
               return {};
             },
             true};
}

const std::vector<Key>& keys() {
  static const std::vector<Key> table = [] {
    std::vector<Key> k;
    Key listen = list_key("listen", "ADDR:PORT,...", &Config::listen,
                          "addresses to listen on (numeric IPv4 or [IPv6]; port 0 picks a free one). Anything "
                          "but loopback requires a token.");
    listen.set = [inner = listen.set](Config& c, const std::string& v) -> Result<void> {
      auto r = inner(c, v);
      if (!r) return r;
      if (c.listen.empty()) return bad_value("no address given");
      c.listen_explicit = true;
      return {};
    };
    k.push_back(std::move(listen));
    k.push_back(string_key("unix_socket", "PATH", &Config::unix_socket,
                           "a Unix socket to serve HTTP and WebSocket on as well (created at start-up, replacing a "
                           "stale socket but nothing else, and removed at exit); its clients need no token: the "
                           "file's permissions decide who may connect"));
    k.push_back(Key{"unix_socket_mode", "MODE", "permissions of the unix_socket file (octal; connecting needs write "
                    "permission)",
                    [](const Config& c) { return fmt::format("{:04o}", c.unix_socket_mode); },
                    [](Config& c, const std::string& v) -> Result<void> {
                      unsigned mode = 0;
                      const auto [end, ec] = std::from_chars(v.data(), v.data() + v.size(), mode, 8);
                      if (v.empty() || ec != std::errc() || end != v.data() + v.size() || mode > 0777) {
                        return bad_value(fmt::format("\"{}\" is not an octal mode from 0000 to 0777", v),
                                         "write it like 0660 (owner and group may connect)");
                      }
                      c.unix_socket_mode = mode;
                      return {};
                    }});
    k.push_back(string_key("token_file", "FILE", &Config::token_file,
                           "file holding the access token (at least 16 characters; keep it mode 0600)"));
    k.push_back(string_key("token", "TOKEN", &Config::token, "the access token itself (prefer token_file)"));
    k.back().show = [](const Config& c) { return c.token.empty() ? std::string() : std::string("(set)"); };
    k.push_back(bool_key("require_token_on_loopback", &Config::require_token_on_loopback,
                         "loopback TCP clients need the token too, like remote ones (Unix-socket clients never "
                         "do); without token_file or token one is generated into STATE_DIR/token"));
    k.push_back(string_key("token_share_file", "FILE", &Config::token_share_file,
                           "also write the token to this file, mode 0640 (readable by the daemon's group), and "
                           "remove it at exit"));
    k.push_back(list_key("allowed_hosts", "NAME,...", &Config::allowed_hosts,
                         "extra names clients may use in the Host header (loopback names and the listen "
                         "addresses are always allowed; * allows any)"));
    k.push_back(list_key("allowed_origins", "ORIGIN,...", &Config::allowed_origins,
                         "extra browser origins (http://host:port) allowed to call the API (* allows any)"));
    k.push_back(string_key("web_root", "DIR", &Config::web_root,
                           "directory of the dashboard's static files; empty: the dashboard installed with the "
                           "executable (../share/shimmercal/web from its directory), or web/ of the source tree for "
                           "a binary in the build tree"));
    k.push_back(string_key("state_dir", "DIR", &Config::state_dir,
                           "directory for persistent state (device registry, the calibration history "
                           "history.sqlite); created if missing; defaults to $STATE_DIRECTORY under systemd; "
                           "without one the history is kept in memory only"));
    k.push_back(string_key("log_level", "LEVEL", &Config::log_level, "trace, debug, info, warn, error or off",
                           {"trace", "debug", "info", "warn", "error", "off"}));
    k.push_back(string_key("log_target", "TARGET", &Config::log_target,
                           "auto (the journal when stderr is connected to it), stderr or journal",
                           {"auto", "stderr", "journal"}));
    k.push_back(int_key("io_threads", &Config::io_threads, 1, 16, "threads running the event loop (one streams cheapest; blocking work has its own worker)"));
    k.push_back(int_key("max_message_bytes", &Config::max_message_bytes, 1024, 16 << 20,
                        "largest JSON-RPC message (HTTP body or WebSocket message)"));
    k.push_back(int_key("max_json_depth", &Config::max_json_depth, 2, 256, "deepest nesting of arrays and objects"));
    k.push_back(int_key("max_batch", &Config::max_batch, 1, 1024, "most requests in one batch"));
    k.push_back(int_key("max_connections", &Config::max_connections, 1, 100000,
                        "most open connections (HTTP and WebSocket); at the limit the longest-idle HTTP connection "
                        "is closed for a new one, and only without one is the new one refused (503)"));
    k.push_back(int_key("max_connections_per_client", &Config::max_connections_per_client, 1, 100000,
                        "most open connections from one client IP address (Unix-socket clients count toward "
                        "max_connections only); at the limit that client's longest-idle HTTP connection is closed "
                        "for its new one"));
    k.push_back(number_key("rate_limit_per_s", &Config::rate_limit_per_s, 0.1, 1e6, "calls per second per connection"));
    k.push_back(number_key("rate_limit_burst", &Config::rate_limit_burst, 1, 1e6, "calls a connection may save up"));
    k.push_back(int_key("send_queue_messages", &Config::send_queue_messages, 1, 1 << 20,
                        "responses and events queued for one WebSocket client before it is closed (1008)"));
    k.push_back(int_key("send_queue_bytes", &Config::send_queue_bytes, 1024, 1 << 30,
                        "bytes of responses and events queued for one WebSocket client before it is closed"));
    k.push_back(int_key("max_subscriptions", &Config::max_subscriptions, 1, 10000, "subscriptions per WebSocket connection"));
    k.push_back(int_key("max_in_flight", &Config::max_in_flight, 1, 10000,
                        "requests per connection awaiting a reply before reading pauses"));
    k.push_back(int_key("auth_timeout_ms", &Config::auth_timeout_ms, 100, 600000,
                        "time a WebSocket client has to authenticate when a token is required"));
    k.push_back(int_key("http_timeout_ms", &Config::http_timeout_ms, 100, 600000,
                        "time to read one HTTP request or write one response (also the keep-alive idle time)"));
    k.push_back(int_key("drain_timeout_ms", &Config::drain_timeout_ms, 0, 600000,
                        "on SIGTERM, how long in-flight requests may take before connections are cut"));
    k.push_back(bool_key("test_source", &Config::test_source,
                         "enable the test.* methods (a test event and data source); never in production"));
    k.push_back(int_key("stream_batch_ms", &Config::stream_batch_ms, 20, 100,
                        "time of samples one stream.data notification carries"));
    k.push_back(int_key("simulate", &Config::simulate, 0, 64,
                        "start N emulated Shimmers in-process, on pseudo-terminals, and register them (sim-1 ...); "
                        "for demos and tests"));
    k.push_back(list_key("simulate_profiles", "PROFILE,...", &Config::simulate_profiles,
                         "profiles of the emulated devices, repeating (shimmer3-ls016, shimmer3-ls016-newimu, "
                         "shimmer3-ls1, shimmer3-bts07, shimmer2r-bts12); empty: a mix of them"));
    k.push_back(int_key("simulate_control_port", &Config::simulate_control_port, -1, 65535,
                        "emulator control channel (docs/emulator.md) on 127.0.0.1:PORT; 0 picks a free port "
                        "(logged), -1: none"));
    k.push_back(bool_key("simulate_fast", &Config::simulate_fast,
                         "emulated devices stream as fast as the daemon reads instead of in real time"));
    k.push_back(string_key("mqtt_url", "URL", &Config::mqtt_url,
                           "the lab's MQTT broker, mqtt://HOST:PORT or mqtts://HOST:PORT (docs/lab.md); empty: no "
                           "MQTT"));
    k.push_back(string_key("mqtt_ca_file", "FILE", &Config::mqtt_ca_file,
                           "CA certificate file (PEM) that verifies an mqtts:// broker"));
    k.push_back(string_key("mqtt_credentials_file", "FILE", &Config::mqtt_credentials_file,
                           "the broker's username (first line) and password (second line) for this daemon; keep it "
                           "mode 0600; empty: connect without credentials"));
    k.push_back(string_key("host_name", "NAME", &Config::host_name,
                           "this host's name in the lab's topics (letters, digits, - and .); empty: the machine's "
                           "host name"));
    k.push_back(string_key("mqtt_topic_prefix", "PREFIX", &Config::mqtt_topic_prefix,
                           "first topic level(s) of everything published (PREFIX/HOST/...)"));
    k.push_back(int_key("mqtt_queue_messages", &Config::mqtt_queue_messages, 1, 1 << 20,
                        "MQTT messages not yet written to the broker's socket beyond which new ones are dropped "
                        "(counted in /metrics)"));
    k.push_back(int_key("mqtt_keepalive_s", &Config::mqtt_keepalive_s, 5, 600,
                        "MQTT keep-alive: a silent broker is given up after 1.5 times this; the last will is "
                        "sent as late"));
    k.push_back(list_key("mqtt_data", "ID@HZ,...", &Config::mqtt_data,
                         "devices whose calibrated samples are published on PREFIX/HOST/data/ID, each at HZ "
                         "(decimated from the device's rate) while it streams; empty: none"));
    return k;
  }();
  return table;
}

const Key* find_key(std::string_view name) {
  for (const auto& k : keys()) {
    if (k.name == name) return &k;
  }
  return nullptr;
}

std::string flag_name(const std::string& key) {
  std::string f = key;
  std::replace(f.begin(), f.end(), '_', '-');
  return "--" + f;
}

Result<std::string> read_file(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return make_error("invalidConfig", fmt::format("cannot read the {} {}", what, path), "check the path and its permissions");
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

// The MQTT keys: the URL, host name and prefix checked, the credentials file read.
Result<void> finalise_mqtt(Config& config) {
  if (config.host_name.empty()) {
    char name[256] = {};
    if (::gethostname(name, sizeof name - 1) == 0) config.host_name = name;
    // A fully qualified name keeps its first label: topics name hosts as people do.
    if (const auto dot = config.host_name.find('.'); dot != std::string::npos) config.host_name.resize(dot);
  }
  if (config.mqtt_url.empty()) return {};
  if (auto u = lab::parse_mqtt_url(config.mqtt_url); !u) {
    return u.error();
  } else if (u->tls && config.mqtt_ca_file.empty()) {
    return bad_value("mqtt_url is mqtts:// but mqtt_ca_file is not set", "give the CA certificate that signed the broker's");
  } else if (!u->tls && !config.mqtt_ca_file.empty()) {
    return bad_value("mqtt_ca_file is set but mqtt_url is not mqtts://", "use mqtts://HOST:PORT for TLS");
  }
  if (!config.mqtt_ca_file.empty()) {
    if (auto ca = read_file(config.mqtt_ca_file, "MQTT CA file"); !ca) return ca.error();
  }
  if (auto r = lab::check_host_name(config.host_name); !r) return r.error();
  if (auto r = lab::check_topic_prefix(config.mqtt_topic_prefix); !r) return r.error();
  for (const auto& d : config.mqtt_data) {
    const auto at = d.rfind('@');
    double hz = 0;
    if (at == std::string::npos || at == 0 ||
        std::from_chars(d.data() + at + 1, d.data() + d.size(), hz).ptr != d.data() + d.size() || !(hz > 0)) {
      return bad_value(fmt::format("mqtt_data: \"{}\" is not ID@HZ", d), "e.g. mqtt_data = sim-1@10 (ten samples a second)");
    }
  }
  if (!config.mqtt_credentials_file.empty()) {
    auto text = read_file(config.mqtt_credentials_file, "MQTT credentials file");
    if (!text) return text.error();
    std::istringstream in(*text);
    std::getline(in, config.mqtt_username);
    std::getline(in, config.mqtt_password);
    if (!config.mqtt_password.empty() && config.mqtt_password.back() == '\r') config.mqtt_password.pop_back();
    if (!config.mqtt_username.empty() && config.mqtt_username.back() == '\r') config.mqtt_username.pop_back();
    if (config.mqtt_username.empty()) {
      return bad_value(fmt::format("the MQTT credentials file {} has no username on its first line", config.mqtt_credentials_file),
                       "write the username on the first line and the password on the second");
    }
  }
  return {};
}

}  // namespace

Result<void> apply_config_text(Config& config, const std::string& text, const std::string& origin) {
  std::istringstream in(text);
  std::string line;
  std::set<std::string> seen;
  for (int number = 1; std::getline(in, line); ++number) {
    const std::string content = trim(line.substr(0, line.find('#')));
    if (content.empty()) continue;
    const auto eq = content.find('=');
    if (eq == std::string::npos) {
      return make_error("invalidConfig", fmt::format("{}:{}: expected key = value", origin, number));
    }
    const std::string name = trim(std::string_view(content).substr(0, eq));
    const std::string value = trim(std::string_view(content).substr(eq + 1));
    const Key* key = find_key(name);
    if (!key) {
      return make_error("invalidConfig", fmt::format("{}:{}: unknown key \"{}\"", origin, number, name),
                        "shimmercald --help lists the keys");
    }
    if (!seen.insert(name).second) {
      return make_error("invalidConfig", fmt::format("{}:{}: \"{}\" is set twice", origin, number, name),
                        "lists go on one line, separated by commas");
    }
    auto r = key->set(config, value);
    if (!r) {
      return make_error("invalidConfig", fmt::format("{}:{}: {}: {}", origin, number, name, r.error().message),
                        r.error().hint);
    }
  }
  return {};
}

Result<CommandLine> parse_command_line(const std::vector<std::string>& args, Config defaults) {
  CommandLine cl;
  cl.config = std::move(defaults);
  // The config file first, whatever its position, so that every flag overrides it.
  for (std::size_t i = 0; i < args.size(); ++i) {
    if (args[i] == "--config" || args[i].rfind("--config=", 0) == 0) {
      if (args[i] == "--config") {
        if (i + 1 >= args.size()) return make_error("invalidConfig", "--config needs a FILE");
        cl.config_file = args[++i];
      } else {
        cl.config_file = args[i].substr(9);
      }
    }
  }
  if (!cl.config_file.empty()) {
    auto text = read_file(cl.config_file, "config file");
    if (!text) return text.error();
    auto r = apply_config_text(cl.config, *text, cl.config_file);
    if (!r) return r.error();
  }
  for (std::size_t i = 0; i < args.size(); ++i) {
    const std::string& a = args[i];
    if (a == "--config") {
      ++i;
      continue;
    }
    if (a.rfind("--config=", 0) == 0) continue;
    if (a == "--help" || a == "-h") { cl.action = Action::Help; continue; }
    if (a == "--version") { cl.action = Action::Version; continue; }
    if (a == "--print-openrpc") { cl.action = Action::PrintOpenRpc; continue; }
    if (a == "--print-api-doc") { cl.action = Action::PrintApiDoc; continue; }
    if (a == "--print-config-doc") { cl.action = Action::PrintConfigDoc; continue; }
    if (a == "--print-man-page") { cl.action = Action::PrintManPage; continue; }
    if (a.rfind("--", 0) != 0) {
      return make_error("invalidConfig", fmt::format("unexpected argument \"{}\"", a), "shimmercald --help");
    }
    std::string name = a.substr(2);
    std::optional<std::string> value;
    if (const auto eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
    }
    std::replace(name.begin(), name.end(), '-', '_');
    const Key* key = find_key(name);
    if (!key) return make_error("invalidConfig", fmt::format("unknown option {}", a), "shimmercald --help lists the options");
    if (!value) {
      if (key->is_flag) {
        value = "true";
      } else {
        if (i + 1 >= args.size()) {
          return make_error("invalidConfig", fmt::format("{} needs a value ({})", flag_name(key->name), key->value_hint));
        }
        value = args[++i];
      }
    }
    auto r = key->set(cl.config, *value);
    if (!r) return make_error("invalidConfig", fmt::format("{}: {}", flag_name(key->name), r.error().message), r.error().hint);
  }
  return cl;
}

Result<std::vector<std::string>> finalise(Config& config) {
  std::vector<std::string> warnings;
  if (!config.token_file.empty()) {
    if (!config.token.empty()) {
      return make_error("invalidConfig", "both token and token_file are set", "keep one of them, preferably token_file");
    }
    auto text = read_file(config.token_file, "token file");
    if (!text) return text.error();
    config.token = trim(*text);
    struct stat st {};
    if (::stat(config.token_file.c_str(), &st) == 0 && (st.st_mode & 077) != 0) {
      // Not fatal (a group-readable file may be intended), but worth saying.
      warnings.push_back(fmt::format("the token file {} is readable by others; chmod 600 it", config.token_file));
    }
  }
  if (!config.token.empty()) {
    if (auto r = check_token(config.token); !r) return r.error();
  }
  if (!config.unix_socket.empty() && (config.unix_socket_mode & 0002) != 0) {
    warnings.push_back(fmt::format("unix_socket_mode {:04o} lets every local user use the daemon without a token; "
                                   "0660 limits it to the daemon's group",
                                   config.unix_socket_mode));
  }
  if (auto r = finalise_mqtt(config); !r) return r.error();
  return warnings;
}

Result<void> check_token(const std::string& token) {
  if (token.size() < 16) {
    return make_error("invalidConfig", fmt::format("the token has {} characters; at least 16 are required", token.size()),
                      "generate one with: head -c 24 /dev/urandom | base64 > TOKEN_FILE");
  }
  for (char c : token) {
    // The token travels in HTTP headers and as a WebSocket subprotocol name.
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_' || c == '.' || c == '~' || c == '+' ||
          c == '/' || c == '=')) {
      return make_error("invalidConfig", "the token may contain only letters, digits and - _ . ~ + / =",
                        "generate one with: head -c 24 /dev/urandom | base64 > TOKEN_FILE");
    }
  }
  return {};
}

std::string usage_text() {
  std::string out =
      "usage: shimmercald [--config FILE] [--KEY VALUE ...]\n"
      "       shimmercald --print-openrpc | --print-api-doc | --print-config-doc | --print-man-page | --version | --help\n\n"
      "The shimmercal calibration daemon: JSON-RPC 2.0 over HTTP (POST /rpc) and WebSocket (GET /ws),\n"
      "and the dashboard. Flags override the config file (key = value lines). Keys:\n\n";
  for (const auto& k : keys()) {
    std::string flag = flag_name(k.name) + (k.is_flag ? "" : " " + k.value_hint);
    out += fmt::format("  {:<28} {}\n", flag, k.help);
  }
  return out;
}

std::string config_reference_markdown() {
  std::string out =
      "# shimmercald configuration\n\n"
      "<!-- Generated from the key table by `shimmercald --print-config-doc`; do not edit by hand.\n"
      "     Regenerate with `cmake --build build --target config-doc`. A test fails when it is stale. -->\n\n"
      "`shimmercald --config FILE` reads `key = value` lines (`#` starts a comment; lists are comma\n"
      "separated; a key may appear once). Every key is also a flag, `--key value` or `--key=value`\n"
      "with `_` written as `-`, and flags override the file.\n\n"
      "| key | flag | default | meaning |\n|---|---|---|---|\n";
  const Config defaults;
  for (const auto& k : keys()) {
    std::string def = k.show(defaults);
    out += fmt::format("| `{}` | `{}{}` | {} | {} |\n", k.name, flag_name(k.name), k.is_flag ? "" : " " + k.value_hint,
                       def.empty() ? "(none)" : "`" + def + "`", k.help);
  }
  return out;
}

std::vector<ConfigKeyDoc> config_key_docs() {
  std::vector<ConfigKeyDoc> out;
  const Config defaults;
  for (const auto& k : keys()) {
    out.push_back({k.name, flag_name(k.name), k.is_flag ? std::string() : k.value_hint, k.show(defaults), k.help});
  }
  return out;
}

}  // namespace shimmercal::daemon
