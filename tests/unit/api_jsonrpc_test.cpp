// The JSON-RPC 2.0 envelope: every rule of the specification that implementations get
// wrong (ids of every type, params by name and by position, batches, notifications, the
// error object), plus our size and nesting limits.
#include <gtest/gtest.h>

#include "api/jsonrpc.hpp"
#include "api_test_support.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;
using testing::MemoryClient;
using testing::run;
using testing::run_json;

// A table with the specification's own example methods.
class JsonRpcSpec : public ::testing::Test {
 protected:
  JsonRpcSpec() {
    table.add(MethodSpec{.name = "subtract",
                         .summary = "minuend - subtrahend",
                         .description = {},
                         .params = Schema::object({required_field("minuend", Schema::number()),
                                                   required_field("subtrahend", Schema::number())}),
                         .result = Schema::number(),
                         .errors = {},
                         .requires_auth = true,
                         .needs_notifications = false,
                         .handler = [](const json& p, const std::shared_ptr<ClientSession>&, Responder r) {
                           r.result(p["minuend"].get<double>() - p["subtrahend"].get<double>());
                         }});
    table.add(MethodSpec{.name = "sum",
                         .summary = "a + b + c",
                         .description = {},
                         .params = Schema::object({optional_field("a", Schema::integer(), 0),
                                                   optional_field("b", Schema::integer(), 0),
                                                   optional_field("c", Schema::integer(), 0)}),
                         .result = Schema::integer(),
                         .errors = {},
                         .requires_auth = true,
                         .needs_notifications = false,
                         .handler = [this](const json& p, const std::shared_ptr<ClientSession>&, Responder r) {
                           ++calls;
                           r.result(p["a"].get<int>() + p["b"].get<int>() + p["c"].get<int>());
                         }});
    table.add(MethodSpec{.name = "notify_hello",
                         .summary = "counts",
                         .description = {},
                         .params = Schema::object({optional_field("n", Schema::integer())}),
                         .result = Schema::null(),
                         .errors = {},
                         .requires_auth = true,
                         .needs_notifications = false,
                         .handler = [this](const json&, const std::shared_ptr<ClientSession>&, Responder r) {
                           ++calls;
                           r.result(nullptr);
                         }});
  }
  json call(const std::string& text) { return run_json(dispatcher, text, client); }

  MethodTable table;
  Dispatcher dispatcher{table, Limits{}};
  std::shared_ptr<MemoryClient> client = std::make_shared<MemoryClient>();
  int calls = 0;
};

TEST_F(JsonRpcSpec, PositionalParameters) {
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"subtract","params":[42,23],"id":1})"),
            json::parse(R"({"jsonrpc":"2.0","result":19.0,"id":1})"));
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"subtract","params":[23,42],"id":2})")["result"], -19.0);
}

TEST_F(JsonRpcSpec, NamedParametersInAnyOrder) {
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"subtract","params":{"subtrahend":23,"minuend":42},"id":3})")["result"], 19.0);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"subtract","params":{"minuend":42,"subtrahend":23},"id":4})")["result"], 19.0);
}

TEST_F(JsonRpcSpec, NotificationsGetNoReplyButRun) {
  EXPECT_TRUE(call(R"({"jsonrpc":"2.0","method":"notify_hello","params":[7]})").is_null());
  EXPECT_EQ(calls, 1);
  // Not even an error is sent for a notification of an unknown method or with bad params.
  EXPECT_TRUE(call(R"({"jsonrpc":"2.0","method":"foobar"})").is_null());
  EXPECT_TRUE(call(R"({"jsonrpc":"2.0","method":"subtract","params":["x"]})").is_null());
}

TEST_F(JsonRpcSpec, IdsOfEveryTypeAreEchoedExactly) {
  for (const char* id : {"1", "-5", "0", "1.5", "\"abc\"", "\"\"", "18446744073709551615", "null", "1e3"}) {
    const json reply = call(std::string(R"({"jsonrpc":"2.0","method":"sum","id":)") + id + "}");
    EXPECT_EQ(reply["id"], json::parse(id)) << id;
    EXPECT_EQ(reply["id"].dump(), json::parse(id).dump()) << id;  // same type, same text
    EXPECT_EQ(reply["result"], 0) << id;
  }
  // id null is a request (it gets a reply), unlike a missing id.
  EXPECT_TRUE(call(R"({"jsonrpc":"2.0","method":"sum","id":null})").contains("result"));
}

