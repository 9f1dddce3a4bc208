#include "dragd3d/deform/edit_spec.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fstream>
#include <set>
#include <sstream>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kNonFinite = "@@dragd3d-non-finite@@";

// JSON has no NaN/Infinity; a hand-written spec may still contain them. They become marker
// strings so the error can name the field instead of a byte offset.
std::string mark_non_finite(const std::string& text) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (size_t i = 0; i < text.size();) {
    const char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size()) {
        out += text[i + 1];
        i += 2;
        continue;
      }
      if (c == '"') in_string = false;
      ++i;
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      ++i;
      continue;
    }
    bool matched = false;
    for (const char* word : {"-Infinity", "Infinity", "-inf", "inf", "NaN", "nan", "-NaN", "-nan"}) {
      const size_t len = std::char_traits<char>::length(word);
      if (text.compare(i, len, word) == 0 && (i + len >= text.size() || !std::isalnum((unsigned char)text[i + len]))) {
        out += '"';
        out += kNonFinite;
        out += word;
        out += '"';
        i += len;
        matched = true;
        break;
      }
    }
    if (!matched) {
      out += c;
      ++i;
    }
  }
  return out;
}

class Reader {
 public:
  explicit Reader(std::string file) : file_(std::move(file)) {}

  [[noreturn]] void fail(const std::string& field, const std::string& message) const {
    throw InvalidInput(fmt::format("{}: {}{}", file_, field, message));
  }

  void keys(const json& obj, const std::string& field, const std::vector<std::string>& allowed) const {
    if (!obj.is_object()) fail(field, fmt::format(" must be an object, got {}", describe(obj)));
    for (const auto& [k, v] : obj.items())
      if (std::find(allowed.begin(), allowed.end(), k) == allowed.end())
        fail(field.empty() ? k : field + "." + k,
             fmt::format(": unknown key (expected one of: {})", fmt::join(allowed, ", ")));
  }

  double number(const json& v, const std::string& field) const {
    if (v.is_string() && v.get<std::string>().rfind(kNonFinite, 0) == 0)
      fail(field, fmt::format(" = {} is not a finite number", v.get<std::string>().substr(std::strlen(kNonFinite))));
    if (!v.is_number()) fail(field, fmt::format(" must be a number, got {}", describe(v)));
    const double d = v.get<double>();
    if (!std::isfinite(d)) fail(field, " is not a finite number");
    return d;
  }

  double positive(const json& v, const std::string& field) const {
    const double d = number(v, field);
    if (!(d > 0)) fail(field, fmt::format(" = {} must be positive", d));
    return d;
  }

  double non_negative(const json& v, const std::string& field) const {
    const double d = number(v, field);
    if (d < 0) fail(field, fmt::format(" = {} must be >= 0", d));
    return d;
  }

  int64_t integer(const json& v, const std::string& field) const {
    const double d = number(v, field);
    if (std::floor(d) != d || std::abs(d) > 9.0e15) fail(field, fmt::format(" = {} must be an integer", d));
    return v.is_number_integer() ? v.get<int64_t>() : static_cast<int64_t>(d);
  }

  std::string string(const json& v, const std::string& field) const {
    if (!v.is_string() || v.get<std::string>().rfind(kNonFinite, 0) == 0)
      fail(field, fmt::format(" must be a string, got {}", describe(v)));
    return v.get<std::string>();
  }

  template <int N>
  Eigen::Matrix<double, N, 1> vec(const json& v, const std::string& field) const {
    if (!v.is_array() || v.size() != N) fail(field, fmt::format(" must be an array of {} numbers, got {}", N, describe(v)));
    Eigen::Matrix<double, N, 1> out;
    for (int i = 0; i < N; ++i) out[i] = number(v[i], fmt::format("{}[{}]", field, i));
    return out;
  }

  std::vector<int> indices(const json& v, const std::string& field) const {
    if (!v.is_array()) fail(field, fmt::format(" must be an array of indices, got {}", describe(v)));
    std::vector<int> out;
    out.reserve(v.size());
    for (size_t i = 0; i < v.size(); ++i) {
      const int64_t k = integer(v[i], fmt::format("{}[{}]", field, i));
      if (k < 0 || k > INT32_MAX) fail(fmt::format("{}[{}]", field, i), fmt::format(" = {} must be a non-negative index", k));
      out.push_back(static_cast<int>(k));
    }
    return out;
  }

  static std::string describe(const json& v) {
    if (v.is_string() && v.get<std::string>().rfind(kNonFinite, 0) == 0)
      return v.get<std::string>().substr(std::strlen(kNonFinite));
    std::string s = v.dump();
    if (s.size() > 60) s = s.substr(0, 57) + "...";
    return s;
  }

  const std::string& file() const { return file_; }

 private:
  std::string file_;
};

const std::vector<std::string>& keys_of(const std::string& object) { return edit_spec_key_sets().at(object); }

