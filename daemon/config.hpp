#pragma once
// shimmercald's configuration: one table of keys serves the config file
// (`key = value` lines), the command-line flags (`--key value`, which override the file),
// --help and the generated reference in docs/configuration.md.
#include <string>
#include <vector>

#include "core/util/error.hpp"

namespace shimmercal::daemon {

struct Config {
  std::vector<std::string> listen = {"127.0.0.1:8750", "[::1]:8750"};
  bool listen_explicit = false;  // set by the file or a flag (then every address must bind)
  std::string unix_socket;       // path of a Unix socket to serve on too (empty: none)
  unsigned unix_socket_mode = 0660;
  std::string token;             // prefer token_file: a token in a config file is easy to leak
  std::string token_file;
  bool require_token_on_loopback = false;  // loopback TCP clients need the token too (generated if none is given)
  std::string token_share_file;            // a group-readable copy of the token, removed at exit
  std::vector<std::string> allowed_hosts;
  std::vector<std::string> allowed_origins;
  std::string web_root;  // empty: the installed dashboard
  std::string state_dir;
  std::string log_level = "info";
  std::string log_target = "auto";
  int io_threads = 1;  // one thread streams cheapest (docs/performance.md); blocking work has its worker
  int max_message_bytes = 64 * 1024;
  int max_json_depth = 32;
  int max_batch = 32;
  int max_connections = 64;
  int max_connections_per_client = 16;
  double rate_limit_per_s = 50;
  double rate_limit_burst = 100;
  int send_queue_messages = 256;
  int send_queue_bytes = 8 << 20;
  int max_subscriptions = 64;
  int max_in_flight = 32;
  int auth_timeout_ms = 10000;
  int http_timeout_ms = 30000;
  int drain_timeout_ms = 10000;
  bool test_source = false;
  int stream_batch_ms = 25;         // time covered by one stream.data notification
  int simulate = 0;                 // emulated devices started in-process (0: none)
  std::vector<std::string> simulate_profiles;  // their profiles, repeating; empty: a mix
  int simulate_control_port = -1;   // emulator control channel on 127.0.0.1 (0: any free port, -1: none)
  bool simulate_fast = false;       // emulated devices stream as fast as read (tests), not in real time
  // The lab's MQTT broker (docs/lab.md); empty: no MQTT at all.
  std::string mqtt_url;
  std::string mqtt_ca_file;           // mqtts:// only: the CA certificate(s) that signed the broker's
  std::string mqtt_credentials_file;  // username line, password line
  std::string mqtt_username;          // filled from mqtt_credentials_file by finalise()
  std::string mqtt_password;
  std::string host_name;              // this host's topic level; empty: the machine's host name
  std::string mqtt_topic_prefix = "shimmercal";
  int mqtt_queue_messages = 1024;     // publishes libmosquitto has not written yet, beyond which we drop
  int mqtt_keepalive_s = 10;
  std::vector<std::string> mqtt_data;  // ID@HZ: live samples of device ID on PREFIX/HOST/data/ID
};

enum class Action { Run, Help, Version, PrintOpenRpc, PrintApiDoc, PrintConfigDoc, PrintManPage };

struct CommandLine {
  Config config;
  Action action = Action::Run;
  std::string config_file;
};

// Reads `--config FILE` (if given) and then applies the other flags over it. Errors name
// the flag or the file and line.
Result<CommandLine> parse_command_line(const std::vector<std::string>& args, Config defaults = {});
// Applies one config file's text; `origin` names it in errors ("shimmercald.conf").
Result<void> apply_config_text(Config& config, const std::string& text, const std::string& origin);

// Cross-key checks and the token file: fills `token` from token_file. Returns warnings
// (things that work but deserve a log line).
Result<std::vector<std::string>> finalise(Config& config);
// The rules every token follows, wherever it comes from (length, characters).
Result<void> check_token(const std::string& token);

std::string usage_text();
std::string config_reference_markdown();

// The key table as the documents show it (--help, docs/configuration.md, shimmercald(8)).
struct ConfigKeyDoc {
  std::string name;           // listen
  std::string flag;           // --listen
  std::string value_hint;     // ADDR:PORT,... (empty for a boolean flag)
  std::string default_value;  // as text; empty: none
  std::string help;
};
std::vector<ConfigKeyDoc> config_key_docs();

}  // namespace shimmercal::daemon
