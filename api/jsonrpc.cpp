#include "api/jsonrpc.hpp"

#include "api/schema.hpp"

#include <fmt/format.h>

#include <array>
#include <charconv>
#include <cmath>

namespace shimmercal::api {
namespace {

using nlohmann::json;

bool is_valid_id(const json& id) { return id.is_string() || id.is_number() || id.is_null(); }

json invalid_request(const json& id, std::string message, std::string hint = {}) {
  return make_error_response(id, rpc_error("invalidRequest", std::move(message), std::move(hint)));
}

// Validates one request object. The spec wants id null in the error when the id itself
// could not be determined; a well-formed id is echoed so the client can match the error.
std::variant<Request, json> parse_request(const json& v) {
  if (!v.is_object()) {
    return invalid_request(nullptr, fmt::format("a request must be an object, got {}", json_type_phrase(v)));
  }
  json id = nullptr;
  const auto id_it = v.find("id");
  const bool has_id = id_it != v.end();
  if (has_id) {
    if (!is_valid_id(*id_it)) {
      return invalid_request(nullptr, fmt::format("\"id\" must be a string, a number or null, got {}",
                                                  json_type_phrase(*id_it)));
    }
    id = *id_it;
  }
  const auto version = v.find("jsonrpc");
  if (version == v.end() || !version->is_string() || version->get_ref<const std::string&>() != "2.0") {
    return invalid_request(id, "\"jsonrpc\" must be the string \"2.0\"");
  }
  const auto method = v.find("method");
  if (method == v.end() || !method->is_string()) {
    return invalid_request(id, "\"method\" must be a string");
  }
  const auto params = v.find("params");
  if (params != v.end() && !params->is_object() && !params->is_array()) {
    return invalid_request(id, fmt::format("\"params\" must be an object or an array, got {}", json_type_phrase(*params)),
                           "leave \"params\" out when a method takes none");
  }
  for (const auto& [key, unused] : v.items()) {
    if (key != "jsonrpc" && key != "method" && key != "params" && key != "id") {
      return invalid_request(id, fmt::format("unknown member \"{}\" in the request", key),
                             "a request has only jsonrpc, method, params and id");
    }
  }
  Request r;
  r.id = std::move(id);
  r.notification = !has_id;
  r.method = method->get<std::string>();
  r.params = params == v.end() ? json(nullptr) : *params;
  return r;
}

}  // namespace

bool nesting_exceeds(std::string_view text, int max_depth) {
  int depth = 0;
  bool in_string = false;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      if (c == '\\') ++i;
      else if (c == '"') in_string = false;
      continue;
    }
    switch (c) {
      case '"': in_string = true; break;
      case '[':
      case '{':
        if (++depth > max_depth) return true;
        break;
      case ']':
      case '}': --depth; break;
      default: break;
    }
  }
  return false;
}

Envelope parse_envelope(std::string_view text, const Limits& limits) {
  Envelope env;
  if (text.size() > limits.max_message_bytes) {
    env.failure = make_error_response(
        nullptr, rpc_error("messageTooLarge",
                           fmt::format("the message has {} bytes; the limit is {}", text.size(), limits.max_message_bytes),
                           "split the batch or send smaller parameters"));
    return env;
  }
  if (nesting_exceeds(text, limits.max_depth)) {
    env.failure = make_error_response(
        nullptr, rpc_error("nestingTooDeep", fmt::format("the message nests deeper than {} levels", limits.max_depth),
                           "flatten the parameters"));
    return env;
  }
  json doc = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (doc.is_discarded()) {
    env.failure = make_error_response(nullptr, rpc_error("parseError", "the message is not valid JSON",
                                                         "send one JSON object (or an array of them) as UTF-8"));
    return env;
  }
  if (doc.is_array()) {
    if (doc.empty()) {
      env.failure = invalid_request(nullptr, "an empty batch is not a request", "send at least one request object");
      return env;
    }
    if (doc.size() > limits.max_batch) {
      env.failure = make_error_response(
          nullptr, rpc_error("batchTooLarge",
                             fmt::format("the batch has {} requests; the limit is {}", doc.size(), limits.max_batch),
                             "split it into smaller batches"));
      return env;
    }
    env.batch = true;
    env.items.reserve(doc.size());
    for (const auto& member : doc) env.items.push_back(parse_request(member));
    return env;
  }
  env.items.push_back(parse_request(doc));
  return env;
}

json make_result_response(const json& id, json result) {
  return {{"jsonrpc", "2.0"}, {"id", id}, {"result", std::move(result)}};
}

json make_error_response(const json& id, const RpcError& error) {
  return {{"jsonrpc", "2.0"}, {"id", id}, {"error", error.to_json()}};
}

std::string make_subscription_notification(std::string_view method, std::string_view subscription,
                                           std::string_view result_json) {
  std::string out;
  out.reserve(64 + method.size() + subscription.size() + result_json.size());
  out += R"({"jsonrpc":"2.0","method":)";
  out += to_text(json(method));
  out += R"(,"params":{"subscription":)";
  out += to_text(json(subscription));
  out += R"(,"result":)";
  out += result_json;
  out += "}}";
  return out;
}

std::string to_text(const json& value) { return value.dump(-1, ' ', false, json::error_handler_t::replace); }

void append_json_number(std::string& out, double value) {
  // nlohmann's own number writer (the one its serializer calls), so that the text is the
  // same bytes: its Grisu2 digits are not always the shortest round trip std::to_chars
  // would give (0.5674400000000001 for 0.56744), and a stream's text should not depend on
  // which path wrote it. The unit test StreamDataText.* holds this to dump().
  if (!std::isfinite(value)) {
    out += "null";
    return;
  }
  std::array<char, 64> text;
  // Raw counts are whole numbers: nlohmann writes an integral double below 1e15 as its digits
  // and ".0", which std::to_chars on the integer gives several times faster (-0.0 excepted).
  if (std::abs(value) < 1e15 && value == std::trunc(value) && !(value == 0 && std::signbit(value))) {
    const auto r = std::to_chars(text.data(), text.data() + text.size(), static_cast<int64_t>(value));
    out.append(text.data(), static_cast<std::size_t>(r.ptr - text.data()));
    out += ".0";
    return;
  }
  char* end = nlohmann::detail::to_chars(text.data(), text.data() + text.size(), value);
  out.append(text.data(), static_cast<std::size_t>(end - text.data()));
}

}  // namespace shimmercal::api
