// Rows 7-9 and 12 of issue 34: every body and connection has a limit and a timeout, and every
// request a deadline for its headers. The timing figures are printed; their bounds leave room for
// a busy machine (each is stated where it is).
#include <algorithm>
#include <thread>
#include <vector>

#include "security_fixture.h"  // last: it includes <httplib.h>

namespace dragd3d::test {
namespace {

using Clock = std::chrono::steady_clock;

double ms_since(Clock::time_point t0) { return std::chrono::duration<double, std::milli>(Clock::now() - t0).count(); }

std::string post_head(const std::string& path, const std::string& headers) {
  return "POST " + path + " HTTP/1.1\r\nHost: 127.0.0.1\r\nX-DragD3D: 1\r\n" + headers + "Connection: close";
}

// Row 7: an array nested 100 000 deep is a 400 naming the limit, and the server lives on.
TEST_F(SecureServer, Row07_DeepNestingIsA400NamingTheLimitNeverACrash) {
  start();
  for (const size_t depth : {100000u, 30000u, 65u}) {
    const std::string body = "{\"spec\": {\"mesh\": \"grid.obj\", \"handles\": " + std::string(depth, '[') +
                             std::string(depth, ']') + "}}";
    auto r = running_->client().Post("/api/spec/resolve", {{"X-DragD3D", "1"}}, body, "application/json");
    ASSERT_TRUE(r) << depth;
    EXPECT_EQ(r->status, 400) << r->body;
    EXPECT_NE(r->body.find("nesting deeper than 64"), std::string::npos) << r->body;
  }
  auto r = get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

// Row 8: a chunked body is counted against the 8 MiB limit as it arrives; an encoded body is
// refused (a 261 KB gzip body would inflate to 256 MiB).
TEST_F(SecureServer, Row08_ChunkedBodiesMeetTheLimitAndEncodedBodiesAreRefused) {
  start();
  RawConnection c(port_);
  ASSERT_TRUE(c.connected());
  c.send(post_head("/api/meshes?name=big.obj", "Content-Type: application/octet-stream\r\nTransfer-Encoding: chunked\r\n") +
         "\r\n\r\n");
  const std::string chunk(1 << 16, '#');
  char size[32];
  std::snprintf(size, sizeof size, "%zx\r\n", chunk.size());
  size_t sent = 0;
  while (sent < (64u << 20) && c.send(size + chunk + "\r\n")) sent += chunk.size();
  c.send("0\r\n\r\n");
  const std::string a = c.receive();
  EXPECT_EQ(status_of(a), 413) << a.substr(0, 200) << " after " << sent << " bytes";
  EXPECT_FALSE(fs::exists(root_ / "uploads" / "big.obj"));

  const std::string gz("\x1f\x8b\x08\x00\x00\x00\x00\x00\x00\x03\x03\x00\x00\x00\x00\x00\x00\x00\x00\x00", 20);
  const std::string b = raw(post_head("/api/meshes?name=gz.obj", "Content-Type: application/octet-stream\r\nContent-Encoding: gzip\r\n"
                                                                 "Content-Length: 20\r\n"),
                            gz);
  EXPECT_EQ(status_of(b), 415) << b;
  EXPECT_FALSE(fs::exists(root_ / "uploads" / "gz.obj"));
}

// A job that runs until cancelled: a geometry-only edit with many iterations.
std::string start_long_job(SecureServer& s, httplib::Client& c) {
  json spec{{"mesh", "grid.obj"}, {"prior", "none"}, {"iterations", 1000000}, {"region", "all"},
            {"handles", json::array({json{{"vertex", 24}, {"offset", {0.0, 0.0, 0.2}}}})}};
  auto r = c.Post("/api/jobs", {{"X-DragD3D", "1"}}, json{{"spec", spec}}.dump(), "application/json");
  EXPECT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
  return json::parse(r->body)["id"].get<std::string>();
}

// Row 9: 50 clients sending a header byte a second and 16 open event streams leave the server
// answering a new client's GET /api/files within 1 s; a body that never arrives is dropped.
TEST_F(SecureServer, Row09_SlowClientsAndEventStreamsCannotStarveTheServer) {
  start();
  httplib::Client api("127.0.0.1", port_);
  api.set_read_timeout(10, 0);
  const std::string id = start_long_job(*this, api);
  std::vector<std::unique_ptr<RawConnection>> streams, slow;
  for (int i = 0; i < 16; ++i) {
    streams.push_back(std::make_unique<RawConnection>(port_));
    streams.back()->send("GET /api/jobs/" + id + "/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");
  }
  for (int i = 0; i < 50; ++i) {
    slow.push_back(std::make_unique<RawConnection>(port_));
    slow.back()->send("G");
  }
  std::atomic<bool> stop{false};
  std::thread drip([&] {
    const std::string line = "ET /api/files HTTP/1.1\r\nX-Slow: ";
    for (size_t k = 0; !stop; k = (k + 1) % line.size()) {
      for (auto& s : slow) s->send(std::string(1, line[k]));
      for (int t = 0; t < 10 && !stop; ++t) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  });
  std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  std::vector<double> ms;
  for (int i = 0; i < 5; ++i) {
    httplib::Client fresh("127.0.0.1", port_);
    fresh.set_read_timeout(5, 0);
    const auto t0 = Clock::now();
    auto r = fresh.Get("/api/files");
    ms.push_back(r && r->status == 200 ? ms_since(t0) : 1e9);
  }
  stop = true;
  drip.join();
  std::printf("GET /api/files with 50 slow clients and 16 event streams: %.1f %.1f %.1f %.1f %.1f ms\n", ms[0], ms[1],
              ms[2], ms[3], ms[4]);
  std::sort(ms.begin(), ms.end());
  EXPECT_LT(ms[2], 1000.0) << "median";  // the bound; the median rides out a busy moment
  EXPECT_LT(ms[4], 5000.0) << "slowest";
  auto r = api.Post(("/api/jobs/" + id + "/cancel").c_str(), {{"X-DragD3D", "1"}}, "{}", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
  slow.clear();
  streams.clear();

  // A 2 GB Content-Length with a 40-byte body: dropped after the read timeout, not held.
  RawConnection c(port_);
  c.send(post_head("/api/jobs", "Content-Type: application/json\r\nContent-Length: 2000000000\r\n") + "\r\n\r\n" +
         std::string(40, ' '));
  const auto t0 = Clock::now();
  EXPECT_TRUE(c.closed_within(std::chrono::milliseconds(12000)));
  const double held = ms_since(t0);
  std::printf("a body that never arrives held its connection %.0f ms\n", held);
  EXPECT_LT(held, 8000.0);  // the read timeout is 5 s; the old server held it 15 s
}

// Row 9, the headers: a client that sends its request line a byte at a time, each byte well
// within the read timeout, is cut off once read_timeout + header_deadline have passed since its
// accept (cpp-httplib alone held it as long as the bytes kept coming); a kept-alive client that
// is idle for less than that, and a request that takes longer than that once its headers are
// in (an event stream), are not.
TEST_F(SecureServer, Row09_HeadersDrippedAByteAtATimeAreCutOffAtTheDeadline) {
  start("", [](serve::ServerOptions& o) {
    o.read_timeout = std::chrono::seconds(2);
    o.header_deadline = std::chrono::seconds(1);
  });
  httplib::Client api("127.0.0.1", port_);
  api.set_read_timeout(10, 0);
  api.set_keep_alive(true);
  const std::string id = start_long_job(*this, api);
  RawConnection stream(port_);
  stream.send("GET /api/jobs/" + id + "/events HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n");

  RawConnection drip(port_);
  const std::string line = "GET /api/files HTTP/1.1\r\nHost: 127.0.0.1\r\nX-Slow: " + std::string(200, 'x');
  const auto t0 = Clock::now();
  bool open = true;
  size_t k = 0;
  while (open && ms_since(t0) < 9000) {
    open = drip.send(std::string(1, line[k++ % line.size()])) && !drip.closed_within(std::chrono::milliseconds(400));
  }
  const double held = ms_since(t0);
  std::printf("a request line dripped at 2.5 bytes/s: %s after %.0f ms (allowance 3000 ms)\n",
              open ? "still open" : "cut off", held);
  EXPECT_FALSE(open) << "still open after " << held << " ms";
  EXPECT_GT(held, 2500.0);  // not before its allowance
  EXPECT_LT(held, 6000.0);  // the allowance, the watch's 0.2 s and room for a busy machine

  // The kept-alive client, idle 1.5 s between requests (< the allowance), is answered each time
  // on the same connection; the event stream (headers in long ago) is still open.
  for (int i = 0; i < 2; ++i) {
    const auto r = api.Get("/api/files");
    ASSERT_TRUE(r) << httplib::to_string(r.error());
    EXPECT_EQ(r->status, 200);
    std::this_thread::sleep_for(std::chrono::milliseconds(1500));
  }
  EXPECT_FALSE(stream.closed_within(std::chrono::milliseconds(200))) << "the event stream was cut off";
  auto r = api.Post(("/api/jobs/" + id + "/cancel").c_str(), {{"X-DragD3D", "1"}}, "{}", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200) << r->body;
}

// Row 12: a request on a kept-alive connection is answered in about the time of a fresh one
// (TCP_NODELAY: no Nagle + delayed-ACK wait of ~40 ms).
TEST_F(SecureServer, Row12_KeptAliveRequestsAreNotDelayed) {
  start();
  httplib::Client c("127.0.0.1", port_);
  c.set_keep_alive(true);
  c.set_tcp_nodelay(true);  // the client's own writes are not what is measured
  std::vector<double> ms;
  for (int i = 0; i < 21; ++i) {
    const auto t0 = Clock::now();
    auto r = c.Get("/api/jobs");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
    if (i > 0) ms.push_back(ms_since(t0));  // the first one opens the connection
  }
  std::sort(ms.begin(), ms.end());
  std::printf("kept-alive GET: median %.2f ms, slowest %.2f ms over %zu\n", ms[ms.size() / 2], ms.back(), ms.size());
  EXPECT_LT(ms[ms.size() / 2], 5.0);  // the bound, on the median
}

}  // namespace
}  // namespace dragd3d::test
