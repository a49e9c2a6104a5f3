// The real shimmercald on 127.0.0.1 (random free port, temporary state directory), driven
// over real sockets: HTTP and WebSocket JSON-RPC, every error from malformed input, access
// rules, static files, the generated documents, metrics, notifications and slow clients,
// authentication, limits, systemd notification and shutdown.
#include <gtest/gtest.h>
#include <sys/un.h>

#include <set>
#include <thread>

#include "daemon_process.hpp"
#include "rpc_client.hpp"
#include "../support/shell_command.hpp"

namespace shimmercal::testing {
namespace {

std::string run_capture(const std::vector<std::string>& args) {
  std::string cmd = daemon_binary().string();
  for (const auto& a : args) cmd += " " + a;
  return run_shell(cmd).out;
}

json rpc(int id, const std::string& method, json params = json::object()) { return WsClient::request(id, method, std::move(params)); }

// name{label="value",...} number, as the Prometheus text format has it (no escapes used).
bool is_prometheus_sample(const std::string& line) {
  const auto name_char = [](char c, bool first) {
    return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || c == ':' ||
           (!first && std::isdigit(static_cast<unsigned char>(c)));
  };
  std::size_t i = 0;
  if (line.empty() || !name_char(line[0], true)) return false;
  while (i < line.size() && name_char(line[i], i == 0)) ++i;
  if (i < line.size() && line[i] == '{') {
    const auto close = line.find('}', i);
    if (close == std::string::npos) return false;
    std::string labels = line.substr(i + 1, close - i - 1);
    for (std::size_t at = 0; at < labels.size();) {
      const auto eq = labels.find("=\"", at);
      const auto end = eq == std::string::npos ? std::string::npos : labels.find('"', eq + 2);
      if (eq == std::string::npos || end == std::string::npos || eq == at) return false;
      at = end + 1;
      if (at < labels.size() && labels[at++] != ',') return false;
    }
    i = close + 1;
  }
  if (i >= line.size() || line[i] != ' ') return false;
  const std::string value = line.substr(i + 1);
  std::size_t used = 0;
  try {
    std::stod(value, &used);
  } catch (...) {
    return false;
  }
  return used == value.size();
}

std::string nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

// ---- one daemon shared by the suite ----------------------------------------------------

class Server : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    daemon_ = new DaemonProcess({"--test-source", "--web-root", (source_dir() / "web").string(), "--send-queue-messages",
                                 "64", "--log-level", "debug"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
  }
  static void TearDownTestSuite() {
    delete daemon_;
    daemon_ = nullptr;
  }
  void TearDown() override {
    // Whatever a test did, the daemon is still serving.
    ASSERT_FALSE(daemon_->wait_exit(0ms)) << daemon_->log();
    const HttpReply r = rpc_post(port(), rpc(99, "server.info"));
    ASSERT_EQ(r.status, 200u) << r.ec.message() << "\n" << daemon_->log();
    ASSERT_TRUE(r.json_body()["result"].is_object()) << r.body;
  }
  static uint16_t port() { return daemon_->port(); }
  static std::string origin() { return "http://127.0.0.1:" + std::to_string(port()); }
  static std::unique_ptr<WsClient> ws(const WsOptions& o = WsOptions()) {
    auto c = std::make_unique<WsClient>();
    const auto h = c->connect(port(), o);
    EXPECT_FALSE(h.ec) << h.ec.message() << " status " << h.status;
    return c;
  }
  static double metric(const std::string& series) {
    const std::string text = http_request(port(), http::verb::get, "/metrics").body;
    const auto at = text.find("\n" + series + " ");
    if (at == std::string::npos) return -1;
    return std::stod(text.substr(at + series.size() + 2));
  }

  static DaemonProcess* daemon_;
};
DaemonProcess* Server::daemon_ = nullptr;

TEST_F(Server, HealthzAndSecurityHeaders) {
  const HttpReply r = http_request(port(), http::verb::get, "/healthz");
  EXPECT_EQ(r.status, 200u);
  EXPECT_EQ(r.json_body(), json::parse(R"({"status":"ok"})"));
  EXPECT_EQ(r.header("x-content-type-options"), "nosniff");
  EXPECT_EQ(r.header("referrer-policy"), "no-referrer");
  EXPECT_EQ(r.header("server"), "shimmercald/0.1.0");
}

TEST_F(Server, ServerInfoOverHttp) {
  const HttpReply r = rpc_post(port(), rpc(1, "server.info"));
  ASSERT_EQ(r.status, 200u);
  EXPECT_EQ(r.header("content-type"), "application/json");
  const json info = r.json_body()["result"];
  EXPECT_EQ(info["name"], "shimmercald");
  EXPECT_EQ(info["listening"], json::array({"127.0.0.1:" + std::to_string(port())}));
  EXPECT_GE(info["clients"]["http"].get<int>(), 1);
  EXPECT_EQ(info["limits"]["max_message_bytes"], 65536);
  EXPECT_EQ(info["limits"]["send_queue_messages"], 64);
  EXPECT_EQ(info["auth"]["token_required"], false);
  EXPECT_EQ(info["test_source"], true);
  EXPECT_GT(info["uptime_s"].get<double>(), 0.0);
}

TEST_F(Server, NotificationsOverHttpGetNoContent) {
  HttpReply r = rpc_post_text(port(), R"({"jsonrpc":"2.0","method":"server.info"})");
  EXPECT_EQ(r.status, 204u);
  EXPECT_TRUE(r.body.empty());
  r = rpc_post_text(port(), R"([{"jsonrpc":"2.0","method":"server.info"},{"jsonrpc":"2.0","method":"nope"}])");
  EXPECT_EQ(r.status, 204u);
  EXPECT_TRUE(r.body.empty());
}

TEST_F(Server, EveryErrorFromMalformedInputOverHttp) {
  struct Case {
    std::string body;
    int code;
    std::string name;
  };
  const std::vector<Case> cases = {
      {R"({"jsonrpc":"2.0","method":"server.info","id":1)", -32700, "parseError"},
      {"\xff\xfe{}", -32700, "parseError"},
      {R"({"jsonrpc":"2.0","method":5,"id":1})", -32600, "invalidRequest"},
      {"[]", -32600, "invalidRequest"},
      {R"({"jsonrpc":"2.0","method":"no.such","id":1})", -32601, "methodNotFound"},
      {R"({"jsonrpc":"2.0","method":"test.delay","params":{"ms":"soon"},"id":1})", -32602, "invalidParams"},
      {R"({"jsonrpc":"2.0","method":"test.delay","params":{"ms":-1},"id":1})", -32602, "invalidParams"},
      {R"({"jsonrpc":"2.0","method":"events.subscribe","id":1})", -32004, "websocketRequired"},
      {R"({"jsonrpc":"2.0","method":"stream.subscribe","params":{"device":"x","kind":"raw"},"id":1})", -32004,
       "websocketRequired"},
      {R"({"jsonrpc":"2.0","method":"x","id":1,"params":)" + nested(40) + "}", -32600, "nestingTooDeep"},
      {R"([{"jsonrpc":"2.0","method":"server.info","id":1},)", -32700, "parseError"},
  };
  for (const auto& c : cases) {
    const HttpReply r = rpc_post_text(port(), c.body);
    ASSERT_EQ(r.status, 200u) << c.body;
    const json e = r.json_body()["error"];
    EXPECT_EQ(e["code"], c.code) << c.body;
    EXPECT_EQ(e["data"]["code"], c.name) << c.body;
    EXPECT_TRUE(e["message"].is_string());
  }
  const json bad_param = rpc_post_text(port(), R"({"jsonrpc":"2.0","method":"test.delay","params":{"ms":"soon"},"id":1})").json_body();
  EXPECT_EQ(bad_param["error"]["data"]["field"], "params.ms");
  EXPECT_EQ(bad_param["error"]["message"], "params.ms: expected an integer, got a string");

  std::string batch = "[";
  for (int i = 0; i < 33; ++i) batch += std::string(i ? "," : "") + R"({"jsonrpc":"2.0","method":"server.info","id":1})";
  batch += "]";
  EXPECT_EQ(rpc_post_text(port(), batch).json_body()["error"]["data"]["code"], "batchTooLarge");
}

TEST_F(Server, TransportRefusalsOverHttp) {
  // Oversize body: 413 with a JSON-RPC error, and the daemon keeps going.
  const std::string big = R"({"jsonrpc":"2.0","method":"x","id":1,"params":{"p":")" + std::string(70000, 'a') + "\"}}";
  HttpReply r = rpc_post_text(port(), big);
  EXPECT_EQ(r.status, 413u);
  EXPECT_EQ(r.json_body()["error"]["data"]["code"], "messageTooLarge");