FaceSelection parse_selection(const Reader& r, const json& v, const std::string& field) {
  FaceSelection s;
  if (v.is_string()) {
    if (r.string(v, field) != "all") r.fail(field, fmt::format(" = \"{}\": expected \"all\" or an object", v.get<std::string>()));
    s.kind = FaceSelection::Kind::All;
    return s;
  }
  r.keys(v, field, keys_of(field == "region" ? "region" : "rigid"));
  if (v.size() != 1) r.fail(field, " must have exactly one of \"faces\", \"vertices\", \"sphere\"");
  if (v.contains("faces")) {
    s.kind = FaceSelection::Kind::Faces;
    s.indices = r.indices(v["faces"], field + ".faces");
  } else if (v.contains("vertices")) {
    s.kind = FaceSelection::Kind::Vertices;
    s.indices = r.indices(v["vertices"], field + ".vertices");
  } else {
    const json& sp = v["sphere"];
    r.keys(sp, field + ".sphere", keys_of(field == "region" ? "region.sphere" : "rigid.sphere"));
    if (!sp.contains("center") || !sp.contains("radius")) r.fail(field + ".sphere", " needs \"center\" and \"radius\"");
    s.kind = FaceSelection::Kind::Sphere;
    s.center = r.vec<3>(sp["center"], field + ".sphere.center");
    s.radius = r.positive(sp["radius"], field + ".sphere.radius");
  }
  return s;
}

HandleSpec parse_handle(const Reader& r, const json& v, const std::string& field) {
  r.keys(v, field, keys_of("handles[]"));
  HandleSpec h;
  const int sources = int(v.contains("vertex")) + int(v.contains("face")) + int(v.contains("screen"));
  if (sources != 1) r.fail(field, " must have exactly one of \"vertex\", \"face\" (with \"barycentric\"), \"screen\"");
  if (v.contains("barycentric") != v.contains("face"))
    r.fail(field, v.contains("face") ? ".face needs \"barycentric\"" : ".barycentric needs \"face\"");
  if (v.contains("vertex")) {
    h.source = HandleSpec::Source::Vertex;
    const int64_t k = r.integer(v["vertex"], field + ".vertex");
    if (k < 0) r.fail(field + ".vertex", fmt::format(" = {} must be a non-negative index", k));
    h.vertex = static_cast<int>(k);
  } else if (v.contains("face")) {
    h.source = HandleSpec::Source::Face;
    const int64_t k = r.integer(v["face"], field + ".face");
    if (k < 0) r.fail(field + ".face", fmt::format(" = {} must be a non-negative index", k));
    h.face = static_cast<int>(k);
    h.barycentric = r.vec<3>(v["barycentric"], field + ".barycentric");
    const double sum = h.barycentric.sum();
    if (std::abs(sum - 1) > kBarycentricTolerance)
      r.fail(field + ".barycentric",
             fmt::format(" = [{}] must sum to 1 (sums to {:.9g})", fmt::join(h.barycentric.data(), h.barycentric.data() + 3, ", "), sum));
    if (h.barycentric.minCoeff() < -kBarycentricTolerance)
      r.fail(field + ".barycentric", " has a negative weight (the point must lie on the face)");
  } else {
    h.source = HandleSpec::Source::Screen;
    h.screen = r.vec<2>(v["screen"], field + ".screen");
  }
  const int goals = int(v.contains("target")) + int(v.contains("offset")) + int(v.contains("target_screen"));
  if (goals != 1) r.fail(field, " must have exactly one of \"target\", \"offset\", \"target_screen\"");
  if (v.contains("target")) {
    h.goal = HandleSpec::Goal::Target;
    h.target = r.vec<3>(v["target"], field + ".target");
  } else if (v.contains("offset")) {
    h.goal = HandleSpec::Goal::Offset;
    h.target = r.vec<3>(v["offset"], field + ".offset");
  } else {
    h.goal = HandleSpec::Goal::TargetScreen;
    h.target_screen = r.vec<2>(v["target_screen"], field + ".target_screen");
  }
  if (v.contains("source_position")) h.source_position = r.vec<3>(v["source_position"], field + ".source_position");
  if (v.contains("resolved_from")) {
    if (!v["resolved_from"].is_object()) r.fail(field + ".resolved_from", " must be an object");
    h.resolved_from = v["resolved_from"];
  }
  return h;
}

BoundaryMode parse_boundary(const Reader& r, const std::string& s) {
  if (s == "soft") return BoundaryMode::Soft;
  if (s == "hard") return BoundaryMode::Hard;
  r.fail("boundary", fmt::format(" = \"{}\": expected \"soft\" or \"hard\"", s));
}

template <typename F>
auto rethrow_as_field(const Reader& r, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const InvalidInput& e) {
    throw InvalidInput(fmt::format("{}: {}", r.file(), e.what()));
  }
}

}  // namespace

Camera ReferenceView::camera() const {
  Camera c;
  c.elevation_deg = elevation_deg;
  c.azimuth_deg = azimuth_deg;
  c.distance = distance;
  c.fov_deg = fov_deg;
  c.width = c.height = resolution;
  c.up = up;
  return c;
}

json FaceSelection::as_json() const {
  switch (kind) {
    case Kind::All: return "all";
    case Kind::Faces: return json{{"faces", indices}};
    case Kind::Vertices: return json{{"vertices", indices}};
    case Kind::Sphere:
      return json{{"sphere", {{"center", {center[0], center[1], center[2]}}, {"radius", radius}}}};
  }
  return "all";
}

