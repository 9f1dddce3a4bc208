// Row 11 of issue 34: the token's details — scheme, file mode, printing, loopback, redirects.
#include <sys/stat.h>

#include "security_fixture.h"  // last: it includes <httplib.h>

namespace dragd3d::test {
namespace {

constexpr const char* kToken = "0123456789abcdef-security-token";

TEST_F(SecureServer, Row11_TheBearerSchemeIsCaseInsensitive) {
  start(kToken);
  for (const std::string scheme : {"Bearer", "bearer", "BEARER", "bEaReR"}) {
    auto r = running_->client().Get("/api/files", {{"Authorization", scheme + " " + kToken}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200) << scheme;
  }
  auto r = running_->client().Get("/api/files", {{"Authorization", std::string("Basic ") + kToken}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
}

TEST_F(SecureServer, Row11_NoRedirectToAnotherHost) {
  start(kToken);
  for (const std::string path : {"//evil.example/", "/\\evil.example/", "//evil.example"}) {
    const std::string a = raw("GET " + path + "?token=" + kToken + " HTTP/1.1\r\nHost: 127.0.0.1\r\nConnection: close");
    EXPECT_EQ(status_of(a), 303) << a;
    const auto at = a.find("Location: ");
    ASSERT_NE(at, std::string::npos) << a;
    EXPECT_EQ(a.substr(at + 10, 2), "/\r") << path << ": " << a.substr(at, 60);
  }
}

TEST(ServeSecurity, Row11_LoopbackIsDecidedByTheParsedAddress) {
  EXPECT_TRUE(serve::is_loopback("127.0.0.1"));
  EXPECT_TRUE(serve::is_loopback("127.255.0.3"));
  EXPECT_TRUE(serve::is_loopback("::1"));
  EXPECT_TRUE(serve::is_loopback("localhost"));
  EXPECT_FALSE(serve::is_loopback("127.evil.example"));
  EXPECT_FALSE(serve::is_loopback("127.0.0.1.evil.example"));
  EXPECT_FALSE(serve::is_loopback("0.0.0.0"));
  EXPECT_FALSE(serve::is_loopback("::ffff:127.0.0.1"));
  const fs::path d = temp_dir("security-host");
  const CommandResult r =
      run_command(dragd3d_binary().string() + " serve --root " + d.string() + " --port 0 --host 127.evil.example 2>&1");
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.out.find("is not a loopback address"), std::string::npos) << r.out;
}

// A token file others can read is named in one warning line, and a token from a file is never
// printed.
TEST(ServeSecurity, Row11_AReadableTokenFileIsWarnedAboutAndItsTokenNeverPrinted) {
  const fs::path d = temp_dir("security-token-file");
  std::ofstream(d / "token") << kToken << "\n";
  ::chmod((d / "token").c_str(), 0644);
  const std::string cmd = "timeout -s INT 3 " + dragd3d_binary().string() + " serve --root " + d.string() +
                          " --port 0 --token-file " + (d / "token").string() + " 2>&1";
  CommandResult r = run_command(cmd);
  EXPECT_NE(r.out.find("readable by group or others"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find(kToken), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("open http://127.0.0.1:"), std::string::npos) << r.out;
  ::chmod((d / "token").c_str(), 0600);
  r = run_command(cmd);
  EXPECT_EQ(r.out.find("readable by group"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find(kToken), std::string::npos) << r.out;
}

}  // namespace
}  // namespace dragd3d::test
