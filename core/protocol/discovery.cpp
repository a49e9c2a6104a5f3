#include "core/protocol/discovery.hpp"

namespace shimmercal::protocol {

std::string_view to_string(CandidateKind kind) {
  switch (kind) {
    case CandidateKind::SerialPort:
      return "serial";
    case CandidateKind::Rfcomm:
      return "rfcomm";
    case CandidateKind::Bluetooth:
      return "bluetooth";
  }
  return "unknown";
}

}  // namespace shimmercal::protocol
