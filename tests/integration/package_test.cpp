// The installed service: `cmake --install` into a scratch root (layout, the unit written for
// the prefix), the units under systemd-analyze (verify, and the security exposure, which
// docs/operations.md quotes), the generated man pages under groff and man, the packaged
// config file, the build tree's dashboard, and the Debian package: cpack, lintian, dpkg -x,
// and the installed shimmercald started from the unpacked tree on loopback. A tool this
// machine lacks skips its test with the reason.
#include <gtest/gtest.h>
#include <sys/wait.h>

#include <array>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <sstream>
#include <string>
#include <vector>

#include "daemon_process.hpp"
#include "rpc_client.hpp"
#include "../support/shell_command.hpp"

namespace shimmercal::testing {
namespace {

namespace fs = std::filesystem;

using Output = shimmercal::testing::CommandOutput;  // stdout and stderr together

Output sh(const std::string& command) { return shimmercal::testing::run_shell("(" + command + ") 2>&1"); }

bool have(const std::string& tool) { return sh("command -v " + tool + " >/dev/null").status == 0; }

std::string quoted(const fs::path& p) { return "'" + p.string() + "'"; }

fs::path build_dir() { return SHIMMERCAL_BINARY_DIR; }
// Where the build installs a kind of file under `root`: the directory of pkg-config systemd,
// or relative to the prefix without it.
fs::path installed_dir(const fs::path& root, const std::string& prefix, const fs::path& dir) {
  return dir.is_absolute() ? root / dir.relative_path() : root / fs::path(prefix).relative_path() / dir;
}
fs::path unit_dir_under(const fs::path& root, const std::string& prefix) {
  return installed_dir(root, prefix, SHIMMERCAL_SYSTEMD_UNIT_DIR);
}

std::string line_starting(const std::string& text, const std::string& start) {
  std::istringstream in(text);
  for (std::string line; std::getline(in, line);)
    if (line.rfind(start, 0) == 0) return line;
  return {};
}

// The keys shimmercald knows, from the generated reference (| `key` | ... rows).
std::set<std::string> daemon_keys() {
  std::set<std::string> keys;
  const Output doc = sh(quoted(daemon_binary()) + " --print-config-doc");
  static const std::regex row(R"(^\| `([a-z_0-9]+)` \|)");
  std::istringstream in(doc.out);
  for (std::string line; std::getline(in, line);) {
    std::smatch m;
    if (std::regex_search(line, m, row)) keys.insert(m[1]);
  }
  return keys;
}

// ---- cmake --install into a scratch root, once for the suite -----------------------------

class Installed : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new fs::path(make_temp_dir("install"));
    install_ = new Output(sh("DESTDIR=" + quoted(*root_) + " cmake --install " + quoted(build_dir()) + " --prefix /usr"));
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    fs::remove_all(*root_, ec);
    delete root_;
    delete install_;
  }
  void SetUp() override { ASSERT_EQ(install_->status, 0) << install_->out; }
  static const fs::path& root() { return *root_; }
  static fs::path service() { return unit_dir_under(root(), "/usr") / "shimmercald.service"; }

  static fs::path* root_;
  static Output* install_;
};
fs::path* Installed::root_ = nullptr;
Output* Installed::install_ = nullptr;

TEST_F(Installed, LaysOutProgramsDashboardUnitsManPagesAndDocs) {
  for (const char* f : {"usr/sbin/shimmercald", "usr/bin/shimmercal", "usr/bin/shimmer-sim",
                        "usr/share/shimmercal/web/index.html", "etc/shimmercal/shimmercald.conf",
                        "usr/share/man/man8/shimmercald.8.gz", "usr/share/man/man1/shimmercal.1.gz",
                        "usr/share/man/man1/shimmer-sim.1.gz", "usr/share/doc/shimmercal/operations.md",
                        "usr/share/doc/shimmercal/configuration.md", "usr/share/doc/shimmercal/copyright",
                        "usr/share/doc/shimmercal/changelog.gz"}) {
    EXPECT_TRUE(fs::exists(root() / f)) << f;
  }
  EXPECT_TRUE(fs::exists(service()));
  EXPECT_TRUE(fs::exists(unit_dir_under(root(), "/usr") / "shimmercald.socket"));
  EXPECT_TRUE(fs::exists(installed_dir(root(), "/usr", SHIMMERCAL_SYSUSERS_DIR) / "shimmercal.conf"));
  EXPECT_TRUE(fs::exists(installed_dir(root(), "/usr", SHIMMERCAL_UDEV_RULES_DIR) / "60-shimmercal.rules"));
  // The dashboard's vendored libraries come along when scripts/setup has filled web/vendor.
  if (fs::exists(source_dir() / "web" / "vendor")) {
    EXPECT_TRUE(fs::exists(root() / "usr/share/shimmercal/web/vendor"));
  }
  // The unit names the installed paths of this prefix.
  EXPECT_EQ(line_starting(read_text(service()), "ExecStart="),
            "ExecStart=/usr/sbin/shimmercald --config /etc/shimmercal/shimmercald.conf");
}

