// The dispatcher beyond the envelope: handlers that reply later (alone and in batches),
// dropped and doubled replies, exceptions, access rules, rate limiting, after-reply hooks.
#include <gtest/gtest.h>

#include <thread>

#include "api_test_support.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;
using testing::MemoryClient;
using testing::run;
using testing::run_json;

class DispatcherTest : public ::testing::Test {
 protected:
  DispatcherTest() {
    add("later", [this](const json&, const std::shared_ptr<ClientSession>&, Responder r) { pending.push_back(r); });
    add("drop", [](const json&, const std::shared_ptr<ClientSession>&, Responder) {});
    add("twice", [](const json&, const std::shared_ptr<ClientSession>&, Responder r) {
      r.result(1);
      r.result(2);
      r.error(make_error("deviceBusy", "no"));
    });
    add("throws", [](const json&, const std::shared_ptr<ClientSession>&, Responder) -> void {
      throw std::runtime_error("secret internals");
    });
    add("fails", [](const json&, const std::shared_ptr<ClientSession>&, Responder r) {
      r.error(make_error("deviceNotFound", "no device \"x\"", "devices.list shows the devices"));
    });
    add("hooked", [this](const json&, const std::shared_ptr<ClientSession>&, Responder r) {
      r.after_reply([this] { ++hooks_run; });
      r.result("ok");
    });
    MethodSpec open{.name = "open",
                    .summary = "",
                    .description = {},
                    .params = Schema::object({}),
                    .result = Schema::any(),
                    .errors = {},
                    .requires_auth = false,
                    .needs_notifications = false,
                    .handler = [](const json&, const std::shared_ptr<ClientSession>&, Responder r) { r.result(true); }};
    table.add(open);
    MethodSpec push{.name = "push",
                    .summary = "",
                    .description = {},
                    .params = Schema::object({}),
                    .result = Schema::any(),
                    .errors = {},
                    .requires_auth = true,
                    .needs_notifications = true,
                    .handler = [](const json&, const std::shared_ptr<ClientSession>&, Responder r) { r.result(true); }};
    table.add(push);
  }
  void add(const std::string& name, Handler h) {
    table.add(MethodSpec{.name = name,
                         .summary = "",
                         .description = {},
                         .params = Schema::object({}),
                         .result = Schema::any(),
                         .errors = {},
                         .requires_auth = true,
                         .needs_notifications = false,
                         .handler = std::move(h)});
  }
  static std::string req(const std::string& method, int id) {
    return R"({"jsonrpc":"2.0","method":")" + method + R"(","id":)" + std::to_string(id) + "}";
  }

  MethodTable table;
  std::vector<std::string> internal_errors;
  std::vector<std::string> error_names;
  Dispatcher dispatcher{table, Limits{},
                        DispatchObserver{
                            .on_call = {},
                            .on_error = [this](std::string_view, const RpcError& e) { error_names.push_back(e.name); },
                            .on_internal_error =
                                [this](std::string_view m, std::string_view what) {
                                  internal_errors.push_back(std::string(m) + ": " + std::string(what));
                                },
                        }};
  std::shared_ptr<MemoryClient> client = std::make_shared<MemoryClient>();
  std::vector<Responder> pending;
  int hooks_run = 0;
};

TEST_F(DispatcherTest, HandlerRepliesLaterFromAnotherThread) {
  std::optional<Reply> reply;
  dispatcher.handle(req("later", 1), client, [&](Reply r) { reply = std::move(r); });
  EXPECT_FALSE(reply.has_value());
  ASSERT_EQ(pending.size(), 1u);
  std::thread([r = pending[0]] { r.result("done"); }).join();
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(json::parse(reply->text), json::parse(R"({"jsonrpc":"2.0","id":1,"result":"done"})"));
}

TEST_F(DispatcherTest, BatchWaitsForEveryReplyAndKeepsOrder) {
  std::optional<Reply> reply;
  dispatcher.handle("[" + req("later", 1) + "," + req("fails", 2) + "," + req("later", 3) + "]", client,
                    [&](Reply r) { reply = std::move(r); });
  ASSERT_EQ(pending.size(), 2u);
  pending[1].result("third");
  EXPECT_FALSE(reply.has_value());
  pending[0].result("first");
  ASSERT_TRUE(reply.has_value());
  const json j = json::parse(reply->text);
  ASSERT_EQ(j.size(), 3u);
  EXPECT_EQ(j[0]["result"], "first");
  EXPECT_EQ(j[1]["error"]["data"]["code"], "deviceNotFound");
  EXPECT_EQ(j[2]["result"], "third");
}

TEST_F(DispatcherTest, DroppedResponderStillAnswers) {
  const json reply = run_json(dispatcher, req("drop", 4), client);
  EXPECT_EQ(reply["id"], 4);
  EXPECT_EQ(reply["error"]["code"], -32603);
  EXPECT_EQ(reply["error"]["data"]["code"], "internalError");
}

