#pragma once
// Discovery for devices.scan: serial ports (libserialport), bound rfcomm ttys (a glob of
// /dev/rfcomm*, which libserialport skips while they are idle) and paired Bluetooth devices
// from BlueZ over D-Bus. BlueZ is optional: without a system bus or bluetoothd the scan still
// lists ports and says why Bluetooth devices are missing. The results are plain structs of
// core (core/protocol/discovery.hpp); the API turns them into JSON.
#include <boost/asio/any_completion_handler.hpp>
#include <boost/asio/any_io_executor.hpp>
#include <boost/asio/async_result.hpp>

#include <chrono>
#include <string>
#include <string_view>
#include <vector>

#include "core/protocol/discovery.hpp"

namespace shimmercal::links {

using protocol::CandidateKind;
using protocol::ScanCandidate;
using protocol::ScanResult;

struct ScanOptions {
  bool list_serial_ports = true;       // ask libserialport
  std::string dev_dir = "/dev";        // where rfcomm ttys appear (tests point it elsewhere)
  std::string sys_class_tty_dir = "/sys/class/tty";  // rfcommN/address and rfcommN/channel
  bool query_bluez = true;
  std::string bluez_bus_address;       // empty: the system bus ($DBUS_SYSTEM_BUS_ADDRESS or default)
  std::chrono::milliseconds bluez_timeout{2000};
};

// Shimmer3 radios advertise "Shimmer3-XXXX" (XXXX: the last four hex digits of the address),
// Shimmer2r keeps the RN42 factory name "RN42-XXXX", newer Shimmer3 radios "RN4678-XXXX"
// (protocol.md §13). Names starting with "Shimmer" in any case count too.
bool is_likely_shimmer_name(std::string_view bluetooth_name);

namespace detail {
using ScanSignature = void(ScanResult);
void start_scan(const boost::asio::any_io_executor& executor, ScanOptions options,
                boost::asio::any_completion_handler<ScanSignature> handler);
}  // namespace detail

// Lists candidates. The port listing reads /dev and sysfs synchronously (fast); the BlueZ
// query runs asynchronously on `executor`, bounded by options.bluez_timeout. Never fails:
// problems are reported in bluez_message / serial_message.
template <class CompletionToken>
auto async_scan(const boost::asio::any_io_executor& executor, ScanOptions options, CompletionToken&& token) {
  return boost::asio::async_initiate<CompletionToken, detail::ScanSignature>(
      [](auto handler, const boost::asio::any_io_executor& ex, ScanOptions o) {
        detail::start_scan(ex, std::move(o), std::move(handler));
      },
      token, executor, std::move(options));
}

}  // namespace shimmercal::links