// The same build installed elsewhere: the unit follows the prefix (GNUInstallDirs' /opt rule).
TEST(Install, UnitFollowsThePrefix) {
  const fs::path root = make_temp_dir("install-opt");
  const Output o = sh("DESTDIR=" + quoted(root) + " cmake --install " + quoted(build_dir()) + " --prefix /opt/shimmercal");
  ASSERT_EQ(o.status, 0) << o.out;
  const fs::path unit = unit_dir_under(root, "/opt/shimmercal") / "shimmercald.service";
  EXPECT_EQ(line_starting(read_text(unit), "ExecStart="),
            "ExecStart=/opt/shimmercal/sbin/shimmercald --config /etc/opt/shimmercal/shimmercal/shimmercald.conf");
  EXPECT_TRUE(fs::exists(root / "etc/opt/shimmercal/shimmercal/shimmercald.conf"));
  std::error_code ec;
  fs::remove_all(root, ec);
}

// systemd-analyze verify on the installed units. It checks that ExecStart= and
// Documentation=man: exist on this host, so the copies it reads differ from the installed
// files in one thing only: ExecStart= names the binary under the scratch root; the man pages
// are found there through MANPATH. (Its --root= would also need sysinit.target and /bin/sh
// inside the root.)
TEST_F(Installed, UnitsVerify) {
  if (!have("systemd-analyze")) GTEST_SKIP() << "systemd-analyze is not installed (Debian package systemd)";
  const fs::path units = unit_dir_under(root(), "/usr");
  const fs::path copies = make_temp_dir("units");
  std::string service = read_text(units / "shimmercald.service");
  const std::string exec = "ExecStart=/usr/sbin/shimmercald";
  ASSERT_NE(service.find(exec), std::string::npos);
  service.replace(service.find(exec), exec.size(), "ExecStart=" + (root() / "usr/sbin/shimmercald").string());
  std::ofstream(copies / "shimmercald.service") << service;
  fs::copy_file(units / "shimmercald.socket", copies / "shimmercald.socket");
  const Output o = sh("MANPATH=" + quoted(root() / "usr/share/man") + " systemd-analyze verify " +
                      quoted(copies / "shimmercald.service") + " " + quoted(copies / "shimmercald.socket"));
  EXPECT_EQ(o.status, 0) << o.out;
  EXPECT_EQ(o.out, "") << "systemd-analyze verify has remarks";
  std::error_code ec;
  fs::remove_all(copies, ec);
}

TEST_F(Installed, ServiceExposureAtMostTwoAndAHalf) {
  if (!have("systemd-analyze")) GTEST_SKIP() << "systemd-analyze is not installed (Debian package systemd)";
  const Output o = sh("systemd-analyze security --offline=yes --root=" + quoted(root()) + " " + quoted(service()));
  const std::smatch m = [&] {
    std::smatch r;
    static const std::regex overall(R"(Overall exposure level for shimmercald\.service: ([0-9.]+))");
    std::regex_search(o.out, r, overall);
    return r;
  }();
  ASSERT_FALSE(m.empty()) << o.out;
  const double exposure = std::stod(m[1]);
  std::printf("systemd-analyze security --offline=yes: exposure %.1f\n", exposure);
  EXPECT_LE(exposure, 2.5) << o.out;
  // docs/operations.md quotes the figure; keep it in step.
  EXPECT_NE(read_text(source_dir() / "docs" / "operations.md").find(m[1].str() + " "), std::string::npos)
      << "docs/operations.md does not quote the exposure " << m[1];
}

