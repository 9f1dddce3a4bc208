// Single-file checkpoints (see single_file.h): the census of the keys (what the file is), the
// architecture from the shapes, the presets for what shapes do not tell, and a per-component view
// that offers the LDM tensors under diffusers names to load_state_dict_strict.
#include "dragd3d/diffusion/single_file.h"

#include <torch/serialize.h>
#include <torch/torch.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <fstream>
#include <nlohmann/json.hpp>
#include <set>
#include <unordered_map>
#include <unordered_set>

#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/diffusion/state_dict.h"

namespace dragd3d {

namespace fs = std::filesystem;
using ldm::Component;
using ldm::TextLayout;

namespace {

bool starts_with(const std::string& s, const std::string& prefix) { return s.rfind(prefix, 0) == 0; }

// ---- the tensors of a checkpoint ----------------------------------------------------------------

struct TensorInfo {
  std::string dtype;
  std::vector<int64_t> shape;
};

/// A checkpoint's tensors by LDM key: a safetensors file (only its header is read until a tensor
/// is asked for) or tensors in memory (an unpickled .ckpt, a test's export).
class Store {
 public:
  virtual ~Store() = default;
  virtual const std::vector<std::string>& keys() const = 0;
  virtual bool contains(const std::string& key) const = 0;
  virtual TensorInfo info(const std::string& key) const = 0;
  virtual at::Tensor tensor(const std::string& key) const = 0;
  virtual std::map<std::string, std::string> metadata() const { return {}; }
};

class SafeTensorsStore : public Store {
 public:
  explicit SafeTensorsStore(const fs::path& path) : file_(path) {}
  const std::vector<std::string>& keys() const override { return file_.keys(); }
  bool contains(const std::string& key) const override { return file_.contains(key); }
  TensorInfo info(const std::string& key) const override {
    const auto& e = file_.entry(key);
    return {e.dtype, e.shape};
  }
  at::Tensor tensor(const std::string& key) const override { return file_.tensor(key); }
  std::map<std::string, std::string> metadata() const override { return file_.metadata(); }

 private:
  SafeTensorsFile file_;
};

std::string dtype_name(c10::ScalarType t) {
  switch (t) {
    case torch::kFloat32: return "F32";
    case torch::kFloat16: return "F16";
    case torch::kBFloat16: return "BF16";
    case torch::kFloat64: return "F64";
    case torch::kInt64: return "I64";
    case torch::kInt32: return "I32";
    case torch::kInt16: return "I16";
    case torch::kInt8: return "I8";
    case torch::kUInt8: return "U8";
    case torch::kBool: return "BOOL";
    default: return c10::toString(t);
  }
}

class MemoryStore : public Store {
 public:
  MemoryStore(std::vector<std::pair<std::string, at::Tensor>> tensors, const std::string& origin) {
    for (auto& [key, t] : tensors) {
      if (!tensors_.emplace(key, t.detach().to(torch::kCPU).contiguous()).second)
        throw ModelLoadError(fmt::format("{}: tensor '{}' appears twice", origin, key));
      keys_.push_back(key);
    }
  }
  const std::vector<std::string>& keys() const override { return keys_; }
  bool contains(const std::string& key) const override { return tensors_.count(key) > 0; }
  TensorInfo info(const std::string& key) const override {
    const auto& t = tensors_.at(key);
    return {dtype_name(t.scalar_type()), t.sizes().vec()};
  }
  at::Tensor tensor(const std::string& key) const override { return tensors_.at(key); }

