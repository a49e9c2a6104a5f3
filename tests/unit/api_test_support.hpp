#pragma once
// In-memory peers for api/ tests: a client session with a recording notification channel,
// and a synchronous way to run a message through the dispatcher.
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "api/dispatcher.hpp"

namespace shimmercal::api::testing {

struct MemoryChannel : NotificationChannel {
  struct Sub {
    std::string topic;
    DeliveryClass delivery;
    bool active = false;
  };
  std::map<std::string, Sub> subs;
  int next = 1;
  std::size_t max = 4;

  Result<std::string> subscribe(const std::string& topic, DeliveryClass delivery) override {
    if (subs.size() >= max) return make_error("tooManySubscriptions", "full");
    std::string id = "s" + std::to_string(next++);
    subs[id] = Sub{topic, delivery, false};
    return id;
  }
  void activate(const std::string& id) override { subs.at(id).active = true; }
  bool unsubscribe(const std::string& id, DeliveryClass delivery) override {
    auto it = subs.find(id);
    if (it == subs.end() || it->second.delivery != delivery) return false;
    subs.erase(it);
    return true;
  }
};

struct MemoryClient : ClientSession {
  bool is_authenticated = true;
  bool websocket = true;
  int budget = 1000000;  // calls admitted before rateLimited
  MemoryChannel channel;

  uint64_t client_id() const override { return 7; }
  Transport transport() const override { return websocket ? Transport::WebSocket : Transport::Http; }
  std::string peer() const override { return "memory"; }
  bool authenticated() const override { return is_authenticated; }
  void set_authenticated() override { is_authenticated = true; }
  Result<void> admit_call() override {
    if (budget <= 0) return make_error("rateLimited", "too many requests", "slow down");
    --budget;
    return {};
  }
  NotificationChannel* notifications() override { return websocket ? &channel : nullptr; }
};

// The reply of a message whose handlers complete synchronously. nullopt: nothing was sent
// yet (an asynchronous handler still holds its Responder). A Reply with empty text: the
// dispatcher answered with nothing (notifications).
inline std::optional<Reply> run(const Dispatcher& d, const std::string& text, const std::shared_ptr<ClientSession>& client) {
  auto out = std::make_shared<std::optional<Reply>>();
  d.handle(text, client, [out](Reply r) { *out = std::move(r); });
  return *out;
}

// The parsed reply text; null json when nothing is owed.
inline nlohmann::json run_json(const Dispatcher& d, const std::string& text, const std::shared_ptr<ClientSession>& client) {
  auto r = run(d, text, client);
  if (!r) throw std::runtime_error("no reply yet");
  if (r->text.empty()) return nullptr;
  return nlohmann::json::parse(r->text);
}

}  // namespace shimmercal::api::testing