TEST_F(JsonRpcSpec, InvalidIdTypesAreInvalidRequestsWithNullId) {
  for (const char* id : {"{}", "[1]", "true", "false"}) {
    const json reply = call(std::string(R"({"jsonrpc":"2.0","method":"sum","id":)") + id + "}");
    EXPECT_EQ(reply["error"]["code"], -32600) << id;
    EXPECT_TRUE(reply["id"].is_null()) << id;
  }
}

TEST_F(JsonRpcSpec, UnknownMethod) {
  const json reply = call(R"({"jsonrpc":"2.0","method":"foobar","id":"1"})");
  EXPECT_EQ(reply["id"], "1");
  EXPECT_EQ(reply["error"]["code"], -32601);
  EXPECT_EQ(reply["error"]["data"]["code"], "methodNotFound");
  EXPECT_NE(reply["error"]["message"].get<std::string>().find("foobar"), std::string::npos);
}

TEST_F(JsonRpcSpec, InvalidJsonIsAParseErrorWithNullId) {
  for (const char* text : {R"({"jsonrpc":"2.0","method":"foobar,"params":"bar","baz])", "", "{", "nul", "\xff\xfe",
                           R"({"jsonrpc":"2.0","method":"sum","id":1} trailing)", R"({"a":"\ud800"})"}) {
    const json reply = call(text);
    EXPECT_EQ(reply["error"]["code"], -32700) << text;
    EXPECT_EQ(reply["error"]["data"]["code"], "parseError") << text;
    EXPECT_TRUE(reply["id"].is_null()) << text;
    EXPECT_EQ(reply["jsonrpc"], "2.0");
  }
}

TEST_F(JsonRpcSpec, InvalidRequestObjects) {
  // The specification's example: method not a string, params not structured.
  json reply = call(R"({"jsonrpc":"2.0","method":1,"params":"bar"})");
  EXPECT_EQ(reply["error"]["code"], -32600);
  EXPECT_TRUE(reply["id"].is_null());  // even without an id, an invalid request is answered

  struct Case {
    const char* text;
    const char* why;
  };
  for (const Case& c : {Case{R"({"method":"sum","id":1})", "no jsonrpc"},
                        Case{R"({"jsonrpc":"1.0","method":"sum","id":1})", "jsonrpc 1.0"},
                        Case{R"({"jsonrpc":2.0,"method":"sum","id":1})", "jsonrpc as a number"},
                        Case{R"({"jsonrpc":"2.0","id":1})", "no method"},
                        Case{R"({"jsonrpc":"2.0","method":"sum","params":"x","id":1})", "params a string"},
                        Case{R"({"jsonrpc":"2.0","method":"sum","params":5,"id":1})", "params a number"},
                        Case{R"({"jsonrpc":"2.0","method":"sum","params":null,"id":1})", "params null"},
                        Case{R"({"jsonrpc":"2.0","method":"sum","param":{},"id":1})", "unknown member"},
                        Case{R"("just a string")", "a string"}, Case{"42", "a number"}, Case{"null", "null"}}) {
    reply = call(c.text);
    EXPECT_EQ(reply["error"]["code"], -32600) << c.why;
    EXPECT_EQ(reply["error"]["data"]["code"], "invalidRequest") << c.why;
  }
  // A well-formed id is echoed so the client can match the error to its request.
  EXPECT_EQ(call(R"({"jsonrpc":"1.0","method":"sum","id":"k"})")["id"], "k");
  EXPECT_EQ(calls, 0);
}

TEST_F(JsonRpcSpec, EmptyBatchIsOneInvalidRequestNotAnArray) {
  const json reply = call("[]");
  ASSERT_TRUE(reply.is_object());
  EXPECT_EQ(reply["error"]["code"], -32600);
  EXPECT_TRUE(reply["id"].is_null());
}

