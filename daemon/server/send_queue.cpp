#include "daemon/server/send_queue.hpp"

#include <algorithm>

namespace shimmercal::server {

bool SendQueue::push_control(Message m) {
  if (control_.size() + 1 > limits_.max_control_messages) return false;
  if (control_bytes_ + m->size() > limits_.max_control_bytes) return false;
  control_bytes_ += m->size();
  control_.push_back(std::move(m));
  return true;
}

bool SendQueue::push_live(const std::string& key, Message m) {
  auto [it, inserted] = live_.try_emplace(key, m);
  if (inserted) {
    live_order_.push_back(key);
    return false;
  }
  it->second = std::move(m);  // keeps its place in the order
  return true;
}

std::optional<SendQueue::Item> SendQueue::pop() {
  if (!control_.empty()) {
    Message m = std::move(control_.front());
    control_.pop_front();
    control_bytes_ -= m->size();
    return Item{std::move(m), false};
  }
  if (!live_order_.empty()) {
    const auto it = live_.find(live_order_.front());
    live_order_.pop_front();
    Message m = std::move(it->second);
    live_.erase(it);
    return Item{std::move(m), true};
  }
  return std::nullopt;
}

void SendQueue::drop_live(const std::string& key) {
  if (live_.erase(key) == 0) return;
  live_order_.erase(std::remove(live_order_.begin(), live_order_.end(), key), live_order_.end());
}

void SendQueue::clear() {
  control_.clear();
  control_bytes_ = 0;
  live_.clear();
  live_order_.clear();
}

}  // namespace shimmercal::server
