// The methods that need no device (server.info, auth.login, events.*, stream.*, test.*)
// against in-memory services: results match their own documented schemas, errors carry
// the right names, and subscriptions activate only after their reply.
#include <gtest/gtest.h>

#include "api/server_methods.hpp"
#include "api/subscription_methods.hpp"
#include "api/test_methods.hpp"
#include "api_test_support.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;
using testing::MemoryClient;
using testing::run;
using testing::run_json;

struct FixedServer : ServerService {
  bool token = false;
  ServerStatus status() const override {
    ServerStatus s;
    s.version = "9.9.9";
    s.started_at = "2025-01-01T00:00:00Z";
    s.uptime_s = 12.5;
    s.listening = {"127.0.0.1:8750"};
    s.websocket_clients = 2;
    s.max_connections = 64;
    s.token_required = token;
    return s;
  }
  bool token_required() const override { return token; }
  bool token_matches(std::string_view t) const override { return t == "sesame"; }
};

struct OneStream : StreamService {
  Result<StreamInfo> find_stream(const std::string& device, const std::string& kind,
                                 std::optional<double> rate_hz) const override {
    if (device != "dev1") return make_error("deviceNotFound", "no device \"" + device + "\"", "devices.list");
    if (kind != "raw") return make_error("streamNotAvailable", "only raw");
    if (rate_hz && *rate_hz != 51.2) return make_error("unsupportedRate", "51.2 Hz only");
    return StreamInfo{stream_topic(device, kind), 51.2, {{"x", "counts"}}};
  }
};

struct InstantTest : TestService {
  int events = 0;
  void emit_events(int count, int, int, std::function<void(int)> done) override {
    events += count;
    done(count);
  }
  void emit_data(int count, int, int, std::function<void(int)> done) override { done(count); }
  void delay(int, std::function<void()> done) override { done(); }
};

class MethodsTest : public ::testing::Test {
 protected:
  MethodsTest() {
    register_server_methods(table, server);
    register_subscription_methods(table, streams);
    register_test_methods(table, test);
  }
  json call(const std::string& method, const json& params = json::object()) {
    return run_json(dispatcher, json{{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}}.dump(), client);
  }

  FixedServer server;
  OneStream streams;
  InstantTest test;
  MethodTable table;
  Dispatcher dispatcher{table, Limits{}};
  std::shared_ptr<MemoryClient> client = std::make_shared<MemoryClient>();
};

TEST_F(MethodsTest, ServerInfoMatchesItsDocumentedSchema) {
  const json reply = call("server.info");
  ASSERT_TRUE(reply.contains("result")) << reply.dump();
  const json& r = reply["result"];
  EXPECT_EQ(r["version"], "9.9.9");
  EXPECT_EQ(r["clients"]["websocket"], 2);
  EXPECT_EQ(r["limits"]["max_connections"], 64);
  auto checked = table.find("server.info")->result.validate(r, "result");
  EXPECT_TRUE(checked.ok()) << checked.error().message;
}

TEST_F(MethodsTest, EveryResultMatchesItsSchema) {
  // One successful call per method that needs no device; each result must satisfy the
  // schema the documentation shows.
  const std::vector<std::pair<std::string, json>> calls = {
      {"server.info", json::object()},
      {"auth.login", {{"token", "anything"}}},
      {"events.subscribe", json::object()},
      {"stream.subscribe", {{"device", "dev1"}, {"kind", "raw"}}},
      {"test.emitEvents", {{"count", 3}}},
      {"test.emitData", {{"count", 3}}},
      {"test.delay", {{"ms", 1}}},
  };
  for (const auto& [method, params] : calls) {
    const json reply = call(method, params);
    ASSERT_TRUE(reply.contains("result")) << method << ": " << reply.dump();
    auto checked = table.find(method)->result.validate(reply["result"], "result");
    EXPECT_TRUE(checked.ok()) << method << ": " << checked.error().message;
  }
}

TEST_F(MethodsTest, AuthLogin) {
  server.token = true;
  client->is_authenticated = false;
  EXPECT_EQ(call("server.info")["error"]["data"]["code"], "unauthorized");
  const json bad = call("auth.login", {{"token", "wrong"}});
  EXPECT_EQ(bad["error"]["code"], -32001);
  EXPECT_FALSE(client->is_authenticated);
  EXPECT_EQ(call("auth.login", {{"token", "sesame"}})["result"]["authenticated"], true);
  EXPECT_TRUE(client->is_authenticated);
  EXPECT_TRUE(call("server.info").contains("result"));
  EXPECT_EQ(call("auth.login", json::object())["error"]["data"]["field"], "params.token");
}

