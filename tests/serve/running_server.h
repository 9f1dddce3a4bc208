// What the serve tests share: an EditorServer on a free loopback port, run on its own thread,
// with a client for it. Stopped and joined when it goes.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <thread>

#include "dragd3d/serve/server.h"

// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

namespace dragd3d::test {

/// Options for a server over `root` on any free loopback port, with `token` ("" for none).
inline serve::ServerOptions loopback_options(const std::filesystem::path& root, const std::string& token = "") {
  serve::ServerOptions o;
  o.root = root;
  o.port = 0;
  o.token = token;
  return o;
}

class RunningServer {
 public:
  /// `options.port` 0: any free port. `read_timeout_s`: the client's.
  explicit RunningServer(serve::ServerOptions options, int read_timeout_s = 20)
      : server_(std::make_unique<serve::EditorServer>(std::move(options))) {
    port_ = server_->bind();
    thread_ = std::thread([this] { server_->run(); });
    client_ = std::make_unique<httplib::Client>("127.0.0.1", port_);
    client_->set_read_timeout(read_timeout_s, 0);
    client_->set_default_headers({{"X-DragD3D", "1"}});  // as the page and the add-on send (request_guard.h)
  }
  ~RunningServer() {
    server_->stop();
    if (thread_.joinable()) thread_.join();
  }
  RunningServer(const RunningServer&) = delete;
  RunningServer& operator=(const RunningServer&) = delete;

  int port() const { return port_; }
  httplib::Client& client() { return *client_; }

 private:
  std::unique_ptr<serve::EditorServer> server_;
  std::thread thread_;
  int port_ = 0;
  std::unique_ptr<httplib::Client> client_;
};

}  // namespace dragd3d::test
