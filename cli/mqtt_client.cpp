// The synchronous lab client (mqtt_client.hpp).
#include "cli/mqtt_client.hpp"

#include <fmt/format.h>
#include <mosquitto.h>
#include <mqtt_protocol.h>

#include <fstream>
#include <mutex>
#include <random>
#include <sstream>

namespace shimmercal::cli {

using nlohmann::json;

namespace {

std::string random_hex(std::size_t n) {
  std::random_device rd;
  std::string out;
  for (std::size_t i = 0; i < n; ++i) out += "0123456789abcdef"[rd() % 16];
  return out;
}

Error broker_error(const BrokerOptions& o, const std::string& what) {
  return make_error("brokerUnreachable", fmt::format("MQTT broker {}: {}", o.url.to_string(), what),
                    "is the broker running there? give its address with --mqtt mqtt://HOST:PORT");
}

}  // namespace

Result<BrokerOptions> broker_options(const std::string& url, const std::optional<std::string>& ca_file,
                                     const std::optional<std::string>& credentials_file) {
  BrokerOptions o;
  auto u = lab::parse_mqtt_url(url);
  if (!u) return u.error();
  o.url = *u;
  if (ca_file) o.ca_file = *ca_file;
  if (o.url.tls && o.ca_file.empty())
    return make_error("invalidUrl", "mqtts:// needs --ca-file", "give the CA certificate that signed the broker's");
  if (credentials_file) {
    std::ifstream in(*credentials_file);
    if (!in) {
      return make_error("invalidCredentials", fmt::format("cannot read the credentials file {}", *credentials_file),
                        "it holds the username on its first line and the password on its second");
    }
    std::getline(in, o.username);
    std::getline(in, o.password);
    for (auto* s : {&o.username, &o.password})
      if (!s->empty() && s->back() == '\r') s->pop_back();
    if (o.username.empty())
      return make_error("invalidCredentials", fmt::format("the credentials file {} has no username", *credentials_file),
                        "write the username on the first line and the password on the second");
  }
  return o;
}

struct BrokerClient::Callbacks {
  static void on_connect(mosquitto*, void* self, int rc, int, const mosquitto_property*) {
    auto* c = static_cast<BrokerClient*>(self);
    c->connack_rc_ = rc;
    c->connected_ = rc == 0;
  }
  static void on_disconnect(mosquitto*, void* self, int, const mosquitto_property*) {
    static_cast<BrokerClient*>(self)->connected_ = false;
  }
  static void on_subscribe(mosquitto*, void* self, int mid, int count, const int* granted, const mosquitto_property*) {
    auto* c = static_cast<BrokerClient*>(self);
    if (mid == c->pending_mid_) c->suback_rc_ = count > 0 ? granted[0] : 0x80;
  }
  static void on_publish(mosquitto*, void* self, int mid, int reason, const mosquitto_property*) {
    auto* c = static_cast<BrokerClient*>(self);
    if (mid == c->pending_mid_) c->puback_rc_ = reason;
  }
  static void on_message(mosquitto*, void* self, const mosquitto_message* m, const mosquitto_property* props) {
    auto* c = static_cast<BrokerClient*>(self);
    BrokerMessage msg;
    msg.topic = m->topic;
    if (m->payloadlen > 0) msg.payload.assign(static_cast<const char*>(m->payload), std::size_t(m->payloadlen));
    msg.retained = m->retain;
    void* value = nullptr;
    uint16_t len = 0;
    if (mosquitto_property_read_binary(props, MQTT_PROP_CORRELATION_DATA, &value, &len, false) && value) {
      msg.correlation_data.assign(static_cast<const char*>(value), len);
      std::free(value);
    }
    c->messages_.push_back(std::move(msg));
  }
};

BrokerClient::BrokerClient(BrokerOptions options) : options_(std::move(options)) {}

BrokerClient::~BrokerClient() {
  if (mosq_) {
    if (connected_) {
      mosquitto_disconnect(mosq_);
      mosquitto_loop(mosq_, 10, 1);
    }
    mosquitto_destroy(mosq_);
  }
}

Result<std::unique_ptr<BrokerClient>> BrokerClient::connect(BrokerOptions options, std::chrono::milliseconds timeout) {
  static std::once_flag once;
  std::call_once(once, [] { mosquitto_lib_init(); });
  if (options.client_id.empty()) options.client_id = "shimmercal-lab-" + random_hex(12);
  std::unique_ptr<BrokerClient> c(new BrokerClient(std::move(options)));
  const BrokerOptions& o = c->options_;
  c->mosq_ = mosquitto_new(o.client_id.c_str(), true, c.get());
  if (!c->mosq_) return make_error("brokerUnreachable", "cannot create an MQTT client");
  mosquitto_int_option(c->mosq_, MOSQ_OPT_PROTOCOL_VERSION, MQTT_PROTOCOL_V5);
  mosquitto_int_option(c->mosq_, MOSQ_OPT_TCP_NODELAY, 1);  // each request is one small write
  if (!o.username.empty())
    mosquitto_username_pw_set(c->mosq_, o.username.c_str(), o.password.empty() ? nullptr : o.password.c_str());
  if (o.url.tls && mosquitto_tls_set(c->mosq_, o.ca_file.c_str(), nullptr, nullptr, nullptr, nullptr) != MOSQ_ERR_SUCCESS)
    return make_error("invalidUrl", fmt::format("cannot use the CA file {}", o.ca_file));
  mosquitto_connect_v5_callback_set(c->mosq_, &Callbacks::on_connect);
  mosquitto_disconnect_v5_callback_set(c->mosq_, &Callbacks::on_disconnect);
  mosquitto_subscribe_v5_callback_set(c->mosq_, &Callbacks::on_subscribe);
  mosquitto_publish_v5_callback_set(c->mosq_, &Callbacks::on_publish);
  mosquitto_message_v5_callback_set(c->mosq_, &Callbacks::on_message);
  const int rc = mosquitto_connect(c->mosq_, o.url.host.c_str(), o.url.port, 30);
  if (rc != MOSQ_ERR_SUCCESS)
    return broker_error(o, rc == MOSQ_ERR_ERRNO ? std::string(std::strerror(errno)) : mosquitto_strerror(rc));
  BrokerClient* raw = c.get();
  if (!c->run_until([raw] { return raw->connack_rc_ >= 0; }, timeout))
    return broker_error(o, fmt::format("no CONNACK within {} ms", timeout.count()));
  if (c->connack_rc_ != 0) {
    return make_error("brokerRefused",
                      fmt::format("MQTT broker {} refused the connection: {}", o.url.to_string(),
                                  mosquitto_reason_string(c->connack_rc_)),
                      "check --credentials-file and the broker's password file");
  }
  return c;
}

bool BrokerClient::run_until(const std::function<bool()>& done, std::chrono::milliseconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (!done()) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) return false;
    const int rc = mosquitto_loop(mosq_, int(std::min<long>(left.count(), 50)), 1);
    if (rc != MOSQ_ERR_SUCCESS) {
      connected_ = false;
      if (connack_rc_ < 0) connack_rc_ = 0x80;  // a connection that never answered
      return done();
    }
  }
  return true;
}