TEST_F(DispatcherTest, FirstCompletionWins) {
  EXPECT_EQ(run_json(dispatcher, req("twice", 1), client)["result"], 1);
}

TEST_F(DispatcherTest, ExceptionsBecomeInternalErrorsWithoutLeakingDetails) {
  const json reply = run_json(dispatcher, req("throws", 1), client);
  EXPECT_EQ(reply["error"]["code"], -32603);
  EXPECT_EQ(reply.dump().find("secret"), std::string::npos);
  ASSERT_EQ(internal_errors.size(), 1u);
  EXPECT_EQ(internal_errors[0], "throws: secret internals");
}

TEST_F(DispatcherTest, ApplicationErrorsCarryNameNumberAndHint) {
  const json e = run_json(dispatcher, req("fails", 1), client)["error"];
  EXPECT_EQ(e["code"], -32010);
  EXPECT_EQ(e["message"], "no device \"x\"");
  EXPECT_EQ(e["data"]["code"], "deviceNotFound");
  EXPECT_EQ(e["data"]["hint"], "devices.list shows the devices");
  EXPECT_EQ(error_names, std::vector<std::string>{"deviceNotFound"});
}

TEST_F(DispatcherTest, UnauthenticatedClientsReachOnlyOpenMethods) {
  client->is_authenticated = false;
  const json e = run_json(dispatcher, req("hooked", 1), client)["error"];
  EXPECT_EQ(e["code"], -32001);
  EXPECT_EQ(e["data"]["code"], "unauthorized");
  EXPECT_EQ(hooks_run, 0);
  EXPECT_EQ(run_json(dispatcher, req("open", 2), client)["result"], true);
}

TEST_F(DispatcherTest, PushMethodsNeedANotificationChannel) {
  client->websocket = false;
  const json e = run_json(dispatcher, req("push", 1), client)["error"];
  EXPECT_EQ(e["code"], -32004);
  EXPECT_EQ(e["data"]["code"], "websocketRequired");
  client->websocket = true;
  EXPECT_EQ(run_json(dispatcher, req("push", 2), client)["result"], true);
}

TEST_F(DispatcherTest, RateLimitCountsEveryCallOfABatch) {
  client->budget = 2;
  const json j = run_json(dispatcher, "[" + req("open", 1) + "," + req("nope", 2) + "," + req("open", 3) + "]", client);
  ASSERT_EQ(j.size(), 3u);
  EXPECT_EQ(j[0]["result"], true);
  EXPECT_EQ(j[1]["error"]["code"], -32601);
  EXPECT_EQ(j[2]["error"]["code"], -32002);
  EXPECT_EQ(j[2]["error"]["data"]["code"], "rateLimited");
}

TEST_F(DispatcherTest, AfterReplyHooksTravelWithTheReply) {
  auto reply = run(dispatcher, req("hooked", 1), client);
  ASSERT_TRUE(reply.has_value());
  EXPECT_EQ(hooks_run, 0);  // the transport runs them once the text is queued
  ASSERT_EQ(reply->after_queued.size(), 1u);
  reply->after_queued[0]();
  EXPECT_EQ(hooks_run, 1);

  // In a batch, and for a notification (no text, the hook still runs).
  reply = run(dispatcher, "[" + req("hooked", 1) + "," + req("hooked", 2) + "]", client);
  EXPECT_EQ(reply->after_queued.size(), 2u);
  reply = run(dispatcher, R"({"jsonrpc":"2.0","method":"hooked"})", client);
  EXPECT_TRUE(reply->text.empty());
  EXPECT_EQ(reply->after_queued.size(), 1u);
}

TEST(MethodTableTest, RejectsProgrammingErrors) {
  MethodTable t;
  auto spec = [](std::string name, Schema params) {
    return MethodSpec{.name = std::move(name),
                      .summary = "",
                      .description = {},
                      .params = std::move(params),
                      .result = Schema::any(),
                      .errors = {},
                      .requires_auth = true,
                      .needs_notifications = false,
                      .handler = [](const json&, const std::shared_ptr<ClientSession>&, Responder r) { r.result(1); }};
  };
  t.add(spec("a.b", Schema::object({})));
  EXPECT_THROW(t.add(spec("a.b", Schema::object({}))), std::logic_error);
  EXPECT_THROW(t.add(spec("a.c", Schema::array(Schema::any()))), std::logic_error);
  ASSERT_EQ(t.methods().size(), 1u);
  EXPECT_EQ(t.find("a.b")->name, "a.b");
  EXPECT_EQ(t.find("a.x"), nullptr);
}

}  // namespace
}  // namespace shimmercal::api
