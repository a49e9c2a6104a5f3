#include "daemon/server/access.hpp"

#include <arpa/inet.h>
#include <fmt/format.h>
#include <netinet/in.h>
#include <sys/socket.h>

#include <algorithm>
#include <cctype>
#include <charconv>

namespace shimmercal::server {
namespace {

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t')) s.remove_suffix(1);
  return s;
}

// Splits "name:port", "[v6]:port", "name" into the name (IPv6 kept in brackets) and port.
bool split_host_port(std::string_view text, std::string& name, std::optional<uint16_t>& port) {
  port.reset();
  std::string_view rest;
  if (!text.empty() && text.front() == '[') {
    const auto close = text.find(']');
    if (close == std::string_view::npos) return false;
    name = lower(text.substr(0, close + 1));
    rest = text.substr(close + 1);
  } else {
    const auto colon = text.rfind(':');
    if (colon != std::string_view::npos && text.find(':') != colon) return false;  // bare IPv6 is not a Host
    name = lower(text.substr(0, colon));
    rest = colon == std::string_view::npos ? std::string_view() : text.substr(colon);
  }
  if (name.empty()) return false;
  if (rest.empty()) return true;
  if (rest.front() != ':' || rest.size() < 2) return false;
  unsigned value = 0;
  const auto digits = rest.substr(1);
  const auto [end, ec] = std::from_chars(digits.data(), digits.data() + digits.size(), value);
  if (ec != std::errc() || end != digits.data() + digits.size() || value > 65535) return false;
  port = static_cast<uint16_t>(value);
  return true;
}

}  // namespace

std::string ListenAddress::to_string() const {
  return host.find(':') != std::string::npos ? fmt::format("[{}]:{}", host, port) : fmt::format("{}:{}", host, port);
}

Result<ListenAddress> parse_listen_address(std::string_view text) {
  const auto bad = [&](std::string why) {
    return make_error("invalidConfig", fmt::format("listen address \"{}\": {}", text, why),
                      "write it as 127.0.0.1:8750 or [::1]:8750");
  };
  std::string name;
  std::optional<uint16_t> port;
  if (!split_host_port(text, name, port)) return bad("not ADDRESS:PORT");
  if (!port) return bad("the port is missing");
  if (name.front() == '[') name = name.substr(1, name.size() - 2);
  unsigned char buf[16];
  const bool v4 = inet_pton(AF_INET, name.c_str(), buf) == 1;
  const bool v6 = !v4 && inet_pton(AF_INET6, name.c_str(), buf) == 1;
  if (!v4 && !v6) return bad("not a numeric IPv4 or IPv6 address");
  return ListenAddress{name, *port};
}

bool is_loopback(const ListenAddress& a) {
  unsigned char buf[16];
  if (inet_pton(AF_INET, a.host.c_str(), buf) == 1) return buf[0] == 127;
  if (inet_pton(AF_INET6, a.host.c_str(), buf) == 1) {
    static const unsigned char kV6Loopback[16] = {0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1};
    return std::equal(buf, buf + 16, kV6Loopback);
  }
  return false;
}

std::optional<ListenAddress> inet_address(const sockaddr* address) {
  char text[INET6_ADDRSTRLEN] = {};
  if (address->sa_family == AF_INET) {
    const auto* v4 = reinterpret_cast<const sockaddr_in*>(address);
    if (!inet_ntop(AF_INET, &v4->sin_addr, text, sizeof text)) return std::nullopt;
    return ListenAddress{text, ntohs(v4->sin_port)};
  }
  if (address->sa_family == AF_INET6) {
    const auto* v6 = reinterpret_cast<const sockaddr_in6*>(address);
    if (IN6_IS_ADDR_V4MAPPED(&v6->sin6_addr)) {
      if (!inet_ntop(AF_INET, &v6->sin6_addr.s6_addr[12], text, sizeof text)) return std::nullopt;
    } else if (!inet_ntop(AF_INET6, &v6->sin6_addr, text, sizeof text)) {
      return std::nullopt;
    }
    return ListenAddress{text, ntohs(v6->sin6_port)};
  }
  return std::nullopt;
}

