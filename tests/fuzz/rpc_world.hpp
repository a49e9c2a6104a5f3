#pragma once
// The daemon's JSON-RPC method table without hardware, for the dispatcher fuzzer and its seed
// corpus: the real device manager (nothing registered, no serial-port listing, no BlueZ query),
// the real calibration manager, the real SQLite history in memory, the real stream publisher,
// every register_*_methods call of daemon/app.cpp except the --test-source methods, and the
// dispatcher with the default limits. Two things differ from the daemon, both so that a fuzzed
// message can reach nothing outside the process: devices.connect is refused (linkFailed)
// instead of opening the link of a device a message registered (any path, host or Bluetooth
// address), and there is no state directory (no file is written). server.status answers fixed
// figures (the daemon's own status object lives with its server).
#include <chrono>
#include <memory>
#include <optional>
#include <string_view>

#include "api/dispatcher.hpp"

namespace shimmercal::fuzz {

class RpcWorld {
 public:
  RpcWorld();
  ~RpcWorld();
  RpcWorld(const RpcWorld&) = delete;
  RpcWorld& operator=(const RpcWorld&) = delete;

  // Hands `text` to the dispatcher as one message of an authenticated WebSocket client and runs
  // the event loop (on this thread) until the reply arrives, at most `timeout`; nullopt when it
  // did not. The reply's after_queued hooks have run when it returns.
  std::optional<api::Reply> call(std::string_view text, std::chrono::milliseconds timeout);

  const api::MethodTable& table() const;
  const api::Dispatcher& dispatcher() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Quiets the daemon libraries' logging (spdlog's default logger, which they clone) for runs of
// millions of messages; call before the first RpcWorld.
void silence_logs();

}  // namespace shimmercal::fuzz
