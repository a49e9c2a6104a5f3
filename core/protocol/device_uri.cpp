#include "core/protocol/device_uri.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <charconv>

namespace shimmercal::protocol {
namespace {

constexpr const char* kExamples =
    "examples: /dev/rfcomm0, bt://00:06:66:42:24:18, tcp://127.0.0.1:5000, tty:///dev/pts/3";

Error invalid(std::string message, std::string hint = kExamples) {
  return make_error("invalidUri", std::move(message), std::move(hint));
}

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

std::string lower(std::string_view s) {
  std::string out(s);
  std::transform(out.begin(), out.end(), out.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return out;
}

int hex_value(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

// Decimal digits only (no sign, no spaces); false when empty, not a number or out of [lo, hi].
bool parse_decimal(std::string_view s, unsigned lo, unsigned hi, unsigned& out) {
  if (s.empty() || s.size() > 5) return false;
  unsigned value = 0;
  const auto [end, ec] = std::from_chars(s.data(), s.data() + s.size(), value);
  if (ec != std::errc{} || end != s.data() + s.size()) return false;
  if (value < lo || value > hi) return false;
  out = value;
  return true;
}

Result<std::string> parse_device_path(std::string_view path, std::string_view scheme_prefix) {
  if (path.empty() || path.front() != '/') {
    return invalid(fmt::format("'{}{}' does not name an absolute device path", scheme_prefix, path),
                   fmt::format("write {}/dev/ttyUSB0 (the path starts with /)", scheme_prefix));
  }
  for (char c : path) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7F) {
      return invalid(fmt::format("the device path '{}' contains a control character", path));
    }
  }
  if (path.back() == '/') {
    return invalid(fmt::format("the device path '{}' names a directory", path),
                   "name the device itself, e.g. /dev/ttyUSB0");
  }
  return std::string(path);
}

Result<DeviceUri> parse_tcp(std::string_view rest, std::string_view text) {
  if (!rest.empty() && rest.back() == '/') rest.remove_suffix(1);
  const std::string hint = "write tcp://HOST:PORT, e.g. tcp://127.0.0.1:5000 or tcp://[::1]:5000";
  if (rest.find('/') != std::string_view::npos || rest.find('?') != std::string_view::npos) {
    return invalid(fmt::format("'{}': a TCP device URI has no path or query", text), hint);
  }
  std::string_view host;
  std::string_view port_text;
  if (!rest.empty() && rest.front() == '[') {
    const auto close = rest.find(']');
    if (close == std::string_view::npos) {
      return invalid(fmt::format("'{}': the IPv6 address has no closing ']'", text), hint);
    }
    host = rest.substr(1, close - 1);
    const auto after = rest.substr(close + 1);
    if (after.empty() || after.front() != ':') {
      return invalid(fmt::format("'{}' has no port", text), hint);
    }
    port_text = after.substr(1);
    if (host.empty() ||
        !std::all_of(host.begin(), host.end(), [](char c) { return c == ':' || c == '.' || hex_value(c) >= 0; })) {
      return invalid(fmt::format("'{}': '{}' is not an IPv6 address", text, host), hint);
    }
  } else {
    const auto colon = rest.rfind(':');
    if (colon == std::string_view::npos) {
      return invalid(fmt::format("'{}' has no port", text), hint);
    }
    host = rest.substr(0, colon);
    port_text = rest.substr(colon + 1);
    if (host.find(':') != std::string_view::npos) {
      return invalid(fmt::format("'{}': put an IPv6 address in brackets", text), hint);
    }
    if (host.empty()) return invalid(fmt::format("'{}' has no host", text), hint);
    const bool host_chars_ok = std::all_of(host.begin(), host.end(), [](char c) {
      return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_';
    });
    if (!host_chars_ok) {
      return invalid(fmt::format("'{}': '{}' is not a host name or address", text, host), hint);
    }
  }
  unsigned port = 0;
  if (!parse_decimal(port_text, 1, 65535, port)) {
    return invalid(fmt::format("'{}': the port '{}' is not a number from 1 to 65535", text, port_text), hint);
  }
  DeviceUri uri;
  uri.scheme = UriScheme::Tcp;
  uri.host = std::string(host);
  uri.port = static_cast<uint16_t>(port);
  return uri;
}

Result<DeviceUri> parse_bluetooth(std::string_view rest, std::string_view text) {
  const std::string hint = "write bt://ADDRESS or bt://ADDRESS/CHANNEL, e.g. bt://00:06:66:42:24:18/1";
  std::string_view address_text = rest;
  std::string_view channel_text;
  const auto slash = rest.find('/');
  if (slash != std::string_view::npos) {
    address_text = rest.substr(0, slash);
    channel_text = rest.substr(slash + 1);
    if (channel_text.empty()) {
      return invalid(fmt::format("'{}' ends with '/' but names no RFCOMM channel", text), hint);
    }
  }
  auto address = parse_bt_address(address_text);
  if (!address) return invalid(fmt::format("'{}': {}", text, address.error().message), hint);
  unsigned channel = kDefaultRfcommChannel;
  if (!channel_text.empty() && !parse_decimal(channel_text, 1, kMaxRfcommChannel, channel)) {
    return invalid(fmt::format("'{}': the RFCOMM channel '{}' is not a number from 1 to {}", text,
                               channel_text, kMaxRfcommChannel),
                   hint);
  }
  DeviceUri uri;
  uri.scheme = UriScheme::Bluetooth;
  uri.bt_address = *address;
  uri.rfcomm_channel = static_cast<uint8_t>(channel);
  return uri;
}

// Text that is not a URI: say what it looks like and how to write it.
Error unrecognised(std::string_view text) {
  if (parse_bt_address(text).ok()) {
    return invalid(fmt::format("'{}' is a Bluetooth address, not a device URI", text),
                   fmt::format("write bt://{}", text));
  }
  const std::string_view after_com = text.size() > 3 ? text.substr(3) : std::string_view{};
  if (lower(text.substr(0, 3)) == "com" && !after_com.empty() &&
      std::all_of(after_com.begin(), after_com.end(), [](char c) { return c >= '0' && c <= '9'; })) {
    return invalid(fmt::format("'{}' is a Windows port name", text),
                   "on Linux name the device path, e.g. /dev/rfcomm0 or /dev/ttyUSB0");
  }
  if (text.find(':') == std::string_view::npos) {
    // A bare device name ("ttyUSB0", "dev/rfcomm0") gets its absolute path; any other
    // relative path only the advice, never a path made up from it.
    const std::string_view name = text.starts_with("dev/") ? text.substr(4) : text;
    const bool device_name = !name.empty() && name.find('/') == std::string_view::npos && name.front() != '.';
    return invalid(fmt::format("'{}' is a relative path; a device path starts with /", text),
                   device_name ? fmt::format("write /dev/{} if that is the device", name)
                               : std::string("give the device's absolute path, e.g. /dev/rfcomm0 or /dev/ttyUSB0"));
  }
  return invalid(fmt::format("'{}' is not a device URI", text));
}

}  // namespace

std::string BtAddress::to_string() const {
  return fmt::format("{:02X}:{:02X}:{:02X}:{:02X}:{:02X}:{:02X}", octets[0], octets[1], octets[2],
                     octets[3], octets[4], octets[5]);
}

Result<BtAddress> parse_bt_address(std::string_view text) {
  const auto bad = [&] {
    return invalid(fmt::format("'{}' is not a Bluetooth address (six hex pairs like 00:06:66:42:24:18)", text),
                   "the address is printed on the device label and listed by devices.scan");
  };
  if (text.size() != 17) return bad();
  const char separator = text[2];
  if (separator != ':' && separator != '-') return bad();
  BtAddress address;
  for (std::size_t i = 0; i < 6; ++i) {
    const std::size_t at = i * 3;
    const int high = hex_value(text[at]);
    const int low = hex_value(text[at + 1]);
    if (high < 0 || low < 0) return bad();
    if (i < 5 && text[at + 2] != separator) return bad();
    address.octets[i] = static_cast<uint8_t>(high * 16 + low);
  }
  return address;
}

Result<DeviceUri> parse_device_uri(std::string_view raw) {
  const std::string_view text = trim(raw);
  if (text.empty()) return invalid("the device URI is empty");
  if (text.front() == '/') {
    auto path = parse_device_path(text, "");
    if (!path) return path.error();
    DeviceUri uri;
    uri.path = std::move(*path);
    return uri;
  }
  const auto separator = text.find("://");
  if (separator == std::string_view::npos) return unrecognised(text);
  const std::string scheme = lower(text.substr(0, separator));
  const std::string_view rest = text.substr(separator + 3);
  if (scheme == "serial" || scheme == "tty") {
    auto path = parse_device_path(rest, scheme + "://");
    if (!path) return path.error();
    DeviceUri uri;
    uri.scheme = scheme == "serial" ? UriScheme::Serial : UriScheme::Tty;
    uri.path = std::move(*path);
    return uri;
  }
  if (scheme == "tcp") return parse_tcp(rest, text);
  if (scheme == "bt") return parse_bluetooth(rest, text);
  return invalid(fmt::format("'{}': unknown scheme '{}'", text, scheme),
                 "use a device path, serial://, tty://, tcp:// or bt://");
}

std::string to_string(const DeviceUri& uri) {
  switch (uri.scheme) {
    case UriScheme::Path:
      return uri.path;
    case UriScheme::Serial:
      return "serial://" + uri.path;
    case UriScheme::Tty:
      return "tty://" + uri.path;
    case UriScheme::Tcp:
      if (uri.host.find(':') != std::string::npos) return fmt::format("tcp://[{}]:{}", uri.host, uri.port);
      return fmt::format("tcp://{}:{}", uri.host, uri.port);
    case UriScheme::Bluetooth:
      if (uri.rfcomm_channel == kDefaultRfcommChannel) return "bt://" + uri.bt_address.to_string();
      return fmt::format("bt://{}/{}", uri.bt_address.to_string(), uri.rfcomm_channel);
  }
  return {};
}

}  // namespace shimmercal::protocol
