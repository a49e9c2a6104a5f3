#pragma once
// What a method handler knows about its caller, and what the transport offers it. The
// transport (daemon/server) implements these interfaces; api/ only declares them, so the
// method table can be tested with in-memory clients.
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <string_view>

#include "core/util/error.hpp"

namespace shimmercal::api {

enum class Transport { Http, WebSocket };

// How a subscription's notifications travel when the client reads slowly.
enum class DeliveryClass {
  Event,     // never dropped; a client that cannot keep up is disconnected (close 1008)
  LiveData,  // latest wins: an unsent batch is replaced by the next one of its subscription
};

// Topic names shared by the subscribe methods and the publishers in the daemon.
std::string events_topic(std::string_view device);  // "events" (all) or "events/<device>"
std::string stream_topic(std::string_view device, std::string_view kind);  // "stream/<device>/<kind>"

// Push notifications of one WebSocket client. Thread-safe.
class NotificationChannel {
 public:
  virtual ~NotificationChannel() = default;
  // Registers a subscription and returns its id. Its notifications are held back until
  // activate(), which the subscribe method arranges to run right after its reply has been
  // queued, so a client never sees a notification for an id it has not received yet.
  virtual Result<std::string> subscribe(const std::string& topic, DeliveryClass delivery) = 0;
  virtual void activate(const std::string& subscription) = 0;
  // False when this client has no such subscription of that class.
  virtual bool unsubscribe(const std::string& subscription, DeliveryClass delivery) = 0;
};

class ClientSession {
 public:
  virtual ~ClientSession() = default;
  virtual uint64_t client_id() const = 0;
  virtual Transport transport() const = 0;
  virtual std::string peer() const = 0;  // "127.0.0.1:50312", for logs
  virtual bool authenticated() const = 0;
  virtual void set_authenticated() = 0;
  // Takes one call from the client's rate budget; an Error (rateLimited) when it is spent.
  virtual Result<void> admit_call() = 0;
  // Null when the transport cannot push (HTTP).
  virtual NotificationChannel* notifications() = 0;

  // What the leases this client takes hold on to (api::Caller::alive): it expires with the
  // session, or earlier through end_leases(), which a transport calls before it writes the
  // last response of a connection, so a client that has read that reply can never find the
  // device still held by its own finished connection.
  std::weak_ptr<const void> lease_token() const {
    std::lock_guard lock(lease_mutex_);
    return lease_token_;
  }

 protected:
  void end_leases() {
    std::lock_guard lock(lease_mutex_);
    lease_token_.reset();
  }

 private:
  mutable std::mutex lease_mutex_;
  std::shared_ptr<const void> lease_token_ = std::make_shared<char>();
};

}  // namespace shimmercal::api
