#pragma once
// Who may talk to the server: listen addresses (loopback or not), the Host allow-list
// (stops DNS rebinding), the Origin allow-list (stops cross-site WebSocket hijacking and
// cross-site POSTs), and the bearer token. Pure functions; the sessions apply them.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "core/util/error.hpp"

struct sockaddr;

namespace shimmercal::server {

struct ListenAddress {
  std::string host;  // numeric IP: "127.0.0.1", "::1", "0.0.0.0"
  uint16_t port = 0;

  std::string to_string() const;  // "127.0.0.1:8750", "[::1]:8750"
};

// "127.0.0.1:8750", "[::1]:8750", "0.0.0.0:80". Names are refused: a daemon binds to an
// address, and a name could resolve somewhere unexpected.
Result<ListenAddress> parse_listen_address(std::string_view text);
bool is_loopback(const ListenAddress& a);
// The numeric address and port of an AF_INET or AF_INET6 socket address (an IPv4 client of
// a dual-stack socket, ::ffff:a.b.c.d, as a.b.c.d); nullopt for other families.
std::optional<ListenAddress> inet_address(const sockaddr* address);

class AccessPolicy {
 public:
  // `hosts`: extra names (or "*") clients may use in Host, beside the loopback names and
  // the listen addresses; `origins`: extra exact origins (or "*") beside http(s)://<an
  // allowed host>; `ports`: the ports actually bound.
  AccessPolicy(std::vector<std::string> hosts, std::vector<std::string> origins, const std::vector<ListenAddress>& listen);

  bool host_allowed(std::string_view host_header) const;
  // An absent Origin (a non-browser client) is not judged here; callers decide.
  bool origin_allowed(std::string_view origin) const;
  // For the Unix socket, where the Host has no names to be checked against (a reverse proxy
  // passes the browser's): the page must come from that very Host, or from allowed_origins.
  bool origin_allowed_for_host(std::string_view origin, std::string_view host_header) const;

 private:
  std::vector<std::string> names_;  // lower case, IPv6 in brackets
  std::vector<uint16_t> ports_;
  std::vector<std::string> origins_;
  bool any_host_ = false;
  bool any_origin_ = false;
};

// Constant-time comparison, so the token cannot be guessed byte by byte from timings.
bool token_equal(std::string_view a, std::string_view b);
// The token of an "Authorization: Bearer TOKEN" header value.
std::optional<std::string_view> bearer_token(std::string_view authorization);

// The WebSocket subprotocol of our API, and the prefix browsers use to pass the token in
// Sec-WebSocket-Protocol (they cannot set Authorization on a WebSocket handshake).
inline constexpr std::string_view kSubprotocol = "shimmercal.v1";
inline constexpr std::string_view kBearerSubprotocolPrefix = "bearer.";

struct OfferedSubprotocols {
  bool api = false;                  // shimmercal.v1 offered
  std::optional<std::string> token;  // from bearer.TOKEN
  bool any = false;                  // the header was present
};
OfferedSubprotocols parse_subprotocols(std::string_view header);

}  // namespace shimmercal::server