  r = http_request(port(), http::verb::post, "/rpc", R"({"jsonrpc":"2.0","method":"server.info","id":1})",
                   {{"Content-Type", "text/plain"}});
  EXPECT_EQ(r.status, 415u);
  EXPECT_EQ(r.json_body()["error"]["code"], -32600);

  r = http_request(port(), http::verb::get, "/rpc");
  EXPECT_EQ(r.status, 405u);
  EXPECT_EQ(r.header("allow"), "POST");

  r = http_request(port(), http::verb::get, "/ws");
  EXPECT_EQ(r.status, 426u);

  // Malformed HTTP itself.
  const std::string garbage = raw_exchange(port(), "GARBAGE\r\n\r\n");
  EXPECT_EQ(garbage.rfind("HTTP/1.1 400", 0), 0u) << garbage;
  const std::string huge_header = raw_exchange(port(), "GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Big: " +
                                                           std::string(20000, 'h') + "\r\n\r\n");
  EXPECT_EQ(huge_header.rfind("HTTP/1.1 431", 0), 0u) << huge_header.substr(0, 100);
}

TEST_F(Server, HostAllowList) {
  for (const char* target : {"/rpc", "/", "/healthz", "/openrpc.json"}) {
    const HttpReply r = http_request(port(), target == std::string("/rpc") ? http::verb::post : http::verb::get, target,
                                     R"({"jsonrpc":"2.0","method":"server.info","id":1})",
                                     {{"Host", "evil.example:" + std::to_string(port())}, {"Content-Type", "application/json"}});
    EXPECT_EQ(r.status, 403u) << target;
    EXPECT_EQ(r.body.find("result"), std::string::npos);
  }
  for (const std::string& host : {"localhost:" + std::to_string(port()), "127.0.0.1:" + std::to_string(port())}) {
    EXPECT_EQ(http_request(port(), http::verb::get, "/healthz", {}, {{"Host", host}}).status, 200u) << host;
  }
  WsClient c;
  const auto h = c.connect(port(), WsOptions().with_host("rebound.example:" + std::to_string(port())));
  EXPECT_TRUE(h.ec);
  EXPECT_EQ(h.status, 403u);
  EXPECT_GE(metric("shimmercal_requests_refused_total{reason=\"host\"}"), 5);
}

TEST_F(Server, OriginAllowList) {
  HttpReply r = rpc_post(port(), rpc(1, "server.info"), {{"Origin", "http://evil.example"}});
  EXPECT_EQ(r.status, 403u);
  EXPECT_EQ(r.json_body()["error"]["data"]["code"], "unauthorized");
  r = rpc_post(port(), rpc(1, "server.info"), {{"Origin", "null"}});
  EXPECT_EQ(r.status, 403u);
  r = rpc_post(port(), rpc(1, "server.info"), {{"Origin", origin()}});
  EXPECT_EQ(r.status, 200u);

  WsClient bad;
  auto h = bad.connect(port(), WsOptions().with_origin("http://evil.example"));
  EXPECT_TRUE(h.ec);
  EXPECT_EQ(h.status, 403u);
  WsClient good;
  h = good.connect(port(), WsOptions().with_origin(origin()));
  ASSERT_FALSE(h.ec);
  EXPECT_EQ(good.call(rpc(1, "server.info"))["result"]["name"], "shimmercald");
}

TEST_F(Server, StaticFilesFromTheAllowListOnly) {
  HttpReply r = http_request(port(), http::verb::get, "/");
  ASSERT_EQ(r.status, 200u);
  EXPECT_EQ(r.header("content-type"), "text/html; charset=utf-8");
  EXPECT_NE(r.body.find("js/main.js"), std::string::npos);
  EXPECT_NE(r.header("content-security-policy").find("default-src 'self'"), std::string::npos);
  const std::string etag = r.header("etag");
  ASSERT_FALSE(etag.empty());
  EXPECT_EQ(http_request(port(), http::verb::get, "/", {}, {{"If-None-Match", etag}}).status, 304u);

  const HttpReply head = http_request(port(), http::verb::head, "/index.html");
  EXPECT_EQ(head.status, 200u);
  EXPECT_EQ(head.header("content-length"), std::to_string(r.body.size()));
  EXPECT_TRUE(head.body.empty());

  r = http_request(port(), http::verb::get, "/js/rpc.js?v=1");
  EXPECT_EQ(r.status, 200u);
  EXPECT_EQ(r.header("content-type"), "text/javascript; charset=utf-8");
  EXPECT_NE(r.body.find("server.info"), std::string::npos);

  for (const char* target : {"/../CMakeLists.txt", "/%2e%2e/CMakeLists.txt", "/..%2fCMakeLists.txt", "//etc/passwd",
                             "/index.html/../../CMakeLists.txt", "/web/index.html", "/nope.html", "/..", "/%00"}) {
    r = http_request(port(), http::verb::get, target);
    EXPECT_EQ(r.status, 404u) << target;
    EXPECT_EQ(r.body, "not found\n") << target;  // the target is never echoed
    EXPECT_EQ(r.body.find("cmake"), std::string::npos);
  }
  EXPECT_EQ(http_request(port(), http::verb::post, "/", "x", {{"Content-Type", "text/plain"}}).status, 405u);
}

TEST_F(Server, OpenRpcDocumentIsTheMethodTable) {
  const HttpReply r = http_request(port(), http::verb::get, "/openrpc.json");
  ASSERT_EQ(r.status, 200u);
  EXPECT_EQ(r.header("content-type"), "application/json");
  const json served = r.json_body();
  const json printed = json::parse(run_capture({"--print-openrpc", "--test-source"}));
  EXPECT_EQ(served, printed);
  std::set<std::string> names;
  for (const auto& m : served["methods"]) names.insert(m["name"]);
  for (const char* m : {"server.info", "auth.login", "events.subscribe", "events.unsubscribe", "stream.subscribe",
                        "stream.unsubscribe", "test.emitEvents", "test.emitData", "test.delay"}) {
    EXPECT_EQ(names.count(m), 1u) << m;
  }
}

TEST_F(Server, CommittedDocsAreCurrent) {
  EXPECT_EQ(read_text(source_dir() / "docs" / "api.md"), run_capture({"--print-api-doc"}))
      << "docs/api.md is stale: cmake --build build --target api-doc";
  EXPECT_EQ(read_text(source_dir() / "docs" / "configuration.md"), run_capture({"--print-config-doc"}))
      << "docs/configuration.md is stale: cmake --build build --target config-doc";
  // The documents of a production configuration carry no test methods.
  EXPECT_EQ(run_capture({"--print-openrpc"}).find("test.delay"), std::string::npos);
}

TEST_F(Server, MetricsInPrometheusFormat) {
  rpc_post(port(), rpc(1, "server.info"));
  rpc_post(port(), rpc(1, "no.such.method"));
  const HttpReply r = http_request(port(), http::verb::get, "/metrics");
  ASSERT_EQ(r.status, 200u);
  EXPECT_EQ(r.header("content-type"), "text/plain; version=0.0.4; charset=utf-8");
  std::istringstream lines(r.body);
  std::string line;
  int samples = 0;
  while (std::getline(lines, line)) {
    if (line.rfind("# HELP ", 0) == 0 || line.rfind("# TYPE ", 0) == 0) continue;
    EXPECT_TRUE(is_prometheus_sample(line)) << line;
    ++samples;
  }
  EXPECT_GT(samples, 10);
  EXPECT_GE(metric("shimmercal_rpc_calls_total{method=\"server.info\"}"), 1);
  EXPECT_GE(metric("shimmercal_rpc_calls_total{method=\"unknown\"}"), 1);  // no label per unknown name
  EXPECT_GE(metric("shimmercal_rpc_errors_total{code=\"methodNotFound\"}"), 1);
  EXPECT_GT(metric("shimmercal_uptime_seconds"), 0);
}

TEST_F(Server, WebSocketRpcAndErrors) {
  auto c = ws();
  const json info = c->call(rpc(1, "server.info"));
  EXPECT_GE(info["result"]["clients"]["websocket"].get<int>(), 1);

  // Malformed messages get errors and the connection stays open.
  ASSERT_TRUE(c->send_text("{not json"));
  WsClient::Frame f = c->read();
  ASSERT_EQ(f.kind, WsClient::Frame::Message);
  EXPECT_EQ(json::parse(f.text)["error"]["code"], -32700);
  EXPECT_EQ(c->call(rpc(2, "no.such"))["error"]["code"], -32601);
  EXPECT_EQ(c->call(rpc(3, "test.delay", {{"ms", true}}))["error"]["data"]["field"], "params.ms");
  ASSERT_TRUE(c->send_text(R"({"jsonrpc":"2.0","method":"x","id":4,"params":)" + nested(40) + "}"));
  f = c->read();
  EXPECT_EQ(json::parse(f.text)["error"]["data"]["code"], "nestingTooDeep");

  // A notification gets nothing: the next frame is the reply to the following request.
  ASSERT_TRUE(c->send_text(R"({"jsonrpc":"2.0","method":"server.info"})"));
  ASSERT_TRUE(c->send(rpc(5, "server.info")));
  f = c->read();
  EXPECT_EQ(json::parse(f.text)["id"], 5);

  // A batch comes back as one array.
  ASSERT_TRUE(c->send_text(R"([{"jsonrpc":"2.0","method":"server.info","id":"a"},{"jsonrpc":"2.0","method":"nope","id":"b"}])"));
  f = c->read();
  const json batch = json::parse(f.text);
  ASSERT_TRUE(batch.is_array());
  EXPECT_EQ(batch.size(), 2u);
}

TEST_F(Server, OversizeWebSocketMessageClosesTheConnection) {
  const double refused_before = metric("shimmercal_requests_refused_total{reason=\"size\"}");
  auto c = ws();
  // Beast sends close 1009 as soon as the frame header announces too much, then drops the
  // connection; whether the client still reads that frame or a reset depends on timing.
  c->send_text(R"({"jsonrpc":"2.0","method":"x","id":1,"params":{"p":")" + std::string(70000, 'a') + "\"}}");
  const WsClient::Frame f = c->read();
  EXPECT_NE(f.kind, WsClient::Frame::Message);
  EXPECT_NE(f.kind, WsClient::Frame::Timeout);
  if (f.kind == WsClient::Frame::Closed) {
    EXPECT_EQ(f.close_code, 1009u);
  }
  EXPECT_EQ(metric("shimmercal_requests_refused_total{reason=\"size\"}"), refused_before + 1);
  auto again = ws();
  EXPECT_TRUE(again->call(rpc(1, "server.info")).contains("result"));
}