Result<void> BrokerClient::subscribe(const std::string& filter, std::chrono::milliseconds timeout) {
  suback_rc_.reset();
  int mid = 0;
  if (const int rc = mosquitto_subscribe_v5(mosq_, &mid, filter.c_str(), 1, 0, nullptr); rc != MOSQ_ERR_SUCCESS)
    return broker_error(options_, fmt::format("subscribing to {}: {}", filter, mosquitto_strerror(rc)));
  pending_mid_ = mid;
  if (!run_until([this] { return suback_rc_.has_value(); }, timeout))
    return broker_error(options_, fmt::format("no SUBACK for {} within {} ms", filter, timeout.count()));
  if (*suback_rc_ >= 0x80) {
    return make_error("brokerRefused", fmt::format("the broker refused the subscription {}: {}", filter,
                                                   mosquitto_reason_string(*suback_rc_)),
                      "the broker's ACL does not let this user read there");
  }
  return {};
}

Result<json> BrokerClient::call(const std::string& prefix, const std::string& host, const std::string& method,
                                const json& params, const std::string& token, std::chrono::milliseconds timeout) {
  const std::string reply = lab::reply_topic(prefix, options_.client_id);
  if (reply_subscribed_ != reply) {
    if (auto r = subscribe(reply); !r) return r.error();
    reply_subscribed_ = reply;
  }
  const std::string correlation = fmt::format("{}-{}", options_.client_id, next_correlation_++);
  const json request = {{"jsonrpc", "2.0"}, {"id", 1}, {"method", method}, {"params", params}};
  const std::string body = request.dump();
  mosquitto_property* props = nullptr;
  mosquitto_property_add_string(&props, MQTT_PROP_RESPONSE_TOPIC, reply.c_str());
  mosquitto_property_add_binary(&props, MQTT_PROP_CORRELATION_DATA, correlation.data(), uint16_t(correlation.size()));
  if (!token.empty())
    mosquitto_property_add_string_pair(&props, MQTT_PROP_USER_PROPERTY, std::string(lab::kTokenProperty).c_str(),
                                       token.c_str());
  puback_rc_.reset();
  int mid = 0;
  const lab::Topics topics{prefix, host};
  const int rc = mosquitto_publish_v5(mosq_, &mid, topics.rpc().c_str(), int(body.size()), body.data(), 1, false, props);
  mosquitto_property_free_all(&props);
  if (rc != MOSQ_ERR_SUCCESS) return broker_error(options_, fmt::format("publishing: {}", mosquitto_strerror(rc)));
  pending_mid_ = mid;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  const auto matching = [&]() -> std::optional<BrokerMessage> {
    for (auto it = messages_.begin(); it != messages_.end(); ++it) {
      if (it->topic == reply && it->correlation_data == correlation) {
        BrokerMessage m = std::move(*it);
        messages_.erase(it);
        return m;
      }
    }
    return std::nullopt;
  };
  std::optional<BrokerMessage> answer;
  const bool got = run_until(
      [&] {
        if (puback_rc_ && *puback_rc_ >= 0x80) return true;
        answer = matching();
        return answer.has_value();
      },
      std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now()));
  if (puback_rc_ && *puback_rc_ >= 0x80) {
    return make_error("brokerRefused",
                      fmt::format("the broker refused the request to {}: {}", topics.rpc(),
                                  mosquitto_reason_string(*puback_rc_)),
                      "the broker's ACL does not let this user publish there");
  }
  if (!got || !answer) {
    return make_error("noResponse", fmt::format("no response from host {} within {} ms", host, timeout.count()),
                      "is the host online (shimmercal lab), does it have a token configured (MQTT RPC is off "
                      "without one), and may this user publish to its rpc topic?");
  }
  json response = json::parse(answer->payload, nullptr, false);
  if (!response.is_object())
    return make_error("invalidResponse", fmt::format("host {} answered with something that is not JSON-RPC", host));
  return response;
}

}  // namespace shimmercal::cli
