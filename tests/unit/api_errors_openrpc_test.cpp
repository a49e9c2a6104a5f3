// The error-code table (stable, unique, in the reserved ranges), the mapping of core errors,
// and the OpenRPC / Markdown documents generated from the method table.
#include <gtest/gtest.h>

#include <set>

#include "api/openrpc.hpp"
#include "api/server_methods.hpp"
#include "api/subscription_methods.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;

TEST(ErrorCodes, TableIsConsistent) {
  std::set<std::string_view> names;
  std::set<int> app_codes;
  for (const auto& e : error_codes()) {
    EXPECT_TRUE(names.insert(e.name).second) << "duplicate name " << e.name;
    EXPECT_FALSE(e.meaning.empty()) << e.name;
    const bool standard = e.code <= -32600 && e.code >= -32700;
    const bool application = e.code <= -32000 && e.code >= -32099;
    EXPECT_TRUE(standard || application) << e.name << " " << e.code;
    if (application) {
      EXPECT_TRUE(app_codes.insert(e.code).second) << "duplicate code " << e.code;
    }
  }
  EXPECT_EQ(error_code_for("parseError"), -32700);
  EXPECT_EQ(error_code_for("invalidRequest"), -32600);
  EXPECT_EQ(error_code_for("methodNotFound"), -32601);
  EXPECT_EQ(error_code_for("invalidParams"), -32602);
  EXPECT_EQ(error_code_for("internalError"), -32603);
  // The names design.md promises.
  for (const char* n : {"deviceNotFound", "deviceBusy", "notConnected", "notStreaming", "stepOutOfOrder", "deviceMoved",
                        "wrongFace", "insufficientData", "deviceTimeout", "writeVerifyFailed", "unauthorized",
                        "rateLimited"}) {
    EXPECT_NE(error_code_for(n), rpc_code::kApplicationError) << n;
  }
}

TEST(ErrorCodes, CoreErrorsMapThroughTheTable) {
  RpcError e = to_rpc_error(make_error("singularMatrix", "K R cannot be inverted", "check the parameters"));
  EXPECT_EQ(e.code, -32051);
  EXPECT_EQ(e.to_json(), json::parse(R"({"code":-32051,"message":"K R cannot be inverted",
                                         "data":{"code":"singularMatrix","hint":"check the parameters"}})"));
  // A code nobody numbered yet stays an application error with its name, never -32603.
  e = to_rpc_error(make_error("brandNewProblem", "x"));
  EXPECT_EQ(e.code, rpc_code::kApplicationError);
  EXPECT_EQ(e.name, "brandNewProblem");
  EXPECT_FALSE(e.to_json()["data"].contains("hint"));
  // A service cannot pose as an envelope error.
  EXPECT_EQ(to_rpc_error(make_error("parseError", "x")).code, rpc_code::kApplicationError);
  EXPECT_EQ(to_rpc_error(make_error("invalidParams", "x")).code, -32602);
  EXPECT_EQ(to_rpc_error(make_error("", "x")).name, "applicationError");
}

struct NoServer : ServerService {
  ServerStatus status() const override { return {}; }
  bool token_required() const override { return false; }
  bool token_matches(std::string_view) const override { return false; }
};
struct NoStreams : StreamService {
  Result<StreamInfo> find_stream(const std::string&, const std::string&, std::optional<double>) const override {
    return make_error("deviceNotFound", "none");
  }
};

TEST(OpenRpc, DocumentDescribesEveryMethod) {
  NoServer server;
  NoStreams streams;
  MethodTable table;
  register_server_methods(table, server);
  register_subscription_methods(table, streams);
  const json doc = openrpc_document(table);
  EXPECT_EQ(doc["openrpc"], "1.2.6");
  EXPECT_EQ(doc["info"]["version"], kApiVersion);
  ASSERT_EQ(doc["methods"].size(), table.methods().size());
  for (const auto& m : doc["methods"]) {
    const MethodSpec* spec = table.find(m["name"].get<std::string>());
    ASSERT_NE(spec, nullptr);
    EXPECT_EQ(m["summary"], spec->summary);
    ASSERT_EQ(m["params"].size(), spec->params.fields().size());
    for (std::size_t i = 0; i < spec->params.fields().size(); ++i) {
      EXPECT_EQ(m["params"][i]["name"], spec->params.fields()[i].name);  // positional order
      EXPECT_EQ(m["params"][i]["required"], spec->params.fields()[i].required);
    }
    for (const auto& e : m["errors"]) EXPECT_EQ(e["code"], error_code_for(e["data"]["code"].get<std::string>()));
  }
  const json& sub = doc["methods"][2];
  EXPECT_EQ(sub["name"], "events.unsubscribe");
  EXPECT_EQ(sub["x-websocket-only"], true);
  EXPECT_EQ(doc["x-notifications"].size(), 2u);
  EXPECT_EQ(doc["x-error-codes"].size(), error_codes().size());

  const std::string md = api_markdown(table);
  for (const MethodSpec* m : table.methods()) EXPECT_NE(md.find("### `" + m->name + "`"), std::string::npos) << m->name;
  EXPECT_NE(md.find("- `kind` (string, one of `raw`, `calibrated`)"), std::string::npos);
  EXPECT_NE(md.find("| `deviceNotFound` | -32010 |"), std::string::npos);
}

}  // namespace
}  // namespace shimmercal::api
