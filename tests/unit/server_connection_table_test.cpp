// The connection registry's choices at the limits: which idle connection gives way to a new
// one (the longest-idle, of the same address when the per-client limit is reached), which
// never do (WebSockets, requests in flight, sessions not attached), and when a new one is
// refused.
#include <gtest/gtest.h>

#include "daemon/server/connection_table.hpp"

namespace shimmercal::server {
namespace {

using namespace std::chrono_literals;
using Clock = ConnectionTable::Clock;
using Limit = ConnectionTable::Limit;

struct FakeSession final : SessionControl {
  void drain() override {}
  void force_close() override {}
};

class Table : public ::testing::Test {
 protected:
  // Admits connection `id` from `client` at t0 + `at`, with a session attached.
  ConnectionTable::Admission admit(uint64_t id, const std::string& client, Clock::duration at = {}) {
    auto a = table.admit(id, client, t0 + at);
    if (a.admitted) {
      sessions[id] = std::make_shared<FakeSession>();
      table.attach(id, sessions[id]);
    }
    return a;
  }
  bool is(const ConnectionTable::Admission& a, uint64_t id) const {
    const auto it = sessions.find(id);
    return it != sessions.end() && a.evicted == it->second;
  }

  ConnectionTable table{ConnectionTable::Limits{6, 3}};
  Clock::time_point t0 = Clock::now();
  std::map<uint64_t, std::shared_ptr<FakeSession>> sessions;
};

TEST_F(Table, BelowTheLimitsEveryoneIsAdmittedAndCounted) {
  for (uint64_t id = 1; id <= 3; ++id) {
    const auto a = admit(id, "127.0.0.1");
    EXPECT_TRUE(a.admitted);
    EXPECT_EQ(a.limit, Limit::None);
    EXPECT_FALSE(a.evicted);
  }
  EXPECT_EQ(table.count("127.0.0.1"), 3);
  table.remove(2);
  EXPECT_EQ(table.count("127.0.0.1"), 2);
  EXPECT_EQ(table.size(), 2u);
}

TEST_F(Table, ThePerClientLimitEvictsThatClientsLongestIdleConnection) {
  admit(1, "10.0.0.1", 0s);
  admit(2, "10.0.0.2", 1s);  // idle longer than 3 and 4, but another client's
  admit(3, "10.0.0.1", 2s);
  admit(4, "10.0.0.1", 3s);
  const auto a = admit(5, "10.0.0.1", 4s);
  ASSERT_TRUE(a.admitted);
  EXPECT_EQ(a.limit, Limit::PerClient);
  EXPECT_TRUE(is(a, 1));
  EXPECT_EQ(a.evicted_client, "10.0.0.1");
  EXPECT_EQ(a.evicted_idle, 4s);
  EXPECT_EQ(table.count("10.0.0.1"), 3);
  EXPECT_FALSE(table.set_busy(1)) << "an evicted connection is gone from the table";
}

TEST_F(Table, TheTotalLimitEvictsAnyClientsLongestIdleConnection) {
  admit(1, "10.0.0.1", 0s);
  admit(2, "10.0.0.2", 1s);
  admit(3, "10.0.0.3", 2s);
  admit(4, "10.0.0.4", 3s);
  admit(5, "", 4s);  // the Unix socket: toward the total only
  admit(6, "", 5s);
  EXPECT_EQ(table.count(""), 0);
  table.set_busy(1);  // a request in flight
  const auto a = admit(7, "10.0.0.9", 6s);
  ASSERT_TRUE(a.admitted);
  EXPECT_EQ(a.limit, Limit::Total);
  EXPECT_TRUE(is(a, 2));
  EXPECT_EQ(table.size(), 6u);
}

TEST_F(Table, IdleMeansSinceTheLastRequestEnded) {
  admit(1, "10.0.0.1", 0s);
  admit(2, "10.0.0.1", 1s);
  admit(3, "10.0.0.1", 2s);
  table.set_busy(1);
  table.set_idle(1, t0 + 10s);  // its request ended last
  table.set_idle(2, t0 + 20s);  // already idle: still idle since 1 s
  EXPECT_TRUE(is(admit(4, "10.0.0.1", 30s), 2));
  EXPECT_TRUE(is(admit(5, "10.0.0.1", 31s), 3));
  EXPECT_TRUE(is(admit(6, "10.0.0.1", 32s), 1));
}

TEST_F(Table, WebSocketsRequestsInFlightAndUnattachedConnectionsAreNeverEvicted) {
  table.add_busy(1, "10.0.0.1", sessions[1] = std::make_shared<FakeSession>());  // a WebSocket
  admit(2, "10.0.0.1");
  table.set_busy(2);
  ASSERT_TRUE(table.admit(3, "10.0.0.1", t0).admitted);  // admitted, its session not attached yet
  const auto a = admit(4, "10.0.0.1", 5s);
  EXPECT_FALSE(a.admitted);
  EXPECT_EQ(a.limit, Limit::PerClient);
  EXPECT_EQ(table.count("10.0.0.1"), 3);
  // Another address is not affected by this one's connections.
  EXPECT_TRUE(admit(5, "10.0.0.2").admitted);
}

TEST_F(Table, ANewConnectionIsRefusedAtTheTotalWhenNothingIsIdle) {
  for (uint64_t id = 1; id <= 6; ++id) {
    table.add_busy(id, "10.0.0." + std::to_string(id), sessions[id] = std::make_shared<FakeSession>());
  }
  const auto a = admit(7, "");
  EXPECT_FALSE(a.admitted);
  EXPECT_EQ(a.limit, Limit::Total);
  table.remove(3);
  EXPECT_TRUE(admit(8, "").admitted);
  EXPECT_EQ(table.sessions().size(), 7u - 1u);
}

}  // namespace
}  // namespace shimmercal::server