TEST_F(MethodsTest, EventSubscriptionActivatesAfterTheReply) {
  auto reply = run(dispatcher, R"({"jsonrpc":"2.0","id":1,"method":"events.subscribe","params":{"device":"dev1"}})", client);
  ASSERT_TRUE(reply.has_value());
  const std::string id = json::parse(reply->text)["result"]["subscription"];
  ASSERT_EQ(client->channel.subs.count(id), 1u);
  EXPECT_EQ(client->channel.subs[id].topic, "events/dev1");
  EXPECT_EQ(client->channel.subs[id].delivery, DeliveryClass::Event);
  EXPECT_FALSE(client->channel.subs[id].active);  // not before the transport queued the reply
  for (auto& hook : reply->after_queued) hook();
  EXPECT_TRUE(client->channel.subs[id].active);

  EXPECT_EQ(call("stream.unsubscribe", {{"subscription", id}})["error"]["data"]["code"], "subscriptionNotFound");
  EXPECT_EQ(call("events.unsubscribe", {{"subscription", id}})["result"]["unsubscribed"], true);
  EXPECT_EQ(call("events.unsubscribe", {{"subscription", id}})["error"]["code"], -32005);
}

TEST_F(MethodsTest, AllEventsTopic) {
  const std::string id = call("events.subscribe")["result"]["subscription"];
  EXPECT_EQ(client->channel.subs[id].topic, "events");
}

TEST_F(MethodsTest, SubscriptionLimitIsAnError) {
  for (int i = 0; i < 4; ++i) ASSERT_TRUE(call("events.subscribe").contains("result"));
  const json e = call("events.subscribe")["error"];
  EXPECT_EQ(e["code"], -32006);
  EXPECT_EQ(e["data"]["code"], "tooManySubscriptions");
}

TEST_F(MethodsTest, StreamSubscribe) {
  const json r = call("stream.subscribe", {{"device", "dev1"}, {"kind", "raw"}})["result"];
  EXPECT_EQ(r["rate_hz"], 51.2);
  EXPECT_EQ(r["channels"], json::parse(R"([{"name":"x","unit":"counts"}])"));
  EXPECT_EQ(client->channel.subs[r["subscription"]].delivery, DeliveryClass::LiveData);
  EXPECT_EQ(client->channel.subs[r["subscription"]].topic, "stream/dev1/raw");

  EXPECT_EQ(call("stream.subscribe", {{"device", "dev2"}, {"kind", "raw"}})["error"]["code"], -32010);
  EXPECT_EQ(call("stream.subscribe", {{"device", "dev1"}, {"kind", "calibrated"}})["error"]["data"]["code"],
            "streamNotAvailable");
  EXPECT_EQ(call("stream.subscribe", {{"device", "dev1"}, {"kind", "raw"}, {"rate_hz", 10}})["error"]["code"], -32019);
  const json bad = call("stream.subscribe", {{"device", "dev1"}, {"kind", "cooked"}})["error"];
  EXPECT_EQ(bad["code"], -32602);
  EXPECT_EQ(bad["data"]["field"], "params.kind");
  EXPECT_EQ(call("stream.subscribe", {{"device", "dev1"}, {"kind", "raw"}, {"rate_hz", -1}})["error"]["data"]["field"],
            "params.rate_hz");
}

TEST_F(MethodsTest, SubscriptionsOverHttpAreRefused) {
  client->websocket = false;
  for (const char* m : {"events.subscribe", "stream.subscribe", "events.unsubscribe", "stream.unsubscribe"}) {
    EXPECT_EQ(call(m, json::object())["error"]["data"]["code"], "websocketRequired") << m;
  }
}

TEST_F(MethodsTest, TestMethodsReplyWithTheCount) {
  EXPECT_EQ(call("test.emitEvents", {{"count", 5}})["result"]["emitted"], 5);
  EXPECT_EQ(test.events, 5);
  EXPECT_EQ(call("test.emitEvents", {{"count", 0}})["error"]["data"]["field"], "params.count");
  EXPECT_EQ(call("test.delay", {{"ms", 3}})["result"]["delayed_ms"], 3);
}

}  // namespace
}  // namespace shimmercal::api
