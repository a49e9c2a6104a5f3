#include "api/openrpc.hpp"

#include <fmt/format.h>

namespace shimmercal::api {
namespace {

using nlohmann::json;

json error_object(std::string_view name) {
  for (const auto& e : error_codes()) {
    if (e.name == name) return {{"code", e.code}, {"message", std::string(e.meaning)}, {"data", {{"code", name}}}};
  }
  return {{"code", rpc_code::kApplicationError}, {"message", "application error"}, {"data", {{"code", name}}}};
}

std::string number_text(const json& v) {
  return v.is_number_integer() || v.is_number_unsigned() ? v.dump() : fmt::format("{}", v.get<double>());
}

// "string, one of \"raw\", \"calibrated\"", "number > 0", "integer, 0 to 1000".
std::string type_text(const json& s) {
  std::string t = "any";
  std::string or_null;
  if (s.contains("type") && s["type"].is_array()) {  // [T, "null"]: a nullable T
    t = s["type"][0].get<std::string>();
    or_null = " or null";
  } else if (s.contains("type")) {
    t = s["type"].get<std::string>();
  }
  if (t == "array" && s.contains("items")) t = "array of " + type_text(s["items"]);
  if (t == "object" && s.contains("additionalProperties") && s["additionalProperties"].is_object()) {
    t = "object of " + type_text(s["additionalProperties"]);
  }
  std::vector<std::string> parts;
  if (s.contains("enum")) {
    std::string values;
    for (const auto& v : s["enum"]) values += (values.empty() ? "" : ", ") + ("`" + v.get<std::string>() + "`");
    parts.push_back("one of " + values);
  }
  if (s.contains("exclusiveMinimum")) parts.push_back("> " + number_text(s["exclusiveMinimum"]));
  if (s.contains("minimum")) parts.push_back("≥ " + number_text(s["minimum"]));
  if (s.contains("maximum")) parts.push_back("≤ " + number_text(s["maximum"]));
  if (s.contains("maxLength")) parts.push_back(fmt::format("at most {} characters", s["maxLength"].get<int>()));
  if (s.contains("maxItems")) parts.push_back(fmt::format("at most {} items", s["maxItems"].get<int>()));
  for (const auto& p : parts) t += ", " + p;
  return t + or_null;
}

// A nested bullet list of an object schema's fields, in declaration order (the order of
// positional parameters).
void fields_markdown(const Schema& s, int indent, std::string& out) {
  for (const Field& f : s.fields()) {
    out += fmt::format("{}- `{}` ({}{})", std::string(indent * 2, ' '), f.name, type_text(f.schema.to_json_schema()),
                       f.required ? "" : ", optional");
    if (f.default_value) out += fmt::format(", default `{}`", f.default_value->dump());
    if (!f.schema.description().empty()) out += ": " + f.schema.description();
    out += "\n";
    const Schema* nested = &f.schema;
    if (nested->type() == Schema::Type::Array && nested->items()) nested = nested->items();
    if (nested->type() == Schema::Type::Object) fields_markdown(*nested, indent + 1, out);
  }
}

}  // namespace

json openrpc_document(const MethodTable& table) {
  json methods = json::array();
  for (const MethodSpec* m : table.methods()) {
    json params = json::array();
    for (const Field& f : m->params.fields()) {
      json p = {{"name", f.name}, {"required", f.required}, {"schema", f.schema.to_json_schema()}};
      if (f.default_value) p["schema"]["default"] = *f.default_value;
      if (!f.schema.description().empty()) p["description"] = f.schema.description();
      params.push_back(std::move(p));
    }
    json result = {{"name", "result"}, {"schema", m->result.to_json_schema()}};
    if (!m->result.description().empty()) result["description"] = m->result.description();
    json errors = json::array();
    for (const auto& name : m->errors) errors.push_back(error_object(name));
    json method = {{"name", m->name},         {"summary", m->summary}, {"paramStructure", "either"},
                   {"params", std::move(params)}, {"result", std::move(result)}, {"errors", std::move(errors)},
                   {"x-websocket-only", m->needs_notifications}, {"x-requires-auth", m->requires_auth}};
    if (!m->description.empty()) method["description"] = m->description;
    methods.push_back(std::move(method));
  }
  json notifications = json::array();
  for (const auto& n : table.notifications()) {
    notifications.push_back({{"method", n.method}, {"summary", n.summary}, {"result", n.result.to_json_schema()}});
  }
  json codes = json::array();
  for (const auto& e : error_codes()) codes.push_back({{"name", e.name}, {"code", e.code}, {"meaning", e.meaning}});
  return {{"openrpc", "1.2.6"},
          {"info",
           {{"title", "shimmercal"},
            {"version", kApiVersion},
            {"description", "Calibration service for Shimmer IMUs: JSON-RPC 2.0 over POST /rpc and GET /ws."}}},
          {"methods", std::move(methods)},
          {"x-notifications", std::move(notifications)},
          {"x-error-codes", std::move(codes)}};
}

std::string api_markdown(const MethodTable& table) {
  std::string out;
  out += "# shimmercal API reference\n\n";
  out += "<!-- Generated from the method table by `shimmercald --print-api-doc`; do not edit by hand.\n";
  out += "     Regenerate with `cmake --build build --target api-doc`. A test fails when it is stale. -->\n\n";
  out += fmt::format("API version {}. JSON-RPC 2.0 over `POST /rpc` (one request or a batch per body) and over\n", kApiVersion);
  out += "the WebSocket `GET /ws` (one message per frame, notifications pushed). The same document in\n";
  out += "OpenRPC form is served at `GET /openrpc.json`.\n\n";
  out += "Parameters may be given by name (an object) or by position (an array, in the order listed).\n";
  out += "Unknown parameters are refused. Errors carry a stable name in `error.data.code`, a hint in\n";
  out += "`error.data.hint` and, for invalid parameters, the offending path in `error.data.field`.\n\n";
  out += "## Methods\n\n";
  for (const MethodSpec* m : table.methods()) {
    out += fmt::format("### `{}`\n\n{}\n\n", m->name, m->summary);
    if (!m->description.empty()) out += m->description + "\n\n";
    std::vector<std::string> notes;
    if (m->needs_notifications) notes.push_back("WebSocket only");
    if (!m->requires_auth) notes.push_back("allowed before authentication");
    if (!notes.empty()) {
      out += "*";
      for (std::size_t i = 0; i < notes.size(); ++i) out += (i ? "; " : "") + notes[i];
      out += ".*\n\n";
    }
    if (m->params.fields().empty()) {
      out += "Parameters: none.\n\n";
    } else {
      out += "Parameters:\n\n";
      fields_markdown(m->params, 0, out);
      out += "\n";
    }
    const json result = m->result.to_json_schema();
    out += fmt::format("Result ({})", type_text(result));
    if (!m->result.description().empty()) out += ": " + m->result.description();
    out += "\n\n";
    if (!m->result.fields().empty()) {
      fields_markdown(m->result, 0, out);
      out += "\n";
    }
    if (!m->errors.empty()) {
      out += "Errors:";
      for (std::size_t i = 0; i < m->errors.size(); ++i) {
        out += fmt::format("{} `{}` ({})", i ? "," : "", m->errors[i], error_code_for(m->errors[i]));
      }
      out += ".\n\n";
    }
  }
  out += "## Notifications\n\n";
  out += "Sent over the WebSocket only, and only after the reply of the subscribe call that created\n";
  out += "them. Shape: `{\"jsonrpc\": \"2.0\", \"method\": M, \"params\": {\"subscription\": ID, \"result\": R}}`.\n\n";
  for (const auto& n : table.notifications()) {
    out += fmt::format("### `{}`\n\n{}\n\n", n.method, n.summary);
    const json result = n.result.to_json_schema();
    out += fmt::format("`result` ({})\n\n", type_text(result));
    if (!n.result.fields().empty()) {
      fields_markdown(n.result, 0, out);
      out += "\n";
    }
  }
  out += "## Error codes\n\n";
  out += "| `data.code` | `code` | meaning |\n|---|---|---|\n";
  for (const auto& e : error_codes()) out += fmt::format("| `{}` | {} | {} |\n", e.name, e.code, e.meaning);
  return out;
}

}  // namespace shimmercal::api
