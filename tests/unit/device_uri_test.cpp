// Device URI parsing: every accepted form, its canonical spelling, and the message and hint a
// user gets for each kind of mistake.
#include <gtest/gtest.h>

#include "core/protocol/device_uri.hpp"

namespace shimmercal::protocol {
namespace {

DeviceUri parse_ok(std::string_view text) {
  auto uri = parse_device_uri(text);
  EXPECT_TRUE(uri.ok()) << text << ": " << (uri.ok() ? "" : uri.error().message);
  return uri.ok() ? *uri : DeviceUri{};
}

Error parse_error(std::string_view text) {
  auto uri = parse_device_uri(text);
  EXPECT_FALSE(uri.ok()) << text << " parsed as " << (uri.ok() ? to_string(*uri) : "");
  return uri.ok() ? Error{} : uri.error();
}

TEST(BtAddress, ParsesBothCasesAndSeparators) {
  auto a = parse_bt_address("00:06:66:42:24:18");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->octets, (std::array<uint8_t, 6>{0x00, 0x06, 0x66, 0x42, 0x24, 0x18}));
  auto b = parse_bt_address("e8-eb-1b-71-3e-36");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(b->to_string(), "E8:EB:1B:71:3E:36");
}

TEST(BtAddress, RejectsMalformed) {
  for (const char* bad : {"", "00:06:66:42:24", "00:06:66:42:24:18:00", "00:06:66:42:24:1G",
                          "00:06-66:42:24:18", "0006.6642.2418", "00:06:66:42:24:18 "}) {
    auto a = parse_bt_address(bad);
    ASSERT_FALSE(a.ok()) << bad;
    EXPECT_EQ(a.error().code, "invalidUri");
    EXPECT_NE(a.error().message.find("is not a Bluetooth address"), std::string::npos) << a.error().message;
  }
}

TEST(DeviceUri, BarePathsKeepTheirPath) {
  for (const char* path : {"/dev/rfcomm0", "/dev/ttyUSB0", "/dev/pts/3", "/dev/serial/by-id/usb-FTDI_x-if00"}) {
    const DeviceUri uri = parse_ok(path);
    EXPECT_EQ(uri.scheme, UriScheme::Path);
    EXPECT_EQ(uri.path, path);
    EXPECT_EQ(to_string(uri), path);
  }
}

TEST(DeviceUri, SurroundingWhitespaceIsIgnored) {
  EXPECT_EQ(parse_ok("  /dev/rfcomm0\n").path, "/dev/rfcomm0");
}

TEST(DeviceUri, SerialAndTtySchemesForceTheLink) {
  const DeviceUri serial = parse_ok("serial:///dev/ttyS0");
  EXPECT_EQ(serial.scheme, UriScheme::Serial);
  EXPECT_EQ(serial.path, "/dev/ttyS0");
  EXPECT_EQ(to_string(serial), "serial:///dev/ttyS0");
  const DeviceUri tty = parse_ok("TTY:///dev/pts/7");
  EXPECT_EQ(tty.scheme, UriScheme::Tty);
  EXPECT_EQ(tty.path, "/dev/pts/7");
  EXPECT_EQ(to_string(tty), "tty:///dev/pts/7");
}

TEST(DeviceUri, Tcp) {
  const DeviceUri v4 = parse_ok("tcp://127.0.0.1:5000");
  EXPECT_EQ(v4.scheme, UriScheme::Tcp);
  EXPECT_EQ(v4.host, "127.0.0.1");
  EXPECT_EQ(v4.port, 5000);
  EXPECT_EQ(to_string(v4), "tcp://127.0.0.1:5000");

  const DeviceUri name = parse_ok("tcp://lab-bridge.local:65535/");
  EXPECT_EQ(name.host, "lab-bridge.local");
  EXPECT_EQ(name.port, 65535);
  EXPECT_EQ(to_string(name), "tcp://lab-bridge.local:65535");

  const DeviceUri v6 = parse_ok("tcp://[::1]:7001");
  EXPECT_EQ(v6.host, "::1");
  EXPECT_EQ(v6.port, 7001);
  EXPECT_EQ(to_string(v6), "tcp://[::1]:7001");
}

TEST(DeviceUri, BluetoothWithDefaultAndExplicitChannel) {
  const DeviceUri def = parse_ok("bt://00:06:66:aa:bb:cc");
  EXPECT_EQ(def.scheme, UriScheme::Bluetooth);
  EXPECT_EQ(def.bt_address.to_string(), "00:06:66:AA:BB:CC");
  EXPECT_EQ(def.rfcomm_channel, 1);
  EXPECT_EQ(to_string(def), "bt://00:06:66:AA:BB:CC");

  const DeviceUri one = parse_ok("bt://00:06:66:AA:BB:CC/1");
  EXPECT_EQ(one, def);

  const DeviceUri ch = parse_ok("bt://00:06:66:AA:BB:CC/30");
  EXPECT_EQ(ch.rfcomm_channel, 30);
  EXPECT_EQ(to_string(ch), "bt://00:06:66:AA:BB:CC/30");
}

TEST(DeviceUri, CanonicalFormRoundTrips) {
  for (const char* text : {"/dev/rfcomm3", "serial:///dev/ttyACM0", "tty:///dev/pts/12", "tcp://10.0.0.2:2000",
                           "tcp://[fe80::1]:23", "bt://E8:EB:1B:71:3E:36", "bt://E8:EB:1B:71:3E:36/5"}) {
    const DeviceUri uri = parse_ok(text);
    EXPECT_EQ(to_string(uri), text);
    EXPECT_EQ(parse_ok(to_string(uri)), uri);
  }
}

struct BadCase {
  const char* text;
  const char* message_part;
  const char* hint_part;
};

class DeviceUriErrors : public ::testing::TestWithParam<BadCase> {};

TEST_P(DeviceUriErrors, SayWhatIsWrongAndHowToWriteIt) {
  const BadCase& c = GetParam();
  const Error e = parse_error(c.text);
  EXPECT_EQ(e.code, "invalidUri");
  EXPECT_NE(e.message.find(c.message_part), std::string::npos) << "message: " << e.message;
  EXPECT_NE(e.hint.find(c.hint_part), std::string::npos) << "hint: " << e.hint;
}

INSTANTIATE_TEST_SUITE_P(
    All, DeviceUriErrors,
    ::testing::Values(
        BadCase{"", "is empty", "bt://00:06:66:42:24:18"},
        BadCase{"   ", "is empty", "tcp://127.0.0.1:5000"},
        BadCase{"dev/ttyUSB0", "is a relative path", "write /dev/ttyUSB0 if that is the device"},
        BadCase{"rfcomm0", "is a relative path", "/dev/rfcomm0"},
        // A relative path is named as given; the hint makes up no path from it.
        BadCase{"../../etc/passwd", "'../../etc/passwd' is a relative path", "give the device's absolute path"},
        BadCase{"COM4", "Windows port name", "/dev/rfcomm0"},
        BadCase{"00:06:66:42:24:18", "is a Bluetooth address", "bt://00:06:66:42:24:18"},
        BadCase{"/dev/", "names a directory", "/dev/ttyUSB0"},
        BadCase{"/dev/tty\x01", "control character", "examples"},
        BadCase{"serial://dev/ttyS0", "does not name an absolute device path", "serial:///dev/ttyUSB0"},
        BadCase{"tty://", "does not name an absolute device path", "tty:///dev/ttyUSB0"},
        BadCase{"tcp://127.0.0.1", "has no port", "tcp://HOST:PORT"},
        BadCase{"tcp://:5000", "has no host", "tcp://HOST:PORT"},
        BadCase{"tcp://127.0.0.1:0", "not a number from 1 to 65535", "tcp://HOST:PORT"},
        BadCase{"tcp://127.0.0.1:65536", "not a number from 1 to 65535", "tcp://HOST:PORT"},
        BadCase{"tcp://127.0.0.1:50a", "not a number from 1 to 65535", "tcp://HOST:PORT"},
        BadCase{"tcp://127.0.0.1:-1", "not a number from 1 to 65535", "tcp://HOST:PORT"},
        BadCase{"tcp://127.0.0.1:5000/x", "no path or query", "tcp://HOST:PORT"},
        BadCase{"tcp://::1:5000", "put an IPv6 address in brackets", "tcp://[::1]:5000"},
        BadCase{"tcp://[::1:5000", "no closing ']'", "tcp://[::1]:5000"},
        BadCase{"tcp://[::1]", "has no port", "tcp://HOST:PORT"},
        BadCase{"tcp://[zz::1]:5000", "is not an IPv6 address", "tcp://HOST:PORT"},
        BadCase{"tcp://lab host:5000", "is not a host name or address", "tcp://HOST:PORT"},
        BadCase{"bt://00:06:66:42:24", "is not a Bluetooth address", "bt://ADDRESS/CHANNEL"},
        BadCase{"bt://00:06:66:42:24:18/", "names no RFCOMM channel", "bt://ADDRESS/CHANNEL"},
        BadCase{"bt://00:06:66:42:24:18/0", "not a number from 1 to 30", "bt://ADDRESS/CHANNEL"},
        BadCase{"bt://00:06:66:42:24:18/31", "not a number from 1 to 30", "bt://ADDRESS/CHANNEL"},
        BadCase{"bt://00:06:66:42:24:18/one", "not a number from 1 to 30", "bt://ADDRESS/CHANNEL"},
        BadCase{"http://127.0.0.1:5000", "unknown scheme 'http'", "tcp://"},
        BadCase{"mailto:x@y", "is not a device URI", "examples"}));

}  // namespace
}  // namespace shimmercal::protocol