TEST_F(Server, AsynchronousHandlersDoNotBlockOtherCalls) {
  auto c = ws();
  ASSERT_TRUE(c->send(rpc(1, "test.delay", {{"ms", 400}})));
  const auto t0 = std::chrono::steady_clock::now();
  const json quick = c->call(rpc(2, "server.info"));
  EXPECT_TRUE(quick.contains("result"));
  EXPECT_TRUE(c->others.empty()) << "server.info waited for the delayed call";
  const json slow = c->wait_response(1);
  EXPECT_EQ(slow["result"]["delayed_ms"], 400);
  EXPECT_GE(std::chrono::steady_clock::now() - t0, 350ms);

  const auto t1 = std::chrono::steady_clock::now();
  const HttpReply r = rpc_post(port(), rpc(3, "test.delay", {{"ms", 300}}));
  EXPECT_EQ(r.json_body()["result"]["delayed_ms"], 300);
  EXPECT_GE(std::chrono::steady_clock::now() - t1, 280ms);
}

TEST_F(Server, NotificationsOnlyAfterTheSubscribeReply) {
  // Events stream continuously from another connection while this one subscribes: the
  // first frame after the subscribe request must be its reply, and every event after it
  // carries the id, with no gap in the sequence.
  // About 1000 events and 500 batches a second: a steady flow a reader keeps up with.
  auto source = ws();
  ASSERT_TRUE(source->send(rpc(1, "test.emitEvents", {{"count", 3000}, {"interval_ms", 1}})));
  ASSERT_TRUE(source->send(rpc(2, "test.emitData", {{"count", 1500}, {"interval_ms", 2}})));
  std::this_thread::sleep_for(20ms);

  for (int round = 0; round < 5; ++round) {
    auto c = ws();
    ASSERT_TRUE(c->send(rpc(10, "events.subscribe")));
    ASSERT_TRUE(c->send(rpc(11, "stream.subscribe", {{"device", "test"}, {"kind", "raw"}})));
    WsClient::Frame f = c->read();
    ASSERT_EQ(f.kind, WsClient::Frame::Message);
    const json first = json::parse(f.text);
    ASSERT_EQ(first["id"], 10) << f.text;
    const std::string events_id = first["result"]["subscription"];
    std::string stream_id;
    int last_event = -1, events = 0, data = 0;
    while (events < 200 || data < 20) {
      f = c->read();
      ASSERT_EQ(f.kind, WsClient::Frame::Message) << "events " << events << " data " << data;
      const json j = json::parse(f.text);
      if (j.contains("id")) {
        ASSERT_EQ(j["id"], 11);
        ASSERT_TRUE(stream_id.empty());
        stream_id = j["result"]["subscription"];
        EXPECT_EQ(j["result"]["rate_hz"], 100.0);
        continue;
      }
      if (j["method"] == "event") {
        ASSERT_EQ(j["params"]["subscription"], events_id);
        const int seq = j["params"]["result"]["seq"];
        if (last_event >= 0) {
          ASSERT_EQ(seq, last_event + 1);  // no event lost
        }
        last_event = seq;
        ++events;
      } else {
        ASSERT_EQ(j["method"], "stream.data");
        ASSERT_FALSE(stream_id.empty()) << "stream.data before the stream.subscribe reply";
        ASSERT_EQ(j["params"]["subscription"], stream_id);
        ++data;
      }
    }
  }
  // Let the emitters finish, so the flow does not spill into later tests.
  EXPECT_EQ(source->wait_response(1, 30s)["result"]["emitted"], 3000);
  EXPECT_EQ(source->wait_response(2, 30s)["result"]["emitted"], 1500);
}

