// What the server may read: files under one root folder, named by paths relative to it. A path
// with a `..` component, an absolute path, a NUL byte, or one whose real location (symlinks
// followed) lies outside the root is refused. Percent-decoding happens before (the HTTP layer
// decodes the request), so `%2e%2e/` arrives here as `../`.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace dragd3d::serve {

class FileAccess {
 public:
  /// `root` must be an existing folder. \throw InvalidInput otherwise.
  explicit FileAccess(const std::filesystem::path& root);

  const std::filesystem::path& root() const { return root_; }

  /// The real path of `relative` when it names something under the root (it need not exist
  /// when `must_exist` is false: its existing ancestors are checked), else nullopt.
  std::optional<std::filesystem::path> resolve(const std::string& relative, bool must_exist = true) const;

  /// True when `path` (any path; symlinks followed) lies under the root.
  bool contains(const std::filesystem::path& path) const;

  /// `path` relative to the root with '/' separators (path must be under the root).
  std::string relative(const std::filesystem::path& path) const;

  /// Meshes (.obj .ply .off .gltf .glb) and edit specifications (.json with "mesh" and "handles")
  /// under the root, sorted, skipping hidden folders, node_modules and build*/out* folders; at most
  /// `limit` of each, at most `max_depth` folders deep.
  struct Listing {
    std::vector<std::string> meshes, specs;
    bool truncated = false;
  };
  Listing list(int limit = 2000, int max_depth = 8) const;

 private:
  std::filesystem::path root_;  // canonical
};

/// The MIME type for a file name's extension (application/octet-stream when unknown).
std::string content_type_for(const std::filesystem::path& path);

}  // namespace dragd3d::serve
