#pragma once
// A list of subscribers (sample sinks, event listeners) that one thread walks while others
// add and remove: copy on write, so walking holds no lock and never sees a half-changed list.
// The walk holds its version of the list (for_each), so a change during it frees nothing.
#include <cstdint>
#include <memory>
#include <mutex>
#include <utility>
#include <vector>

namespace shimmercal::devices {

template <class T>
class SubscriberList {
 public:
  using Items = std::vector<std::pair<uint64_t, std::shared_ptr<T>>>;

  uint64_t add(std::shared_ptr<T> item) {
    std::lock_guard lock(mutex_);
    auto next = std::make_shared<Items>(*items_);
    const uint64_t id = next_id_++;
    next->emplace_back(id, std::move(item));
    items_ = std::move(next);
    return id;
  }

  void remove(uint64_t id) {
    std::lock_guard lock(mutex_);
    auto next = std::make_shared<Items>(*items_);
    std::erase_if(*next, [id](const auto& e) { return e.first == id; });
    items_ = std::move(next);
  }

  // Calls f(subscriber) for each one of the list as it is now, holding that version for the
  // walk. (`for (auto& e : *current())` would not: the temporary snapshot dies before the
  // loop runs, and a concurrent add or remove then frees the vector under it.)
  template <class F>
  void for_each(F&& f) const {
    const std::shared_ptr<const Items> snapshot = current();
    for (const auto& entry : *snapshot) f(*entry.second);
  }

 private:
  std::shared_ptr<const Items> current() const {
    std::lock_guard lock(mutex_);
    return items_;
  }

  mutable std::mutex mutex_;
  std::shared_ptr<const Items> items_ = std::make_shared<Items>();
  uint64_t next_id_ = 1;
};

}  // namespace shimmercal::devices
