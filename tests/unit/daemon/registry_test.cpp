// The device registry file: its JSON form, validation that names what is wrong, atomic
// saves, and files that cannot be read kept aside rather than overwritten.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <sstream>
#include <unistd.h>

#include "daemon/devices/registry.hpp"

namespace shimmercal::devices {
namespace {

namespace fs = std::filesystem;

std::vector<api::DeviceRecord> two() {
  return {api::DeviceRecord{"00:06:66:42:24:18", "bt://00:06:66:42:24:18", "lab 1", "2026-12-13T10:00:00.000Z", false},
          api::DeviceRecord{"tcp://127.0.0.1:5000", "tcp://127.0.0.1:5000", "", "2026-12-13T10:01:00.000Z", false},
          api::DeviceRecord{"E8:EB:1B:00:00:01", "tcp://127.0.0.1:5001", "emulated", "", true}};
}

std::string read(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

struct TempDir {
  TempDir() : path(fs::path(::testing::TempDir()) / ("registry-unit-" + std::to_string(::getpid()))) {
    fs::remove_all(path);
    fs::create_directories(path);
  }
  ~TempDir() { fs::remove_all(path); }
  fs::path path;
};

TEST(Registry, RoundTripLeavesEmulatedDevicesOut) {
  const auto text = registry_to_json(two());
  auto back = registry_from_json(text);
  ASSERT_TRUE(back) << back.error().message;
  ASSERT_EQ(back->size(), 2u);
  EXPECT_EQ((*back)[0].id, "00:06:66:42:24:18");
  EXPECT_EQ((*back)[0].name, "lab 1");
  EXPECT_EQ((*back)[1].added_at, "2026-12-13T10:01:00.000Z");
  EXPECT_NE(text.find("\"format\": \"shimmercal-devices/1\""), std::string::npos);
}

TEST(Registry, ValidationNamesWhatIsWrong) {
  const struct {
    const char* text;
    const char* says;
  } cases[] = {
      {"", "not valid JSON"},
      {"{\"format\": \"other/1\", \"devices\": []}", "\"format\""},
      {"{\"format\": \"shimmercal-devices/1\"}", "no \"devices\" array"},
      {"{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"uri\": \"tcp://h:1\"}]}", "device 0 has no \"id\""},
      {"{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\": \"a\", \"uri\": 5}]}", "\"uri\" must be a string"},
      {"{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\": \"a\", \"uri\": \"ftp://x\"}]}", "device 0 (a)"},
      {"{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\": \"a\", \"uri\": \"tcp://h:1\"}, "
       "{\"id\": \"a\", \"uri\": \"tcp://h:2\"}]}",
       "appears twice"},
  };
  for (const auto& c : cases) {
    auto r = registry_from_json(c.text);
    ASSERT_FALSE(r) << c.text;
    EXPECT_EQ(r.error().code, "invalidRegistry");
    EXPECT_NE(r.error().message.find(c.says), std::string::npos) << r.error().message;
  }
}

TEST(Registry, SaveIsAtomicAndLoadKeepsBadFilesAside) {
  TempDir dir;
  RegistryFile file(dir.path.string());
  ASSERT_TRUE(file.save(two()));
  EXPECT_FALSE(fs::exists(dir.path / "devices.json.tmp"));
  auto loaded = file.load();
  EXPECT_TRUE(loaded.problems.empty());
  EXPECT_EQ(loaded.records.size(), 2u);

  // An interrupted write left its temporary file: the registry is intact, the leftover kept aside.
  std::ofstream(dir.path / "devices.json.tmp") << "{\"format\": \"shimm";
  loaded = file.load();
  EXPECT_EQ(loaded.records.size(), 2u);
  ASSERT_EQ(loaded.problems.size(), 1u);
  EXPECT_NE(loaded.problems[0].find("interrupted"), std::string::npos) << loaded.problems[0];
  EXPECT_FALSE(fs::exists(dir.path / "devices.json.tmp"));

  // A damaged registry: nothing loads, the file is moved aside intact, and the next save
  // does not touch the kept copy.
  std::ofstream(dir.path / "devices.json") << "{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\"";
  loaded = file.load();
  EXPECT_TRUE(loaded.records.empty());
  ASSERT_EQ(loaded.problems.size(), 1u);
  EXPECT_NE(loaded.problems[0].find("kept as"), std::string::npos) << loaded.problems[0];
  EXPECT_FALSE(fs::exists(dir.path / "devices.json"));
  fs::path kept;
  for (const auto& f : fs::directory_iterator(dir.path))
    if (f.path().filename().string().rfind("devices.json.unreadable-", 0) == 0) kept = f.path();
  ASSERT_FALSE(kept.empty());
  EXPECT_EQ(read(kept), "{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\"");
  ASSERT_TRUE(file.save({}));
  EXPECT_EQ(read(kept), "{\"format\": \"shimmercal-devices/1\", \"devices\": [{\"id\"");
}

TEST(Registry, WithoutStateDirectoryNothingIsWritten) {
  RegistryFile file("");
  EXPECT_FALSE(file.persistent());
  EXPECT_TRUE(file.save(two()));
  EXPECT_TRUE(file.load().records.empty());
}

TEST(Registry, SaveFailureIsAnErrorWithAHint) {
  RegistryFile file("/nonexistent-dir-for-shimmercal-tests");
  auto r = file.save(two());
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "registryWriteFailed");
  EXPECT_FALSE(r.error().hint.empty());
}

}  // namespace
}  // namespace shimmercal::devices
