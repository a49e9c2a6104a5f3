#pragma once
// Topics -> subscriptions. Publishers (devices, calibration, the test source) publish a
// result to a topic from any thread; the hub serialises it once, wraps it per subscription
// (each carries its own id) and hands it to the subscriber, which moves it onto its own
// strand. A subscription starts inactive: what is published before activate() is held and
// released in order on activation, which the subscribe method triggers once its reply is
// queued, so no client sees a notification for an id it does not know yet.
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <unordered_map>
#include <vector>

#include "api/client.hpp"

namespace shimmercal::server {

class NotificationHub {
 public:
  using Message = std::shared_ptr<const std::string>;

  class Subscriber {
   public:
    virtual ~Subscriber() = default;
    // Called with the hub's lock held: hand the message over (post it) and return.
    virtual void deliver(const std::string& subscription, api::DeliveryClass delivery, Message message) = 0;
  };

  // `pending_limit`: notifications held per inactive subscription (it is inactive only
  // between the subscribe call and the queueing of its reply).
  explicit NotificationHub(std::size_t pending_limit = 4096) : pending_limit_(pending_limit) {}

  void add(uint64_t client, const std::string& subscription, const std::string& topic, api::DeliveryClass delivery,
           std::weak_ptr<Subscriber> subscriber);
  void activate(uint64_t client, const std::string& subscription);
  bool remove(uint64_t client, const std::string& subscription, api::DeliveryClass delivery);
  void remove_client(uint64_t client);

  // Publishes `result` to the subscribers of `topic` as an "event" or "stream.data"
  // notification (by each subscription's delivery class). Returns how many received it.
  std::size_t publish(const std::string& topic, const nlohmann::json& result);
  // The same with the result already serialised (a publisher that writes its text itself).
  std::size_t publish_text(const std::string& topic, std::string_view result_json);
  // An event {type, device?, time, ...} to the "events" topic and to "events/<device>".
  // `time` is set to now when absent.
  void publish_event(std::string_view device, nlohmann::json event);

  std::size_t subscription_count() const;
  std::size_t subscription_count(uint64_t client) const;
  bool has_subscribers(const std::string& topic) const;
  uint64_t pending_overflows() const;

 private:
  using Key = std::pair<uint64_t, std::string>;
  struct Entry {
    std::string topic;
    api::DeliveryClass delivery;
    std::weak_ptr<Subscriber> subscriber;
    bool active = false;
    std::vector<Message> pending;
  };

  void erase_locked(std::map<Key, Entry>::iterator it);

  std::size_t pending_limit_;
  mutable std::mutex mutex_;
  std::map<Key, Entry> entries_;
  std::unordered_map<std::string, std::vector<Key>> by_topic_;
  uint64_t pending_overflows_ = 0;
};

}  // namespace shimmercal::server