TEST_F(JsonRpcSpec, BatchOfInvalidMembersAnswersEach) {
  json reply = call("[1]");
  ASSERT_TRUE(reply.is_array());
  ASSERT_EQ(reply.size(), 1u);
  EXPECT_EQ(reply[0]["error"]["code"], -32600);
  reply = call("[1,2,3]");
  ASSERT_EQ(reply.size(), 3u);
  for (const auto& r : reply) EXPECT_EQ(r["error"]["code"], -32600);
}

TEST_F(JsonRpcSpec, MixedBatchFromTheSpecification) {
  const json reply = call(R"([
    {"jsonrpc":"2.0","method":"sum","params":[1,2,4],"id":"1"},
    {"jsonrpc":"2.0","method":"notify_hello","params":[7]},
    {"jsonrpc":"2.0","method":"subtract","params":[42,23],"id":"2"},
    {"foo":"boo"},
    {"jsonrpc":"2.0","method":"foo.get","params":{"name":"myself"},"id":"5"},
    {"jsonrpc":"2.0","method":"sum","id":"9"}
  ])");
  ASSERT_TRUE(reply.is_array());
  ASSERT_EQ(reply.size(), 5u);  // the notification gets no entry
  std::map<std::string, json> by_id;
  int null_ids = 0;
  for (const auto& r : reply) {
    if (r["id"].is_null()) ++null_ids, by_id["null"] = r;
    else by_id[r["id"].get<std::string>()] = r;
  }
  EXPECT_EQ(null_ids, 1);
  EXPECT_EQ(by_id["1"]["result"], 7);
  EXPECT_EQ(by_id["2"]["result"], 19.0);
  EXPECT_EQ(by_id["null"]["error"]["code"], -32600);
  EXPECT_EQ(by_id["5"]["error"]["code"], -32601);
  EXPECT_EQ(by_id["9"]["result"], 0);
}

TEST_F(JsonRpcSpec, BatchOfNotificationsOnlyGetsNothing) {
  auto r = run(dispatcher, R"([{"jsonrpc":"2.0","method":"notify_hello","params":[1]},
                               {"jsonrpc":"2.0","method":"notify_hello","params":[7]}])",
               client);
  ASSERT_TRUE(r.has_value());
  EXPECT_TRUE(r->text.empty());  // not "[]"
  EXPECT_EQ(calls, 2);
}

TEST_F(JsonRpcSpec, InvalidJsonBatchIsOneParseError) {
  const json reply = call(R"([{"jsonrpc":"2.0","method":"sum","params":[1,2,4],"id":"1"},{"jsonrpc":"2.0","method")");
  ASSERT_TRUE(reply.is_object());
  EXPECT_EQ(reply["error"]["code"], -32700);
}

TEST_F(JsonRpcSpec, ErrorObjectShape) {
  const json reply = call(R"({"jsonrpc":"2.0","method":"subtract","params":{"minuend":"x","subtrahend":1},"id":5})");
  ASSERT_EQ(reply.size(), 3u);  // jsonrpc, id, error; never both result and error
  EXPECT_FALSE(reply.contains("result"));
  const json& e = reply["error"];
  EXPECT_TRUE(e["code"].is_number_integer());
  EXPECT_TRUE(e["message"].is_string());
  EXPECT_EQ(e["code"], -32602);
  EXPECT_EQ(e["data"]["code"], "invalidParams");
  EXPECT_EQ(e["data"]["field"], "params.minuend");
  EXPECT_EQ(e["message"], "params.minuend: expected a number, got a string");
  EXPECT_TRUE(e["data"]["hint"].is_string());
}

TEST_F(JsonRpcSpec, TooManyPositionalParameters) {
  const json reply = call(R"({"jsonrpc":"2.0","method":"subtract","params":[1,2,3],"id":1})");
  EXPECT_EQ(reply["error"]["code"], -32602);
  EXPECT_EQ(reply["error"]["data"]["field"], "params");
}

TEST_F(JsonRpcSpec, FewerPositionalParametersUseDefaults) {
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"sum","params":[5],"id":1})")["result"], 5);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"sum","params":[],"id":1})")["result"], 0);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"sum","params":{},"id":1})")["result"], 0);
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"subtract","params":[5],"id":1})")["error"]["data"]["field"],
            "params.subtrahend");
}