const std::map<std::string, std::vector<std::string>>& edit_spec_key_sets() {
  static const std::map<std::string, std::vector<std::string>> sets = {
      {"",
       {"$schema", "description", "mesh", "prompt", "negative_prompt", "handles", "reference_view", "normalisation",
        "region", "rigid", "mode", "front_azimuth_deg", "weights", "reg_norm", "parameterisation", "regulariser", "fold_guard",
        "boundary", "prior", "view_sampling", "texture", "model", "model_config", "tokenizer", "prediction", "weld", "views", "resolution", "guidance_scale", "grad_scale", "t_range", "dtype",
        "vae_checkpointing", "render_backend", "rasterizer", "iterations", "target_schedule", "seed", "device", "learning_rate", "lr_decay", "optimiser",
        "preview_every",
        "frame_every", "output"}},
      {"target_schedule[]", {"iteration", "targets"}},
      {"handles[]",
       {"vertex", "face", "barycentric", "screen", "target", "offset", "target_screen", "source_position",
        "resolved_from"}},
      {"reference_view", {"elevation_deg", "azimuth_deg", "distance", "fov_deg", "resolution", "up"}},
      {"normalisation", {"center", "scale"}},
      {"region", {"faces", "vertices", "sphere"}},
      {"region.sphere", {"center", "radius"}},
      {"rigid", {"faces", "vertices", "sphere"}},
      {"rigid.sphere", {"center", "radius"}},
      {"weights", {"user", "boundary", "prior", "fold", "a", "b", "c", "d", "rigid_b", "rigid_c", "overrides"}},
      {"weights.overrides[]", {"faces", "a", "b", "c", "d"}},
  };
  return sets;
}

void validate_edit_spec(const EditSpec& s) {
  const Reader r(s.name);
  if (s.iterations <= 0) r.fail("iterations", fmt::format(" = {} must be positive", s.iterations));
  if (s.prior != "dds" && s.prior != "sds" && s.prior != "none")
    r.fail("prior", fmt::format(" = \"{}\": expected \"dds\", \"sds\" or \"none\"", s.prior));
  if (!(s.device == "cpu" || s.device == "cuda" || s.device.rfind("cuda:", 0) == 0))
    r.fail("device", fmt::format(" = \"{}\": expected \"cpu\", \"cuda\" or \"cuda:N\"", s.device));
  if (s.handles.empty()) r.fail("handles", " must list at least one handle");
  if (s.views < 1 || s.views > 64) r.fail("views", fmt::format(" = {}: expected 1 to 64 cameras", s.views));
  // The multiple the model's VAE needs (8 for SD) is checked against the model (DiffusionPrior).
  if (s.resolution < 1 || s.resolution > 4096)
    r.fail("resolution", fmt::format(" = {}: expected 1 to 4096 pixels", s.resolution));
  if (!(s.t_min >= 0 && s.t_min <= s.t_max && s.t_max <= 1))
    r.fail("t_range", fmt::format(" = [{}, {}]: expected 0 <= t_min <= t_max <= 1", s.t_min, s.t_max));
  if (!(s.guidance_scale >= 0)) r.fail("guidance_scale", fmt::format(" = {} must be >= 0", s.guidance_scale));
  if (!(s.grad_scale >= 0)) r.fail("grad_scale", fmt::format(" = {} must be >= 0", s.grad_scale));
  if (!(s.weight_prior >= 0)) r.fail("weights.prior", fmt::format(" = {} must be >= 0", s.weight_prior));
  if (s.dtype != "float32" && s.dtype != "float16" && s.dtype != "bfloat16")
    r.fail("dtype", fmt::format(" = \"{}\": expected \"float32\", \"float16\" or \"bfloat16\"", s.dtype));
  if (s.preview_every < 0) r.fail("preview_every", " must be >= 0 (0: no previews)");
  if (s.frame_every < 0) r.fail("frame_every", " must be >= 0 (0: no frames)");
  if (s.mesh.empty()) r.fail("mesh", " is required");
  if (s.output.empty()) r.fail("output", " must not be empty");
}

