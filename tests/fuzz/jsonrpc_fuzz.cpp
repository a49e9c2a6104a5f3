// libFuzzer target for the JSON-RPC envelope and dispatcher with the daemon's real method
// table (rpc_world.hpp: no device, history in memory). The input is one message as a client
// would send it. A fresh world per input keeps every input reproducible on its own.
// Oracles: a reply always arrives (within 3 s); it is empty only when every request of the
// message is a notification; otherwise it is a JSON-RPC 2.0 response object, or a non-empty
// array of them for a batch; every response echoes an id of the message (or null), carries
// exactly one of result and error, and every error's code and data.code are a pair of the
// published error table (api::error_codes()).
#include <algorithm>
#include <chrono>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "api/errors.hpp"
#include "api/jsonrpc.hpp"
#include "tests/fuzz/rpc_world.hpp"

namespace {

using nlohmann::json;
using namespace shimmercal;

[[noreturn]] void fail(const char* what, std::string_view reply) {
  std::fprintf(stderr, "jsonrpc_fuzz: %s\nreply: %.*s\n", what, int(std::min<std::size_t>(reply.size(), 4000)),
               reply.data());
  std::abort();
}

bool published(int code, const std::string& name) {
  for (const auto& e : api::error_codes())
    if (e.name == name) return e.code == code;
  return false;
}

bool valid_id(const json& id) { return id.is_string() || id.is_number() || id.is_null(); }

// One response object; `ids` are the ids of the message's request objects.
void check_response(const json& r, const std::vector<json>& ids, std::string_view text) {
  if (!r.is_object()) fail("a response is not an object", text);
  if (r.value("jsonrpc", json()) != "2.0") fail("a response lacks jsonrpc \"2.0\"", text);
  if (!r.contains("id") || !valid_id(r["id"])) fail("a response lacks a valid id", text);
  const bool has_result = r.contains("result"), has_error = r.contains("error");
  if (has_result == has_error) fail("a response needs exactly one of result and error", text);
  if (r.size() != 3) fail("a response has members besides jsonrpc, id and result/error", text);
  if (!r["id"].is_null()) {
    bool known = false;
    for (const auto& id : ids) known = known || id == r["id"];
    if (!known) fail("a response's id is not one of the message's", text);
  }
  if (has_error) {
    const json& e = r["error"];
    if (!e.is_object() || !e.contains("code") || !e["code"].is_number_integer() || !e.contains("message") ||
        !e["message"].is_string())
      fail("an error lacks an integer code or a string message", text);
    if (!e.contains("data") || !e["data"].is_object() || !e["data"].contains("code") || !e["data"]["code"].is_string())
      fail("an error lacks data.code", text);
    if (!published(e["code"].get<int>(), e["data"]["code"].get<std::string>()))
      fail("an error's code and data.code are not a pair of the published table", text);
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  fuzz::silence_logs();
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string message(reinterpret_cast<const char*>(data), size);
  fuzz::RpcWorld world;
  const auto reply = world.call(message, std::chrono::seconds(3));
  if (!reply) fail("no reply within 3 s", message);
  const std::string& text = reply->text;

  // What the message holds, read independently of the envelope code where it can be: the ids
  // of its request objects and whether every one of them is a notification.
  const api::Limits limits;
  std::vector<json> ids;
  bool all_notifications = false;
  json parsed = json::parse(message, nullptr, false);
  const bool within_limits = size <= limits.max_message_bytes && !api::nesting_exceeds(message, limits.max_depth);
  if (within_limits && !parsed.is_discarded()) {
    std::vector<const json*> items;
    if (parsed.is_array()) {
      for (const auto& item : parsed) items.push_back(&item);
    } else {
      items.push_back(&parsed);
    }
    all_notifications = !items.empty() && items.size() <= limits.max_batch;
    for (const json* item : items) {
      if (item->is_object() && item->contains("id")) ids.push_back((*item)["id"]);
      if (!item->is_object() || item->contains("id")) all_notifications = false;
    }
  }

  if (text.empty()) {
    if (!all_notifications) fail("no reply text for a message that is not all notifications", message);
    return 0;
  }
  const json r = json::parse(text, nullptr, false);
  if (r.is_discarded()) fail("the reply is not JSON", text);
  if (!within_limits) {
    // Refused before parsing: one invalidRequest-class error.
    if (!r.is_object() || !r.contains("error") || r["error"].value("code", 0) != api::rpc_code::kInvalidRequest)
      fail("a message beyond the limits is not refused with one -32600 error", text);
  }
  if (r.is_array()) {
    if (r.empty()) fail("an empty batch reply", text);
    if (!parsed.is_array() || r.size() > parsed.size()) fail("more responses than requests", text);
    for (const auto& item : r) check_response(item, ids, text);
  } else {
    check_response(r, ids, text);
  }
  return 0;
}
