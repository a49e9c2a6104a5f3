// What devices.add can tell about a device at once (check_device_path, check_device_id) and
// the registry keeping to the same id rule, so every registered device can be addressed.
#include <gtest/gtest.h>
#include <pty.h>
#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "api/device_service.hpp"
#include "daemon/devices/device_manager.hpp"
#include "daemon/devices/registry.hpp"

namespace shimmercal::devices {
namespace {

namespace fs = std::filesystem;

struct TempDir {
  TempDir() : path(fs::path(::testing::TempDir()) / ("device-checks-" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  fs::path path;
};

Error refused(const std::string& path) {
  std::vector<Error> warnings;
  auto r = check_device_path(path, warnings);
  EXPECT_FALSE(r.ok()) << path;
  return r.ok() ? Error{} : r.error();
}

TEST(DevicePathCheck, RefusesWhatCanNeverBeADeviceNamingWhatItIs) {
  TempDir dir;
  std::ofstream(dir.path / "notes.txt") << "x";
  ASSERT_EQ(::mkfifo((dir.path / "fifo").c_str(), 0600), 0);
  EXPECT_EQ(refused((dir.path / "missing").string()).code, "noSuchDevice");
  const struct {
    fs::path path;
    const char* what;
  } cases[] = {{dir.path / "notes.txt", "is a regular file"},
               {"/etc/passwd", "is a regular file"},
               {"/proc/self/mem", "is a regular file"},
               {dir.path, "is a directory"},
               {dir.path / "fifo", "is a named pipe (FIFO)"}};
  for (const auto& c : cases) {
    const Error e = refused(c.path.string());
    EXPECT_EQ(e.code, "notASerialPort") << c.path;
    EXPECT_EQ(e.message, c.path.string() + " " + c.what + ", not a serial port or terminal");
    EXPECT_NE(e.hint.find("devices.scan"), std::string::npos) << e.hint;
  }
}

TEST(DevicePathCheck, WarnsAboutACharacterDeviceThatIsNoTerminal) {
  std::vector<Error> warnings;
  ASSERT_TRUE(check_device_path("/dev/null", warnings).ok());
  ASSERT_GE(warnings.size(), 1u);
  EXPECT_EQ(warnings[0].code, "notASerialPort");
  EXPECT_NE(warnings[0].message.find("/dev/null is a character device of the kernel's mem subsystem"),
            std::string::npos)
      << warnings[0].message;

  int master = -1, slave = -1;
  char name[256];
  ASSERT_EQ(::openpty(&master, &slave, name, nullptr, nullptr), 0);
  warnings.clear();
  EXPECT_TRUE(check_device_path(name, warnings).ok());
  EXPECT_TRUE(warnings.empty()) << warnings[0].message;
  ::close(master);
  ::close(slave);
}

TEST(DeviceIds, OneRuleForTheApiAndTheRegistry) {
  EXPECT_TRUE(api::check_device_id("00:06:66:42:24:18").ok());
  EXPECT_TRUE(api::check_device_id(std::string(api::kMaxDeviceIdLength, 'x')).ok());
  const auto long_id = api::check_device_id("/dev/" + std::string(api::kMaxDeviceIdLength, 'x'));
  ASSERT_FALSE(long_id.ok());
  EXPECT_EQ(long_id.error().code, "invalidUri");
  EXPECT_NE(long_id.error().message.find("ids are at most 256"), std::string::npos) << long_id.error().message;
  EXPECT_FALSE(api::check_device_id("").ok());
  EXPECT_FALSE(api::check_device_id("a\nb").ok());

  // A registry entry the API could not address makes the file invalid (it is kept aside and
  // reported), rather than a device nobody can read, connect or remove.
  const std::string path = "/dev/" + std::string(300, 'x');
  const std::string text = R"({"format": "shimmercal-devices/1", "devices": [{"id": ")" + path + R"(", "uri": ")" +
                           path + R"("}]})";
  const auto loaded = registry_from_json(text);
  ASSERT_FALSE(loaded.ok());
  EXPECT_EQ(loaded.error().code, "invalidRegistry");
  EXPECT_NE(loaded.error().message.find("at most 256"), std::string::npos) << loaded.error().message;
}

}  // namespace
}  // namespace shimmercal::devices
