// The last line of defence for what the server sends: every answer and event passes through a
// Redactor, which turns the root's absolute path into paths relative to it and the Hugging Face
// cache's into "<model cache>", so no message (a reader's, a model loader's) shows where the
// server's files are.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

namespace dragd3d::serve {

class Redactor {
 public:
  /// `root` the served folder (canonical); `hidden` other folders never to show (the caches).
  Redactor(std::filesystem::path root, const std::vector<std::filesystem::path>& hidden);

  /// `text` with "<root>/" removed, "<root>" as ".", each hidden folder as "<model cache>".
  std::string operator()(std::string text) const;

 private:
  std::vector<std::pair<std::string, std::string>> replace_;  // longest first
};

}  // namespace dragd3d::serve
