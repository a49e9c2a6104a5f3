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
  if (empty()) {
    batch_left_ = 0;
    return std::nullopt;
  }
  if (batch_left_ == 0) batch_left_ = control_.size() + live_order_.size();
  Item item;
  if (!control_.empty()) {
    item.message = std::move(control_.front());
    control_.pop_front();
    control_bytes_ -= item.message->size();
  } else {
    const auto it = live_.find(live_order_.front());
    live_order_.pop_front();
    item.message = std::move(it->second);
    item.live = true;
    live_.erase(it);
  }
  --batch_left_;
  // A dropped live slot may have shrunk the batch: it never outlasts the queue.
  if (empty()) batch_left_ = 0;
  item.batch_continues = batch_left_ > 0;
  return item;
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
  batch_left_ = 0;
}

}  // namespace shimmercal::server
