// libFuzzer target for the device URI parser (core/protocol/device_uri). The input is the URI
// text. Oracles: no crash or sanitizer report; a URI that parses has a canonical spelling
// (to_string) that parses to the same value and is its own canonical spelling.
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "core/protocol/device_uri.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace shimmercal::protocol;
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  const auto uri = parse_device_uri(text);
  if (!uri) {
    if (uri.error().code != "invalidUri") std::abort();
    return 0;
  }
  const std::string canonical = to_string(*uri);
  const auto again = parse_device_uri(canonical);
  if (!again) {
    std::fprintf(stderr, "device_uri_fuzz: the canonical form '%s' is refused: %s\n", canonical.c_str(),
                 again.error().message.c_str());
    std::abort();
  }
  if (!(*again == *uri)) {
    std::fprintf(stderr, "device_uri_fuzz: '%s' parses to another value than its source\n", canonical.c_str());
    std::abort();
  }
  if (to_string(*again) != canonical) std::abort();
  // Bluetooth addresses have their own parser and spelling too.
  if (uri->scheme == UriScheme::Bluetooth) {
    const auto address = parse_bt_address(uri->bt_address.to_string());
    if (!address || !(*address == uri->bt_address)) std::abort();
  }
  return 0;
}
