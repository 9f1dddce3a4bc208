// What the server may open: files under one root folder. Every path the server opens — named by a
// request, a specification, a mesh's material library or texture — goes through locate(), which
// follows symlinks component by component (dangling ones too) and refuses a path whose real
// location lies outside the root, before anything is opened and whether or not it exists.
// Percent-decoding happens before (the HTTP layer decodes the request), so `%2e%2e/` arrives here
// as `../`.
#pragma once

#include <filesystem>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dragd3d/mesh/reference_check.h"

namespace dragd3d::serve {

/// A path that lies outside the root (HTTP 403). The message names the path as the client or the
/// file wrote it, never where it leads.
struct OutsideRoot : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class FileAccess {
 public:
  /// `root` must be an existing folder. \throw InvalidInput otherwise.
  explicit FileAccess(const std::filesystem::path& root);

  const std::filesystem::path& root() const { return root_; }

  /// The real location of `path` (absolute, or relative to `base`, an absolute folder), every
  /// symlink on the way followed, when it lies under the root; else nullopt. The answer never
  /// depends on whether the last existing component is followed by missing ones, so an outside
  /// path is refused alike whether it exists or not. NUL bytes and backslashes are refused.
  std::optional<std::filesystem::path> locate(const std::string& path, const std::filesystem::path& base) const;

  /// locate(path, base), or \throw OutsideRoot "<what> = \"<path>\": outside the served folder".
  std::filesystem::path require(const std::string& path, const std::filesystem::path& base, const std::string& what) const;

  /// What the mesh readers ask before opening a file a mesh names: OutsideRoot unless under the root.
  ReferenceCheck reference_check() const;

  /// locate(relative, root()) when the result exists (`must_exist`), else nullopt.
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
