// Access rules: listen addresses, the Host and Origin allow-lists, tokens, subprotocols;
// and the static allow-list, which serves only what it loaded.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "daemon/server/access.hpp"
#include "daemon/server/metrics.hpp"
#include "daemon/server/static_files.hpp"

namespace shimmercal::server {
namespace {

TEST(ListenAddressTest, Parse) {
  auto a = parse_listen_address("127.0.0.1:8750");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 8750);
  EXPECT_TRUE(is_loopback(*a));
  a = parse_listen_address("[::1]:0");
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->host, "::1");
  EXPECT_EQ(a->to_string(), "[::1]:0");
  EXPECT_TRUE(is_loopback(*a));
  EXPECT_FALSE(is_loopback(*parse_listen_address("0.0.0.0:80")));
  EXPECT_FALSE(is_loopback(*parse_listen_address("[::]:80")));
  EXPECT_FALSE(is_loopback(*parse_listen_address("192.168.1.5:80")));
  EXPECT_TRUE(is_loopback(*parse_listen_address("127.0.0.2:80")));
  for (const char* bad : {"localhost:8750", "127.0.0.1", "127.0.0.1:99999", "::1:80", "[::1]", ":80", "1.2.3.4:x"}) {
    auto r = parse_listen_address(bad);
    EXPECT_FALSE(r.ok()) << bad;
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find(bad), std::string::npos);
    }
  }
}

TEST(AccessPolicyTest, HostAllowList) {
  AccessPolicy p({"lab-pc.local"}, {}, {*parse_listen_address("127.0.0.1:8750"), *parse_listen_address("[::1]:8750")});
  for (const char* ok : {"localhost:8750", "127.0.0.1:8750", "[::1]:8750", "LOCALHOST:8750", "localhost", "lab-pc.local:8750"}) {
    EXPECT_TRUE(p.host_allowed(ok)) << ok;
  }
  for (const char* bad : {"evil.example:8750", "localhost:8751", "", "127.0.0.1:", "[::1", "::1", "localhost.:8750",
                          "0.0.0.0:8750"}) {
    EXPECT_FALSE(p.host_allowed(bad)) << bad;
  }
  AccessPolicy any({"*"}, {}, {*parse_listen_address("127.0.0.1:8750")});
  EXPECT_TRUE(any.host_allowed("whatever:1"));
}

TEST(AccessPolicyTest, UnspecifiedListenAddressIsNotAHostName) {
  AccessPolicy p({}, {}, {*parse_listen_address("0.0.0.0:8750")});
  EXPECT_FALSE(p.host_allowed("0.0.0.0:8750"));
  EXPECT_TRUE(p.host_allowed("localhost:8750"));
}

TEST(AccessPolicyTest, OriginAllowList) {
  AccessPolicy p({}, {"https://dash.example"}, {*parse_listen_address("127.0.0.1:8750")});
  EXPECT_TRUE(p.origin_allowed("http://localhost:8750"));
  EXPECT_TRUE(p.origin_allowed("http://127.0.0.1:8750"));
  EXPECT_TRUE(p.origin_allowed("https://dash.example"));
  for (const char* bad : {"null", "http://evil.example", "http://localhost:9999", "file://", "http://localhost:8750/x",
                          "https://dash.example.evil", "ws://localhost:8750"}) {
    EXPECT_FALSE(p.origin_allowed(bad)) << bad;
  }
}

TEST(Tokens, ComparisonAndHeaders) {
  EXPECT_TRUE(token_equal("abcdefghijklmnop", "abcdefghijklmnop"));
  EXPECT_FALSE(token_equal("abcdefghijklmnop", "abcdefghijklmnoq"));
  EXPECT_FALSE(token_equal("abc", "abcd"));
  EXPECT_FALSE(token_equal("", "x"));
  EXPECT_EQ(bearer_token("Bearer abc"), "abc");
  EXPECT_EQ(bearer_token("bearer   abc  "), "abc");
  EXPECT_FALSE(bearer_token("Basic abc"));
  EXPECT_FALSE(bearer_token("Bearer "));
  EXPECT_FALSE(bearer_token(""));
}

