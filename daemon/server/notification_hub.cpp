#include "daemon/server/notification_hub.hpp"

#include <algorithm>

#include "api/jsonrpc.hpp"
#include "daemon/server/iso_time.hpp"

namespace shimmercal::server {
namespace {

const char* method_for(api::DeliveryClass d) { return d == api::DeliveryClass::Event ? "event" : "stream.data"; }

}  // namespace

void NotificationHub::add(uint64_t client, const std::string& subscription, const std::string& topic,
                          api::DeliveryClass delivery, std::weak_ptr<Subscriber> subscriber) {
  std::lock_guard lock(mutex_);
  Key key{client, subscription};
  entries_[key] = Entry{topic, delivery, std::move(subscriber), false, {}};
  by_topic_[topic].push_back(std::move(key));
}

void NotificationHub::activate(uint64_t client, const std::string& subscription) {
  std::vector<std::shared_ptr<Subscriber>> keep_alive;  // released after the lock (see publish)
  std::lock_guard lock(mutex_);
  const auto it = entries_.find(Key{client, subscription});
  if (it == entries_.end() || it->second.active) return;
  Entry& e = it->second;
  e.active = true;
  if (auto s = e.subscriber.lock()) {
    for (auto& m : e.pending) s->deliver(subscription, e.delivery, std::move(m));
    keep_alive.push_back(std::move(s));
  }
  e.pending.clear();
  e.pending.shrink_to_fit();
}

void NotificationHub::erase_locked(std::map<Key, Entry>::iterator it) {
  auto topic_it = by_topic_.find(it->second.topic);
  if (topic_it != by_topic_.end()) {
    auto& keys = topic_it->second;
    keys.erase(std::remove(keys.begin(), keys.end(), it->first), keys.end());
    if (keys.empty()) by_topic_.erase(topic_it);
  }
  entries_.erase(it);
}

bool NotificationHub::remove(uint64_t client, const std::string& subscription, api::DeliveryClass delivery) {
  std::lock_guard lock(mutex_);
  const auto it = entries_.find(Key{client, subscription});
  if (it == entries_.end() || it->second.delivery != delivery) return false;
  erase_locked(it);
  return true;
}

void NotificationHub::remove_client(uint64_t client) {
  std::lock_guard lock(mutex_);
  auto it = entries_.lower_bound(Key{client, std::string()});
  while (it != entries_.end() && it->first.first == client) erase_locked(it++);
}

std::size_t NotificationHub::publish(const std::string& topic, const nlohmann::json& result) {
  if (!has_subscribers(topic)) return 0;  // nothing to serialise for
  return publish_text(topic, api::to_text(result));
}

std::size_t NotificationHub::publish_text(const std::string& topic, std::string_view text) {
  // Subscribers locked below are released only after the mutex: the last reference to a
  // session may be dropped here, and its destructor calls remove_client().
  std::vector<std::shared_ptr<Subscriber>> keep_alive;
  std::lock_guard lock(mutex_);
  const auto topic_it = by_topic_.find(topic);
  if (topic_it == by_topic_.end()) return 0;
  std::size_t delivered = 0;
  for (const Key& key : topic_it->second) {
    Entry& e = entries_.at(key);
    auto message = std::make_shared<const std::string>(
        api::make_subscription_notification(method_for(e.delivery), key.second, text));
    if (!e.active) {
      if (e.delivery == api::DeliveryClass::LiveData) e.pending.clear();  // latest wins here too
      if (e.pending.size() >= pending_limit_) {
        e.pending.erase(e.pending.begin());
        ++pending_overflows_;
      }
      e.pending.push_back(std::move(message));
      continue;
    }
    auto s = e.subscriber.lock();
    if (!s) continue;  // the session is going away; its destructor removes the entries
    s->deliver(key.second, e.delivery, std::move(message));
    keep_alive.push_back(std::move(s));
    ++delivered;
  }
  return delivered;
}

void NotificationHub::publish_event(std::string_view device, nlohmann::json event) {
  if (!event.contains("time")) event["time"] = iso8601_utc(std::chrono::system_clock::now());
  if (!device.empty()) event["device"] = std::string(device);
  publish(api::events_topic(""), event);
  if (!device.empty()) publish(api::events_topic(device), event);
}

std::size_t NotificationHub::subscription_count() const {
  std::lock_guard lock(mutex_);
  return entries_.size();
}

std::size_t NotificationHub::subscription_count(uint64_t client) const {
  std::lock_guard lock(mutex_);
  std::size_t n = 0;
  for (auto it = entries_.lower_bound(Key{client, std::string()}); it != entries_.end() && it->first.first == client; ++it) ++n;
  return n;
}

bool NotificationHub::has_subscribers(const std::string& topic) const {
  std::lock_guard lock(mutex_);
  return by_topic_.count(topic) != 0;
}

uint64_t NotificationHub::pending_overflows() const {
  std::lock_guard lock(mutex_);
  return pending_overflows_;
}

}  // namespace shimmercal::server
