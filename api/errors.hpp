#pragma once
// JSON-RPC error codes and the stable-name <-> number table of every application error.
// A name, once released, keeps its number forever: clients switch on error.data.code (the
// name) or error.code (the number), and both must stay meaningful across versions.
#include <nlohmann/json.hpp>
#include <span>
#include <string>
#include <string_view>

#include "core/util/error.hpp"

namespace shimmercal::api {

// The codes the JSON-RPC 2.0 specification defines.
namespace rpc_code {
inline constexpr int kParseError = -32700;
inline constexpr int kInvalidRequest = -32600;
inline constexpr int kMethodNotFound = -32601;
inline constexpr int kInvalidParams = -32602;
inline constexpr int kInternalError = -32603;
// An application error whose name is not in the table (a new core code nobody mapped yet).
inline constexpr int kApplicationError = -32000;
}  // namespace rpc_code

struct ErrorCodeInfo {
  std::string_view name;     // stable camelCase, the value of error.data.code
  int code;                  // error.code
  std::string_view meaning;  // one line for the docs
};

// Every named error, standard ones first (the limit errors messageTooLarge, nestingTooDeep
// and batchTooLarge share -32600 with invalidRequest), then the application codes in -32000..-32099
// grouped by area (server, devices and protocol, procedures, solvers, parameters).
std::span<const ErrorCodeInfo> error_codes();

// The number for a name; rpc_code::kApplicationError for a name not in the table.
int error_code_for(std::string_view name);

// A JSON-RPC error object: {code, message, data: {code: name, hint?, field?, ...details}}.
struct RpcError {
  int code = rpc_code::kInternalError;
  std::string name;     // stable name, also for the standard codes ("invalidParams")
  std::string message;  // what happened
  std::string hint;     // what to do about it (may be empty)
  std::string field;    // the offending parameter path for invalidParams ("params.rate_hz")
  // More members of error.data, for errors that say where ({line, key} of a file, ...).
  nlohmann::json details = nlohmann::json::object();

  nlohmann::json to_json() const;
};

// An error value from core or a service, numbered through the table.
RpcError to_rpc_error(const Error& e);
// A standard or application error by name (the number comes from the table).
RpcError rpc_error(std::string_view name, std::string message, std::string hint = {});

}  // namespace shimmercal::api