TEST_F(Server, MessagesQueuedTogetherLeaveInOneWriteIntactAndInOrder) {
  // A burst queues many messages behind the one being written; they go out gathered into
  // few socket writes (gathering_socket.hpp), and the client must still read every frame
  // whole and in order.
  auto c = ws();
  const std::string id = c->call(rpc(1, "events.subscribe", {{"device", "test"}}))["result"]["subscription"];
  const double gathered_before = metric("shimmercal_ws_gathered_writes_total");
  ASSERT_TRUE(c->send(rpc(2, "test.emitEvents", {{"count", 200}})));
  int next_seq = 1;
  bool replied = false;
  while (next_seq <= 200 || !replied) {
    const WsClient::Frame f = c->read(10s);
    ASSERT_EQ(f.kind, WsClient::Frame::Message) << "after event " << next_seq - 1;
    const json j = json::parse(f.text);
    if (j.contains("id")) {
      EXPECT_EQ(j["result"]["emitted"], 200);
      replied = true;
      continue;
    }
    ASSERT_EQ(j["params"]["subscription"], id);
    ASSERT_EQ(j["params"]["result"]["seq"], next_seq) << "an event was lost or reordered";
    ++next_seq;
  }
  EXPECT_GT(metric("shimmercal_ws_gathered_writes_total"), gathered_before) << "every message had a write of its own";
}

