// The per-client send queue (control never dropped, live data latest-wins) and the
// notification hub (per-subscription ids, held until activation, released in order).
#include <gtest/gtest.h>

#include "daemon/server/notification_hub.hpp"
#include "daemon/server/send_queue.hpp"
#include "daemon/server/token_bucket.hpp"

namespace shimmercal::server {
namespace {

using nlohmann::json;

SendQueue::Message msg(const std::string& s) { return std::make_shared<const std::string>(s); }

TEST(SendQueue, ControlBeforeLiveAndFifo) {
  SendQueue q({10, 1000});
  q.push_live("a", msg("a1"));
  ASSERT_TRUE(q.push_control(msg("r1")));
  ASSERT_TRUE(q.push_control(msg("r2")));
  std::vector<std::string> order;
  while (auto m = q.pop()) order.push_back(*m->message + (m->live ? "L" : "C"));
  EXPECT_EQ(order, (std::vector<std::string>{"r1C", "r2C", "a1L"}));
  EXPECT_TRUE(q.empty());
}

TEST(SendQueue, LiveDataCoalescesPerKeyAndKeepsItsTurn) {
  SendQueue q({10, 1000});
  EXPECT_FALSE(q.push_live("a", msg("a1")));
  EXPECT_FALSE(q.push_live("b", msg("b1")));
  EXPECT_TRUE(q.push_live("a", msg("a2")));  // replaced: a1 was never sent
  EXPECT_TRUE(q.push_live("a", msg("a3")));
  EXPECT_EQ(q.live_count(), 2u);
  EXPECT_EQ(*q.pop()->message, "a3");  // newest of a, still first in line
  EXPECT_EQ(*q.pop()->message, "b1");
  EXPECT_FALSE(q.pop());
  q.push_live("c", msg("c1"));
  q.drop_live("c");
  EXPECT_TRUE(q.empty());
}

TEST(SendQueue, ControlLimitsRefuseInsteadOfDropping) {
  SendQueue q({3, 10});
  EXPECT_TRUE(q.push_control(msg("aaaa")));
  EXPECT_TRUE(q.push_control(msg("bbbb")));
  EXPECT_FALSE(q.push_control(msg("ccc")));  // 11 bytes > 10
  EXPECT_TRUE(q.push_control(msg("cc")));
  EXPECT_FALSE(q.push_control(msg("")));  // 4 messages > 3
  EXPECT_EQ(q.control_count(), 3u);
  EXPECT_EQ(q.control_bytes(), 10u);
  // Everything that was accepted is still there, in order.
  EXPECT_EQ(*q.pop()->message, "aaaa");
  EXPECT_EQ(*q.pop()->message, "bbbb");
  EXPECT_EQ(*q.pop()->message, "cc");
  EXPECT_EQ(q.control_bytes(), 0u);
}

// A batch is what was queued when it began: messages that arrive while it is written wait for
// the next one, so a queue that refills as fast as it drains still ends its batches (and the
// gathered bytes leave the daemon) instead of holding everything back.
TEST(SendQueue, ABatchEndsWithWhatWasQueuedWhenItBegan) {
  SendQueue q({10, 1000});
  ASSERT_TRUE(q.push_control(msg("r1")));
  q.push_live("a", msg("a1"));
  q.push_live("b", msg("b1"));
  auto m = q.pop();
  EXPECT_EQ(*m->message, "r1");
  EXPECT_TRUE(m->batch_continues);
  // While the batch is written every slot fills again, and a new one appears.
  q.push_live("c", msg("c1"));
  m = q.pop();
  EXPECT_EQ(*m->message, "a1");
  EXPECT_TRUE(m->batch_continues);
  q.push_live("a", msg("a2"));
  m = q.pop();
  EXPECT_EQ(*m->message, "b1");
  EXPECT_FALSE(m->batch_continues) << "the batch of three ends here although c1 and a2 wait";
  // The next batch: what is queued now.
  m = q.pop();
  EXPECT_EQ(*m->message, "c1");
  EXPECT_TRUE(m->batch_continues);
  m = q.pop();
  EXPECT_EQ(*m->message, "a2");
  EXPECT_FALSE(m->batch_continues);
  EXPECT_FALSE(q.pop());
}

// A live slot dropped (an unsubscription) during a batch: the batch ends with the queue, and
// never says more follow when nothing does.
TEST(SendQueue, ABatchNeverOutlastsTheQueue) {
  SendQueue q({10, 1000});
  q.push_live("a", msg("a1"));
  q.push_live("b", msg("b1"));
  q.push_live("c", msg("c1"));
  EXPECT_TRUE(q.pop()->batch_continues);
  q.drop_live("c");
  const auto m = q.pop();
  EXPECT_EQ(*m->message, "b1");
  EXPECT_FALSE(m->batch_continues);
  q.push_live("d", msg("d1"));
  EXPECT_FALSE(q.pop()->batch_continues);  // a batch of its own
  q.push_live("e", msg("e1"));
  q.push_live("f", msg("f1"));
  EXPECT_TRUE(q.pop()->batch_continues);
  q.clear();
  q.push_live("g", msg("g1"));
  EXPECT_FALSE(q.pop()->batch_continues);
}

TEST(TokenBucketTest, BurstThenRate) {
  const auto t0 = TokenBucket::Clock::time_point{};
  TokenBucket b(10, 3, t0);
  EXPECT_TRUE(b.try_take(t0));
  EXPECT_TRUE(b.try_take(t0));
  EXPECT_TRUE(b.try_take(t0));
  EXPECT_FALSE(b.try_take(t0));
  EXPECT_FALSE(b.try_take(t0 + std::chrono::milliseconds(50)));  // half a token
  EXPECT_TRUE(b.try_take(t0 + std::chrono::milliseconds(100)));
  EXPECT_FALSE(b.try_take(t0 + std::chrono::milliseconds(100)));
  // Saving up stops at the burst.
  const auto later = t0 + std::chrono::seconds(60);
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(b.try_take(later));
  EXPECT_FALSE(b.try_take(later));
}

struct Recorder : NotificationHub::Subscriber {
  std::vector<std::pair<std::string, json>> got;
  void deliver(const std::string& sub, api::DeliveryClass, NotificationHub::Message m) override {
    got.emplace_back(sub, json::parse(*m));
  }
};

TEST(NotificationHubTest, HeldUntilActivatedThenInOrder) {
  NotificationHub hub;
  auto r = std::make_shared<Recorder>();
  hub.add(1, "s1", "events", api::DeliveryClass::Event, r);
  hub.publish("events", {{"seq", 1}});
  hub.publish("events", {{"seq", 2}});
  EXPECT_TRUE(r->got.empty());
  hub.activate(1, "s1");
  hub.publish("events", {{"seq", 3}});
  ASSERT_EQ(r->got.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(r->got[i].first, "s1");
    EXPECT_EQ(r->got[i].second["method"], "event");
    EXPECT_EQ(r->got[i].second["params"]["subscription"], "s1");
    EXPECT_EQ(r->got[i].second["params"]["result"]["seq"], i + 1);
  }
}

TEST(NotificationHubTest, LiveDataHeldOnlyAsTheLatest) {
  NotificationHub hub;
  auto r = std::make_shared<Recorder>();
  hub.add(1, "s1", "stream/d/raw", api::DeliveryClass::LiveData, r);
  for (int i = 1; i <= 5; ++i) hub.publish("stream/d/raw", {{"seq", i}});
  hub.activate(1, "s1");
  ASSERT_EQ(r->got.size(), 1u);
  EXPECT_EQ(r->got[0].second["method"], "stream.data");
  EXPECT_EQ(r->got[0].second["params"]["result"]["seq"], 5);
}

TEST(NotificationHubTest, TopicsClientsAndRemoval) {
  NotificationHub hub;
  auto a = std::make_shared<Recorder>();
  auto b = std::make_shared<Recorder>();
  hub.add(1, "s1", "events", api::DeliveryClass::Event, a);
  hub.add(1, "s2", "events/dev1", api::DeliveryClass::Event, a);
  hub.add(2, "s1", "events", api::DeliveryClass::Event, b);
  for (auto [c, s] : {std::pair{1, "s1"}, {1, "s2"}, {2, "s1"}}) hub.activate(c, s);
  EXPECT_EQ(hub.subscription_count(), 3u);
  EXPECT_EQ(hub.subscription_count(1), 2u);

  hub.publish_event("dev1", {{"type", "stateChanged"}});
  ASSERT_EQ(a->got.size(), 2u);  // once per subscription, each with its own id
  EXPECT_EQ(a->got[0].second["params"]["result"]["device"], "dev1");
  EXPECT_TRUE(a->got[0].second["params"]["result"]["time"].is_string());
  ASSERT_EQ(b->got.size(), 1u);
  hub.publish_event("dev2", {{"type", "x"}});
  EXPECT_EQ(a->got.size(), 3u);  // only the all-events subscription
  EXPECT_EQ(b->got.size(), 2u);

  EXPECT_FALSE(hub.remove(1, "s1", api::DeliveryClass::LiveData));  // wrong class
  EXPECT_TRUE(hub.remove(1, "s1", api::DeliveryClass::Event));
  EXPECT_FALSE(hub.remove(1, "s1", api::DeliveryClass::Event));
  hub.remove_client(2);
  EXPECT_EQ(hub.subscription_count(), 1u);
  EXPECT_FALSE(hub.has_subscribers("events"));
  EXPECT_EQ(hub.publish("events", {{"type", "x"}}), 0u);
}

TEST(NotificationHubTest, GoneSubscribersAreSkipped) {
  NotificationHub hub;
  {
    auto r = std::make_shared<Recorder>();
    hub.add(1, "s1", "events", api::DeliveryClass::Event, r);
    hub.activate(1, "s1");
  }
  EXPECT_EQ(hub.publish("events", {{"seq", 1}}), 0u);
}

}  // namespace
}  // namespace shimmercal::server