 private:
  std::vector<std::string> keys_;
  std::unordered_map<std::string, at::Tensor> tensors_;
};

std::string first_line(std::string s) {
  const auto nl = s.find('\n');
  if (nl != std::string::npos) s = s.substr(0, nl);
  return s.size() > 300 ? s.substr(0, 300) + "..." : s;
}

constexpr const char* kConvertHint =
    "convert it to safetensors (for example in Python: sd = torch.load(path, map_location='cpu', "
    "weights_only=True)['state_dict']; safetensors.torch.save_file({k: v.contiguous() for k, v in sd.items()}, "
    "'model.safetensors')) and pass the .safetensors file";

/// A .ckpt / .pt zip archive through LibTorch's restricted unpickler (it builds tensors, dicts
/// and lists, and runs no code); its "state_dict" entry, or the top-level dict itself.
std::unique_ptr<Store> open_ckpt(const fs::path& path) {
  std::ifstream is(path, std::ios::binary);
  if (!is) throw ModelLoadError(fmt::format("{}: cannot open", path.string()));
  std::vector<char> data((std::istreambuf_iterator<char>(is)), std::istreambuf_iterator<char>());
  c10::IValue root;
  try {
    root = torch::pickle_load(data);
  } catch (const std::exception& e) {
    throw ModelLoadError(fmt::format("{}: LibTorch's restricted unpickler cannot read this .ckpt ({}); {}",
                                     path.string(), first_line(e.what()), kConvertHint));
  }
  if (!root.isGenericDict())
    throw ModelLoadError(fmt::format("{}: the .ckpt holds a {}, not a dict of tensors; {}", path.string(),
                                     root.tagKind(), kConvertHint));
  auto dict = root.toGenericDict();
  for (const auto& item : root.toGenericDict())
    if (item.key().isString() && item.key().toStringRef() == "state_dict" && item.value().isGenericDict()) {
      dict = item.value().toGenericDict();
      break;
    }
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  for (const auto& item : dict)
    if (item.key().isString() && item.value().isTensor())
      tensors.emplace_back(item.key().toStringRef(), item.value().toTensor());
  return std::make_unique<MemoryStore>(std::move(tensors), path.string());
}

// ---- what the file is --------------------------------------------------------------------------

const std::set<std::string>& ddpm_buffers() {
  // LatentDiffusion.register_schedule's buffers (and two more some trainers keep).
  static const std::set<std::string> names = {
      "betas", "alphas_cumprod", "alphas_cumprod_prev", "sqrt_alphas_cumprod", "sqrt_one_minus_alphas_cumprod",
      "log_one_minus_alphas_cumprod", "sqrt_recip_alphas_cumprod", "sqrt_recipm1_alphas_cumprod",
      "posterior_variance", "posterior_log_variance_clipped", "posterior_mean_coef1", "posterior_mean_coef2",
      "logvar", "lvlb_weights"};
  return names;
}

constexpr const char* kSupported =
    "dragd3d reads Stable Diffusion 1.x / 2.x as a diffusers folder or as one file with "
    "model.diffusion_model.* (UNet), first_stage_model.* (VAE) and cond_stage_model.transformer.* (SD 1.x) or "
    "cond_stage_model.model.* (SD 2.x) tensors";

[[noreturn]] void unsupported(const std::string& origin, const std::string& found) {
  throw ModelLoadError(fmt::format("{}: {}; {}", origin, found, kSupported));
}

struct Census {
  int64_t unet = 0, vae = 0, clip = 0, open_clip = 0, ema = 0, ddpm = 0;
  std::vector<std::string> lora, sdxl, bare_vae, diffusers_style, others;
};

Census take_census(const Store& store) {
  Census c;
  for (const auto& k : store.keys()) {
    if (starts_with(k, ldm::kUNetPrefix)) ++c.unet;
    else if (starts_with(k, ldm::kVaePrefix)) ++c.vae;
    else if (starts_with(k, ldm::kClipPrefix)) ++c.clip;
    else if (starts_with(k, ldm::kOpenClipPrefix)) ++c.open_clip;
    else if (starts_with(k, "model_ema.")) ++c.ema;
    else if (ddpm_buffers().count(k)) ++c.ddpm;
    else if (starts_with(k, "conditioner.embedders.")) c.sdxl.push_back(k);
    else if (starts_with(k, "encoder.") || starts_with(k, "decoder.") || starts_with(k, "quant_conv.") ||
             starts_with(k, "post_quant_conv."))
      c.bare_vae.push_back(k);
    else if (starts_with(k, "down_blocks.") || starts_with(k, "up_blocks.") || starts_with(k, "mid_block.") ||
             starts_with(k, "text_model.") || starts_with(k, "unet.") || starts_with(k, "vae.") ||
             starts_with(k, "text_encoder."))
      c.diffusers_style.push_back(k);
    else c.others.push_back(k);
    if (k.find("lora_") != std::string::npos || k.find(".lora.") != std::string::npos ||
        k.find("lora_A.") != std::string::npos || k.find("lora_B.") != std::string::npos)
      c.lora.push_back(k);
  }
  return c;
}

std::string examples(const std::vector<std::string>& keys, size_t n = 3) {
  std::vector<std::string> q;
  for (size_t i = 0; i < keys.size() && i < n; ++i) q.push_back("'" + keys[i] + "'");
  return fmt::format("{}{}", fmt::join(q, ", "), keys.size() > n ? ", ..." : "");
}

/// Throws, in one line, for anything but an SD 1.x / 2.x single file.
void check_census(const Census& c, const std::string& origin, size_t n_keys) {
  if (n_keys == 0) unsupported(origin, "the file holds no tensors");
  if (!c.lora.empty())
    unsupported(origin, fmt::format("a LoRA adapter ({} LoRA tensors such as {}), not a whole model", c.lora.size(),
                                    examples(c.lora, 2)));
  if (!c.sdxl.empty())
    unsupported(origin, fmt::format("an SDXL checkpoint ({} conditioner.embedders.* text-encoder tensors), which is "
                                    "not supported",
                                    c.sdxl.size()));
  if (c.clip > 0 && c.open_clip > 0)
    unsupported(origin, fmt::format("mixed prefixes: {} cond_stage_model.transformer.* (SD 1.x) and {} "
                                    "cond_stage_model.model.* (SD 2.x) text-encoder tensors in one file",
                                    c.clip, c.open_clip));
  const int64_t ldm_keys = c.unet + c.vae + c.clip + c.open_clip;
  if (c.unet == 0 && c.clip + c.open_clip == 0) {
    if (c.vae > 0 || !c.bare_vae.empty())
      unsupported(origin, fmt::format("a VAE-only file ({} VAE tensors, no model.diffusion_model.* UNet and no "
                                      "cond_stage_model.* text encoder)",
                                      c.vae + static_cast<int64_t>(c.bare_vae.size())));
    if (!c.diffusers_style.empty())
      unsupported(origin, fmt::format("the weights of one diffusers component (keys such as {}), not a single-file "
                                      "checkpoint: point --model at the diffusers folder",
                                      examples(c.diffusers_style, 2)));
  }
  std::vector<std::string> stray = c.others;
  stray.insert(stray.end(), c.sdxl.begin(), c.sdxl.end());
  stray.insert(stray.end(), c.bare_vae.begin(), c.bare_vae.end());
  stray.insert(stray.end(), c.diffusers_style.begin(), c.diffusers_style.end());
  if (ldm_keys == 0) unsupported(origin, fmt::format("no Stable Diffusion single-file keys (keys such as {})", examples(stray)));
  if (!stray.empty())
    unsupported(origin, fmt::format("mixed prefixes: {} tensors outside the single-file layout, such as {}, next to "
                                    "{} model.diffusion_model./first_stage_model./cond_stage_model. tensors",
                                    stray.size(), examples(stray), ldm_keys));
  std::vector<std::string> missing;
  if (c.unet == 0) missing.emplace_back("no UNet (model.diffusion_model.*)");
  if (c.vae == 0) missing.emplace_back("no VAE (first_stage_model.*)");
  if (c.clip + c.open_clip == 0) missing.emplace_back("no text encoder (cond_stage_model.*)");
  if (!missing.empty())
    unsupported(origin, fmt::format("an incomplete checkpoint: {} UNet, {} VAE and {} text-encoder tensors, {}",
                                    c.unet, c.vae, c.clip + c.open_clip, fmt::join(missing, ", ")));
}

// ---- the architecture from the shapes ------------------------------------------------------------

struct Detected {
  // UNet
  int64_t levels = 0, layers_per_block = 0, in_channels = 0, out_channels = 0, cross_attention_dim = 0;
  std::vector<int64_t> channels, transformer_depth;
  std::vector<bool> down_attention, up_attention;
  bool linear_projection = false;
  // VAE
  std::vector<int64_t> vae_channels;
  int64_t vae_layers = 0, latent_channels = 0, vae_in = 0, vae_out = 0;
  // text encoder
  TextLayout text = TextLayout::clip;
  int64_t text_width = 0, text_ffn = 0, vocab = 0, positions = 0, text_blocks = 0;
};

class ShapeReader {
 public:
  ShapeReader(const Store& store, std::string origin) : store_(store), origin_(std::move(origin)) {}
  bool has(const std::string& key) const { return store_.contains(key); }
  std::vector<int64_t> shape(const std::string& key) const {
    if (!store_.contains(key))
      throw ModelLoadError(fmt::format("{}: no tensor '{}', which every SD 1.x / 2.x checkpoint has (needed to read "
                                       "the architecture)",
                                       origin_, key));
    return store_.info(key).shape;
  }
  int64_t dim(const std::string& key, size_t d) const {
    const auto s = shape(key);
    if (d >= s.size())
      throw ModelLoadError(fmt::format("{}: tensor '{}' has shape [{}], expected at least {} dims", origin_, key,
                                       fmt::join(s, ", "), d + 1));
    return s[d];
  }
  /// The largest N of keys "<prefix>N.…", or −1.
  int64_t max_index(const std::string& prefix) const {
    int64_t best = -1;
    for (const auto& k : store_.keys()) {
      if (!starts_with(k, prefix)) continue;
      const auto rest = k.substr(prefix.size());
      const auto dot = rest.find('.');
      const auto num = rest.substr(0, dot);
      if (!num.empty() && num.find_first_not_of("0123456789") == std::string::npos)
        best = std::max<int64_t>(best, std::stoll(num));
    }
    return best;
  }
  /// How many N = 0, 1, ... have "<before>N<after>".
  int64_t count(const std::string& before, const std::string& after) const {
    int64_t n = 0;
    while (has(before + std::to_string(n) + after)) ++n;
    return n;
  }

