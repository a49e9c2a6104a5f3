#pragma once
// The command line's way to a running shimmercald: one JSON-RPC call per HTTP POST to its
// /rpc endpoint (docs/api.md), synchronous and bounded in time. The Beast code behind it is
// in rpc_client.cpp only, so no other part of the CLI compiles Beast.
#include <chrono>
#include <nlohmann/json.hpp>
#include <string>

#include "core/util/error.hpp"

namespace shimmercal::cli {

// shimmercald's default listen address (daemon/config.hpp: 127.0.0.1:8750).
inline constexpr const char* kDefaultDaemonUrl = "http://127.0.0.1:8750";

struct DaemonEndpoint {
  std::string url = kDefaultDaemonUrl;  // http://HOST[:PORT][/PATH] (the path defaults to /rpc), or unix:SOCKET_PATH
  std::string token;                    // sent as Authorization: Bearer TOKEN; empty: none
};

// One call: the result, or an Error. A JSON-RPC error keeps its stable name (error.data.code)
// as the code, its message, and error.data.hint as the hint; a daemon that cannot be reached,
// or answers with something that is no JSON-RPC response, is an Error saying so
// (daemonUnreachable, invalidResponse).
Result<nlohmann::json> call_daemon(const DaemonEndpoint& daemon, const std::string& method,
                                   const nlohmann::json& params,
                                   std::chrono::milliseconds timeout = std::chrono::seconds(60));

}  // namespace shimmercal::cli