// ---- man pages ---------------------------------------------------------------------------

TEST(ManPages, GeneratedFromTheTablesAndValidRoff) {
  const fs::path man = build_dir() / "man";
  const std::vector<std::string> pages = {"shimmercald.8", "shimmercal.1", "shimmer-sim.1"};
  for (const auto& p : pages) {
    ASSERT_TRUE(fs::exists(man / p)) << p;
    ASSERT_TRUE(fs::exists(man / (p + ".gz"))) << p;
  }
  // Every configuration key and every command is in its page.
  const std::string daemon_page = read_text(man / "shimmercald.8");
  for (const auto& key : daemon_keys()) {
    EXPECT_NE(daemon_page.find("Key: " + key + "."), std::string::npos) << key;
  }
  const std::string cli_page = read_text(man / "shimmercal.1");
  for (const char* command : {"solve", "simulate", "history", "params"})
    EXPECT_NE(cli_page.find("COMMAND: " + std::string(command)), std::string::npos) << command;

  if (!have("groff")) GTEST_SKIP() << "groff is not installed (Debian package groff-base)";
  for (const auto& p : pages) {
    const Output o = sh("groff -man -z -ww " + quoted(man / p));
    EXPECT_EQ(o.status, 0) << p << "\n" << o.out;
    EXPECT_EQ(o.out, "") << p << ": groff warnings";
    if (have("man")) {
      // What lintian runs on every page of a package.
      const Output m = sh("LC_ALL=C.UTF-8 MANROFFSEQ='' MANWIDTH=80 man --warnings -E UTF-8 -l -Tutf8 -Z " +
                          quoted(man / (p + ".gz")) + " >/dev/null");
      EXPECT_EQ(m.status, 0) << p << "\n" << m.out;
      EXPECT_EQ(m.out, "") << p << ": man warnings";
    }
  }
}

// ---- the packaged config file ------------------------------------------------------------

// Every key of the packaged config has a comment and is one the daemon knows, and the daemon
// reads the file as the unit passes it.
TEST(ConfigExample, EveryKeyExplainedAndAcceptedByTheDaemon) {
  const fs::path example = source_dir() / "systemd" / "shimmercald.conf";
  const std::set<std::string> known = daemon_keys();
  ASSERT_GT(known.size(), 20u);
  std::istringstream in(read_text(example));
  bool comment_before = false;
  int keys = 0;
  for (std::string line; std::getline(in, line);) {
    if (line.empty()) { comment_before = false; continue; }
    if (line[0] == '#') { comment_before = true; continue; }
    const std::string key = line.substr(0, line.find_first_of(" ="));
    ++keys;
    EXPECT_TRUE(comment_before) << key << " has no comment saying why";
    EXPECT_TRUE(known.count(key)) << "unknown key " << key;
  }
  EXPECT_GE(keys, 7);
  // --version parses the whole configuration, then exits.
  const Output o = sh(quoted(daemon_binary()) + " --config " + quoted(example) + " --version");
  EXPECT_EQ(o.status, 0) << o.out;
}

// ---- the dashboard of a build-tree binary ------------------------------------------------

TEST(WebRoot, BuildTreeBinaryServesTheSourceDashboard) {
  DaemonProcess d({});
  ASSERT_TRUE(d.start()) << d.log();
  const HttpReply r = http_request(d.port(), http::verb::get, "/");
  EXPECT_EQ(r.status, 200u) << d.log();
  EXPECT_EQ(r.body, read_text(source_dir() / "web" / "index.html"));
  EXPECT_NE(d.log().find("dashboard files from " + (source_dir() / "web").string()), std::string::npos) << d.log();
}

// ---- the Debian package ------------------------------------------------------------------