 private:
  const Store& store_;
  std::string origin_;
};

Detected detect(const ShapeReader& r, const std::string& origin, bool clip) {
  Detected d;
  const std::string U = ldm::kUNetPrefix;
  d.in_channels = r.dim(U + "input_blocks.0.0.weight", 1);
  d.out_channels = r.dim(U + "out.2.weight", 0);
  const int64_t max_in = r.max_index(U + "input_blocks.");
  int64_t first_down = -1, downs = 0;
  for (int64_t k = 1; k <= max_in; ++k)
    if (r.has(U + "input_blocks." + std::to_string(k) + ".0.op.weight")) {
      if (first_down < 0) first_down = k;
      ++downs;
    }
  d.layers_per_block = first_down > 0 ? first_down - 1 : max_in;
  d.levels = downs + 1;
  const int64_t L = d.layers_per_block;
  if (L < 1 || max_in != d.levels * (L + 1) - 1)
    throw ModelLoadError(fmt::format("{}: model.diffusion_model.input_blocks 0..{} with {} downsamplers do not form "
                                     "an SD UNet ({} levels of {} layers)",
                                     origin, max_in, downs, d.levels, L));
  for (int64_t i = 0; i < d.levels; ++i) {
    const std::string b = U + "input_blocks." + std::to_string(1 + i * (L + 1)) + ".";
    d.channels.push_back(r.dim(b + "0.in_layers.2.weight", 0));
    d.down_attention.push_back(r.has(b + "1.proj_in.weight"));
    d.transformer_depth.push_back(std::max<int64_t>(1, r.count(b + "1.transformer_blocks.", ".attn1.to_q.weight")));
    d.up_attention.push_back(r.has(U + "output_blocks." + std::to_string(i * (L + 1)) + ".1.proj_in.weight"));
  }
  const std::string mid = U + "middle_block.1.";
  d.cross_attention_dim = r.dim(mid + "transformer_blocks.0.attn2.to_k.weight", 1);
  d.linear_projection = r.shape(mid + "proj_in.weight").size() == 2;

  const std::string V = ldm::kVaePrefix;
  const int64_t vae_levels = r.max_index(V + "encoder.down.") + 1;
  d.vae_layers = r.count(V + "encoder.down.0.block.", ".conv1.weight");
  for (int64_t i = 0; i < vae_levels; ++i)
    d.vae_channels.push_back(r.dim(V + "encoder.down." + std::to_string(i) + ".block.0.conv1.weight", 0));
  d.latent_channels = r.dim(V + "quant_conv.weight", 0) / 2;
  d.vae_in = r.dim(V + "encoder.conv_in.weight", 1);
  d.vae_out = r.dim(V + "decoder.conv_out.weight", 0);

  if (clip) {
    d.text = TextLayout::clip;
    const std::string T = std::string(ldm::kClipPrefix) + "text_model.";
    d.vocab = r.dim(T + "embeddings.token_embedding.weight", 0);
    d.text_width = r.dim(T + "embeddings.token_embedding.weight", 1);
    d.positions = r.dim(T + "embeddings.position_embedding.weight", 0);
    d.text_blocks = r.count(T + "encoder.layers.", ".layer_norm1.weight");
    d.text_ffn = r.dim(T + "encoder.layers.0.mlp.fc1.weight", 0);
  } else {
    d.text = TextLayout::open_clip;
    const std::string O = ldm::kOpenClipPrefix;
    d.vocab = r.dim(O + "token_embedding.weight", 0);
    d.text_width = r.dim(O + "token_embedding.weight", 1);
    d.positions = r.dim(O + "positional_embedding", 0);
    d.text_blocks = r.count(O + "transformer.resblocks.", ".ln_1.weight");
    d.text_ffn = r.dim(O + "transformer.resblocks.0.mlp.c_fc.weight", 0);
  }
  return d;
}

bool known_size(const Detected& d) {
  const std::vector<int64_t> sd_unet{320, 640, 1280, 1280}, sd_vae{128, 256, 512, 512};
  if (d.channels != sd_unet || d.vae_channels != sd_vae || d.layers_per_block != 2) return false;
  if (d.text == TextLayout::clip) return d.text_width == 768 && d.cross_attention_dim == 768 && d.text_blocks == 12;
  return d.text_width == 1024 && d.cross_attention_dim == 1024 && (d.text_blocks == 23 || d.text_blocks == 24);
}

// ---- presets: what the shapes do not tell --------------------------------------------------------

UNet2DConditionConfig preset_unet(const Detected& d, bool sd2, bool v, const std::string& origin) {
  nlohmann::json j;
  j["in_channels"] = d.in_channels;
  j["out_channels"] = d.out_channels;
  j["block_out_channels"] = d.channels;
  j["layers_per_block"] = d.layers_per_block;
  std::vector<std::string> down, up;
  std::vector<int64_t> heads;
  for (int64_t i = 0; i < d.levels; ++i) {
    down.emplace_back(d.down_attention[static_cast<size_t>(i)] ? "CrossAttnDownBlock2D" : "DownBlock2D");
    up.emplace_back(d.up_attention[static_cast<size_t>(i)] ? "CrossAttnUpBlock2D" : "UpBlock2D");
    // SD 1.x: 8 heads everywhere (LDM num_heads: 8); SD 2.x: 64-wide heads (num_head_channels: 64).
    heads.push_back(sd2 ? d.channels[static_cast<size_t>(i)] / 64 : 8);
  }
  j["down_block_types"] = down;
  j["up_block_types"] = up;
  j["mid_block_type"] = "UNetMidBlock2DCrossAttn";
  j["attention_head_dim"] = heads;
  j["transformer_layers_per_block"] = d.transformer_depth;
  j["cross_attention_dim"] = d.cross_attention_dim;
  j["use_linear_projection"] = d.linear_projection;
  j["norm_num_groups"] = 32;  // hard-coded in the LDM code
  j["sample_size"] = v ? 96 : 64;
  j["upcast_attention"] = v;  // as diffusers' stable-diffusion-2-1 (768-v) config
  return UNet2DConditionConfig::from_json_string(j.dump(), origin);
}

AutoencoderKLConfig preset_vae(const Detected& d, bool v, const std::string& origin) {
  nlohmann::json j;
  j["in_channels"] = d.vae_in;
  j["out_channels"] = d.vae_out;
  j["block_out_channels"] = d.vae_channels;
  j["down_block_types"] = std::vector<std::string>(d.vae_channels.size(), "DownEncoderBlock2D");
  j["up_block_types"] = std::vector<std::string>(d.vae_channels.size(), "UpDecoderBlock2D");
  j["layers_per_block"] = d.vae_layers;
  j["latent_channels"] = d.latent_channels;
  j["norm_num_groups"] = 32;
  j["sample_size"] = v ? 768 : 512;
  j["scaling_factor"] = 0.18215;
  return AutoencoderKLConfig::from_json_string(j.dump(), origin);
}

CLIPTextConfig preset_text(const Detected& d) {
  CLIPTextConfig c;
  c.vocab_size = d.vocab;
  c.hidden_size = d.text_width;
  c.intermediate_size = d.text_ffn;
  c.max_position_embeddings = d.positions;
  c.num_attention_heads = d.text_width / 64;
  if (d.text == TextLayout::clip) {
    c.num_hidden_layers = d.text_blocks;  // SD 1.x runs every layer ("last")
    c.hidden_act = "quick_gelu";
  } else {
    c.num_hidden_layers = 23;  // SD 2.x runs the OpenCLIP-H tower but its last block ("penultimate")
    c.hidden_act = "gelu";
  }
  return c;
}

std::string lower(std::string s) {
  for (auto& ch : s) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  return s;
}

std::string normalise_prediction(const std::string& p) {
  if (p == "epsilon" || p == "eps") return "epsilon";
  if (p == "v" || p == "v_prediction") return "v_prediction";
  throw InvalidInput(fmt::format("--prediction '{}': expected epsilon or v", p));
}

bool has_bpe(const fs::path& dir) {
  std::error_code ec;
  return fs::is_regular_file(dir / "vocab.json", ec) && fs::is_regular_file(dir / "merges.txt", ec);
}

// ---- one component's view: the LDM tensors under diffusers names ---------------------------------

at::Tensor to_diffusers(const ldm::LdmKey& k, const at::Tensor& t, const std::string& origin) {
  switch (k.transform) {
    case ldm::Transform::none: return t;
    case ldm::Transform::conv1x1_to_linear:
      return t.dim() == 4 && t.size(2) == 1 && t.size(3) == 1 ? t.flatten(1) : t;
    case ldm::Transform::qkv_rows: {
      if (t.dim() < 1 || t.size(0) % 3 != 0)
        throw ModelLoadError(fmt::format("{}: '{}' has shape [{}]; a fused q/k/v needs 3·D rows", origin, k.key,
                                         fmt::join(t.sizes(), ", ")));
      const int64_t D = t.size(0) / 3;
      return t.narrow(0, k.part * D, D).contiguous();
    }
  }
  return t;
}

class ComponentView : public TensorSource {
 public:
  ComponentView(const Store& store, Component component, ldm::KeyLayout layout, const std::vector<std::string>& own,
                std::string origin)
      : store_(store), component_(component), layout_(std::move(layout)), own_(own), origin_(std::move(origin)) {}

