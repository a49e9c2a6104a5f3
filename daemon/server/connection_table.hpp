#pragma once
// Every open connection of the server, by client address, and the choice a new connection
// forces when a limit is reached: `max_connections` in all, `max_connections_per_client` per
// IP address. Before a new connection is refused, the longest-idle connection that is idle
// between requests (an HTTP keep-alive connection waiting for its next request, or one that
// has not sent a byte yet) is closed in its favour: of the same address when the per-client
// limit is the one reached, of any client when the total is. WebSocket sessions and
// connections with a request in flight are never chosen. Without this, a client that opens
// sockets and sends nothing holds every slot until the HTTP timeout. Pure bookkeeping, no
// I/O and no lock: ServerState holds it under its mutex.
#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

namespace shimmercal::server {

// What the server asks of a session; both post onto the session's strand.
class SessionControl {
 public:
  virtual ~SessionControl() = default;
  virtual void drain() = 0;
  virtual void force_close() = 0;
};

class ConnectionTable {
 public:
  using Clock = std::chrono::steady_clock;
  struct Limits {
    int max_total = 64;
    int max_per_client = 16;
  };
  enum class Limit { None, Total, PerClient };
  struct Admission {
    bool admitted = false;
    Limit limit = Limit::None;  // the limit the new connection reached (None: below both)
    // Admitted in place of this connection, which the caller closes (already removed here).
    std::shared_ptr<SessionControl> evicted;
    std::string evicted_client;
    Clock::duration evicted_idle{};
  };

  explicit ConnectionTable(Limits limits) : limits_(limits) {}

  // A new connection from `client` (its IP address; empty for a Unix-socket client, which
  // counts toward the total only). It is idle from `now` (no byte sent yet) and evictable
  // once a session is attached.
  Admission admit(uint64_t id, const std::string& client, Clock::time_point now);
  void attach(uint64_t id, std::weak_ptr<SessionControl> session);
  // A connection that is never idle in this sense (a WebSocket session), counted from now on.
  void add_busy(uint64_t id, const std::string& client, std::weak_ptr<SessionControl> session);
  // Idle between requests from `now` (unless idle already) / a request started. False when the connection is no
  // longer in the table: it was evicted, and the session closes.
  bool set_idle(uint64_t id, Clock::time_point now);
  bool set_busy(uint64_t id);
  void remove(uint64_t id);

  bool empty() const { return entries_.empty(); }
  std::size_t size() const { return entries_.size(); }
  int count(const std::string& client) const;
  std::vector<std::shared_ptr<SessionControl>> sessions() const;

 private:
  struct Entry {
    std::string client;
    std::weak_ptr<SessionControl> session;
    bool evictable = false;  // an HTTP connection (WebSocket sessions never are)
    bool idle = false;
    Clock::time_point idle_since{};
  };
  // The longest-idle evictable connection (of `client` when given), or end().
  std::map<uint64_t, Entry>::iterator longest_idle(const std::string* client);
  void insert(uint64_t id, Entry e);
  void erase(std::map<uint64_t, Entry>::iterator it);

  Limits limits_;
  std::map<uint64_t, Entry> entries_;
  std::map<std::string, int> per_client_;
};

}  // namespace shimmercal::server