TEST_F(JsonRpcSpec, ReservedRpcMethodNamesAreNotFound) {
  EXPECT_EQ(call(R"({"jsonrpc":"2.0","method":"rpc.discover","id":1})")["error"]["code"], -32601);
}

// ---- limits -------------------------------------------------------------------------

std::string nested(int depth) { return std::string(depth, '[') + std::string(depth, ']'); }

TEST(JsonRpcLimits, NestingDepthScan) {
  EXPECT_FALSE(nesting_exceeds(nested(32), 32));
  EXPECT_TRUE(nesting_exceeds(nested(33), 32));
  EXPECT_FALSE(nesting_exceeds(R"({"a":"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[["})", 2));  // inside a string
  EXPECT_FALSE(nesting_exceeds(R"({"a":"\"[[[[","b":[1]})", 2));                          // escaped quote
  EXPECT_TRUE(nesting_exceeds(R"({"a":"\\",  "b":[[1]]})", 2));                           // escaped backslash
}

TEST(JsonRpcLimits, DeepMessagesAreRefusedBeforeParsing) {
  MethodTable table;
  Dispatcher d(table, Limits{});
  auto client = std::make_shared<MemoryClient>();
  // 32 levels in all is fine (the envelope object counts as one)...
  std::string ok = R"({"jsonrpc":"2.0","method":"x","id":1,"params":)" + nested(31) + "}";
  EXPECT_EQ(run_json(d, ok, client)["error"]["code"], -32601);
  // ...33 is not, and a hostile depth never reaches nlohmann-json's recursive copy and dump.
  for (int depth : {32, 100000}) {
    std::string deep = R"({"jsonrpc":"2.0","method":"x","id":1,"params":)" + nested(depth) + "}";
    Limits big;
    big.max_message_bytes = 1 << 20;
    Dispatcher d2(table, big);
    const json reply = run_json(d2, deep, client);
    EXPECT_EQ(reply["error"]["code"], -32600);
    EXPECT_EQ(reply["error"]["data"]["code"], "nestingTooDeep");
    EXPECT_TRUE(reply["id"].is_null());
  }
}

TEST(JsonRpcLimits, OversizeMessagesAreRefused) {
  MethodTable table;
  Limits limits;
  limits.max_message_bytes = 100;
  Dispatcher d(table, limits);
  auto client = std::make_shared<MemoryClient>();
  std::string msg = R"({"jsonrpc":"2.0","method":"x","id":1,"params":{"a":")" + std::string(100, 'a') + "\"}}";
  const json reply = run_json(d, msg, client);
  EXPECT_EQ(reply["error"]["code"], -32600);
  EXPECT_EQ(reply["error"]["data"]["code"], "messageTooLarge");
  EXPECT_NE(reply["error"]["message"].get<std::string>().find("limit is 100"), std::string::npos);
}

TEST(JsonRpcLimits, BatchLength) {
  MethodTable table;
  Limits limits;
  limits.max_batch = 3;
  Dispatcher d(table, limits);
  auto client = std::make_shared<MemoryClient>();
  const std::string one = R"({"jsonrpc":"2.0","method":"x","id":1})";
  EXPECT_EQ(run_json(d, "[" + one + "," + one + "," + one + "]", client).size(), 3u);
  const json reply = run_json(d, "[" + one + "," + one + "," + one + "," + one + "]", client);
  ASSERT_TRUE(reply.is_object());
  EXPECT_EQ(reply["error"]["data"]["code"], "batchTooLarge");
}

TEST(JsonRpcBuild, SubscriptionNotificationIsValidJson) {
  const std::string n = make_subscription_notification("event", "s\"1", R"({"type":"x"})");
  const json j = json::parse(n);
  EXPECT_EQ(j, json::parse(R"({"jsonrpc":"2.0","method":"event","params":{"subscription":"s\"1","result":{"type":"x"}}})"));
  EXPECT_FALSE(j.contains("id"));
}

}  // namespace
}  // namespace shimmercal::api
