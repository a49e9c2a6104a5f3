// The lab's topics and payloads (core/lab/lab_topics.hpp): URLs, names, the topic mapping both
// ways, the calibration progress folded from events, and the listing a lab client builds.
#include "core/lab/lab_topics.hpp"

#include <gtest/gtest.h>

namespace shimmercal::lab {
namespace {

using nlohmann::json;

TEST(LabTopics, BrokerUrls) {
  auto u = parse_mqtt_url("mqtt://127.0.0.1:18830");
  ASSERT_TRUE(u) << u.error().message;
  EXPECT_FALSE(u->tls);
  EXPECT_EQ(u->host, "127.0.0.1");
  EXPECT_EQ(u->port, 18830);
  u = parse_mqtt_url("mqtts://broker.lab");
  ASSERT_TRUE(u);
  EXPECT_TRUE(u->tls);
  EXPECT_EQ(u->port, kDefaultMqttsPort);
  u = parse_mqtt_url("mqtt://[::1]:1884");
  ASSERT_TRUE(u);
  EXPECT_EQ(u->host, "::1");
  EXPECT_EQ(u->to_string(), "mqtt://[::1]:1884");
  EXPECT_EQ(parse_mqtt_url("mqtt://broker")->port, kDefaultMqttPort);
  for (const char* bad : {"http://broker:1883", "mqtt://", "mqtt://broker:", "mqtt://broker:0", "mqtt://broker:70000",
                          "mqtt://broker:18x", "mqtt://broker/path", "mqtt://[::1", "mqtt://user@broker"}) {
    EXPECT_FALSE(parse_mqtt_url(bad)) << bad;
  }
  EXPECT_NE(parse_mqtt_url("ftp://x").error().hint.find("mqtt://HOST:PORT"), std::string::npos);
}

TEST(LabTopics, HostNamesAndPrefixes) {
  for (const char* ok : {"lab-a", "bench3", "pc.lab", "A1"}) EXPECT_TRUE(check_host_name(ok)) << ok;
  for (const char* bad : {"", "-a", ".a", "a/b", "a+b", "a#", "_reply", "a b", std::string(64, 'a').c_str()})
    EXPECT_FALSE(check_host_name(bad)) << bad;
  for (const char* ok : {"shimmercal", "lab/shimmercal"}) EXPECT_TRUE(check_topic_prefix(ok)) << ok;
  for (const char* bad : {"", "/x", "x/", "a//b", "a/+", "#"}) EXPECT_FALSE(check_topic_prefix(bad)) << bad;
}

TEST(LabTopics, DeviceIdsAreOneLevelWhateverTheyHold) {
  const std::string id = "tty:///dev/pts/3+#%";
  const std::string level = encode_level(id);
  EXPECT_EQ(level.find_first_of("/+#"), std::string::npos) << level;
  EXPECT_EQ(decode_level(level), id);
  EXPECT_EQ(encode_level("00:06:66:AA:BB:CC"), "00:06:66:AA:BB:CC");
  EXPECT_EQ(decode_level("100%"), "100%");  // a stray % stays as it is
}

TEST(LabTopics, TopicsAndTheirParsingAgree) {
  const Topics t{"lab/shimmercal", "lab-a"};
  EXPECT_EQ(t.status(), "lab/shimmercal/lab-a/status");
  EXPECT_EQ(t.device("sim-1"), "lab/shimmercal/lab-a/devices/sim-1");
  EXPECT_EQ(t.solution("a/b", "gyro"), "lab/shimmercal/lab-a/solutions/a%2Fb/gyro");

  auto p = parse_topic(t.prefix, t.device("tty:///dev/x"));
  ASSERT_TRUE(p);
  EXPECT_EQ(p->kind, ParsedTopic::Kind::Device);
  EXPECT_EQ(p->host, "lab-a");
  EXPECT_EQ(p->device, "tty:///dev/x");
  p = parse_topic(t.prefix, t.solution("sim-2", "mag"));
  ASSERT_TRUE(p);
  EXPECT_EQ(p->kind, ParsedTopic::Kind::Solution);
  EXPECT_EQ(p->sensor, "mag");
  EXPECT_EQ(parse_topic(t.prefix, t.status())->kind, ParsedTopic::Kind::Status);
  EXPECT_EQ(parse_topic(t.prefix, t.events())->kind, ParsedTopic::Kind::Events);
  EXPECT_EQ(parse_topic(t.prefix, t.rpc())->kind, ParsedTopic::Kind::Rpc);
  EXPECT_EQ(parse_topic(t.prefix, t.data("sim-1"))->kind, ParsedTopic::Kind::Data);
  EXPECT_FALSE(parse_topic(t.prefix, reply_topic(t.prefix, "client-1")));  // not a host
  EXPECT_FALSE(parse_topic("shimmercal", t.status()));                     // another prefix
  EXPECT_FALSE(parse_topic(t.prefix, "lab/shimmercal/lab-a/devices"));
  EXPECT_FALSE(parse_topic(t.prefix, "lab/shimmercal/lab-a/unknown"));
  EXPECT_FALSE(parse_topic(t.prefix, "lab/shimmercalX/lab-a/status"));
}

TEST(LabTopics, StatusPayload) {
  StatusInfo s{"lab-a", "0.1.0", "0.2.0", "http://127.0.0.1:8750/", "2026-01-01T00:00:00Z", true};
  const json on = status_payload(s, true, "");
  EXPECT_EQ(on["online"], true);
  EXPECT_EQ(on["dashboard_url"], "http://127.0.0.1:8750/");
  EXPECT_FALSE(on.contains("reason"));
  const json off = status_payload(s, false, "connection lost");
  EXPECT_EQ(off["online"], false);
  EXPECT_EQ(off["reason"], "connection lost");
  EXPECT_EQ(off["version"], "0.1.0");
}

TEST(LabTopics, ProgressFollowsARunThroughItsEvents) {
  CalibrationProgress p;
  EXPECT_FALSE(p.apply({{"type", "deviceCounters"}, {"device", "sim-1"}}));  // no sensor: not a run's
  EXPECT_TRUE(p.empty());
  EXPECT_TRUE(p.apply({{"type", "runStarted"}, {"sensor", "lnAccel"}, {"run", "r1"}}));
  EXPECT_TRUE(p.apply({{"type", "stepStarted"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"step", "x+"},
                       {"instruction", "x+ up"}}));
  EXPECT_TRUE(p.apply({{"type", "stepProgress"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"step", "x+"}, {"fraction", 0.5}}));
  json j = p.to_json()["lnAccel"];
  EXPECT_EQ(j["state"], "inStep");
  EXPECT_EQ(j["step"], "x+");
  EXPECT_DOUBLE_EQ(j["fraction"].get<double>(), 0.5);
  EXPECT_TRUE(p.apply({{"type", "stepCompleted"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"step", "x+"}}));
  EXPECT_TRUE(p.apply({{"type", "stepCompleted"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"step", "x+"}}));  // a redo
  j = p.to_json()["lnAccel"];
  EXPECT_EQ(j["state"], "running");
  EXPECT_EQ(j["completed_steps"], json::array({"x+"}));
  EXPECT_FALSE(j.contains("step"));
  // Manual entry is not a solve; a solve is.
  EXPECT_FALSE(p.apply({{"type", "appParameters"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"origin", "manual"}}));
  EXPECT_TRUE(p.apply({{"type", "appParameters"}, {"sensor", "lnAccel"}, {"run", "r1"}, {"origin", "best"}}));
  EXPECT_EQ(p.to_json()["lnAccel"]["state"], "solved");
  EXPECT_EQ(p.to_json()["lnAccel"]["method"], "best");
  // A new run of the sensor starts afresh; another sensor has its own entry.
  EXPECT_TRUE(p.apply({{"type", "stepStarted"}, {"sensor", "lnAccel"}, {"run", "r2"}, {"step", "z+"}}));
  EXPECT_EQ(p.to_json()["lnAccel"]["completed_steps"], json::array());
  EXPECT_TRUE(p.apply({{"type", "runAborted"}, {"sensor", "gyro"}, {"run", "r3"}, {"error", {{"code", "linkLost"}}}}));
  EXPECT_EQ(p.to_json()["gyro"]["state"], "aborted");
  EXPECT_EQ(p.to_json()["gyro"]["last_error"]["code"], "linkLost");
}

TEST(LabTopics, TheListingShowsHostsDevicesAndWhatIsUnreachable) {
  const Topics a{"shimmercal", "lab-a"}, b{"shimmercal", "lab-b"};
  StatusInfo sa{"lab-a", "0.1.0", "0.2.0", "http://127.0.0.1:1/", "", true};
  StatusInfo sb{"lab-b", "0.1.0", "0.2.0", "http://127.0.0.1:2/", "", true};
  LabView view("shimmercal");
  EXPECT_TRUE(view.add(a.status(), status_payload(sa, true, "").dump()));
  EXPECT_TRUE(view.add(b.status(), status_payload(sb, false, "connection lost").dump()));
  CalibrationProgress progress;
  progress.apply({{"type", "stepStarted"}, {"sensor", "gyro"}, {"run", "r"}, {"step", "rotate-x"}});
  json entry = {{"id", "sim-1"}, {"state", "streaming"}, {"hardware", "shimmer3"}, {"battery_volts", 3.91},
                {"lease", {{"peer", "mqtt:shimmercal/_reply/x"}}}};
  EXPECT_TRUE(view.add(a.device("sim-1"), device_payload("lab-a", entry, progress).dump()));
  EXPECT_TRUE(view.add(b.device("sim-1"), device_payload("lab-b", {{"id", "sim-1"}, {"state", "connected"}}, {}).dump()));
  EXPECT_TRUE(view.add(b.device("sim-2"), json({{"id", "sim-2"}}).dump()));
  EXPECT_TRUE(view.add(b.device("sim-2"), ""));  // cleared: removed
  EXPECT_FALSE(view.add(a.events(), R"({"type":"deviceCounters"})"));
  EXPECT_FALSE(view.add(a.device("sim-3"), "not json"));

  ASSERT_EQ(view.hosts().size(), 2u);
  EXPECT_TRUE(view.hosts().at("lab-a").online());
  EXPECT_FALSE(view.hosts().at("lab-b").online());
  EXPECT_EQ(view.hosts().at("lab-b").devices.count("sim-2"), 0u);

  const std::string table = lab_table(view);
  EXPECT_NE(table.find("lab-a  online"), std::string::npos) << table;
  EXPECT_NE(table.find("lab-b  OFFLINE"), std::string::npos) << table;
  EXPECT_NE(table.find("(connection lost)"), std::string::npos) << table;
  EXPECT_NE(table.find("unreachable (last connected)"), std::string::npos) << table;
  EXPECT_NE(table.find("3.91 V"), std::string::npos) << table;
  EXPECT_NE(table.find("held by mqtt:shimmercal/_reply/x"), std::string::npos) << table;
  EXPECT_NE(table.find("gyro inStep rotate-x 0%"), std::string::npos) << table;

  const json j = view.to_json();
  ASSERT_EQ(j["hosts"].size(), 2u);
  EXPECT_EQ(j["hosts"][1]["devices"][0]["reachable"], false);
  EXPECT_EQ(j["hosts"][0]["devices"][0]["reachable"], true);
  EXPECT_EQ(lab_table(LabView("shimmercal")), "no shimmercald host has published on this broker\n");
}

}  // namespace
}  // namespace shimmercal::lab