  std::string origin() const override { return origin_; }

  std::vector<std::string> keys(const std::vector<std::string>& module_keys) const override {
    claimed_.clear();
    std::unordered_set<std::string> used;
    std::vector<std::string> out;
    for (const auto& mk : module_keys) {
      ldm::LdmKey lk;
      try {
        lk = ldm::ldm_key(component_, mk, layout_);
      } catch (const ModelLoadError&) {
        continue;  // reported as missing, named by its diffusers key
      }
      if (!store_.contains(lk.key)) continue;
      claimed_.emplace(mk, lk);
      used.insert(lk.key);
      out.push_back(mk);
    }
    for (const auto& k : own_)
      if (used.count(k) == 0) out.push_back(k);  // reported as unexpected, by its LDM key
    return out;
  }
  std::string dtype(const std::string& key) const override {
    const auto it = claimed_.find(key);
    return store_.info(it != claimed_.end() ? it->second.key : key).dtype;
  }
  at::Tensor tensor(const std::string& key) const override {
    const auto it = claimed_.find(key);
    if (it == claimed_.end()) return store_.tensor(key);
    return to_diffusers(it->second, store_.tensor(it->second.key), origin_);
  }
  std::string describe(const std::string& key) const override {
    for (const char* p : {ldm::kUNetPrefix, ldm::kVaePrefix, ldm::kClipPrefix, ldm::kOpenClipPrefix})
      if (starts_with(key, p)) return key;
    try {
      return fmt::format("{} ({} {})", ldm::ldm_key(component_, key, layout_).key, ldm::component_name(component_), key);
    } catch (const ModelLoadError&) {
      return fmt::format("{} {} (no LDM counterpart)", ldm::component_name(component_), key);
    }
  }

