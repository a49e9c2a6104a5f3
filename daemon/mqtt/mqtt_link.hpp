#pragma once
// The daemon's one connection to the lab's MQTT broker (libmosquitto, MQTT 5), driven by the
// daemon's own event loop: libmosquitto's socket is watched by an Asio descriptor on a strand,
// mosquitto_loop_read / _write run on readiness and mosquitto_loop_misc on a timer; no thread of
// libmosquitto's. It reconnects with backoff and never blocks its callers: publish() only queues.
//
// What is not yet written to the socket is bounded (`max_queued`): for QoS 0 libmosquitto's
// on_publish fires once the packet is written, so the count of publishes without it is what the
// broker has not taken. Three classes of message share the bound:
//   retained state (status, devices, solutions): latest per topic, kept until there is room;
//   control (RPC responses, events): a FIFO, dropped beyond the bound;
//   data: written when there is room, dropped otherwise.
// Every drop is counted in shimmercal_mqtt_dropped_total{reason}.
// Asio stays in mqtt_link.cpp; this header is free of it and of libmosquitto.
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "api/dispatcher.hpp"
#include "core/lab/lab_topics.hpp"
#include "daemon/server/metrics.hpp"

namespace boost::asio {
class io_context;
}

namespace shimmercal::mqtt {

struct LinkOptions {
  lab::MqttUrl url;
  std::string ca_file;  // mqtts:// only
  std::string username;  // empty: none
  std::string password;
  std::string client_id;
  int keepalive_s = 10;
  // The last will: published (retained) by the broker when the connection dies without a
  // DISCONNECT.
  std::string will_topic;
  std::string will_payload;
  std::size_t max_queued = 1024;
  std::chrono::milliseconds backoff_min{500};
  std::chrono::milliseconds backoff_max{30000};
  std::chrono::milliseconds connack_timeout{10000};
};

struct Message {
  std::string topic;
  std::string payload;
  bool retained = false;
  std::string response_topic;  // MQTT 5 request/response
  std::string correlation_data;
  std::vector<std::pair<std::string, std::string>> user_properties;
};

enum class MessageClass { Retained, Control, Data };

class Link {
 public:
  // `connect_runner` runs mosquitto_connect_async, whose DNS lookup blocks, off the event loop
  // (the daemon's blocking worker).
  Link(boost::asio::io_context& io, LinkOptions options, api::BlockingRunner connect_runner,
       server::MetricsRegistry& metrics);
  ~Link();
  Link(const Link&) = delete;
  Link& operator=(const Link&) = delete;

  // Handlers run on the link's strand. on_connected: after every accepted CONNACK (subscribe
  // and republish there); on_message: every message of a subscription.
  void on_connected(std::function<void()> handler);
  void on_message(std::function<void(const Message&)> handler);

  void start();
  // Writes what is queued (at most `flush_timeout`), sends DISCONNECT (no last will), then
  // runs `done` on the event loop. Nothing is sent afterwards.
  void stop(std::chrono::milliseconds flush_timeout, std::function<void()> done);

  // Thread-safe; never blocks. Dropped (and counted) when the link is down or the bound is
  // reached, except retained state, which waits for the next connection (latest per topic).
  void publish(std::string topic, std::string payload, MessageClass cls, std::string correlation_data = {});
  // Subscriptions are made again after every reconnection. `no_local`: our own publications
  // are not echoed back.
  void subscribe(std::string filter, bool no_local);

  bool connected() const;

 private:
  struct Impl;
  std::shared_ptr<Impl> impl_;
};

}  // namespace shimmercal::mqtt
