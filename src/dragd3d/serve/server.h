// `dragd3d serve`: the editor's HTTP server (docs/serve.md). cpp-httplib stays inside server.cpp.
#pragma once

#include <chrono>
#include <cstddef>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace dragd3d::serve {

struct ServerOptions {
  std::filesystem::path root;             ///< the only folder whose files are served
  std::string host = "127.0.0.1";
  std::vector<std::string> allowed_hosts;  ///< --allowed-host: more names the Host header may give (request_guard.h)
  int port = 8080;                        ///< 0: any free port
  std::optional<std::filesystem::path> web_dir;  ///< serve the page from here instead of the embedded files
  std::string open;                       ///< the MESH or SPEC given on the command line (relative to root)
  std::chrono::seconds orphan_timeout{30};
  std::size_t max_body = 8u << 20;        ///< larger JSON request bodies get 413, chunked ones too
  /// --max-upload: larger mesh uploads (POST /api/meshes) get 413 naming the size, the limit and
  /// the option. The default fits a 2M-face mesh as binary PLY (float64 positions: 47.7 MiB).
  std::size_t max_upload = 48u << 20;
  std::chrono::seconds read_timeout{5};   ///< a connection silent this long (headers, body, keep-alive) is closed
  std::chrono::seconds body_deadline{10}; ///< a body not received in full this long after the headers: 408
  /// A request's headers not received in full within read_timeout + this of the connection's
  /// accept or its previous answer: the connection is closed (header_deadline.h).
  std::chrono::seconds header_deadline{5};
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

/// True for "localhost" and the literals of 127.0.0.0/8 and ::1 (the parsed address, never a prefix).
bool is_loopback(const std::string& host);

}  // namespace dragd3d::serve