EditSpec parse_edit_spec_text(const std::string& text, const fs::path& base_dir, const std::string& name) {
  const Reader r(name);
  json j;
  try {
    j = json::parse(mark_non_finite(text));
  } catch (const json::parse_error& e) {
    std::string what = e.what();
    const auto pos = what.find("syntax error");
    throw InvalidInput(fmt::format("{}: not valid JSON ({})", name, pos == std::string::npos ? what : what.substr(pos)));
  }
  r.keys(j, "", keys_of(""));
  EditSpec s;
  s.name = name;
  if (!j.contains("mesh")) r.fail("mesh", " is required (the mesh file, relative to the specification)");
  {
    const std::string m = r.string(j["mesh"], "mesh");
    if (m.empty()) r.fail("mesh", " must not be empty");
    s.mesh = fs::path(m).is_absolute() ? fs::path(m) : base_dir / m;
    s.mesh = s.mesh.lexically_normal();
    std::error_code ec;
    if (!fs::is_regular_file(s.mesh, ec)) r.fail("mesh", fmt::format(" = \"{}\": file not found ({})", m, s.mesh.string()));
  }
  if (j.contains("prompt")) s.prompt = r.string(j["prompt"], "prompt");
  if (j.contains("negative_prompt")) s.negative_prompt = r.string(j["negative_prompt"], "negative_prompt");
  if (j.contains("description")) r.string(j["description"], "description");
  if (j.contains("$schema")) r.string(j["$schema"], "$schema");
  if (!j.contains("handles")) r.fail("handles", " is required (at least one handle)");
  if (!j["handles"].is_array() || j["handles"].empty()) r.fail("handles", " must be a non-empty array");
  for (size_t i = 0; i < j["handles"].size(); ++i)
    s.handles.push_back(parse_handle(r, j["handles"][i], fmt::format("handles[{}]", i)));
  if (j.contains("reference_view")) {
    const json& v = j["reference_view"];
    r.keys(v, "reference_view", keys_of("reference_view"));
    ReferenceView& rv = s.reference_view;
    if (v.contains("elevation_deg")) rv.elevation_deg = r.number(v["elevation_deg"], "reference_view.elevation_deg");
    if (v.contains("azimuth_deg")) rv.azimuth_deg = r.number(v["azimuth_deg"], "reference_view.azimuth_deg");
    if (v.contains("distance")) rv.distance = r.positive(v["distance"], "reference_view.distance");
    if (v.contains("fov_deg")) {
      rv.fov_deg = r.positive(v["fov_deg"], "reference_view.fov_deg");
      if (rv.fov_deg >= 180) r.fail("reference_view.fov_deg", " must be below 180");
    }
    if (v.contains("resolution")) {
      const int64_t k = r.integer(v["resolution"], "reference_view.resolution");
      if (k < 1 || k > 16384) r.fail("reference_view.resolution", fmt::format(" = {} must be in [1, 16384]", k));
      rv.resolution = static_cast<int>(k);
    }
    if (v.contains("up")) {
      rv.up = r.vec<3>(v["up"], "reference_view.up");
      if (rv.up.norm() == 0) r.fail("reference_view.up", " must not be zero");
    }
  }
  if (j.contains("normalisation")) {
    const json& v = j["normalisation"];
    r.keys(v, "normalisation", keys_of("normalisation"));
    if (!v.contains("center") || !v.contains("scale")) r.fail("normalisation", " needs \"center\" and \"scale\"");
    Normalisation n;
    n.center = r.vec<3>(v["center"], "normalisation.center");
    n.scale = r.positive(v["scale"], "normalisation.scale");
    s.normalisation = n;
  }
  if (j.contains("region")) s.region = parse_selection(r, j["region"], "region");
  if (j.contains("rigid")) s.rigid = parse_selection(r, j["rigid"], "rigid");
  if (j.contains("mode")) s.mode = rethrow_as_field(r, [&] { return parse_deform_mode(r.string(j["mode"], "mode")); });
  s.weights.mode = s.mode;
  if (j.contains("front_azimuth_deg")) s.front_azimuth_deg = r.number(j["front_azimuth_deg"], "front_azimuth_deg");
  if (j.contains("weights")) {
    const json& w = j["weights"];
    r.keys(w, "weights", keys_of("weights"));
    if (w.contains("user")) s.weight_user = r.non_negative(w["user"], "weights.user");
    if (w.contains("boundary")) s.weight_boundary = r.non_negative(w["boundary"], "weights.boundary");
    if (w.contains("prior")) s.weight_prior = r.non_negative(w["prior"], "weights.prior");
    if (w.contains("fold")) s.weight_fold = r.non_negative(w["fold"], "weights.fold");
    if (w.contains("a")) s.weights.a = r.non_negative(w["a"], "weights.a");
    if (w.contains("b")) s.weights.b = r.non_negative(w["b"], "weights.b");
    if (w.contains("c")) s.weights.c = r.non_negative(w["c"], "weights.c");
    if (w.contains("d")) s.weights.d = r.non_negative(w["d"], "weights.d");
    if (w.contains("rigid_b")) s.weights.rigid_b = r.non_negative(w["rigid_b"], "weights.rigid_b");
    if (w.contains("rigid_c")) s.weights.rigid_c = r.non_negative(w["rigid_c"], "weights.rigid_c");
    if (w.contains("overrides")) {
      const json& o = w["overrides"];
      if (!o.is_array()) r.fail("weights.overrides", " must be an array of {\"faces\": [...], \"a\"|\"b\"|\"c\"|\"d\": w}");
      for (size_t i = 0; i < o.size(); ++i) {
        const std::string f = fmt::format("weights.overrides[{}]", i);
        r.keys(o[i], f, keys_of("weights.overrides[]"));
        if (!o[i].contains("faces")) r.fail(f, " needs \"faces\"");
        FaceWeightOverride ov;
        ov.faces = r.indices(o[i]["faces"], f + ".faces");
        if (o[i].contains("a")) ov.a = r.non_negative(o[i]["a"], f + ".a");
        if (o[i].contains("b")) ov.b = r.non_negative(o[i]["b"], f + ".b");
        if (o[i].contains("c")) ov.c = r.non_negative(o[i]["c"], f + ".c");
        if (o[i].contains("d")) ov.d = r.non_negative(o[i]["d"], f + ".d");
        s.weights.overrides.push_back(std::move(ov));
      }
    }
  }
  if (j.contains("reg_norm"))
    s.reg_norm = rethrow_as_field(r, [&] { return parse_reg_norm(r.string(j["reg_norm"], "reg_norm")); });
  if (j.contains("parameterisation"))
    s.parameterisation =
        rethrow_as_field(r, [&] { return parse_parameterisation(r.string(j["parameterisation"], "parameterisation")); });
  auto boolean = [&](const char* key) {
    if (!j[key].is_boolean()) r.fail(key, " must be true or false");
    return j[key].get<bool>();
  };
  if (j.contains("regulariser")) s.regulariser = boolean("regulariser");
  if (j.contains("fold_guard")) s.fold_guard = boolean("fold_guard");
  if (j.contains("boundary")) s.boundary = parse_boundary(r, r.string(j["boundary"], "boundary"));
  if (j.contains("view_sampling")) {
    const std::string v = r.string(j["view_sampling"], "view_sampling");
    if (v != "random" && v != "fixed") r.fail("view_sampling", fmt::format(" = \"{}\": expected \"random\" or \"fixed\"", v));
    s.fixed_views = v == "fixed";
  }
  if (j.contains("texture")) s.texture = boolean("texture");
  if (j.contains("prior")) s.prior = r.string(j["prior"], "prior");
  if (j.contains("model")) s.model = r.string(j["model"], "model");
  auto spec_path = [&](const char* key) {
    const std::string v = r.string(j[key], key);
    if (v.empty()) r.fail(key, " must not be empty");
    return fs::path(v).is_absolute() ? fs::path(v) : (base_dir / v).lexically_normal();
  };
  if (j.contains("model_config")) s.model_config = spec_path("model_config");
  if (j.contains("tokenizer")) s.tokenizer = spec_path("tokenizer");
  if (j.contains("prediction")) {
    s.prediction = r.string(j["prediction"], "prediction");
    if (s.prediction != "epsilon" && s.prediction != "v" && s.prediction != "v_prediction")
      r.fail("prediction", fmt::format(" = \"{}\": expected \"epsilon\" or \"v\"", s.prediction));
  }
  if (j.contains("weld")) {
    const json& w = j["weld"];
    if (w.is_boolean()) {
      s.weld = w.get<bool>() ? "on" : "off";
    } else if (w.is_string() && w.get<std::string>() == "auto") {
      s.weld = "auto";
    } else if (w.is_number()) {
      s.weld = "on";
      s.weld_tolerance = r.non_negative(w, "weld");
      if (s.weld_tolerance >= 0.1)
        r.fail("weld", fmt::format(" = {}: expected a tolerance relative to the bounding-box diagonal below 0.1 "
                                   "(default {})", s.weld_tolerance, kDefaultWeldTolerance));
    } else {
      r.fail("weld", fmt::format(" must be \"auto\", true, false or a tolerance relative to the bounding-box "
                                 "diagonal (true: {})", kDefaultWeldTolerance));
    }
  }
  auto count = [&](const char* key, int64_t lo, int64_t hi) {
    const int64_t k = r.integer(j[key], key);
    if (k < lo || k > hi) r.fail(key, fmt::format(" = {}: expected an integer in [{}, {}]", k, lo, hi));
    return static_cast<int>(k);
  };
  if (j.contains("views")) s.views = count("views", 1, 64);
  if (j.contains("resolution")) s.resolution = count("resolution", 1, 4096);
  if (j.contains("guidance_scale")) s.guidance_scale = r.non_negative(j["guidance_scale"], "guidance_scale");
  if (j.contains("grad_scale")) s.grad_scale = r.non_negative(j["grad_scale"], "grad_scale");
  if (j.contains("t_range")) {
    const json& t = j["t_range"];
    if (!t.is_array() || t.size() != 2) r.fail("t_range", " must be [t_min, t_max] (fractions of the training steps)");
    s.t_min = r.number(t[0], "t_range[0]");
    s.t_max = r.number(t[1], "t_range[1]");
  }
  if (j.contains("dtype")) s.dtype = r.string(j["dtype"], "dtype");
  if (j.contains("vae_checkpointing")) s.vae_checkpointing = boolean("vae_checkpointing");
  if (j.contains("render_backend")) {
    s.render_backend = r.string(j["render_backend"], "render_backend");
    if (s.render_backend != "auto" && s.render_backend != "cpu" && s.render_backend != "tensor")
      r.fail("render_backend", fmt::format(" = \"{}\": expected \"auto\", \"cpu\" or \"tensor\"", s.render_backend));
  }
  if (j.contains("rasterizer")) {
    s.rasterizer = r.string(j["rasterizer"], "rasterizer");
    if (s.rasterizer != "auto" && s.rasterizer != "cpu" && s.rasterizer != "cuda")
      r.fail("rasterizer", fmt::format(" = \"{}\": expected \"auto\", \"cpu\" or \"cuda\"", s.rasterizer));
  }
  if (j.contains("preview_every")) s.preview_every = count("preview_every", 0, 100000000);
  if (j.contains("frame_every")) s.frame_every = count("frame_every", 0, 100000000);
  if (j.contains("iterations")) {
    const int64_t k = r.integer(j["iterations"], "iterations");
    if (k <= 0 || k > 100000000) r.fail("iterations", fmt::format(" = {} must be positive", k));
    s.iterations = static_cast<int>(k);
  }
  if (j.contains("target_schedule")) {
    const json& ts = j["target_schedule"];
    if (!ts.is_array()) r.fail("target_schedule", " must be an array of {\"iteration\": k, \"targets\": [[x, y, z], ...]}");
    for (size_t i = 0; i < ts.size(); ++i) {
      const std::string f = fmt::format("target_schedule[{}]", i);
      r.keys(ts[i], f, keys_of("target_schedule[]"));
      if (!ts[i].contains("iteration") || !ts[i].contains("targets")) r.fail(f, " needs \"iteration\" and \"targets\"");
      TargetChange c;
      c.iteration = r.integer(ts[i]["iteration"], f + ".iteration");
      if (c.iteration < 0) r.fail(f + ".iteration", fmt::format(" = {} must be >= 0", c.iteration));
      if (!s.target_schedule.empty() && c.iteration <= s.target_schedule.back().iteration)
        r.fail(f + ".iteration", fmt::format(" = {} must be greater than the previous entry's {}", c.iteration,
                                             s.target_schedule.back().iteration));
      const json& t = ts[i]["targets"];
      if (!t.is_array() || t.size() != s.handles.size())
        r.fail(f + ".targets", fmt::format(" must list one [x, y, z] per handle ({})", s.handles.size()));
      for (size_t k = 0; k < t.size(); ++k) c.targets.push_back(r.vec<3>(t[k], fmt::format("{}.targets[{}]", f, k)));
      s.target_schedule.push_back(std::move(c));
    }
  }
  if (j.contains("seed")) {
    const int64_t k = r.integer(j["seed"], "seed");
    if (k < 0) r.fail("seed", fmt::format(" = {} must be >= 0", k));
    s.seed = static_cast<std::uint64_t>(k);
  }
  if (j.contains("device")) s.device = r.string(j["device"], "device");
  if (j.contains("learning_rate")) s.learning_rate = r.positive(j["learning_rate"], "learning_rate");
  if (j.contains("optimiser"))
    s.optimiser = rethrow_as_field(r, [&] { return parse_optimiser(r.string(j["optimiser"], "optimiser")); });
  s.lr_decay = j.contains("lr_decay") ? r.non_negative(j["lr_decay"], "lr_decay") : default_lr_decay(s);
  if (j.contains("output")) {
    const std::string o = r.string(j["output"], "output");
    if (o.empty()) r.fail("output", " must not be empty");
    s.output = fs::path(o).is_absolute() ? fs::path(o) : base_dir / o;
  } else {
    s.output = base_dir / "out" / fs::path(name).stem();
  }
  s.output = s.output.lexically_normal();
  validate_edit_spec(s);
  return s;
}

