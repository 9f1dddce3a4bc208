#include "dragd3d/serve/spec_paths.h"

#include <algorithm>
#include <cctype>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_dir.h"

namespace dragd3d::serve {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// A Hugging Face name part: letters, digits, '.', '_', '-', not starting with '.' or '-'.
bool id_part(const std::string& s) {
  if (s.empty() || s.size() > 96 || s[0] == '.' || s[0] == '-') return false;
  return std::all_of(s.begin(), s.end(),
                     [](unsigned char c) { return std::isalnum(c) || c == '.' || c == '_' || c == '-'; });
}

// The cache's snapshot of a model id, or empty.
fs::path cached_model(const std::string& model) {
  const auto at = model.find('@');
  const std::string id = model.substr(0, at), revision = at == std::string::npos ? "main" : model.substr(at + 1);
  const auto slash = id.find('/');
  if (slash == std::string::npos || !id_part(id.substr(0, slash)) || !id_part(id.substr(slash + 1)) || !id_part(revision))
    return {};
  for (const fs::path& dir : hf_hub_cache_dirs())
    if (fs::path snap = find_in_hf_cache(dir, id, revision); !snap.empty()) return snap;
  return {};
}

void confine(const FileAccess& files, const fs::path& base, json& j) {
  if (!j.is_object()) return;
  if (j.contains("mesh") && j["mesh"].is_string()) files.require(j["mesh"].get<std::string>(), base, "mesh");
  for (const char* key : {"model_config", "tokenizer"})  // a single file's companions, confined like the model
    if (j.contains(key) && j[key].is_string()) j[key] = files.require(j[key].get<std::string>(), base, key).string();
  if (j.contains("model") && j["model"].is_string()) {
    const std::string model = j["model"];
    const fs::path p = files.require(model, base, "model");
    std::error_code ec;
    const fs::path cached = fs::exists(p, ec) ? fs::path() : cached_model(model);
    // Neither: the path under the root, so that loading fails naming it (never the working folder).
    j["model"] = (cached.empty() ? p : cached).string();
  }
}

}  // namespace

std::string model_for_saved_spec(const FileAccess& files, const std::string& model, const fs::path& spec_dir) {
  const fs::path p(model);
  if (!p.is_absolute()) return model;
  if (files.contains(p)) return p.lexically_relative(spec_dir).generic_string();
  // <cache>/models--ORG--NAME/snapshots/COMMIT
  const std::string repo = p.parent_path().parent_path().filename().string();
  if (p.parent_path().filename() != "snapshots" || repo.rfind("models--", 0) != 0) return model;
  const std::string id = repo.substr(8);
  const auto sep = id.find("--");
  if (sep == std::string::npos) return model;
  return id.substr(0, sep) + "/" + id.substr(sep + 2) + "@" + p.filename().string();
}

void confine_spec_paths(const FileAccess& files, const fs::path& base, json& spec, json& overrides) {
  confine(files, base, spec);
  confine(files, base, overrides);
}

}  // namespace dragd3d::serve
