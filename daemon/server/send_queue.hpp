#pragma once
// The outgoing queue of one WebSocket client, with two classes of message:
//  - control (responses and events): FIFO, bounded in count and bytes, never dropped; when
//    it would overflow the caller closes the client (1008) instead of losing a message;
//  - live data: one slot per subscription, latest wins; a batch not yet written is replaced
//    by the next one of the same subscription, so a slow reader sees fresh data, not a
//    growing backlog.
// Control messages go first. Pure logic: the session calls it on its strand.
//
// Messages also leave in batches (one socket write each, gathering_socket.hpp): a batch is
// what was queued when it began, so one that arrives while a batch is being written waits for
// the next. Without that bound a queue that refills as fast as it drains (a busy daemon, many
// streaming subscriptions) never ended its batch, and the client got nothing until the
// gathered bytes reached their cap: every fast reader of a CPU-starved daemon at once saw
// 30 s of silence.
#include <cstddef>
#include <deque>
#include <map>
#include <memory>
#include <optional>
#include <string>

namespace shimmercal::server {

class SendQueue {
 public:
  using Message = std::shared_ptr<const std::string>;
  struct Limits {
    std::size_t max_control_messages = 256;
    std::size_t max_control_bytes = 8u << 20;
  };

  explicit SendQueue(Limits limits) : limits_(limits) {}

  // False (and nothing queued) when the message would exceed a control limit.
  [[nodiscard]] bool push_control(Message m);
  // True when it replaced an unsent batch of the same key (a coalesced, i.e. dropped, one).
  bool push_live(const std::string& key, Message m);
  struct Item {
    Message message;
    bool live = false;
    bool batch_continues = false;  // more of this message's batch follow it
  };
  // The next message to write: control first, then live slots in the order they filled.
  std::optional<Item> pop();
  void drop_live(const std::string& key);
  void clear();

  bool empty() const { return control_.empty() && live_order_.empty(); }
  std::size_t control_count() const { return control_.size(); }
  std::size_t control_bytes() const { return control_bytes_; }
  std::size_t live_count() const { return live_order_.size(); }

 private:
  Limits limits_;
  std::deque<Message> control_;
  std::size_t control_bytes_ = 0;
  std::map<std::string, Message, std::less<>> live_;
  std::deque<std::string> live_order_;  // keys with a pending batch, each once
  std::size_t batch_left_ = 0;          // messages of the current batch not yet popped
};

}  // namespace shimmercal::server
