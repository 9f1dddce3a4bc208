// What a request must show before any handler sees it, against web pages of other origins and
// DNS rebinding (the Jupyter Server / Ollama model, docs/serve.md "Security"):
// - a Host header naming this server: a loopback name or literal, the --host address, a name
//   given with --allowed-host (any IP literal when --host is 0.0.0.0 or ::, since a rebinding
//   page needs a name);
// - no Origin other than the server's own;
// - for a state change (POST): a JSON body (an upload: a mesh type), no Content-Encoding, and the
//   X-DragD3D header, which no page of another origin can send without a preflight that the
//   server never grants (or the server's own Origin);
// - GET, HEAD or POST: OPTIONS is answered 405 without any Access-Control header.
// Library code without HTTP types: server.cpp fills a RequestHead from the request.
#pragma once

#include <optional>
#include <string>
#include <vector>

namespace dragd3d::serve {

/// The header a client of the API sends with every state-changing request ("X-DragD3D: 1").
inline constexpr const char* kClientHeader = "X-DragD3D";

/// The parts of a request the guard looks at ("" when a header is absent).
struct RequestHead {
  std::string method, path, host, origin, content_type, content_encoding;
  bool client_header = false;  ///< kClientHeader present
};

/// Why a request is refused: the HTTP status and a one-line message.
struct Refusal {
  int status;
  std::string message;
};

class RequestGuard {
 public:
  /// `bind_host` the --host value; `allowed_hosts` the --allowed-host names.
  RequestGuard(std::string bind_host, std::vector<std::string> allowed_hosts);

  /// The refusal for `r`, or nullopt when it may go on (to the token check and the routes).
  std::optional<Refusal> check(const RequestHead& r) const;

  /// True when a Host header value ("name", "name:port", "[::1]:port") names this server.
  bool host_allowed(const std::string& host_header) const;

 private:
  std::string bind_host_;
  bool wildcard_;
  std::vector<std::string> allowed_;
};

/// True for the names and addresses that only this machine can reach: "localhost" and the
/// literals of 127.0.0.0/8 and ::1, decided by the parsed address (inet_pton), never by a prefix.
bool is_loopback_host(const std::string& host);

}  // namespace dragd3d::serve
