#include "batch_manifest.h"

#include <fstream>
#include <set>
#include <sstream>

#include "dragd3d/core/check.h"

namespace dragd3d::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

// A name that is one plain folder: letters, digits, '.', '_', '-', not starting with '.'.
bool folder_name(const std::string& s) {
  if (s.empty() || s.size() > 100 || s[0] == '.') return false;
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return false;
  return true;
}

void only_keys(const json& j, const std::string& where, const std::set<std::string>& allowed, const std::string& file) {
  for (const auto& [k, v] : j.items())
    DRAGD3D_CHECK(allowed.count(k), "{}: {}: unknown key \"{}\" (expected one of: {})", file, where, k,
                  fmt::format("{}", fmt::join(allowed, ", ")));
}

}  // namespace

BatchRun BatchManifest::run(int index) const {
  DRAGD3D_CHECK(index >= 0 && index < num_runs(), "{}: run index {} is out of range (the manifest has {} runs: 0 to {})",
                path.string(), index, num_runs(), num_runs() - 1);
  BatchRun r;
  r.index = index;
  const int m = static_cast<int>(methods.size());
  r.case_ = &cases[static_cast<size_t>(index / m)];
  r.method = &methods[static_cast<size_t>(index % m)];
  return r;
}

BatchManifest read_batch_manifest(const fs::path& path) {
  std::ifstream in(path);
  DRAGD3D_CHECK_AS(IoError, in.good(), "{}: cannot read the manifest", path.string());
  std::stringstream text;
  text << in.rdbuf();
  const std::string file = path.string();
  json j;
  try {
    j = json::parse(text.str());
  } catch (const json::parse_error& e) {
    throw InvalidInput(fmt::format("{}: not valid JSON ({})", file, e.what()));
  }
  DRAGD3D_CHECK(j.is_object(), "{}: the manifest must be a JSON object with \"cases\" and \"methods\"", file);
  only_keys(j, "the manifest", {"$schema", "description", "overrides", "cases", "methods"}, file);
  BatchManifest m;
  m.path = fs::absolute(path).lexically_normal();
  const fs::path base = m.path.parent_path();
  if (j.contains("overrides")) {
    DRAGD3D_CHECK(j["overrides"].is_object(), "{}: overrides must be an object of edit-spec keys", file);
    m.overrides = j["overrides"];
  }

  DRAGD3D_CHECK(j.contains("cases") && j["cases"].is_array() && !j["cases"].empty(),
                "{}: cases must be a non-empty array of {{\"spec\": \"case.json\"}}", file);
  std::set<std::string> case_names;
  for (size_t i = 0; i < j["cases"].size(); ++i) {
    const json& c = j["cases"][i];
    const std::string where = fmt::format("cases[{}]", i);
    DRAGD3D_CHECK(c.is_object() && c.contains("spec") && c["spec"].is_string(),
                  "{}: {} must be an object with \"spec\" (a path to an edit specification)", file, where);
    only_keys(c, where, {"name", "spec", "overrides"}, file);
    BatchCase bc;
    const fs::path spec = c["spec"].get<std::string>();
    bc.spec = spec.is_absolute() ? spec : (base / spec).lexically_normal();
    bc.name = c.contains("name") ? (c["name"].is_string() ? c["name"].get<std::string>() : "") : spec.stem().string();
    DRAGD3D_CHECK(folder_name(bc.name), "{}: {}.name = \"{}\": expected a folder name (letters, digits, . _ -)", file,
                  where, bc.name);
    DRAGD3D_CHECK(case_names.insert(bc.name).second, "{}: {}.name = \"{}\" is used by an earlier case", file, where,
                  bc.name);
    if (c.contains("overrides")) {
      DRAGD3D_CHECK(c["overrides"].is_object(), "{}: {}.overrides must be an object of edit-spec keys", file, where);
      bc.overrides = c["overrides"];
    }
    m.cases.push_back(std::move(bc));
  }

  DRAGD3D_CHECK(j.contains("methods") && j["methods"].is_array() && !j["methods"].empty(),
                "{}: methods must be a non-empty array (\"dragd3d\", \"arap\" or {{\"name\": ..., \"overrides\": ...}})",
                file);
  std::set<std::string> method_names;
  for (size_t i = 0; i < j["methods"].size(); ++i) {
    const json& x = j["methods"][i];
    const std::string where = fmt::format("methods[{}]", i);
    BatchMethod bm;
    if (x.is_string()) {
      bm.name = x.get<std::string>();
      DRAGD3D_CHECK(bm.name == "dragd3d" || bm.name == "arap",
                    "{}: {} = \"{}\": expected \"dragd3d\", \"arap\" or an object {{\"name\", \"method\", \"overrides\"}}",
                    file, where, bm.name);
      bm.arap = bm.name == "arap";
    } else {
      DRAGD3D_CHECK(x.is_object() && x.contains("name") && x["name"].is_string(),
                    "{}: {} must be \"dragd3d\", \"arap\" or an object with a \"name\"", file, where);
      only_keys(x, where, {"name", "method", "overrides", "arap"}, file);
      bm.name = x["name"].get<std::string>();
      const std::string kind = x.value("method", std::string("dragd3d"));
      DRAGD3D_CHECK(kind == "dragd3d" || kind == "arap", "{}: {}.method = \"{}\": expected \"dragd3d\" or \"arap\"", file,
                    where, kind);
      bm.arap = kind == "arap";
      if (x.contains("overrides")) {
        DRAGD3D_CHECK(x["overrides"].is_object(), "{}: {}.overrides must be an object of edit-spec keys", file, where);
        bm.overrides = x["overrides"];
      }
      if (x.contains("arap")) {
        const json& a = x["arap"];
        DRAGD3D_CHECK(bm.arap && a.is_object(), "{}: {}.arap must be an object, and only for \"method\": \"arap\"", file,
                      where);
        only_keys(a, where + ".arap", {"method", "iterations", "tolerance"}, file);
        try {
          if (a.contains("method")) bm.arap_options.method = a["method"].get<std::string>();
          if (a.contains("iterations")) bm.arap_options.iterations = a["iterations"].get<int>();
          if (a.contains("tolerance")) bm.arap_options.tolerance = a["tolerance"].get<double>();
        } catch (const json::exception&) {
          throw InvalidInput(fmt::format("{}: {}.arap: method is a string, iterations an integer, tolerance a number",
                                         file, where));
        }
      }
    }
    DRAGD3D_CHECK(folder_name(bm.name), "{}: {}.name = \"{}\": expected a folder name (letters, digits, . _ -)", file,
                  where, bm.name);
    DRAGD3D_CHECK(method_names.insert(bm.name).second, "{}: {}: the name \"{}\" is used by an earlier method", file,
                  where, bm.name);
    m.methods.push_back(std::move(bm));
  }
  return m;
}

json ablation_manifest(const fs::path& spec, const fs::path& manifest_dir) {
  std::error_code ec;
  fs::path rel = fs::relative(fs::absolute(spec), fs::absolute(manifest_dir), ec);
  if (ec || rel.empty()) rel = fs::absolute(spec);
  auto variant = [](const char* name, json overrides) {
    return json{{"name", name}, {"overrides", std::move(overrides)}};
  };
  return json{
      {"description",
       "The paper's ablation grid (DragD3D §4 \"Ablation Studies\", Fig. ablation and ablation_reg) for one edit"},
      {"cases", json::array({json{{"name", spec.stem().string()}, {"spec", rel.generic_string()}}})},
      {"methods", json::array({"dragd3d",
                               variant("no_jacobian", {{"parameterisation", "vertex"}}),
                               variant("fixed_views", {{"view_sampling", "fixed"}}),
                               variant("sds", {{"prior", "sds"}}),
                               variant("no_texture", {{"texture", false}}),
                               variant("no_regulariser", {{"regulariser", false}}),
                               variant("no_prior", {{"prior", "none"}}),
                               "arap"})},
  };
}

}  // namespace dragd3d::app