TEST_F(Server, UnsubscribeStopsDeliveryAndIdsAreScopedToTheConnection) {
  auto c = ws();
  const std::string id = c->call(rpc(1, "events.subscribe", {{"device", "test"}}))["result"]["subscription"];
  EXPECT_EQ(c->call(rpc(2, "test.emitEvents", {{"count", 5}}))["result"]["emitted"], 5);
  // The emit reply can overtake the last events (they travel separately); wait for them.
  while (c->notifications.size() < 5) {
    const WsClient::Frame f = c->read();
    ASSERT_EQ(f.kind, WsClient::Frame::Message);
    c->notifications.push_back(json::parse(f.text));
  }
  for (const auto& n : c->notifications) {
    EXPECT_EQ(n["params"]["subscription"], id);
    EXPECT_EQ(n["params"]["result"]["device"], "test");
    EXPECT_EQ(n["params"]["result"]["type"], "testEvent");
  }
  auto other = ws();
  EXPECT_EQ(other->call(rpc(1, "events.unsubscribe", {{"subscription", id}}))["error"]["data"]["code"],
            "subscriptionNotFound");
  EXPECT_EQ(c->call(rpc(3, "stream.unsubscribe", {{"subscription", id}}))["error"]["code"], -32005);
  EXPECT_EQ(c->call(rpc(4, "events.unsubscribe", {{"subscription", id}}))["result"]["unsubscribed"], true);
  c->notifications.clear();
  EXPECT_EQ(c->call(rpc(5, "test.emitEvents", {{"count", 5}}))["result"]["emitted"], 5);
  EXPECT_TRUE(c->call(rpc(6, "test.delay", {{"ms", 50}})).contains("result"));
  EXPECT_TRUE(c->notifications.empty());
}

TEST_F(Server, StreamSubscribeErrors) {
  auto c = ws();
  EXPECT_EQ(c->call(rpc(1, "stream.subscribe", {{"device", "ghost"}, {"kind", "raw"}}))["error"]["data"]["code"],
            "deviceNotFound");
  EXPECT_EQ(c->call(rpc(2, "stream.subscribe", {{"device", "test"}, {"kind", "calibrated"}}))["error"]["data"]["code"],
            "streamNotAvailable");
  EXPECT_EQ(c->call(rpc(3, "stream.subscribe", {{"device", "test"}, {"kind", "raw"}, {"rate_hz", 50}}))["error"]["code"],
            -32019);
}

TEST_F(Server, SlowReaderGetsLiveDataCoalescedButEveryEvent) {
  // A reader with a tiny receive window stops reading while a flood of large live batches
  // and a few events arrive. Afterwards it must find every event, in order, and the live
  // data thinned out with the newest batch last.
  auto slow = ws(WsOptions().with_receive_buffer(4096));
  const std::string events_id = slow->call(rpc(1, "events.subscribe"))["result"]["subscription"];
  const std::string data_id = slow->call(rpc(2, "stream.subscribe", {{"device", "test"}, {"kind", "raw"}}))["result"]["subscription"];
  const double coalesced_before = metric("shimmercal_ws_live_coalesced_total");

  auto source = ws();
  ASSERT_TRUE(source->send(rpc(1, "test.emitData", {{"count", 1500}, {"samples_per_batch", 1000}})));
  ASSERT_TRUE(source->send(rpc(2, "test.emitEvents", {{"count", 40}, {"interval_ms", 5}})));
  ASSERT_EQ(source->wait_response(1, 20s)["result"]["emitted"], 1500);
  ASSERT_EQ(source->wait_response(2, 60s)["result"]["emitted"], 40);
  std::this_thread::sleep_for(300ms);

  std::vector<int> event_seqs, data_seqs;
  while (data_seqs.empty() || data_seqs.back() != 1500 || event_seqs.size() < 40) {
    const WsClient::Frame f = slow->read(10s);
    ASSERT_EQ(f.kind, WsClient::Frame::Message) << "events " << event_seqs.size() << " data " << data_seqs.size();
    const json j = json::parse(f.text);
    const std::string sub = j["params"]["subscription"];
    if (j["method"] == "event") {
      ASSERT_EQ(sub, events_id);
      event_seqs.push_back(j["params"]["result"]["seq"]);
    } else {
      ASSERT_EQ(sub, data_id);
      data_seqs.push_back(j["params"]["result"]["seq"]);
      ASSERT_EQ(j["params"]["result"]["samples"].size(), 1000u);
    }
  }
  for (int i = 0; i < 40; ++i) EXPECT_EQ(event_seqs[i], i + 1);
  for (std::size_t i = 1; i < data_seqs.size(); ++i) EXPECT_GT(data_seqs[i], data_seqs[i - 1]);
  EXPECT_LT(data_seqs.size(), 1500u) << "nothing was coalesced; the test did not build back-pressure";
  EXPECT_GT(metric("shimmercal_ws_live_coalesced_total"), coalesced_before);
  std::cout << "[ info     ] slow reader got " << data_seqs.size() << " of 1500 live batches and all 40 events\n";
}

