#include "daemon/links/scan.hpp"

#include <boost/asio/append.hpp>
#include <boost/asio/associated_executor.hpp>
#include <boost/asio/dispatch.hpp>
#include <boost/asio/post.hpp>
#include <fmt/format.h>
#include <libserialport.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <fstream>
#include <map>

#include "core/protocol/device_uri.hpp"
#include "daemon/links/bluez.hpp"

namespace shimmercal::links {

namespace {

bool iequals_prefix(std::string_view text, std::string_view prefix) {
  if (text.size() < prefix.size()) return false;
  return std::equal(prefix.begin(), prefix.end(), text.begin(), [](char a, char b) {
    return std::tolower(static_cast<unsigned char>(a)) == std::tolower(static_cast<unsigned char>(b));
  });
}

// "PREFIX-XXXX" with four hex digits.
bool is_radio_factory_name(std::string_view name, std::string_view prefix) {
  if (name.size() != prefix.size() + 5 || !iequals_prefix(name, prefix) || name[prefix.size()] != '-') return false;
  return std::all_of(name.begin() + static_cast<std::ptrdiff_t>(prefix.size()) + 1, name.end(),
                     [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; });
}

std::string trimmed(std::string s) {
  while (!s.empty() && std::isspace(static_cast<unsigned char>(s.back()))) s.pop_back();
  std::size_t start = 0;
  while (start < s.size() && std::isspace(static_cast<unsigned char>(s[start]))) ++start;
  return s.substr(start);
}

std::string read_attribute(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::string text;
  std::getline(in, text);
  return trimmed(text);
}

// Addresses from sysfs or libserialport, in BlueZ's spelling; empty when not an address.
std::string normalized_address(std::string_view text) {
  auto address = protocol::parse_bt_address(text);
  return address ? address->to_string() : std::string{};
}

void list_serial_ports(ScanResult& result) {
  sp_port** ports = nullptr;
  if (sp_list_ports(&ports) != SP_OK) {
    char* message = sp_last_error_message();
    result.serial_message = fmt::format("libserialport could not list serial ports: {}", message ? message : "");
    sp_free_error_message(message);
    return;
  }
  for (sp_port** p = ports; *p != nullptr; ++p) {
    ScanCandidate c;
    c.uri = sp_get_port_name(*p);
    c.kind = CandidateKind::SerialPort;
    const char* description = sp_get_port_description(*p);
    const std::string port_description = description != nullptr ? description : "";
    switch (sp_get_port_transport(*p)) {
      case SP_TRANSPORT_USB: {
        int vid = 0;
        int pid = 0;
        sp_get_port_usb_vid_pid(*p, &vid, &pid);
        const char* manufacturer = sp_get_port_usb_manufacturer(*p);
        const char* product = sp_get_port_usb_product(*p);
        c.description = fmt::format("USB serial {} {} ({:04x}:{:04x})", manufacturer ? manufacturer : "",
                                    product ? product : port_description, vid, pid);
        break;
      }
      case SP_TRANSPORT_BLUETOOTH: {
        const char* address = sp_get_port_bluetooth_address(*p);
        c.bt_address = normalized_address(address ? address : "");
        c.description = fmt::format("Bluetooth serial port {}", c.bt_address);
        break;
      }
      case SP_TRANSPORT_NATIVE:
        c.description = fmt::format("serial port {}", port_description);
        break;
    }
    result.ports.push_back(std::move(c));
  }
  sp_free_port_list(ports);
}

// rfcomm ttys bound with `rfcomm bind`, connected or not. The tty's sysfs node carries the
// remote address and channel.
void list_rfcomm_ttys(const ScanOptions& options, ScanResult& result) {
  namespace fs = std::filesystem;
  std::error_code ec;
  std::map<int, ScanCandidate> found;  // by tty number, so rfcomm2 sorts before rfcomm10
  for (const auto& entry : fs::directory_iterator(options.dev_dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (!name.starts_with("rfcomm") || name.size() == 6 || name.size() > 9) continue;
    const std::string number = name.substr(6);
    if (!std::all_of(number.begin(), number.end(), [](char ch) { return ch >= '0' && ch <= '9'; })) continue;
    ScanCandidate c;
    c.uri = entry.path().string();
    c.kind = CandidateKind::Rfcomm;
    const fs::path sys = fs::path(options.sys_class_tty_dir) / name;
    c.bt_address = normalized_address(read_attribute(sys / "address"));
    const std::string channel = read_attribute(sys / "channel");
    c.description = c.bt_address.empty()
                        ? std::string("rfcomm tty")
                        : fmt::format("rfcomm tty bound to {}{}", c.bt_address,
                                      channel.empty() ? std::string{} : fmt::format(" channel {}", channel));
    found.emplace(std::stoi(number), std::move(c));
  }
  for (auto& [number, c] : found) {
    // A connected rfcomm tty is also listed by libserialport: keep one entry, as rfcomm.
    std::erase_if(result.ports, [&uri = c.uri](const ScanCandidate& p) { return p.uri == uri; });
    result.ports.push_back(std::move(c));
  }
}

void merge_bluez(const detail::BluezAnswer& answer, ScanResult& result) {
  result.bluez_available = answer.available;
  result.bluez_message = answer.message;
  std::vector<ScanCandidate> bluetooth;
  for (const detail::BluezDevice& device : answer.devices) {
    std::vector<std::string> bound_to;
    for (ScanCandidate& port : result.ports) {
      if (port.bt_address != device.address) continue;
      port.name = device.name;
      port.paired = device.paired;
      port.likely_shimmer = is_likely_shimmer_name(device.name);
      if (!device.name.empty()) port.description += fmt::format(" ({})", device.name);
      bound_to.push_back(port.uri);
    }
    if (!device.paired) continue;
    ScanCandidate c;
    protocol::DeviceUri uri;
    uri.scheme = protocol::UriScheme::Bluetooth;
    uri.bt_address = *protocol::parse_bt_address(device.address);
    c.uri = protocol::to_string(uri);
    c.kind = CandidateKind::Bluetooth;
    c.bt_address = device.address;
    c.name = device.name;
    c.paired = true;
    c.likely_shimmer = is_likely_shimmer_name(device.name);
    c.description = fmt::format("{} ({}), paired{}{}", device.name.empty() ? "unnamed device" : device.name,
                                device.address, device.connected ? ", connected" : "",
                                device.serial_port_profile ? ", serial port profile" : "");
    for (const std::string& path : bound_to) c.description += fmt::format(", bound to {}", path);
    bluetooth.push_back(std::move(c));
  }
  std::sort(bluetooth.begin(), bluetooth.end(),
            [](const ScanCandidate& a, const ScanCandidate& b) { return a.uri < b.uri; });
  for (ScanCandidate& c : bluetooth) result.ports.push_back(std::move(c));
}

}  // namespace

bool is_likely_shimmer_name(std::string_view name) {
  return iequals_prefix(name, "Shimmer") || is_radio_factory_name(name, "RN42") ||
         is_radio_factory_name(name, "RN4678");
}

namespace detail {

void start_scan(const boost::asio::any_io_executor& executor, ScanOptions options,
                boost::asio::any_completion_handler<ScanSignature> handler) {
  ScanResult result;
  if (options.list_serial_ports) list_serial_ports(result);
  std::sort(result.ports.begin(), result.ports.end(),
            [](const ScanCandidate& a, const ScanCandidate& b) { return a.uri < b.uri; });
  list_rfcomm_ttys(options, result);
  if (!options.query_bluez) {
    result.bluez_message = "BlueZ was not asked";
    boost::asio::post(executor, boost::asio::append(std::move(handler), std::move(result)));
    return;
  }
  auto handler_executor = boost::asio::get_associated_executor(handler, executor);
  start_bluez_query(executor, options.bluez_bus_address, options.bluez_timeout,
                    [result = std::move(result), handler = std::move(handler),
                     handler_executor](BluezAnswer answer) mutable {
                      merge_bluez(answer, result);
                      boost::asio::dispatch(handler_executor,
                                            boost::asio::append(std::move(handler), std::move(result)));
                    });
}

}  // namespace detail
}  // namespace shimmercal::links
