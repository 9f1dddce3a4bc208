// The API token of `dragd3d serve --token-file F` / `--generate-token` (docs/serve.md): every
// /api/ request must carry `Authorization: Bearer <token>` (the add-on, scripts) or the cookie the
// page is given for it (a browser: opening `/?token=<token>` once sets it, as Jupyter does, since an
// EventSource cannot send a header). Required whenever the server listens on an address other than
// loopback, so that reaching the port is not enough to read the meshes.
#pragma once

#include <filesystem>
#include <string>

namespace dragd3d::serve {

/// The token in `path`: its first line, surrounding whitespace removed.
/// \throw InvalidInput when the file cannot be read, or the token is shorter than 16 characters or
/// holds characters other than printable ASCII.
std::string read_token_file(const std::filesystem::path& path);

/// The one-line warning for a token file that users other than its owner may read ("" when only
/// the owner can): "--token-file = F: readable by group or others (mode 0644); chmod 600 F".
std::string token_file_warning(const std::filesystem::path& path);

/// A fresh random token: 32 lowercase hex digits (128 bits from std::random_device).
std::string generate_token();

/// True when `authorization` (the header's value) is "Bearer <token>", the scheme in any case
/// (RFC 7235), then one or more spaces. Compares in time
/// independent of where the strings first differ, so the token cannot be guessed byte by byte.
bool bearer_token_matches(const std::string& authorization, const std::string& token);

/// The cookie that carries the token for the page of the server on `port`: "dragd3d_token_<port>".
/// Cookies are per host, not per port: a name of its own keeps it from the pages and servers on
/// the host's other ports.
std::string token_cookie_name(int port);

/// The value of the cookie `name` in a Cookie header ("a=1; dragd3d_token_8080=…"), or "".
std::string token_cookie(const std::string& cookie_header, const std::string& name);

/// True when `candidate` is exactly `token` (non-empty), compared as bearer_token_matches does.
bool token_matches(const std::string& candidate, const std::string& token);

}  // namespace dragd3d::serve