TEST_F(Server, ClientThatCannotKeepUpWithEventsIsClosedWith1008) {
  auto slow = ws(WsOptions().with_receive_buffer(4096));
  slow->call(rpc(1, "events.subscribe"));
  const double closes_before = metric("shimmercal_ws_slow_client_closes_total");
  auto source = ws();
  // 64 responses/events may wait (--send-queue-messages 64); far more arrive.
  ASSERT_EQ(source->call(rpc(1, "test.emitEvents", {{"count", 3000}, {"payload_bytes", 2000}}), 30s)["result"]["emitted"],
            3000);
  int events = 0;
  WsClient::Frame f;
  while ((f = slow->read(10s)).kind == WsClient::Frame::Message) ++events;
  EXPECT_EQ(f.kind, WsClient::Frame::Closed) << f.ec.message();
  EXPECT_EQ(f.close_code, 1008u);
  EXPECT_EQ(f.close_reason, "client is too slow");
  EXPECT_LT(events, 3000);
  EXPECT_EQ(metric("shimmercal_ws_slow_client_closes_total"), closes_before + 1);
}

TEST_F(Server, RateLimitPerConnection) {
  auto c = ws();
  std::string batch = "[";
  for (int i = 0; i < 30; ++i) batch += std::string(i ? "," : "") + rpc(i, "server.info").dump();
  batch += "]";
  for (int k = 0; k < 6; ++k) ASSERT_TRUE(c->send_text(batch));  // 180 calls at once; the burst is 100
  int ok = 0, limited = 0;
  for (int k = 0; k < 6; ++k) {
    const WsClient::Frame f = c->read();
    ASSERT_EQ(f.kind, WsClient::Frame::Message);
    for (const auto& r : json::parse(f.text)) {
      if (r.contains("result")) ++ok;
      else if (r["error"]["data"]["code"] == "rateLimited") {
        ++limited;
        EXPECT_EQ(r["error"]["code"], -32002);
        EXPECT_FALSE(r["error"]["data"]["hint"].get<std::string>().empty());
      }
    }
  }
  EXPECT_GE(ok, 100);      // the burst
  EXPECT_GE(limited, 20);  // unless answering took over a second, most of the rest
  EXPECT_EQ(ok + limited, 180);
  // Another connection has its own budget.
  EXPECT_TRUE(ws()->call(rpc(1, "server.info")).contains("result"));
}

// ---- authentication ---------------------------------------------------------------

constexpr const char* kToken = "Zm9vYmFyLWJhei1xdXV4LTEyMzQ1";

class ServerAuth : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    const auto dir = make_temp_dir("token");
    token_file_ = new std::filesystem::path(dir / "token");
    std::ofstream(*token_file_) << kToken << "\n";
    std::filesystem::permissions(*token_file_, std::filesystem::perms::owner_read | std::filesystem::perms::owner_write);
    daemon_ = new DaemonProcess({"--token-file", token_file_->string(), "--auth-timeout-ms", "500"});
    ASSERT_TRUE(daemon_->start()) << daemon_->log();
  }
  static void TearDownTestSuite() {
    delete daemon_;
    std::filesystem::remove_all(token_file_->parent_path());
    delete token_file_;
  }
  static uint16_t port() { return daemon_->port(); }
  static DaemonProcess* daemon_;
  static std::filesystem::path* token_file_;
};
DaemonProcess* ServerAuth::daemon_ = nullptr;
std::filesystem::path* ServerAuth::token_file_ = nullptr;

TEST_F(ServerAuth, HttpBearerToken) {
  HttpReply r = rpc_post(port(), rpc(1, "server.info"));
  EXPECT_EQ(r.status, 401u);
  EXPECT_EQ(r.header("www-authenticate"), "Bearer realm=\"shimmercal\"");
  EXPECT_EQ(r.json_body()["error"]["code"], -32001);
  EXPECT_EQ(r.json_body()["error"]["data"]["code"], "unauthorized");
  r = rpc_post(port(), rpc(1, "server.info"), {{"Authorization", "Bearer wrong-token-wrong-token"}});
  EXPECT_EQ(r.status, 401u);
  EXPECT_EQ(r.json_body()["error"]["message"], "the token is wrong");
  r = rpc_post(port(), rpc(1, "server.info"), {{"Authorization", std::string("Bearer ") + kToken}});
  ASSERT_EQ(r.status, 200u);
  EXPECT_EQ(r.json_body()["result"]["auth"]["token_required"], true);

  EXPECT_EQ(http_request(port(), http::verb::get, "/metrics").status, 401u);
  EXPECT_EQ(http_request(port(), http::verb::get, "/metrics", {}, {{"Authorization", std::string("Bearer ") + kToken}}).status,
            200u);
  // The page and the health check need no token.
  EXPECT_EQ(http_request(port(), http::verb::get, "/healthz").status, 200u);
}

TEST_F(ServerAuth, WebSocketFirstMessageMustAuthenticate) {
  {
    WsClient c;
    ASSERT_FALSE(c.connect(port()).ec);
    const json r = c.call(rpc(1, "server.info"));
    EXPECT_EQ(r["error"]["data"]["code"], "unauthorized");
    const WsClient::Frame f = c.read();
    EXPECT_EQ(f.kind, WsClient::Frame::Closed);
    EXPECT_EQ(f.close_code, 1008u);
  }
  {
    WsClient c;
    ASSERT_FALSE(c.connect(port()).ec);
    EXPECT_EQ(c.call(rpc(1, "auth.login", {{"token", "not-the-token-at-all"}}))["error"]["code"], -32001);
    EXPECT_EQ(c.read().close_code, 1008u);
  }
  WsClient c;
  ASSERT_FALSE(c.connect(port()).ec);
  EXPECT_EQ(c.call(rpc(1, "auth.login", {{"token", kToken}}))["result"]["authenticated"], true);
  EXPECT_EQ(c.call(rpc(2, "server.info"))["result"]["name"], "shimmercald");
  EXPECT_TRUE(c.call(rpc(3, "events.subscribe")).contains("result"));
}