TEST(Tokens, Subprotocols) {
  auto o = parse_subprotocols("shimmercal.v1, bearer.s3cr3t");
  EXPECT_TRUE(o.any);
  EXPECT_TRUE(o.api);
  EXPECT_EQ(o.token, "s3cr3t");
  o = parse_subprotocols("");
  EXPECT_FALSE(o.any);
  EXPECT_FALSE(o.api);
  o = parse_subprotocols("chat");
  EXPECT_TRUE(o.any);
  EXPECT_FALSE(o.api);
  EXPECT_FALSE(o.token);
}

class StaticFilesTest : public ::testing::Test {
 protected:
  void SetUp() override {
    root = std::filesystem::temp_directory_path() /
           ("shimmercal-static-" + std::to_string(::testing::UnitTest::GetInstance()->random_seed()) + "-" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(root);
    std::filesystem::create_directories(root / "js");
    std::filesystem::create_directories(root / ".git");
    write(root / "index.html", "<h1>hi</h1>");
    write(root / "js" / "app.js", "export {}");
    write(root / ".secret.js", "no");
    write(root / ".git" / "config.txt", "no");
    write(root / "notes.exe", "no");
    write(root.parent_path() / "outside.txt", "outside");
    std::filesystem::create_symlink(root.parent_path() / "outside.txt", root / "link.txt");
  }
  void TearDown() override {
    std::filesystem::remove_all(root);
    std::filesystem::remove(root.parent_path() / "outside.txt");
  }
  static void write(const std::filesystem::path& p, const std::string& s) { std::ofstream(p) << s; }
  std::filesystem::path root;
};

TEST_F(StaticFilesTest, ServesOnlyTheAllowList) {
  auto files = StaticFiles::load(root);
  ASSERT_TRUE(files.ok()) << files.error().message;
  EXPECT_EQ(files->paths(), (std::vector<std::string>{"/index.html", "/js/app.js"}));
  ASSERT_NE(files->find("/"), nullptr);
  EXPECT_EQ(files->find("/")->content, "<h1>hi</h1>");
  EXPECT_EQ(files->find("/index.html?v=2")->mime, "text/html; charset=utf-8");
  EXPECT_EQ(files->find("/js/app.js")->mime, "text/javascript; charset=utf-8");
  EXPECT_EQ(files->find("/js/app.js")->etag.front(), '"');
  for (const char* bad : {"/../outside.txt", "/js/../index.html", "/link.txt", "/.secret.js", "/.git/config.txt",
                          "/notes.exe", "/%2e%2e/outside.txt", "index.html", "", "/js", "/JS/app.js"}) {
    EXPECT_EQ(files->find(bad), nullptr) << bad;
  }
  EXPECT_GE(files->skipped().size(), 3u);
}

TEST_F(StaticFilesTest, MissingRootIsAnError) {
  auto files = StaticFiles::load(root / "nope");
  ASSERT_FALSE(files.ok());
  EXPECT_EQ(files.error().code, "webRootMissing");
}

TEST(Metrics, PrometheusText) {
  MetricsRegistry m;
  m.counter("x_total", "things", {{"kind", "a\"b"}}).inc(3);
  m.counter("x_total", "things", {{"kind", "c"}}).inc();
  m.gauge("y", "level").set(1.5);
  m.gauge_callback("z", "computed", [] { return 7.0; });
  EXPECT_EQ(&m.counter("x_total", "things", {{"kind", "c"}}), &m.counter("x_total", "things", {{"kind", "c"}}));
  EXPECT_EQ(m.render(),
            "# HELP x_total things\n# TYPE x_total counter\nx_total{kind=\"a\\\"b\"} 3\nx_total{kind=\"c\"} 1\n"
            "# HELP y level\n# TYPE y gauge\ny 1.5\n"
            "# HELP z computed\n# TYPE z gauge\nz 7\n");
  EXPECT_THROW(m.gauge("x_total", "things"), std::logic_error);
  EXPECT_THROW(m.counter("bad name", "x"), std::logic_error);
}

}  // namespace
}  // namespace shimmercal::server
