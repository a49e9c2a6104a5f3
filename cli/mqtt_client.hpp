#pragma once
// A small synchronous MQTT 5 client (libmosquitto, driven by the calling thread) for
// `shimmercal lab` and the lab's tests: connect, subscribe, collect messages, and JSON-RPC
// calls to a host's PREFIX/HOST/rpc with a response topic and correlation data
// (docs/lab.md). Every wait is bounded by a timeout. Not thread-safe: one thread uses it.
#include <chrono>
#include <deque>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "core/lab/lab_topics.hpp"
#include "core/util/error.hpp"

struct mosquitto;

namespace shimmercal::cli {

struct BrokerOptions {
  lab::MqttUrl url;
  std::string ca_file;   // mqtts:// only
  std::string username;  // empty: anonymous
  std::string password;
  std::string client_id;  // empty: shimmercal-lab-<random>
};

// --mqtt URL, --ca-file FILE, --credentials-file FILE (username line, password line), as the
// daemon's mqtt_url, mqtt_ca_file and mqtt_credentials_file.
Result<BrokerOptions> broker_options(const std::string& url, const std::optional<std::string>& ca_file,
                                     const std::optional<std::string>& credentials_file);

struct BrokerMessage {
  std::string topic;
  std::string payload;
  bool retained = false;
  std::string correlation_data;
};

class BrokerClient {
 public:
  static Result<std::unique_ptr<BrokerClient>> connect(BrokerOptions options,
                                                       std::chrono::milliseconds timeout = std::chrono::seconds(5));
  ~BrokerClient();
  BrokerClient(const BrokerClient&) = delete;
  BrokerClient& operator=(const BrokerClient&) = delete;

  // Waits for the SUBACK; an Error when the broker refuses the filter (its ACL).
  Result<void> subscribe(const std::string& filter, std::chrono::milliseconds timeout = std::chrono::seconds(5));
  // Runs the network until `done()` is true or `timeout` passed; false on timeout.
  bool run_until(const std::function<bool()>& done, std::chrono::milliseconds timeout);
  // Every message received so far, oldest first (take what you need).
  std::deque<BrokerMessage>& messages() { return messages_; }

  // One JSON-RPC call to `host`: the whole response object ({result} or {error}). An Error
  // when no response came within `timeout` (noResponse: a wrong host, a host whose RPC is off,
  // or a request the broker's ACL refused), or the broker refused the request itself.
  Result<nlohmann::json> call(const std::string& prefix, const std::string& host, const std::string& method,
                              const nlohmann::json& params, const std::string& token,
                              std::chrono::milliseconds timeout = std::chrono::seconds(60));

  const std::string& client_id() const { return options_.client_id; }

 private:
  explicit BrokerClient(BrokerOptions options);
  struct Callbacks;

  BrokerOptions options_;
  mosquitto* mosq_ = nullptr;
  bool connected_ = false;
  int connack_rc_ = -1;
  std::optional<int> suback_rc_;   // of the last SUBSCRIBE: 0..2 granted, >= 0x80 refused
  std::optional<int> puback_rc_;   // of the last QoS 1 PUBLISH
  int pending_mid_ = -1;
  std::deque<BrokerMessage> messages_;
  std::string reply_subscribed_;  // the reply topic once subscribed
  uint64_t next_correlation_ = 1;
};

}  // namespace shimmercal::cli