TEST_F(ServerAuth, WebSocketSubprotocolToken) {
  WsClient c;
  auto h = c.connect(port(), WsOptions().with_subprotocols(std::string("shimmercal.v1, bearer.") + kToken));
  ASSERT_FALSE(h.ec) << h.ec.message();
  EXPECT_EQ(h.subprotocol, "shimmercal.v1");
  EXPECT_EQ(c.call(rpc(1, "server.info"))["result"]["name"], "shimmercald");

  WsClient wrong;
  h = wrong.connect(port(), WsOptions().with_subprotocols("shimmercal.v1, bearer.wrong-token-wrong"));
  EXPECT_TRUE(h.ec);
  EXPECT_EQ(h.status, 401u);
  WsClient other;
  h = other.connect(port(), WsOptions().with_subprotocols("chat"));
  EXPECT_TRUE(h.ec);
  EXPECT_EQ(h.status, 400u);
}

TEST_F(ServerAuth, WebSocketAuthTimeout) {
  WsClient c;
  ASSERT_FALSE(c.connect(port()).ec);
  const auto t0 = std::chrono::steady_clock::now();
  const WsClient::Frame f = c.read(5s);
  EXPECT_EQ(f.kind, WsClient::Frame::Closed);
  EXPECT_EQ(f.close_code, 1008u);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s);
}

// ---- process lifecycle ------------------------------------------------------------

TEST(ServerLifecycle, RefusesToListenBeyondLoopbackWithoutAToken) {
  // Checked before anything is bound, so nothing listens on the network even briefly. With a
  // state directory the daemon would generate a token there (access_test.cpp, on loopback).
  DaemonProcess d({"--listen", "0.0.0.0:" + std::to_string(free_loopback_port()), "--state-dir", ""},
                  {{"STATE_DIRECTORY", ""}}, /*listen=*/false);
  d.spawn();
  const auto status = d.wait_exit(10s);
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(*status, 1);
  EXPECT_NE(d.log().find("without a token"), std::string::npos) << d.log();
}

TEST(ServerLifecycle, BadConfigurationExitsWithAMessage) {
  DaemonProcess d({"--max-batch", "zero"});
  d.spawn();
  EXPECT_EQ(d.wait_exit(10s), 2);
  EXPECT_NE(d.log().find("--max-batch: \"zero\" is not an integer"), std::string::npos) << d.log();
}

TEST(ServerLifecycle, StateDirectoryIsCreated) {
  DaemonProcess d({});
  ASSERT_TRUE(d.start()) << d.log();
  EXPECT_TRUE(std::filesystem::is_directory(d.dir() / "state"));
}

TEST(ServerLifecycle, ConnectionLimit) {
  DaemonProcess d({"--max-connections", "2"});
  ASSERT_TRUE(d.start()) << d.log();
  // The readiness probe's connection may take a moment to be released; retry briefly.
  const auto connect_soon = [&]() -> std::unique_ptr<WsClient> {
    for (int attempt = 0; attempt < 40; ++attempt) {
      auto c = std::make_unique<WsClient>();
      if (!c->connect(d.port()).ec) return c;
      std::this_thread::sleep_for(50ms);
    }
    return nullptr;
  };
  auto a = connect_soon();
  auto b = connect_soon();
  ASSERT_TRUE(a && b);
  const std::string refused = raw_exchange(d.port(), "GET /healthz HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  EXPECT_EQ(refused.rfind("HTTP/1.1 503", 0), 0u) << refused;
  EXPECT_NE(refused.find("too many connections"), std::string::npos);
  a->close();
  unsigned status = 0;
  for (int attempt = 0; attempt < 40 && status != 200; ++attempt) {
    std::this_thread::sleep_for(50ms);
    status = http_request(d.port(), http::verb::get, "/healthz").status;
  }
  EXPECT_EQ(status, 200u);
}

TEST(ServerLifecycle, SigtermFinishesInFlightWorkThenClosesAndExitsZero) {
  DaemonProcess d({"--test-source"});
  ASSERT_TRUE(d.start()) << d.log();
  WsClient c;
  ASSERT_FALSE(c.connect(d.port()).ec);
  ASSERT_TRUE(c.send(rpc(1, "test.delay", {{"ms", 800}})));
  std::this_thread::sleep_for(100ms);
  const auto t0 = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  const json reply = c.wait_response(1, 5s);
  EXPECT_EQ(reply["result"]["delayed_ms"], 800) << d.log();
  const WsClient::Frame f = c.read(5s);
  EXPECT_EQ(f.kind, WsClient::Frame::Closed);
  EXPECT_EQ(f.close_code, 1001u);
  const auto status = d.wait_exit(5s);
  ASSERT_TRUE(status.has_value()) << d.log();
  EXPECT_EQ(*status, 0);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 3s);
  EXPECT_NE(d.log().find("all connections closed"), std::string::npos) << d.log();
}

