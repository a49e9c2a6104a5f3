// shimmercald's configuration: file and flags from one key table, flags override the
// file, every error names its flag or line, the token rules.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <functional>

#include "daemon/config.hpp"

namespace shimmercal::daemon {
namespace {

TEST(ConfigTest, Defaults) {
  auto cl = parse_command_line({});
  ASSERT_TRUE(cl.ok());
  EXPECT_EQ(cl->action, Action::Run);
  EXPECT_EQ(cl->config.listen, (std::vector<std::string>{"127.0.0.1:8750", "[::1]:8750"}));
  EXPECT_FALSE(cl->config.listen_explicit);
  EXPECT_EQ(cl->config.max_message_bytes, 65536);
  EXPECT_EQ(cl->config.max_json_depth, 32);
}

TEST(ConfigTest, FlagsInBothForms) {
  auto cl = parse_command_line({"--listen", "127.0.0.1:1,[::1]:2", "--max-batch=8", "--rate_limit_per_s", "2.5",
                                "--test-source", "--log-level", "debug"});
  ASSERT_TRUE(cl.ok()) << cl.error().message;
  EXPECT_EQ(cl->config.listen, (std::vector<std::string>{"127.0.0.1:1", "[::1]:2"}));
  EXPECT_TRUE(cl->config.listen_explicit);
  EXPECT_EQ(cl->config.max_batch, 8);
  EXPECT_EQ(cl->config.rate_limit_per_s, 2.5);
  EXPECT_TRUE(cl->config.test_source);
  EXPECT_EQ(cl->config.log_level, "debug");
  EXPECT_EQ(parse_command_line({"--print-openrpc"})->action, Action::PrintOpenRpc);
}

TEST(ConfigTest, SimulationAndStreamKeys) {
  auto cl = parse_command_line({"--simulate", "3", "--simulate-profiles", "shimmer3-ls1,shimmer2r-bts12",
                                "--simulate-control-port", "0", "--simulate-fast", "--stream-batch-ms", "50"});
  ASSERT_TRUE(cl.ok()) << cl.error().message;
  EXPECT_EQ(cl->config.simulate, 3);
  EXPECT_EQ(cl->config.simulate_profiles, (std::vector<std::string>{"shimmer3-ls1", "shimmer2r-bts12"}));
  EXPECT_EQ(cl->config.simulate_control_port, 0);
  EXPECT_TRUE(cl->config.simulate_fast);
  EXPECT_EQ(cl->config.stream_batch_ms, 50);
  const auto defaults = parse_command_line({});
  EXPECT_EQ(defaults->config.simulate, 0);
  EXPECT_EQ(defaults->config.simulate_control_port, -1);
  EXPECT_EQ(defaults->config.stream_batch_ms, 25);
  EXPECT_EQ(parse_command_line({"--simulate", "65"}).error().message, "--simulate: 65 is outside 0..64");
  EXPECT_EQ(parse_command_line({"--stream-batch-ms", "10"}).error().message, "--stream-batch-ms: 10 is outside 20..100");
}

TEST(ConfigTest, FlagErrorsNameTheFlag) {
  struct Case {
    std::vector<std::string> args;
    std::string message;
  };
  for (const Case& c : std::vector<Case>{
           {{"--max-batch", "x"}, "--max-batch: \"x\" is not an integer"},
           {{"--max-batch", "0"}, "--max-batch: 0 is outside 1..1024"},
           {{"--max-batch"}, "--max-batch needs a value (N)"},
           {{"--nope", "1"}, "unknown option --nope"},
           {{"--log-level", "loud"}, "--log-level: \"loud\" is not one of trace, debug, info, warn, error, off"},
           {{"stray"}, "unexpected argument \"stray\""},
           {{"--test-source=maybe"}, "--test-source: \"maybe\" is not true or false"},
       }) {
    auto cl = parse_command_line(c.args);
    ASSERT_FALSE(cl.ok()) << c.message;
    EXPECT_EQ(cl.error().message, c.message);
  }
}

TEST(ConfigTest, FileThenFlagsOverride) {
  const auto path = std::filesystem::temp_directory_path() / "shimmercald-config-test.conf";
  std::ofstream(path) << "# a comment\n"
                         "listen = 127.0.0.1:9000   # trailing comment\n"
                         "max_connections = 5\n"
                         "\n"
                         "allowed_hosts = lab-pc.local, lab-pc\n";
  auto cl = parse_command_line({"--max-connections", "7", "--config", path.string()});
  std::filesystem::remove(path);
  ASSERT_TRUE(cl.ok()) << cl.error().message;
  EXPECT_EQ(cl->config.listen, std::vector<std::string>{"127.0.0.1:9000"});
  EXPECT_EQ(cl->config.max_connections, 7);  // the flag wins, wherever it stands
  EXPECT_EQ(cl->config.allowed_hosts, (std::vector<std::string>{"lab-pc.local", "lab-pc"}));
}

TEST(ConfigTest, FileErrorsNameTheLine) {
  Config c;
  auto r = apply_config_text(c, "listen = 127.0.0.1:1\nmax_batch = many\n", "x.conf");
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().message, "x.conf:2: max_batch: \"many\" is not an integer");
  r = apply_config_text(c, "\n\nbogus = 1\n", "x.conf");
  EXPECT_EQ(r.error().message, "x.conf:3: unknown key \"bogus\"");
  r = apply_config_text(c, "max_batch\n", "x.conf");
  EXPECT_EQ(r.error().message, "x.conf:1: expected key = value");
  r = apply_config_text(c, "max_batch = 1\nmax_batch = 2\n", "x.conf");
  EXPECT_EQ(r.error().message, "x.conf:2: \"max_batch\" is set twice");
  EXPECT_FALSE(parse_command_line({"--config", "/nonexistent/shimmercald.conf"}).ok());
}

TEST(ConfigTest, TokenRules) {
  Config c;
  c.token = "short";
  EXPECT_NE(finalise(c).error().message.find("at least 16"), std::string::npos);
  c.token = "with space in it!!";
  EXPECT_FALSE(finalise(c).ok());
  c.token = "abcdefghijklmnopqrstuvwx";
  EXPECT_TRUE(finalise(c).ok());

  const auto path = std::filesystem::temp_directory_path() / "shimmercald-token-test";
  std::ofstream(path) << "  0123456789abcdefXYZ\n";
  std::filesystem::permissions(path, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
  Config f;
  f.token_file = path.string();
  auto w = finalise(f);
  ASSERT_TRUE(w.ok()) << w.error().message;
  EXPECT_TRUE(w->empty());
  EXPECT_EQ(f.token, "0123456789abcdefXYZ");
  std::filesystem::permissions(path, std::filesystem::perms::group_read, std::filesystem::perm_options::add);
  Config g;
  g.token_file = path.string();
  w = finalise(g);
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w->size(), 1u);  // readable by the group: a warning
  g.token = "0123456789abcdefXYZ";
  EXPECT_FALSE(finalise(g).ok());  // both set
  std::filesystem::remove(path);
}

TEST(ConfigTest, AccessKeys) {
  auto cl = parse_command_line({});
  ASSERT_TRUE(cl.ok());
  EXPECT_EQ(cl->config.max_connections_per_client, 16);
  EXPECT_EQ(cl->config.unix_socket_mode, 0660u);
  EXPECT_FALSE(cl->config.require_token_on_loopback);
  Config c;
  ASSERT_TRUE(apply_config_text(c,
                                "unix_socket = /run/shimmercal/api.sock\nunix_socket_mode = 0640\n"
                                "require_token_on_loopback = yes\ntoken_share_file = /run/shimmercal/token\n"
                                "max_connections_per_client = 4\n",
                                "shimmercald.conf")
                  .ok());
  EXPECT_EQ(c.unix_socket, "/run/shimmercal/api.sock");
  EXPECT_EQ(c.unix_socket_mode, 0640u);
  EXPECT_TRUE(c.require_token_on_loopback);
  EXPECT_EQ(c.token_share_file, "/run/shimmercal/token");
  EXPECT_EQ(c.max_connections_per_client, 4);
  for (const char* bad : {"660x", "0800", "01777", "", "rw-rw----"}) {
    auto r = parse_command_line({"--unix-socket-mode", bad});
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find("--unix-socket-mode"), std::string::npos);
    }
  }
  // A socket every local account may write to is worth a warning: they all get in without a token.
  Config open;
  open.unix_socket = "/run/shimmercal/api.sock";
  open.unix_socket_mode = 0666;
  auto w = finalise(open);
  ASSERT_TRUE(w.ok());
  ASSERT_EQ(w->size(), 1u);
  EXPECT_NE(w->front().find("every local user"), std::string::npos);
  EXPECT_NE(config_reference_markdown().find("| `unix_socket_mode` | `--unix-socket-mode MODE` | `0660` |"),
            std::string::npos);
}

