#include "dragd3d/serve/request_guard.h"

#include <arpa/inet.h>

#include <algorithm>
#include <cctype>

#include "dragd3d/core/check.h"

namespace dragd3d::serve {

namespace {

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return s;
}

// "name:port" -> "name"; "[::1]:port" -> "::1"; lower-cased.
std::string host_name(const std::string& header) {
  if (!header.empty() && header[0] == '[') {
    const auto close = header.find(']');
    return close == std::string::npos ? "" : lower(header.substr(1, close - 1));
  }
  const auto colon = header.find(':');
  return lower(colon == std::string::npos ? header : header.substr(0, colon));
}

bool is_ip_literal(const std::string& host) {
  unsigned char buf[16];
  return ::inet_pton(AF_INET, host.c_str(), buf) == 1 || ::inet_pton(AF_INET6, host.c_str(), buf) == 1;
}

// The media type of a Content-Type value, without parameters, lower-cased.
std::string media_type(const std::string& content_type) {
  std::string t = lower(content_type.substr(0, content_type.find(';')));
  t.erase(std::remove_if(t.begin(), t.end(), [](unsigned char c) { return std::isspace(c); }), t.end());
  return t;
}

bool is_mesh_type(const std::string& t) {
  return t == "application/octet-stream" || t == "model/obj" || t == "model/ply" || t == "model/x-ply" ||
         t == "model/x-off" || t == "application/x-ply";
}

}  // namespace

bool is_loopback_host(const std::string& host) {
  if (lower(host) == "localhost") return true;
  in_addr v4{};
  if (::inet_pton(AF_INET, host.c_str(), &v4) == 1) return (ntohl(v4.s_addr) >> 24) == 127;
  in6_addr v6{};
  return ::inet_pton(AF_INET6, host.c_str(), &v6) == 1 && IN6_IS_ADDR_LOOPBACK(&v6);
}

RequestGuard::RequestGuard(std::string bind_host, std::vector<std::string> allowed_hosts)
    : bind_host_(lower(std::move(bind_host))), wildcard_(bind_host_ == "0.0.0.0" || bind_host_ == "::") {
  for (std::string& h : allowed_hosts) allowed_.push_back(lower(std::move(h)));
}

bool RequestGuard::host_allowed(const std::string& header) const {
  const std::string h = host_name(header);
  if (h.empty()) return false;
  if (is_loopback_host(h) || h == bind_host_) return true;
  if (wildcard_ && is_ip_literal(h)) return true;
  return std::find(allowed_.begin(), allowed_.end(), h) != allowed_.end();
}

std::optional<Refusal> RequestGuard::check(const RequestHead& r) const {
  if (!host_allowed(r.host))
    return Refusal{403, r.host.empty() ? std::string("the request has no Host header")
                                       : fmt::format("Host \"{}\" is not this server's name: start dragd3d serve with "
                                                     "--allowed-host {} to allow it",
                                                     r.host, host_name(r.host))};
  const bool own_origin = r.origin == "http://" + r.host || r.origin == "https://" + r.host;
  if (!r.origin.empty() && !own_origin)
    return Refusal{403, fmt::format("Origin \"{}\": requests from other sites' pages are refused", r.origin)};
  if (r.method == "GET" || r.method == "HEAD") return std::nullopt;
  if (r.method != "POST")
    return Refusal{405, fmt::format("method {}: the server answers GET, HEAD and POST only", r.method)};
  if (!r.content_encoding.empty() && lower(r.content_encoding) != "identity")
    return Refusal{415, fmt::format("Content-Encoding = \"{}\": send the body unencoded", r.content_encoding)};
  const std::string type = media_type(r.content_type);
  const bool upload = r.path == "/api/meshes";
  if (upload ? !is_mesh_type(type) : type != "application/json")
    return Refusal{415, fmt::format("Content-Type = \"{}\": expected {}", r.content_type,
                                    upload ? "application/octet-stream (or model/obj, model/ply, model/x-off)"
                                           : "application/json")};
  if (!r.client_header && !own_origin)
    return Refusal{403, fmt::format("a state-changing request needs the header {}: 1 (it keeps other sites' "
                                    "pages out)",
                                    kClientHeader)};
  return std::nullopt;
}

}  // namespace dragd3d::serve