 private:
  const Store& store_;
  Component component_;
  ldm::KeyLayout layout_;
  const std::vector<std::string>& own_;
  std::string origin_;
  mutable std::unordered_map<std::string, ldm::LdmKey> claimed_;
};

}  // namespace

ldm::KeyLayout key_layout(const UNet2DConditionConfig& unet, const AutoencoderKLConfig& vae, TextLayout text) {
  ldm::KeyLayout l;
  l.unet_layers_per_block = unet.layers_per_block;
  l.unet_up_attention.clear();
  for (const auto& t : unet.up_block_types) l.unet_up_attention.push_back(t == "CrossAttnUpBlock2D");
  l.vae_levels = static_cast<int64_t>(vae.block_out_channels.size());
  l.text = text;
  return l;
}

struct SingleFileCheckpoint::Impl {
  std::unique_ptr<Store> store;
  std::string origin;
  SingleFileInfo info;
  ldm::KeyLayout layout;
  std::map<Component, std::vector<std::string>> own;  // each component's LDM keys that are not ignored
};

namespace {

std::unique_ptr<SingleFileCheckpoint::Impl> settle(std::unique_ptr<Store> store, const fs::path& path,
                                                   const std::string& format, const ModelOptions& options) {
  auto m = std::make_unique<SingleFileCheckpoint::Impl>();
  m->store = std::move(store);
  m->origin = path.string();
  const Store& s = *m->store;
  const std::string& origin = m->origin;
  SingleFileInfo& info = m->info;
  info.path = path;
  info.format = format;

  const Census census = take_census(s);
  check_census(census, origin, s.keys().size());
  const bool clip = census.clip > 0;
  const ShapeReader reader(s, origin);
  const Detected d = detect(reader, origin, clip);
  info.text_layout = d.text;
  info.text_blocks_in_file = d.text_blocks;
  const bool sd2 = !clip;

  // The configs: --model-config's files where present, else the family preset.
  const fs::path mc = options.model_config;
  std::error_code ec;
  if (!mc.empty() && !fs::is_directory(mc, ec))
    throw ModelLoadError(fmt::format("--model-config {}: not a folder (expected a diffusers folder with unet/, vae/, "
                                     "text_encoder/ and scheduler/ config files)",
                                     mc.string()));
  auto config_file = [&](const char* sub, const char* file) {
    const fs::path p = mc.empty() ? fs::path() : mc / sub / file;
    return !p.empty() && fs::is_regular_file(p, ec) ? p : fs::path();
  };
  const fs::path unet_cfg = config_file("unet", "config.json"), vae_cfg = config_file("vae", "config.json"),
                 text_cfg = config_file("text_encoder", "config.json"),
                 sched_cfg = config_file("scheduler", "scheduler_config.json");
  if (!mc.empty() && unet_cfg.empty() && vae_cfg.empty() && text_cfg.empty() && sched_cfg.empty())
    throw ModelLoadError(fmt::format("--model-config {}: none of unet/config.json, vae/config.json, "
                                     "text_encoder/config.json, scheduler/scheduler_config.json is there",
                                     mc.string()));
  const bool known = known_size(d);
  std::vector<std::string> preset_parts;
  if ((unet_cfg.empty() || vae_cfg.empty() || text_cfg.empty()) && !known)
    throw ModelLoadError(fmt::format(
        "{}: an SD {}.x-layout checkpoint of non-standard size (UNet widths [{}], text width {}, {} text blocks), whose "
        "attention heads and GroupNorm groups the weights do not tell; pass --model-config DIR (an edit "
        "specification's \"model_config\"), a folder with the diffusers config files (unet/config.json, "
        "vae/config.json, text_encoder/config.json)",
        origin, sd2 ? 2 : 1, fmt::join(d.channels, ", "), d.text_width, d.text_blocks));

  // Prediction type: --prediction, else the scheduler config, else the file's modelspec metadata,
  // else for SD 2.x the file name (768 → v), else ε.
  std::string prediction;
  if (!options.prediction.empty()) {
    prediction = normalise_prediction(options.prediction);
    info.prediction_source = "--prediction";
  } else if (!sched_cfg.empty()) {
    prediction = SchedulerConfig::from_json_file(sched_cfg).prediction_type;
    info.prediction_source = sched_cfg.string();
  } else {
    const auto meta = s.metadata();
    const auto it = meta.find("modelspec.prediction_type");
    const auto arch = meta.find("modelspec.architecture");
    if (it != meta.end() && (it->second == "v" || it->second == "epsilon")) {
      prediction = it->second == "v" ? "v_prediction" : "epsilon";
      info.prediction_source = "the file's modelspec.prediction_type metadata";
    } else if (arch != meta.end() && arch->second.find("768-v") != std::string::npos) {
      prediction = "v_prediction";
      info.prediction_source = "the file's modelspec.architecture metadata";
    } else if (sd2 && lower(path.filename().string()).find("768") != std::string::npos) {
      prediction = "v_prediction";
      info.prediction_source = "'768' in the file name (SD 2.x 768-px models are v-prediction)";
    } else {
      prediction = "epsilon";
      info.prediction_source = sd2 ? "the SD 2.x default for a file without '768' in its name (pass --prediction v "
                                     "for a 768-px v model)"
                                   : "the SD 1.x preset";
    }
  }
  const bool v = prediction == "v_prediction";
  info.family = !sd2 ? "SD 1.x" : v ? "SD 2.x (768-v)" : "SD 2.x-base (512)";
  if (!known) info.family += " layout, non-standard sizes";
  info.family_reason = fmt::format("{} text encoder ({}), cross-attention width {}",
                                   sd2 ? "OpenCLIP" : "CLIP", sd2 ? "cond_stage_model.model.*" : "cond_stage_model.transformer.*",
                                   d.cross_attention_dim);

  const std::string preset_name = !sd2 ? "SD 1.x" : v ? "SD 2.x 768-v" : "SD 2.x-base";
  std::vector<std::string> from_config;
  if (!unet_cfg.empty()) {
    info.unet = UNet2DConditionConfig::from_json_file(unet_cfg);
    from_config.push_back(unet_cfg.string());
  } else {
    info.unet = preset_unet(d, sd2, v, origin + " (" + preset_name + " preset UNet)");
    preset_parts.emplace_back("unet");
  }
  if (!vae_cfg.empty()) {
    info.vae = AutoencoderKLConfig::from_json_file(vae_cfg);
    from_config.push_back(vae_cfg.string());
  } else {
    info.vae = preset_vae(d, v, origin + " (" + preset_name + " preset VAE)");
    preset_parts.emplace_back("vae");
  }
  if (!text_cfg.empty()) {
    info.text_encoder = CLIPTextConfig::from_json_file(text_cfg);
    from_config.push_back(text_cfg.string());
  } else {
    info.text_encoder = preset_text(d);
    preset_parts.emplace_back("text_encoder");
  }
  if (!sched_cfg.empty()) {
    info.scheduler = SchedulerConfig::from_json_file(sched_cfg);
    from_config.push_back(sched_cfg.string());
  } else {
    info.scheduler = SchedulerConfig::stable_diffusion();
    preset_parts.emplace_back("scheduler");
  }
  info.scheduler.prediction_type = prediction;
  std::vector<std::string> sources;
  if (!preset_parts.empty())
    sources.push_back(fmt::format("the {} preset ({})", preset_name, fmt::join(preset_parts, ", ")));
  if (!from_config.empty()) sources.push_back(fmt::format("--model-config ({})", fmt::join(from_config, ", ")));
  info.config_source = fmt::format("{}", fmt::join(sources, "; "));
  m->layout = key_layout(info.unet, info.vae, d.text);

  // What is ignored: the DDPM buffers, EMA copies, OpenCLIP's projection and logit scale, SD 1.x's
  // position_ids, and text blocks beyond the configured count.
  std::unordered_set<std::string> ignored;
  std::vector<std::string> ddpm, ema, extra_blocks, text_extras;
  const int64_t run = info.text_encoder.num_hidden_layers;
  const std::string text_prefix = clip ? ldm::kClipPrefix : ldm::kOpenClipPrefix;
  const std::string block_prefix =
      clip ? std::string(ldm::kClipPrefix) + "text_model.encoder.layers." : std::string(ldm::kOpenClipPrefix) + "transformer.resblocks.";
  std::set<int64_t> blocks_skipped;
  for (const auto& k : s.keys()) {
    if (ddpm_buffers().count(k)) ddpm.push_back(k);
    else if (starts_with(k, "model_ema.")) ema.push_back(k);
    else if (k == std::string(ldm::kOpenClipPrefix) + "text_projection" || k == std::string(ldm::kOpenClipPrefix) + "logit_scale" ||
             k == std::string(ldm::kClipPrefix) + "text_model.embeddings.position_ids")
      text_extras.push_back(k);
    else if (starts_with(k, block_prefix)) {
      const auto rest = k.substr(block_prefix.size());
      const auto n = rest.substr(0, rest.find('.'));
      if (!n.empty() && n.find_first_not_of("0123456789") == std::string::npos && std::stoll(n) >= run) {
        extra_blocks.push_back(k);
        blocks_skipped.insert(std::stoll(n));
      }
    }
  }
  if (!ddpm.empty()) info.ignored.push_back(fmt::format("{} DDPM schedule buffers ({}): the scheduler config defines the schedule", ddpm.size(), examples(ddpm, 2)));
  if (!ema.empty()) info.ignored.push_back(fmt::format("{} EMA tensors (model_ema.*): the file's main weights are used", ema.size()));
  if (!extra_blocks.empty())
    info.ignored.push_back(fmt::format("{} text block(s) {}{}.* ({} tensors) beyond the {} the text encoder runs", blocks_skipped.size(),
                                       block_prefix, fmt::join(blocks_skipped, ","), extra_blocks.size(), run));
  for (const auto& k : text_extras)
    info.ignored.push_back(fmt::format("{} (not used by Stable Diffusion)", k));
  for (const auto* group : {&ddpm, &ema, &extra_blocks, &text_extras})
    for (const auto& k : *group) ignored.insert(k);
  info.ignored_tensors = static_cast<int64_t>(ignored.size());

  // Each component's keys, parameter counts and dtypes.
  std::set<std::string> dtypes;
  const std::vector<std::pair<Component, std::string>> prefixes = {
      {Component::unet, ldm::kUNetPrefix}, {Component::vae, ldm::kVaePrefix}, {Component::text_encoder, text_prefix}};
  for (const auto& [c, prefix] : prefixes) {
    auto& own = m->own[c];
    int64_t n = 0;
    for (const auto& k : s.keys()) {
      if (!starts_with(k, prefix) || ignored.count(k)) continue;
      own.push_back(k);
      const auto ti = s.info(k);
      int64_t numel = 1;
      for (auto x : ti.shape) numel *= x;
      n += numel;
      dtypes.insert(ti.dtype);
    }
    info.parameters[ldm::component_name(c)] = n;
  }
  info.dtypes.assign(dtypes.begin(), dtypes.end());
  for (const auto& dt : info.dtypes)
    if (dt != "F32" && dt != "F16" && dt != "BF16" && dt != "F64")
      throw ModelLoadError(fmt::format("{}: network tensors of dtype {} (float32, float16 and bfloat16 are read)", origin, dt));

  // The tokenizer: --tokenizer, else --model-config's tokenizer/, else tokenizer/ beside the file.
  std::vector<std::string> looked;
  if (!options.tokenizer.empty()) {
    const fs::path t = options.tokenizer;
    if (has_bpe(t)) info.tokenizer_dir = t;
    else if (has_bpe(t / "tokenizer")) info.tokenizer_dir = t / "tokenizer";
    else
      throw ModelLoadError(fmt::format("--tokenizer {}: no vocab.json + merges.txt there or in {}", t.string(),
                                       (t / "tokenizer").string()));
    info.tokenizer_source = "--tokenizer";
  } else {
    std::vector<std::pair<fs::path, std::string>> candidates;
    if (!mc.empty()) candidates.emplace_back(mc / "tokenizer", "--model-config's tokenizer/");
    if (format != "memory") candidates.emplace_back(path.parent_path() / "tokenizer", "the tokenizer/ folder beside the checkpoint");
    for (const auto& [dir, what] : candidates) {
      if (has_bpe(dir)) {
        info.tokenizer_dir = dir;
        info.tokenizer_source = what;
        break;
      }
      looked.push_back(dir.string());
    }
    if (info.tokenizer_dir.empty())
      info.tokenizer_source = fmt::format("none found (looked in: {})", looked.empty() ? std::string("nowhere") : fmt::format("{}", fmt::join(looked, ", ")));
  }
  std::vector<std::string> notes;  // position_ids is in every SD 1.x file: not worth a note
  for (const auto& line : info.ignored)
    if (line.find("position_ids") == std::string::npos) notes.push_back(line);
  if (!notes.empty()) log::info("{}: ignored {}", origin, fmt::join(notes, "; "));
  return m;
}

}  // namespace

SingleFileCheckpoint::SingleFileCheckpoint(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
SingleFileCheckpoint::~SingleFileCheckpoint() = default;

std::shared_ptr<const SingleFileCheckpoint> SingleFileCheckpoint::open(const fs::path& path, const ModelOptions& options) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) throw ModelLoadError(fmt::format("{}: no such file", path.string()));
  char magic[4] = {0, 0, 0, 0};
  {
    std::ifstream is(path, std::ios::binary);
    is.read(magic, 4);
  }
  std::unique_ptr<Store> store;
  std::string format;
  if (magic[0] == 'P' && magic[1] == 'K' && magic[2] == 3 && magic[3] == 4) {
    store = open_ckpt(path);
    format = "ckpt";
  } else if (static_cast<unsigned char>(magic[0]) == 0x80 && magic[1] >= 2 && magic[1] <= 5) {
    throw ModelLoadError(fmt::format("{}: a legacy (non-zip) torch.save pickle, which LibTorch's unpickler cannot "
                                     "read; {}",
                                     path.string(), kConvertHint));
  } else {
    store = std::make_unique<SafeTensorsStore>(path);
    format = "safetensors";
  }
  return std::shared_ptr<const SingleFileCheckpoint>(new SingleFileCheckpoint(settle(std::move(store), path, format, options)));
}