AccessPolicy::AccessPolicy(std::vector<std::string> hosts, std::vector<std::string> origins,
                           const std::vector<ListenAddress>& listen) {
  names_ = {"localhost", "127.0.0.1", "[::1]"};
  for (const auto& a : listen) {
    ports_.push_back(a.port);
    // "0.0.0.0" and "::" are not names of this host; browsers that treat 0.0.0.0 as
    // localhost would otherwise open a door the allow-list is meant to close.
    if (a.host == "0.0.0.0" || a.host == "::") continue;
    names_.push_back(a.host.find(':') != std::string::npos ? "[" + lower(a.host) + "]" : lower(a.host));
  }
  for (auto& h : hosts) {
    if (h == "*") any_host_ = true;
    else names_.push_back(lower(h));
  }
  for (auto& o : origins) {
    if (o == "*") any_origin_ = true;
    else origins_.push_back(lower(o));
  }
}

bool AccessPolicy::host_allowed(std::string_view host_header) const {
  if (any_host_) return true;
  std::string name;
  std::optional<uint16_t> port;
  if (!split_host_port(trim(host_header), name, port)) return false;
  if (port && std::find(ports_.begin(), ports_.end(), *port) == ports_.end()) return false;
  return std::find(names_.begin(), names_.end(), name) != names_.end();
}

bool AccessPolicy::origin_allowed(std::string_view origin) const {
  if (any_origin_) return true;
  const std::string o = lower(trim(origin));
  if (std::find(origins_.begin(), origins_.end(), o) != origins_.end()) return true;
  for (std::string_view scheme : {"http://", "https://"}) {
    if (o.rfind(scheme, 0) == 0) {
      const std::string_view authority = std::string_view(o).substr(scheme.size());
      if (authority.find('/') != std::string_view::npos) return false;  // an origin has no path
      return host_allowed(authority);
    }
  }
  return false;  // "null" (sandboxed or file pages) and other schemes
}

bool AccessPolicy::origin_allowed_for_host(std::string_view origin, std::string_view host_header) const {
  if (any_origin_) return true;
  const std::string o = lower(trim(origin));
  if (std::find(origins_.begin(), origins_.end(), o) != origins_.end()) return true;
  const std::string host = lower(trim(host_header));
  if (host.empty()) return false;
  return o == "http://" + host || o == "https://" + host;
}

bool token_equal(std::string_view a, std::string_view b) {
  // Touch every byte of the longer input whatever the contents.
  const std::size_t n = std::max(a.size(), b.size());
  unsigned char diff = a.size() == b.size() ? 0 : 1;
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char x = i < a.size() ? static_cast<unsigned char>(a[i]) : 0;
    const unsigned char y = i < b.size() ? static_cast<unsigned char>(b[i]) : 0;
    diff |= static_cast<unsigned char>(x ^ y);
  }
  return diff == 0;
}

std::optional<std::string_view> bearer_token(std::string_view authorization) {
  authorization = trim(authorization);
  if (authorization.size() < 7 || lower(authorization.substr(0, 7)) != "bearer ") return std::nullopt;
  const std::string_view token = trim(authorization.substr(7));
  if (token.empty()) return std::nullopt;
  return token;
}

OfferedSubprotocols parse_subprotocols(std::string_view header) {
  OfferedSubprotocols out;
  out.any = !trim(header).empty();
  while (!header.empty()) {
    const auto comma = header.find(',');
    const std::string_view item = trim(header.substr(0, comma));
    if (item == kSubprotocol) out.api = true;
    else if (item.rfind(kBearerSubprotocolPrefix, 0) == 0) out.token = std::string(item.substr(kBearerSubprotocolPrefix.size()));
    if (comma == std::string_view::npos) break;
    header.remove_prefix(comma + 1);
  }
  return out;
}

}  // namespace shimmercal::server
