#pragma once
// The OpenRPC document (served at GET /openrpc.json) and the Markdown reference
// (docs/api.md), both generated from the method table, so the documentation cannot drift
// from what the dispatcher enforces.
#include <nlohmann/json.hpp>
#include <string>

#include "api/dispatcher.hpp"

namespace shimmercal::api {

// The version of the API contract (method names, parameters, results, error codes).
inline constexpr const char* kApiVersion = "0.2.0";

nlohmann::json openrpc_document(const MethodTable& table);
std::string api_markdown(const MethodTable& table);

}  // namespace shimmercal::api
