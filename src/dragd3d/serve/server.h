// `dragd3d serve`: the editor's HTTP server (docs/serve.md). cpp-httplib stays inside server.cpp.
#pragma once

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>

namespace dragd3d::serve {

struct ServerOptions {
  std::filesystem::path root;             ///< the only folder whose files are served
  std::string host = "127.0.0.1";
  int port = 8080;                        ///< 0: any free port
  std::optional<std::filesystem::path> web_dir;  ///< serve the page from here instead of the embedded files
  std::string open;                       ///< the MESH or SPEC given on the command line (relative to root)
  std::chrono::seconds orphan_timeout{30};
  std::size_t max_body = 8u << 20;        ///< larger request bodies get 413
  std::string token;                      ///< non-empty: /api/ requests need `Authorization: Bearer <token>` (401)
};

class EditorServer {
 public:
  explicit EditorServer(ServerOptions options);
  ~EditorServer();  ///< stops, cancels the jobs
  EditorServer(const EditorServer&) = delete;
  EditorServer& operator=(const EditorServer&) = delete;

  /// Binds the address; returns the port. \throw IoError when it cannot be bound.
  int bind();
  /// Serves until stop() (call bind() first).
  void run();
  /// Stops run() (any thread).
  void stop();

  const ServerOptions& options() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

/// True for 127.0.0.0/8, ::1 and "localhost".
bool is_loopback(const std::string& host);

}  // namespace dragd3d::serve
