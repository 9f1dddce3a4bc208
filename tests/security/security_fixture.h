// What the security tests share (issue 34, docs/serve.md "Security"): a real server on a free
// loopback port over a root with a folder beside it that nothing may reach, holding a secret file;
// a client that sends what the API's clients send; and a raw socket for what no well-behaved
// client sends (slow headers, chunked and encoded bodies, forged Host and Origin headers).
#pragma once

#include <functional>
#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <string>

#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/mesh_io.h"
#include "serve/running_server.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

namespace dragd3d::test {

namespace fs = std::filesystem;
using nlohmann::json;

inline std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// A plain TCP connection to 127.0.0.1:port (loopback only), closed when it goes.
class RawConnection {
 public:
  explicit RawConnection(int port) {
    fd_ = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    connected_ = ::connect(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) == 0;
  }
  ~RawConnection() {
    if (fd_ >= 0) ::close(fd_);
  }
  RawConnection(const RawConnection&) = delete;
  RawConnection& operator=(const RawConnection&) = delete;

  bool connected() const { return connected_; }
  /// False once the server has closed the connection.
  bool send(const std::string& bytes) {
    size_t done = 0;
    while (done < bytes.size()) {
      const ssize_t n = ::send(fd_, bytes.data() + done, bytes.size() - done, MSG_NOSIGNAL);
      if (n <= 0) return false;
      done += static_cast<size_t>(n);
    }
    return true;
  }
  /// What arrives until the server closes or `timeout` passes with nothing new.
  std::string receive(std::chrono::milliseconds timeout = std::chrono::milliseconds(10000)) {
    std::string out;
    char buf[65536];
    for (;;) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, static_cast<int>(timeout.count())) <= 0) break;
      const ssize_t n = ::recv(fd_, buf, sizeof buf, 0);
      if (n <= 0) break;
      out.append(buf, static_cast<size_t>(n));
    }
    return out;
  }
  /// True when the server has closed the connection (a read gives end of file or an error).
  bool closed_within(std::chrono::milliseconds timeout) {
    char buf[4096];
    const auto end = std::chrono::steady_clock::now() + timeout;
    while (std::chrono::steady_clock::now() < end) {
      pollfd p{fd_, POLLIN, 0};
      if (::poll(&p, 1, 100) > 0 && ::recv(fd_, buf, sizeof buf, 0) <= 0) return true;
    }
    return false;
  }

 private:
  int fd_ = -1;
  bool connected_ = false;
};

/// The status of a raw HTTP answer ("HTTP/1.1 403 Forbidden" -> 403), 0 when there is none.
inline int status_of(const std::string& answer) {
  return answer.rfind("HTTP/1.", 0) == 0 && answer.size() > 12 ? std::stoi(answer.substr(9, 3)) : 0;
}

class SecureServer : public ::testing::Test {
 protected:
  /// The server over root_/, with outside_/secret.txt beside it (not under it).
  void start(const std::string& token = "", const std::function<void(serve::ServerOptions&)>& adjust = {}) {
    base_ = temp_dir("security");
    root_ = base_ / "root";
    outside_ = base_ / "outside";
    fs::create_directories(root_);
    fs::create_directories(outside_);
    std::ofstream(outside_ / "secret.txt") << kSecret << "\n";
    Mesh m;
    grid_mesh(6, 6, m.V, m.F);
    write_mesh(m, root_ / "grid.obj");
    obj_ = slurp(root_ / "grid.obj");
    serve::ServerOptions o = loopback_options(root_, token);
    o.orphan_timeout = std::chrono::seconds(60);
    if (adjust) adjust(o);
    running_ = std::make_unique<RunningServer>(o);
    port_ = running_->port();
  }
  void TearDown() override { running_.reset(); }

  /// A client of the API as the page and the add-on are: JSON bodies and the X-DragD3D header.
  httplib::Result post(const std::string& path, const json& body, httplib::Headers h = {}) {
    h.emplace("X-DragD3D", "1");
    return running_->client().Post(path.c_str(), h, body.dump(), "application/json");
  }
  httplib::Result upload(const std::string& name, const std::string& bytes) {
    return running_->client().Post(("/api/meshes?name=" + name).c_str(), {{"X-DragD3D", "1"}}, bytes,
                                   "application/octet-stream");
  }
  httplib::Result get(const std::string& path) { return running_->client().Get(path.c_str()); }
  /// A raw request (`head` without the final blank line) and the whole answer.
  std::string raw(const std::string& head, const std::string& body = "") {
    RawConnection c(port_);
    EXPECT_TRUE(c.connected());
    c.send(head + "\r\n\r\n" + body);
    return c.receive(std::chrono::milliseconds(5000));
  }
  /// A spec for an ARAP or geometry-only run on `mesh`.
  static json spec_for(const std::string& mesh) {
    return json{{"mesh", mesh}, {"prior", "none"}, {"iterations", 3}, {"region", "all"},
                {"handles", json::array({json{{"vertex", 24}, {"offset", {0.0, 0.0, 0.2}}}})}};
  }
  /// Checks that `text` shows nothing it must not: the secret's bytes, the root's absolute path.
  void expect_nothing_leaked(const std::string& text) const {
    EXPECT_EQ(text.find(kSecret), std::string::npos) << text;
    EXPECT_EQ(text.find(root_.string()), std::string::npos) << text;
    EXPECT_EQ(text.find(fs::canonical(root_).string()), std::string::npos) << text;
  }

  static constexpr const char* kSecret = "root:x:0:0:the-secret-line";
  fs::path base_, root_, outside_;
  std::string obj_;
  std::unique_ptr<RunningServer> running_;
  int port_ = 0;
};

}  // namespace dragd3d::test
