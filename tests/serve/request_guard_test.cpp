// RequestGuard (request_guard.h): the Host allow-list with --allowed-host, and what a
// state-changing request must show. The attacks themselves are tests/security.
#include "dragd3d/serve/request_guard.h"

#include <gtest/gtest.h>

namespace dragd3d::serve {
namespace {

RequestHead post(const std::string& host, const std::string& type, bool header, const std::string& origin = "") {
  return RequestHead{"POST", "/api/jobs", host, origin, type, "", header};
}

TEST(RequestGuard, HostsAreLoopbackTheBindAddressOrAllowedNames) {
  const RequestGuard g("127.0.0.1", {"Gpu-Box.example.org"});
  for (const std::string h : {"localhost", "localhost:8080", "127.0.0.1:8080", "127.9.9.9", "[::1]:80", "gpu-box.example.org",
                              "GPU-BOX.example.org:443"})
    EXPECT_TRUE(g.host_allowed(h)) << h;
  for (const std::string h : {"", "evil.example", "127.evil.example", "10.0.0.1", "[::2]", "gpu-box.example.org.evil"})
    EXPECT_FALSE(g.host_allowed(h)) << h;
  // Bound to every address: any IP literal (a rebinding page needs a name), names still listed.
  const RequestGuard any("0.0.0.0", {});
  EXPECT_TRUE(any.host_allowed("10.0.0.1:8080"));
  EXPECT_TRUE(any.host_allowed("[fe80::1]:8080"));
  EXPECT_FALSE(any.host_allowed("gpu-box:8080"));
  const std::optional<Refusal> r = g.check(RequestHead{"GET", "/api/files", "evil.example:80", "", "", "", false});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403);
  EXPECT_EQ(r->message, "Host \"evil.example:80\" is not this server's name: start dragd3d serve with --allowed-host "
                        "evil.example to allow it");
}

TEST(RequestGuard, AStateChangeNeedsJsonAndTheHeaderOrTheServersOwnOrigin) {
  const RequestGuard g("127.0.0.1", {});
  EXPECT_FALSE(g.check(post("127.0.0.1:8080", "application/json", true)));
  EXPECT_FALSE(g.check(post("127.0.0.1:8080", "Application/JSON; charset=utf-8", true)));
  EXPECT_FALSE(g.check(post("127.0.0.1:8080", "application/json", false, "http://127.0.0.1:8080")));
  EXPECT_EQ(g.check(post("127.0.0.1:8080", "application/json", false))->status, 403);
  EXPECT_EQ(g.check(post("127.0.0.1:8080", "text/plain", true))->status, 415);
  EXPECT_EQ(g.check(post("127.0.0.1:8080", "application/json", true, "http://127.0.0.1:9999"))->status, 403);
  EXPECT_EQ(g.check(post("127.0.0.1:8080", "application/json", true, "null"))->status, 403);
  RequestHead upload = post("127.0.0.1", "application/octet-stream", true);
  upload.path = "/api/meshes";
  EXPECT_FALSE(g.check(upload));
  upload.content_encoding = "gzip";
  EXPECT_EQ(g.check(upload)->status, 415);
  RequestHead options{"OPTIONS", "/api/jobs", "127.0.0.1", "http://evil.example", "", "", false};
  EXPECT_EQ(g.check(options)->status, 403);  // a foreign Origin, before anything else
  options.origin = "";
  EXPECT_EQ(g.check(options)->status, 405);
}

}  // namespace
}  // namespace dragd3d::serve
