// JSON the server parses from clients and from files under its root (request bodies,
// specifications): parsed only after a first pass has checked the nesting depth, so a deeply
// nested array is a one-line 400, never a crash.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

namespace dragd3d::serve {

/// Deeper arrays and objects are refused (a specification nests 4 levels).
inline constexpr int kMaxJsonDepth = 64;

/// `text` parsed. `what` names it in messages ("request body", a file name).
/// \throw InvalidInput "<what>: nesting deeper than 64 levels (the limit)" or "<what>: not valid
/// JSON (syntax error ...)".
nlohmann::json parse_json_bounded(std::string_view text, const std::string& what);

}  // namespace dragd3d::serve
