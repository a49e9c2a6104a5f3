#pragma once
// The JSON-RPC 2.0 envelope: parse a message (with size and nesting limits applied before
// nlohmann-json builds anything), split batches, validate each request object, and build
// responses and notifications. No I/O here; transports hand in text and get text back.
#include <cstddef>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <string_view>
#include <variant>
#include <vector>

#include "api/errors.hpp"

namespace shimmercal::api {

struct Limits {
  std::size_t max_message_bytes = 64 * 1024;
  // Nesting of arrays and objects, the top level counting as 1. nlohmann-json copies and
  // dumps recursively, so depth is refused before a document is built.
  int max_depth = 32;
  std::size_t max_batch = 32;
};

// One valid request object.
struct Request {
  nlohmann::json id;          // string, number or null, echoed exactly; null when absent
  bool notification = false;  // no "id" member: the client wants no reply
  std::string method;
  nlohmann::json params;      // object, array, or null when absent
};

// A parsed message. Either `failure` is set (the whole message is answered by one error
// response: parse error, an empty batch, a limit), or `items` holds one entry per request
// object: a Request to dispatch, or the error response for an invalid member.
struct Envelope {
  std::optional<nlohmann::json> failure;
  bool batch = false;
  std::vector<std::variant<Request, nlohmann::json>> items;
};

Envelope parse_envelope(std::string_view text, const Limits& limits);

// True when the nesting of `text` exceeds `max_depth` (strings and escapes are skipped; the
// scan stops as soon as the limit is passed).
bool nesting_exceeds(std::string_view text, int max_depth);

nlohmann::json make_result_response(const nlohmann::json& id, nlohmann::json result);
nlohmann::json make_error_response(const nlohmann::json& id, const RpcError& error);

// A server-to-client notification {jsonrpc, method, params: {subscription, result}} built
// from an already serialised result, so one serialisation serves every subscriber.
std::string make_subscription_notification(std::string_view method, std::string_view subscription,
                                           std::string_view result_json);

// Serialises without ever throwing: invalid UTF-8 (impossible for parsed input, but cheap
// to guard) is replaced rather than aborting the reply.
std::string to_text(const nlohmann::json& value);

// Appends a number exactly as to_text(json(value)) writes it ("512.0", "-0.0012",
// "1e-05", "null" for NaN), without a json value: for results written directly as text on
// hot paths.
void append_json_number(std::string& out, double value);

}  // namespace shimmercal::api