TEST(ConfigTest, MqttKeys) {
  auto cl = parse_command_line({"--mqtt-url", "mqtt://127.0.0.1:1883", "--host-name", "bench-3", "--mqtt-data",
                                "sim-1@10, 00:06:66:AA:BB:CC@2.5", "--mqtt-queue-messages", "8"});
  ASSERT_TRUE(cl.ok()) << cl.error().message;
  Config c = cl->config;
  ASSERT_TRUE(finalise(c).ok());
  EXPECT_EQ(c.mqtt_topic_prefix, "shimmercal");
  EXPECT_EQ(c.mqtt_data, (std::vector<std::string>{"sim-1@10", "00:06:66:AA:BB:CC@2.5"}));
  EXPECT_EQ(c.mqtt_queue_messages, 8);

  Config d;  // no host_name: the machine's, first label only
  ASSERT_TRUE(finalise(d).ok());
  EXPECT_FALSE(d.host_name.empty());
  EXPECT_EQ(d.host_name.find('.'), std::string::npos);

  const auto refused = [](Config bad, const std::string& words) {
    auto r = finalise(bad);
    ASSERT_FALSE(r.ok()) << words;
    EXPECT_NE(r.error().message.find(words), std::string::npos) << r.error().message;
  };
  // Each a change to a valid configuration, and words of the error it gets.
  const std::vector<std::pair<std::function<void(Config&)>, std::string>> refusals = {
      {[](Config& x) { x.mqtt_url = "tcp://broker"; }, "not a broker address"},
      {[](Config& x) { x.mqtt_url = "mqtts://broker"; }, "mqtt_ca_file is not set"},
      {[](Config& x) { x.mqtt_ca_file = "/nonexistent/ca.pem"; }, "not mqtts://"},
      {[](Config& x) { x.host_name = "a/b"; }, "host_name"},
      {[](Config& x) { x.mqtt_topic_prefix = "lab/#"; }, "wildcard"},
      {[](Config& x) { x.mqtt_data = {"sim-1"}; }, "ID@HZ"},
      {[](Config& x) { x.mqtt_data = {"sim-1@0"}; }, "ID@HZ"},
  };
  Config base;
  base.mqtt_url = "mqtt://broker:1883";
  base.host_name = "bench-3";
  for (const auto& [change, words] : refusals) {
    Config x = base;
    change(x);
    refused(x, words);
  }

  // The credentials file: username line, password line.
  const auto path = std::filesystem::temp_directory_path() / "shimmercald-mqtt-credentials-test";
  std::ofstream(path) << "daemon\r\nse cret\n";
  Config f = base;
  f.mqtt_credentials_file = path.string();
  ASSERT_TRUE(finalise(f).ok());
  EXPECT_EQ(f.mqtt_username, "daemon");
  EXPECT_EQ(f.mqtt_password, "se cret");
  std::ofstream(path) << "\n";
  Config e = base;
  e.mqtt_credentials_file = path.string();
  refused(e, "no username");
  std::filesystem::remove(path);
}

TEST(ConfigTest, ReferenceListsEveryKey) {
  const std::string doc = config_reference_markdown();
  for (const char* k : {"listen", "token_file", "allowed_hosts", "allowed_origins", "web_root", "state_dir", "max_batch",
                        "send_queue_messages", "drain_timeout_ms", "test_source"}) {
    EXPECT_NE(doc.find(std::string("| `") + k + "` |"), std::string::npos) << k;
  }
  EXPECT_NE(usage_text().find("--max-message-bytes N"), std::string::npos);
}

}  // namespace
}  // namespace shimmercal::daemon
