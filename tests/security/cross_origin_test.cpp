// Rows 5-6 of issue 34: a page of another origin, or a rebound name, can change nothing and read
// nothing; the token's cookie belongs to one server, not to every port of the host.
#include "security_fixture.h"  // last: it includes <httplib.h>

namespace dragd3d::test {
namespace {

constexpr const char* kToken = "0123456789abcdef-security-token";

std::string request(const std::string& method, const std::string& path, int port, const std::string& headers,
                    const std::string& body) {
  return method + " " + path + " HTTP/1.1\r\nHost: 127.0.0.1:" + std::to_string(port) + "\r\n" + headers +
         "Content-Length: " + std::to_string(body.size()) + "\r\nConnection: close";
}

// Row 5: what a no-cors fetch from http://127.0.0.3/ can send (text/plain, no custom header, a
// foreign Origin) stores nothing, starts nothing; OPTIONS grants nothing; a rebound Host is refused.
TEST_F(SecureServer, Row05_APageOfAnotherOriginCanChangeNothingAndAReboundNameReadsNothing) {
  start();
  const std::string evil = "Origin: http://127.0.0.3\r\n";
  std::string a = raw(request("POST", "/api/meshes?name=pwned.obj", port_, evil + "Content-Type: text/plain\r\n", obj_), obj_);
  EXPECT_GE(status_of(a), 400) << a;
  EXPECT_LT(status_of(a), 500) << a;
  // Without an Origin (some clients send none), text/plain is refused all the same.
  a = raw(request("POST", "/api/meshes?name=pwned.obj", port_, "Content-Type: text/plain\r\n", obj_), obj_);
  EXPECT_EQ(status_of(a), 415) << a;
  // JSON without the X-DragD3D header and without the server's own Origin: refused.
  const std::string job = json{{"method", "arap"}, {"spec", spec_for("grid.obj")}}.dump();
  a = raw(request("POST", "/api/jobs", port_, "Content-Type: application/json\r\n", job), job);
  EXPECT_EQ(status_of(a), 403) << a;
  a = raw(request("POST", "/api/jobs", port_, evil + "Content-Type: application/json\r\nX-DragD3D: 1\r\n", job), job);
  EXPECT_EQ(status_of(a), 403) << a;
  EXPECT_FALSE(fs::exists(root_ / "uploads" / "pwned.obj"));
  auto jobs = get("/api/jobs");
  ASSERT_TRUE(jobs);
  EXPECT_EQ(json::parse(jobs->body)["jobs"].size(), 0u) << jobs->body;
  // The server's own page (its Origin) may post without the header.
  const std::string own = "Origin: http://127.0.0.1:" + std::to_string(port_) + "\r\n";
  a = raw(request("POST", "/api/jobs", port_, own + "Content-Type: application/json\r\n", job), job);
  EXPECT_EQ(status_of(a), 201) << a;
  // A preflight is never granted.
  a = raw(request("OPTIONS", "/api/jobs", port_,
                  evil + "Access-Control-Request-Method: POST\r\nAccess-Control-Request-Headers: x-dragd3d\r\n", ""));
  EXPECT_GE(status_of(a), 400) << a;
  EXPECT_EQ(a.find("Access-Control-Allow"), std::string::npos) << a;
  // DNS rebinding: evil.example resolved to 127.0.0.1 reads nothing.
  a = raw("GET /api/files HTTP/1.1\r\nHost: evil.example:" + std::to_string(port_) + "\r\nConnection: close");
  EXPECT_EQ(status_of(a), 403) << a;
  EXPECT_NE(a.find("--allowed-host"), std::string::npos) << a;
  EXPECT_EQ(a.find("grid.obj"), std::string::npos) << a;
  a = raw("GET /api/file?path=grid.obj HTTP/1.1\r\nHost: evil.example\r\nConnection: close");
  EXPECT_EQ(status_of(a), 403) << a;
  // Loopback names and literals are this server.
  for (const std::string host : {"localhost", "127.0.0.1", "[::1]"}) {
    a = raw("GET /api/files HTTP/1.1\r\nHost: " + host + ":" + std::to_string(port_) + "\r\nConnection: close");
    EXPECT_EQ(status_of(a), 200) << host << ": " << a;
  }
}

// Row 6: the cookie is named after the port (a page or server on another port of the host never
// receives it as its own), HttpOnly and SameSite=Strict; a foreign Origin carrying it is refused.
TEST_F(SecureServer, Row06_TheTokenCookieBelongsToThisServerOnly) {
  start(kToken);
  auto r = get(std::string("/?token=") + kToken);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 303);
  const std::string cookie = r->get_header_value("Set-Cookie");
  const std::string name = "dragd3d_token_" + std::to_string(port_);
  EXPECT_EQ(cookie.rfind(name + "=" + kToken + ";", 0), 0u) << cookie;
  EXPECT_NE(cookie.find("HttpOnly"), std::string::npos) << cookie;
  EXPECT_NE(cookie.find("SameSite=Strict"), std::string::npos) << cookie;
  // The port-less name another server of the host would set is not this server's token.
  std::string a = raw("GET /api/files HTTP/1.1\r\nHost: 127.0.0.1\r\nCookie: dragd3d_token=" + std::string(kToken) +
                      "\r\nConnection: close");
  EXPECT_EQ(status_of(a), 401) << a;
  a = raw("GET /api/files HTTP/1.1\r\nHost: 127.0.0.1\r\nCookie: " + name + "=" + kToken + "\r\nConnection: close");
  EXPECT_EQ(status_of(a), 200) << a;
  // A page on another port posting with the cookie (sent by the browser: cookies ignore ports).
  const std::string body = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  a = raw(request("POST", "/api/meshes?name=pwned.obj", port_,
                  "Origin: http://127.0.0.1:9\r\nContent-Type: text/plain\r\nCookie: " + name + "=" + kToken + "\r\n",
                  body),
          body);
  EXPECT_EQ(status_of(a), 403) << a;
  EXPECT_FALSE(fs::exists(root_ / "uploads" / "pwned.obj"));
}

}  // namespace
}  // namespace dragd3d::test