// rateLimited over HTTP: a request whose every call was refused is 429 with Retry-After (the
// wait until the connection's next token) and the JSON-RPC error body; a request with some
// calls answered stays 200.
TEST(ServerLifecycle, RateLimitedRequestIs429WithRetryAfter) {
  DaemonProcess d({"--test-source", "--rate-limit-per-s", "0.5", "--rate-limit-burst", "2"});
  ASSERT_TRUE(d.start()) << d.log();
  const std::string batch = json::array({rpc(1, "server.info"), rpc(2, "server.info"), rpc(3, "server.info")}).dump();
  const std::string single = rpc(4, "server.info").dump();
  auto post = [](const std::string& body, bool close) {
    return "POST /rpc HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n" +
           std::string(close ? "Connection: close\r\n" : "") + "Content-Length: " + std::to_string(body.size()) +
           "\r\n\r\n" + body;
  };
  const std::string out = raw_exchange(d.port(), post(batch, false) + post(single, true));
  EXPECT_EQ(out.rfind("HTTP/1.1 200", 0), 0u) << out;
  const auto second = out.find("HTTP/1.1 ", 1);
  ASSERT_NE(second, std::string::npos) << out;
  const std::string refused = out.substr(second);
  EXPECT_EQ(refused.rfind("HTTP/1.1 429", 0), 0u) << refused;
  EXPECT_NE(refused.find("Retry-After: 2\r\n"), std::string::npos) << refused;
  EXPECT_NE(refused.find(R"("code":"rateLimited")"), std::string::npos) << refused;
  EXPECT_NE(refused.find("retry after 2 s"), std::string::npos) << refused;
}

// While draining, new connections are answered 503 with Retry-After and the shuttingDown
// error, instead of being refused by a closed port.
TEST(ServerLifecycle, DrainingAnswers503WithRetryAfter) {
  DaemonProcess d({"--test-source"});
  ASSERT_TRUE(d.start()) << d.log();
  WsClient c;
  ASSERT_FALSE(c.connect(d.port()).ec);
  ASSERT_TRUE(c.send(rpc(1, "test.delay", {{"ms", 1500}})));
  std::this_thread::sleep_for(100ms);
  d.signal(SIGTERM);
  std::this_thread::sleep_for(200ms);
  for (const HttpReply& r : {http_request(d.port(), http::verb::get, "/healthz"), rpc_post(d.port(), rpc(2, "server.info"))}) {
    EXPECT_EQ(r.status, 503u) << r.ec.message() << " " << r.body;
    EXPECT_EQ(r.header("retry-after"), "5");
    EXPECT_EQ(r.json_body()["error"]["data"]["code"], "shuttingDown") << r.body;
  }
  EXPECT_EQ(c.wait_response(1, 5s)["result"]["delayed_ms"], 1500);
  EXPECT_EQ(c.read(5s).kind, WsClient::Frame::Closed);  // the close handshake ends the drain
  const auto status = d.wait_exit(5s);
  ASSERT_TRUE(status.has_value()) << d.log();
  EXPECT_EQ(*status, 0);
}

TEST(ServerLifecycle, SecondSigtermExitsImmediately) {
  DaemonProcess d({"--test-source"});
  ASSERT_TRUE(d.start()) << d.log();
  WsClient c;
  ASSERT_FALSE(c.connect(d.port()).ec);
  ASSERT_TRUE(c.send(rpc(1, "test.delay", {{"ms", 20000}})));
  std::this_thread::sleep_for(100ms);
  d.signal(SIGTERM);
  std::this_thread::sleep_for(200ms);
  ASSERT_FALSE(d.wait_exit(0ms)) << "the first SIGTERM must wait for the in-flight call";
  const auto t0 = std::chrono::steady_clock::now();
  d.signal(SIGTERM);
  const auto status = d.wait_exit(2s);
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(*status, 128 + SIGTERM);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 1s);
}

TEST(ServerLifecycle, DrainTimeoutCutsConnections) {
  DaemonProcess d({"--test-source", "--drain-timeout-ms", "300"});
  ASSERT_TRUE(d.start()) << d.log();
  WsClient c;
  ASSERT_FALSE(c.connect(d.port()).ec);
  ASSERT_TRUE(c.send(rpc(1, "test.delay", {{"ms", 20000}})));
  std::this_thread::sleep_for(100ms);
  d.signal(SIGTERM);
  const auto status = d.wait_exit(5s);
  ASSERT_TRUE(status.has_value());
  EXPECT_EQ(*status, 0);
  EXPECT_NE(d.log().find("still open after 300 ms"), std::string::npos) << d.log();
}

TEST(ServerLifecycle, SystemdNotifyReadyStatusWatchdogStopping) {
  const auto dir = make_temp_dir("notify");
  const std::string path = (dir / "notify.sock").string();
  const int fd = ::socket(AF_UNIX, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_un addr{};
  addr.sun_family = AF_UNIX;
  std::strncpy(addr.sun_path, path.c_str(), sizeof addr.sun_path - 1);
  ASSERT_EQ(::bind(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr), 0);
  timeval tv{0, 200000};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);

  DaemonProcess d({}, {{"NOTIFY_SOCKET", path}, {"WATCHDOG_USEC", "200000"}});
  ASSERT_TRUE(d.start()) << d.log();
  std::vector<std::string> messages;
  const auto collect = [&](std::chrono::milliseconds span) {
    const auto end = std::chrono::steady_clock::now() + span;
    char buf[512];
    while (std::chrono::steady_clock::now() < end) {
      const ssize_t n = ::recv(fd, buf, sizeof buf, 0);
      if (n > 0) messages.emplace_back(buf, std::size_t(n));
    }
  };
  collect(700ms);
  ASSERT_FALSE(messages.empty()) << d.log();
  EXPECT_EQ(messages[0], "READY=1\nSTATUS=listening on 127.0.0.1:" + std::to_string(d.port()));
  const auto pings = std::count(messages.begin(), messages.end(), std::string("WATCHDOG=1"));
  EXPECT_GE(pings, 2) << "a 200 ms watchdog is pinged every 100 ms";
  messages.clear();
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait_exit(5s), 0);
  collect(300ms);
  EXPECT_NE(std::find(messages.begin(), messages.end(), std::string("STOPPING=1\nSTATUS=draining connections")),
            messages.end());
  ::close(fd);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace shimmercal::testing