double default_lr_decay(const EditSpec& spec) {
  const bool geometry_only = spec.prior == "none" || spec.weight_prior == 0;
  return spec.optimiser == Optimiser::AdanProx && geometry_only ? 0.0001 : 0.0002;
}

EditSpec parse_edit_spec(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  DRAGD3D_CHECK_AS(IoError, in.good(), "{}: cannot read the edit specification", path.string());
  std::stringstream ss;
  ss << in.rdbuf();
  fs::path base = path.parent_path();
  if (base.empty()) base = ".";
  EditSpec s = parse_edit_spec_text(ss.str(), fs::absolute(base), path.filename().string());
  s.spec_path = path;
  return s;
}

std::vector<int> select_faces(const FaceSelection& sel, const Eigen::MatrixXd& V, const Eigen::MatrixXi& F,
                              const std::string& field) {
  std::vector<int> out;
  const int nf = static_cast<int>(F.rows()), nv = static_cast<int>(V.rows());
  switch (sel.kind) {
    case FaceSelection::Kind::All:
      out.resize(nf);
      for (int f = 0; f < nf; ++f) out[f] = f;
      return out;
    case FaceSelection::Kind::Faces:
      for (size_t i = 0; i < sel.indices.size(); ++i) {
        const int f = sel.indices[i];
        DRAGD3D_CHECK(f < nf, "{}.faces[{}] = {} is out of range (mesh has {} faces)", field, i, f, nf);
        out.push_back(f);
      }
      break;
    case FaceSelection::Kind::Vertices: {
      std::vector<char> in(nv, 0);
      for (size_t i = 0; i < sel.indices.size(); ++i) {
        const int v = sel.indices[i];
        DRAGD3D_CHECK(v < nv, "{}.vertices[{}] = {} is out of range (mesh has {} vertices)", field, i, v, nv);
        in[v] = 1;
      }
      for (int f = 0; f < nf; ++f)
        if (in[F(f, 0)] && in[F(f, 1)] && in[F(f, 2)]) out.push_back(f);
      break;
    }
    case FaceSelection::Kind::Sphere: {
      std::vector<char> in(nv, 0);
      for (int v = 0; v < nv; ++v) in[v] = (V.row(v).transpose() - sel.center).norm() <= sel.radius;
      for (int f = 0; f < nf; ++f)
        if (in[F(f, 0)] || in[F(f, 1)] || in[F(f, 2)]) out.push_back(f);
      break;
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

ResolvedEdit resolve_edit_spec(const EditSpec& spec, const Mesh& mesh) {
  const Reader r(spec.name);
  const Eigen::MatrixXd& V = mesh.V;
  const Eigen::MatrixXi& F = mesh.F;
  const int nv = mesh.num_vertices(), nf = mesh.num_faces();
  if (nv == 0 || nf == 0) r.fail("mesh", fmt::format(" = \"{}\" has no triangles", spec.mesh.string()));
  const double diagonal = bounding_box_diagonal(V);
  ResolvedEdit out;
  EditSettings& s = out.settings;
  s.normalisation = spec.normalisation ? *spec.normalisation : bounding_box_normalisation(V);
  const Normalisation& nz = s.normalisation;

  s.region_faces = rethrow_as_field(r, [&] { return select_faces(spec.region, V, F, "region"); });
  if (s.region_faces.empty()) r.fail("region", " selects no faces (the region of influence is empty)");
  std::vector<char> in_region(nf, 0);
  for (int f : s.region_faces) in_region[f] = 1;
  if (spec.rigid) s.rigid_faces = rethrow_as_field(r, [&] { return select_faces(*spec.rigid, V, F, "rigid"); });

  const Camera camera = spec.reference_view.camera();
  const double W = camera.width, H = camera.height;
  Eigen::MatrixXd Vn;  // normalised frame, only for screen picks
  for (size_t i = 0; i < spec.handles.size(); ++i) {
    const HandleSpec& h = spec.handles[i];
    const std::string field = fmt::format("handles[{}]", i);
    SurfaceHandle sh;
    Eigen::Vector3d point;
    double ndc_depth = 0;
    bool have_depth = false;
    json from;
    switch (h.source) {
      case HandleSpec::Source::Vertex: {
        if (h.vertex >= nv) r.fail(field + ".vertex", fmt::format(" = {} is out of range (mesh has {} vertices)", h.vertex, nv));
        for (int f = 0; f < nf && sh.face < 0; ++f) {
          if (!in_region[f]) continue;
          for (int c = 0; c < 3; ++c)
            if (F(f, c) == h.vertex) {
              sh.face = f;
              sh.barycentric = Eigen::Vector3d::Zero();
              sh.barycentric[c] = 1;
            }
        }
        if (sh.face < 0) r.fail(field + ".vertex", fmt::format(" = {} is not on any face of the region of influence", h.vertex));
        point = V.row(h.vertex).transpose();
        from["vertex"] = h.vertex;
        break;
      }
      case HandleSpec::Source::Face: {
        if (h.face >= nf) r.fail(field + ".face", fmt::format(" = {} is out of range (mesh has {} faces)", h.face, nf));
        sh.face = h.face;
        sh.barycentric = h.barycentric;
        point = Eigen::Vector3d::Zero();
        for (int c = 0; c < 3; ++c) point += h.barycentric[c] * V.row(F(h.face, c)).transpose();
        break;
      }
      case HandleSpec::Source::Screen: {
        if (Vn.size() == 0) Vn = apply_normalisation(V, nz);
        const double x = h.screen[0], y = h.screen[1];
        if (!(x >= 0 && x < W && y >= 0 && y < H))
          r.fail(field + ".screen", fmt::format(" = [{}, {}] is outside the {}×{} reference view", x, y, W, H));
        const SurfacePick pick = pick_surface_point_ndc(Vn, F, camera, (x + 0.5) / W * 2 - 1, (y + 0.5) / H * 2 - 1);
        if (pick.face < 0) r.fail(field + ".screen", fmt::format(" = [{}, {}] hits no surface on reference_view", x, y));
        sh.face = pick.face;
        sh.barycentric = pick.barycentric;
        point = Eigen::Vector3d::Zero();
        for (int c = 0; c < 3; ++c) point += sh.barycentric[c] * V.row(F(sh.face, c)).transpose();
        ndc_depth = pick.ndc_depth;
        have_depth = true;
        from["screen"] = {x, y};
        break;
      }
    }
    if (!in_region[sh.face])
      r.fail(field, fmt::format(": the handle's face {} is not in the region of influence", sh.face));
    if (h.source_position) {
      const double d = (*h.source_position - point).norm();
      if (d > kSourcePositionTolerance * diagonal)
        r.fail(field + ".source_position",
               fmt::format(" = [{}] does not match the handle's point [{}] (distance {:.3g} > {:.3g} = {} × bounding-box diagonal)",
                           fmt::join(h.source_position->data(), h.source_position->data() + 3, ", "),
                           fmt::join(point.data(), point.data() + 3, ", "), d, kSourcePositionTolerance * diagonal,
                           kSourcePositionTolerance));
    }
    switch (h.goal) {
      case HandleSpec::Goal::Target: sh.target = h.target; break;
      case HandleSpec::Goal::Offset:
        sh.target = point + h.target;
        from["offset"] = {h.target[0], h.target[1], h.target[2]};
        break;
      case HandleSpec::Goal::TargetScreen: {
        if (!have_depth) ndc_depth = project_to_ndc(camera, (point - nz.center) * nz.scale)[2];
        // DESIGN §1.7: the reference's target NDC has no half-pixel offset.
        const double xt = h.target_screen[0], yt = h.target_screen[1];
        const Eigen::Vector3d pn = unproject_ndc(camera, xt / (W / 2) - 1, yt / (H / 2) - 1, ndc_depth);
        sh.target = pn / nz.scale + nz.center;
        from["target_screen"] = {xt, yt};
        break;
      }
    }
    if (!sh.target.allFinite()) r.fail(field, ": the target is not finite");
    if (!h.resolved_from.is_null() && from.empty()) from = h.resolved_from;
    HandleSpec rh;
    rh.source = HandleSpec::Source::Face;
    rh.face = sh.face;
    rh.barycentric = sh.barycentric;
    rh.goal = HandleSpec::Goal::Target;
    rh.target = sh.target;
    rh.source_position = point;
    rh.resolved_from = from;
    s.handles.push_back(sh);
    out.handles.push_back(rh);
    out.handle_points.push_back(point);
  }

  for (size_t i = 0; i < spec.weights.overrides.size(); ++i)
    for (size_t k = 0; k < spec.weights.overrides[i].faces.size(); ++k)
      if (spec.weights.overrides[i].faces[k] >= nf)
        r.fail(fmt::format("weights.overrides[{}].faces[{}]", i, k),
               fmt::format(" = {} is out of range (mesh has {} faces)", spec.weights.overrides[i].faces[k], nf));

  s.weights = spec.weights;
  s.weights.mode = spec.mode;
  s.lambda_user = spec.weight_user;
  s.lambda_boundary = spec.weight_boundary;
  s.reg_norm = spec.reg_norm;
  s.parameterisation = spec.parameterisation;
  s.regulariser = spec.regulariser;
  s.fold_guard = spec.fold_guard;
  s.lambda_fold = spec.weight_fold;
  s.boundary = spec.boundary;
  s.learning_rate = spec.learning_rate;
  s.lr_decay = spec.lr_decay;
  s.optimiser = spec.optimiser;
  s.device = spec.device;
  return out;
}

json resolved_spec_json(const EditSpec& spec, const ResolvedEdit& res) {
  auto v3 = [](const Eigen::Vector3d& v) { return json::array({v[0], v[1], v[2]}); };
  json j = json::object();
  j["mesh"] = fs::absolute(spec.mesh).lexically_normal().string();
  j["prompt"] = spec.prompt;
  j["negative_prompt"] = spec.negative_prompt;
  json handles = json::array();
  for (const HandleSpec& h : res.handles) {
    json o{{"face", h.face}, {"barycentric", v3(h.barycentric)}, {"target", v3(h.target)}};
    if (h.source_position) o["source_position"] = v3(*h.source_position);
    if (!h.resolved_from.is_null() && !h.resolved_from.empty()) o["resolved_from"] = h.resolved_from;
    handles.push_back(o);
  }
  j["handles"] = handles;
  const ReferenceView& rv = spec.reference_view;
  j["reference_view"] = {{"elevation_deg", rv.elevation_deg}, {"azimuth_deg", rv.azimuth_deg},
                         {"distance", rv.distance},           {"fov_deg", rv.fov_deg},
                         {"resolution", rv.resolution},       {"up", v3(rv.up)}};
  j["normalisation"] = {{"center", v3(res.settings.normalisation.center)}, {"scale", res.settings.normalisation.scale}};
  j["region"] = spec.region.as_json();
  j["rigid"] = spec.rigid ? spec.rigid->as_json() : json{{"faces", json::array()}};
  j["mode"] = to_string(spec.mode);
  j["front_azimuth_deg"] = spec.front_azimuth_deg;
  RegWeights g = mode_weights(spec.mode);
  if (spec.weights.a) g.a = *spec.weights.a;
  if (spec.weights.b) g.b = *spec.weights.b;
  if (spec.weights.c) g.c = *spec.weights.c;
  if (spec.weights.d) g.d = *spec.weights.d;
  json overrides = json::array();
  for (const auto& o : spec.weights.overrides) {
    json x{{"faces", o.faces}};
    if (o.a) x["a"] = *o.a;
    if (o.b) x["b"] = *o.b;
    if (o.c) x["c"] = *o.c;
    if (o.d) x["d"] = *o.d;
    overrides.push_back(x);
  }
  j["weights"] = {{"user", spec.weight_user}, {"boundary", spec.weight_boundary}, {"prior", spec.weight_prior}, {"fold", spec.weight_fold}, {"a", g.a}, {"b", g.b}, {"c", g.c},
                  {"d", g.d}, {"rigid_b", spec.weights.rigid_b}, {"rigid_c", spec.weights.rigid_c},
                  {"overrides", overrides}};
  j["reg_norm"] = to_string(spec.reg_norm);
  j["parameterisation"] = to_string(spec.parameterisation);
  j["regulariser"] = spec.regulariser;
  j["fold_guard"] = spec.fold_guard;
  j["boundary"] = spec.boundary == BoundaryMode::Hard ? "hard" : "soft";
  j["prior"] = spec.prior;
  j["view_sampling"] = spec.fixed_views ? "fixed" : "random";
  j["texture"] = spec.texture;
  j["model"] = spec.model;
  if (!spec.model_config.empty()) j["model_config"] = fs::absolute(spec.model_config).lexically_normal().string();
  if (!spec.tokenizer.empty()) j["tokenizer"] = fs::absolute(spec.tokenizer).lexically_normal().string();
  if (!spec.prediction.empty()) j["prediction"] = spec.prediction;
  // What was applied ("auto" resolved by the job: job/edit_job.cpp overwrites it), so a rerun welds alike.
  j["weld"] = spec.weld == "off" ? json(false) : spec.weld == "on" ? json(spec.weld_tolerance) : json("auto");
  j["views"] = spec.views;
  j["resolution"] = spec.resolution;
  j["guidance_scale"] = spec.guidance_scale;
  j["grad_scale"] = spec.grad_scale;
  j["t_range"] = json::array({spec.t_min, spec.t_max});
  j["dtype"] = spec.dtype;
  j["vae_checkpointing"] = spec.vae_checkpointing;
  j["render_backend"] = spec.render_backend;
  j["rasterizer"] = spec.rasterizer;
  j["iterations"] = spec.iterations;
  if (!spec.target_schedule.empty()) {
    json ts = json::array();
    for (const TargetChange& c : spec.target_schedule) {
      json t = json::array();
      for (const Eigen::Vector3d& p : c.targets) t.push_back({p[0], p[1], p[2]});
      ts.push_back({{"iteration", c.iteration}, {"targets", t}});
    }
    j["target_schedule"] = ts;
  }
  j["seed"] = spec.seed;
  j["device"] = spec.device;
  j["learning_rate"] = spec.learning_rate;
  j["lr_decay"] = spec.lr_decay;
  j["optimiser"] = to_string(spec.optimiser);
  j["preview_every"] = spec.preview_every;
  j["frame_every"] = spec.frame_every;
  j["output"] = fs::absolute(spec.output).lexically_normal().string();
  return j;
}

}  // namespace dragd3d
