// The editor's files (web/: index.html, style.css, src/*.js, and three.js from web/node_modules),
// built into the binary at build time so `dragd3d serve` needs nothing beside it. Without
// web/node_modules at configure time the table holds a page that says how to build the editor.
#pragma once

#include <cstddef>
#include <string_view>

namespace dragd3d::serve {

struct WebAsset {
  std::string_view path;  ///< the URL path, e.g. "/", "/src/editor.js", "/vendor/three/build/three.module.js"
  std::string_view data;
};

/// The asset at URL `path`, or nullptr.
const WebAsset* find_web_asset(std::string_view path);

/// Every asset (for tests and --help).
std::size_t web_asset_count();
const WebAsset& web_asset(std::size_t i);

}  // namespace dragd3d::serve