std::shared_ptr<const SingleFileCheckpoint> SingleFileCheckpoint::from_tensors(
    std::vector<std::pair<std::string, at::Tensor>> tensors, const fs::path& origin, const ModelOptions& options) {
  auto store = std::make_unique<MemoryStore>(std::move(tensors), origin.string());
  return std::shared_ptr<const SingleFileCheckpoint>(new SingleFileCheckpoint(settle(std::move(store), origin, "memory", options)));
}

const SingleFileInfo& SingleFileCheckpoint::info() const { return impl_->info; }

UNet2DConditionModel SingleFileCheckpoint::unet() const {
  const ComponentView view(*impl_->store, Component::unet, impl_->layout, impl_->own.at(Component::unet), impl_->origin);
  return UNet2DConditionModel::from_weights(impl_->info.unet, view);
}

AutoencoderKL SingleFileCheckpoint::vae() const {
  const ComponentView view(*impl_->store, Component::vae, impl_->layout, impl_->own.at(Component::vae), impl_->origin);
  return AutoencoderKL::from_weights(impl_->info.vae, view);
}

CLIPTextModel SingleFileCheckpoint::text_encoder() const {
  const ComponentView view(*impl_->store, Component::text_encoder, impl_->layout, impl_->own.at(Component::text_encoder),
                           impl_->origin);
  return CLIPTextModel::from_weights(impl_->info.text_encoder, view);
}

