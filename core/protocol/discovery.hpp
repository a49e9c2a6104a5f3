#pragma once
// What a discovery scan (devices.scan) finds: candidate links to Shimmers. Plain values: the
// daemon's links layer fills them (serial ports, bound rfcomm ttys, paired Bluetooth devices)
// and the API turns them into JSON.
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace shimmercal::protocol {

enum class CandidateKind : uint8_t {
  SerialPort,  // a port libserialport lists (USB adapters, UARTs, connected rfcomm ttys)
  Rfcomm,      // /dev/rfcommN: an rfcomm tty bound to a Bluetooth address
  Bluetooth,   // a device paired in BlueZ, reached with an RFCOMM socket
};

std::string_view to_string(CandidateKind kind);  // "serial", "rfcomm", "bluetooth"

struct ScanCandidate {
  std::string uri;          // what devices.add takes: a device path or bt://ADDRESS
  CandidateKind kind = CandidateKind::SerialPort;
  std::string description;  // one line for people
  std::string bt_address;   // "00:06:66:42:24:18" when known, else empty
  std::string name;         // the Bluetooth name when known (BlueZ), else empty
  bool paired = false;      // BlueZ lists the address as paired
  bool likely_shimmer = false;
};

struct ScanResult {
  std::vector<ScanCandidate> ports;  // serial ports, then rfcomm ttys, then Bluetooth devices
  bool bluez_available = false;
  std::string bluez_message;  // what BlueZ said, or why it could not be asked
  std::string serial_message; // set when libserialport could not list ports
};

}  // namespace shimmercal::protocol
