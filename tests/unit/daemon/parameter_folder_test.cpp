// The parameters/ folder (daemon/devices/parameter_folder.hpp): the lexical path rules, and on
// a real temporary directory a write/read round trip, folders created on the way, symbolic
// links refused wherever they are, and no folder without a state directory.
#include <gtest/gtest.h>
#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <sstream>

#include "daemon/devices/parameter_folder.hpp"

namespace shimmercal::devices {
namespace {

namespace fs = std::filesystem;

TEST(ParameterPath, RelativeIniPathsInsideTheFolderOnly) {
  for (const char* good : {"a.ini", "lab/dev.ini", "x/y/z-1_2.ini", "Shimmer-A1B2_2026-12-20.ini"}) {
    EXPECT_TRUE(check_parameter_path(good)) << good;
  }
  for (const std::string& bad : std::vector<std::string>{"", "/etc/passwd", "/x.ini", "../x.ini", "a/../../x.ini", "a/./x.ini", "./x.ini",
                                "x.txt", "x.ini/", "a//x.ini", ".ini", ".x.ini", "a/.git/x.ini",
                                std::string("x\0.ini", 6), "x\n.ini", "x\x7f.ini", "x.INI", "x.ini.tmp"}) {
    const auto r = check_parameter_path(bad);
    ASSERT_FALSE(r) << bad;
    EXPECT_EQ(r.error().code, "invalidParams") << bad;
    EXPECT_TRUE(r.error().message.starts_with("params.path: ")) << r.error().message;
    EXPECT_FALSE(r.error().hint.empty()) << bad;
  }
  EXPECT_EQ(*check_parameter_path("lab/dev.ini"), (std::vector<std::string>{"lab", "dev.ini"}));
}

struct TempDir {
  TempDir() {
    std::string pattern = (fs::temp_directory_path() / "shimmercal-params-XXXXXX").string();
    path = ::mkdtemp(pattern.data());
  }
  ~TempDir() { fs::remove_all(path); }
  fs::path path;
};

std::string read_all(const fs::path& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST(ParameterFolder, WritesAtomicallyAndReadsBack) {
  TempDir dir;
  ParameterFolderOnDisk folder(dir.path.string());
  auto w = folder.write("lab/dev.ini", "[device]\nhardware = Shimmer3\n");
  ASSERT_TRUE(w) << w.error().message;
  EXPECT_EQ(*w, "lab/dev.ini");
  EXPECT_EQ(read_all(dir.path / "parameters" / "lab" / "dev.ini"), "[device]\nhardware = Shimmer3\n");
  EXPECT_FALSE(fs::exists(dir.path / "parameters" / "lab" / "dev.ini.tmp"));
  auto r = folder.read("lab/dev.ini");
  ASSERT_TRUE(r);
  EXPECT_EQ(*r, "[device]\nhardware = Shimmer3\n");
  r = folder.read("lab/missing.ini");
  ASSERT_FALSE(r);
  EXPECT_EQ(r.error().code, "invalidParams");
}

TEST(ParameterFolder, SymbolicLinksAnywhereAreRefused) {
  TempDir dir, outside;
  ParameterFolderOnDisk folder(dir.path.string());
  ASSERT_TRUE(folder.write("a.ini", "x\n"));
  std::ofstream(outside.path / "secret.ini") << "secret\n";
  fs::create_symlink(outside.path / "secret.ini", dir.path / "parameters" / "link.ini");
  fs::create_symlink(outside.path, dir.path / "parameters" / "dir");
  for (const char* p : {"link.ini", "dir/secret.ini", "dir/new.ini"}) {
    const auto w = folder.write(p, "overwritten\n");
    ASSERT_FALSE(w) << p;
    EXPECT_NE(w.error().message.find("symbolic link"), std::string::npos) << w.error().message;
    const auto r = folder.read(p);
    ASSERT_FALSE(r) << p;
    EXPECT_EQ(r.error().code, "invalidParams") << p;
  }
  EXPECT_EQ(read_all(outside.path / "secret.ini"), "secret\n");
  EXPECT_FALSE(fs::exists(outside.path / "new.ini"));
  // The folder itself as a link.
  TempDir other;
  fs::create_symlink(outside.path, other.path / "parameters");
  ParameterFolderOnDisk linked(other.path.string());
  EXPECT_FALSE(linked.write("a.ini", "x\n"));
  EXPECT_FALSE(linked.read("secret.ini"));
}

TEST(ParameterFolder, NoStateDirectoryNoFolder) {
  ParameterFolderOnDisk folder("");
  const auto w = folder.write("a.ini", "x\n");
  ASSERT_FALSE(w);
  EXPECT_EQ(w.error().code, "parameterFolderUnavailable");
  EXPECT_NE(w.error().hint.find("--state-dir"), std::string::npos);
  EXPECT_EQ(folder.read("a.ini").error().code, "parameterFolderUnavailable");
}

}  // namespace
}  // namespace shimmercal::devices