CLIPTokenizer SingleFileCheckpoint::tokenizer() const {
  const auto& info = impl_->info;
  if (info.tokenizer_dir.empty())
    throw ModelLoadError(fmt::format("{}: a single-file checkpoint holds no tokenizer and {}; pass --tokenizer DIR "
                                     "(any SD diffusers folder's tokenizer/, or a folder with the CLIP BPE vocab.json + "
                                     "merges.txt) or put a tokenizer/ folder beside the file",
                                     impl_->origin, info.tokenizer_source));
  CLIPTokenizer tok(info.tokenizer_dir);
  // A bare BPE folder has no tokenizer_config.json: the family's pad convention (SD 2.x pads
  // with "!", SD 1.x with <|endoftext|>).
  std::error_code ec;
  if (!fs::exists(info.tokenizer_dir / "tokenizer_config.json", ec) &&
      !fs::exists(info.tokenizer_dir / "special_tokens_map.json", ec))
    tok.set_pad_token(info.text_layout == TextLayout::open_clip ? "!" : "<|endoftext|>");
  return tok;
}

std::vector<std::pair<std::string, at::Tensor>> to_single_file_state_dict(const UNet2DConditionModel& unet,
                                                                          const AutoencoderKL& vae,
                                                                          const CLIPTextModel& text_encoder,
                                                                          TextLayout text_layout) {
  const auto layout = key_layout(unet.config(), vae.config(), text_layout);
  std::vector<std::pair<std::string, at::Tensor>> out;
  std::map<std::string, std::pair<size_t, std::array<at::Tensor, 3>>> fused;  // in_proj key → (slot, q/k/v)
  auto add = [&](Component c, const std::string& key, const at::Tensor& value) {
    const auto lk = ldm::ldm_key(c, key, layout);
    at::Tensor t = value.detach().to(torch::kCPU).clone().contiguous();
    switch (lk.transform) {
      case ldm::Transform::none: out.emplace_back(lk.key, t); break;
      case ldm::Transform::conv1x1_to_linear:
        out.emplace_back(lk.key, t.dim() == 2 ? t.reshape({t.size(0), t.size(1), 1, 1}) : t);
        break;
      case ldm::Transform::qkv_rows: {
        auto it = fused.find(lk.key);
        if (it == fused.end()) {
          it = fused.emplace(lk.key, std::make_pair(out.size(), std::array<at::Tensor, 3>{})).first;
          out.emplace_back(lk.key, at::Tensor());
        }
        it->second.second[static_cast<size_t>(lk.part)] = t;
        break;
      }
    }
  };
  auto add_module = [&](Component c, torch::nn::Module& m) {
    for (const auto& p : m.named_parameters(/*recurse=*/true)) add(c, p.key(), p.value());
    for (const auto& b : m.named_buffers(/*recurse=*/true)) add(c, b.key(), b.value());
  };
  add_module(Component::unet, unet.module());
  add_module(Component::vae, vae.module());
  add_module(Component::text_encoder, text_encoder.module());
  for (auto& [key, slot] : fused) {
    for (const auto& part : slot.second)
      DRAGD3D_CHECK_AS(ModelLoadError, part.defined(), "{}: q, k or v is missing for the fused projection", key);
    out[slot.first].second = torch::cat({slot.second[0], slot.second[1], slot.second[2]}, 0);
  }
  if (text_layout == TextLayout::clip)  // SD 1.x files carry it (a non-persistent buffer in transformers ≥ 4.31)
    out.emplace_back(std::string(ldm::kClipPrefix) + "text_model.embeddings.position_ids",
                     torch::arange(text_encoder.config().max_position_embeddings, torch::kInt64).unsqueeze(0));
  return out;
}

}  // namespace dragd3d