TEST(Package, BuildsLintsAndRunsFromTheUnpackedTree) {
  for (const char* tool : {"cpack", "dpkg-deb", "dpkg-shlibdeps", "lintian"}) {
    if (!have(tool)) GTEST_SKIP() << tool << " is not installed (scripts/setup installs dpkg-dev and lintian)";
  }
  const fs::path scratch = make_temp_dir("package");
  // Packs the build as it is (cpack builds nothing: CMAKE_SKIP_INSTALL_ALL_DEPENDENCY).
  const Output packed = sh("cd " + quoted(scratch) + " && cpack -G DEB --config " +
                           quoted(build_dir() / "CPackConfig.cmake") + " -B " + quoted(scratch));
  ASSERT_EQ(packed.status, 0) << packed.out;
  fs::path deb;
  for (const auto& e : fs::directory_iterator(scratch))
    if (e.path().extension() == ".deb") deb = e.path();
  ASSERT_FALSE(deb.empty()) << packed.out;
  std::printf("package %s, %.0f KiB\n", deb.filename().c_str(), double(fs::file_size(deb)) / 1024.0);

  const Output info = sh("dpkg-deb --info " + quoted(deb));
  EXPECT_NE(info.out.find("Package: shimmercal"), std::string::npos) << info.out;
  EXPECT_NE(info.out.find("libserialport"), std::string::npos) << "dependencies from dpkg-shlibdeps\n" << info.out;
  for (const char* member : {"postinst", "prerm", "postrm", "conffiles"})
    EXPECT_NE(info.out.find(member), std::string::npos) << member << "\n" << info.out;
  EXPECT_EQ(sh("dpkg-deb --ctrl-tarfile " + quoted(deb) + " | tar -xOf - ./conffiles").out,
            "/etc/shimmercal/shimmercald.conf\n");

  // Every error or warning fails (the package has no overrides); the informational findings
  // left are explained in docs/operations.md ("Lintian").
  const Output lint = sh("lintian --fail-on error,warning --display-info " + quoted(deb));
  std::printf("%s", lint.out.c_str());
  EXPECT_EQ(lint.status, 0) << lint.out;
  const std::string operations = read_text(source_dir() / "docs" / "operations.md");
  static const std::regex finding(R"(^[EWIPX]: shimmercal: ([a-z0-9.+-]+))");
  std::set<std::string> tags;
  std::istringstream lines(lint.out);
  for (std::string line; std::getline(lines, line);) {
    std::smatch m;
    if (std::regex_search(line, m, finding)) tags.insert(m[1]);
  }
  for (const auto& tag : tags) {
    EXPECT_NE(operations.find("`" + tag + "`"), std::string::npos)
        << "docs/operations.md does not explain the lintian finding " << tag;
  }

  // The installed daemon, from the unpacked tree: its own web root, an emulated device.
  const fs::path root = scratch / "root";
  const Output unpacked = sh("dpkg -x " + quoted(deb) + " " + quoted(root));
  ASSERT_EQ(unpacked.status, 0) << unpacked.out;
  DaemonProcess d({"--state-dir", (root / "var/lib/shimmercal").string(), "--simulate", "1", "--simulate-fast"});
  d.set_binary(root / "usr/sbin/shimmercald");
  ASSERT_TRUE(d.start()) << d.log();
  const HttpReply health = http_request(d.port(), http::verb::get, "/healthz");
  EXPECT_EQ(health.status, 200u);
  const HttpReply page = http_request(d.port(), http::verb::get, "/");
  EXPECT_EQ(page.status, 200u);
  EXPECT_EQ(page.body, read_text(root / "usr/share/shimmercal/web/index.html"));
  EXPECT_NE(d.log().find("dashboard files from " + (root / "usr/share/shimmercal/web").string()), std::string::npos)
      << d.log();
  const HttpReply devices = rpc_post(d.port(), WsClient::request(1, "devices.list"));
  ASSERT_EQ(devices.status, 200u);
  EXPECT_NE(devices.body.find("\"sim-1\""), std::string::npos) << devices.body;
  EXPECT_TRUE(fs::exists(root / "var/lib/shimmercal/history.sqlite"));
  d.signal(SIGTERM);
  EXPECT_EQ(d.wait_exit(std::chrono::seconds(20)), 0) << d.log();

  std::error_code ec;
  fs::remove_all(scratch, ec);
}

}  // namespace
}  // namespace shimmercal::testing
