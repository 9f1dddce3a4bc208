// The diffusers ↔ LDM key table (see ldm_checkpoint_keys.h). Each block below is one row group of
// ../shared/golden/sd/single-file/README.md's tables, written diffusers → LDM. L = layers_per_block,
// i = diffusers level, j = layer within the level.
#include "dragd3d/diffusion/ldm_checkpoint_keys.h"

#include <cstdlib>
#include <optional>

#include "dragd3d/core/check.h"

namespace dragd3d::ldm {
namespace {

std::vector<std::string> split(const std::string& key) {
  std::vector<std::string> parts;
  size_t start = 0;
  for (size_t dot = key.find('.'); dot != std::string::npos; dot = key.find('.', start)) {
    parts.push_back(key.substr(start, dot - start));
    start = dot + 1;
  }
  parts.push_back(key.substr(start));
  return parts;
}

std::string join(const std::vector<std::string>& parts, size_t from) {
  std::string out;
  for (size_t i = from; i < parts.size(); ++i) out += (i > from ? "." : "") + parts[i];
  return out;
}

/// parts[at] as a non-negative index, or nullopt.
std::optional<int64_t> index_at(const std::vector<std::string>& parts, size_t at) {
  if (at >= parts.size() || parts[at].empty() || parts[at].find_first_not_of("0123456789") != std::string::npos)
    return std::nullopt;
  return std::strtoll(parts[at].c_str(), nullptr, 10);
}

/// `parts` starts with the words of `pattern`, where "#" stands for any index.
bool starts(const std::vector<std::string>& parts, const std::vector<std::string>& pattern) {
  if (parts.size() <= pattern.size()) return false;
  for (size_t i = 0; i < pattern.size(); ++i) {
    if (pattern[i] == "#") {
      if (!index_at(parts, i)) return false;
    } else if (parts[i] != pattern[i]) {
      return false;
    }
  }
  return true;
}

int64_t idx(const std::vector<std::string>& parts, size_t at) { return *index_at(parts, at); }

// ---- UNet (model.diffusion_model.) ---------------------------------------------------------------

/// Inside a ResNet: diffusers name → LDM ResBlock name (the first word; the rest is kept).
std::optional<std::string> unet_resnet(const std::vector<std::string>& parts, size_t at) {
  static const std::pair<const char*, const char*> kRows[] = {
      {"norm1", "in_layers.0"},  {"conv1", "in_layers.2"},  {"time_emb_proj", "emb_layers.1"},
      {"norm2", "out_layers.0"}, {"conv2", "out_layers.3"}, {"conv_shortcut", "skip_connection"},
  };
  for (const auto& [d, l] : kRows)
    if (parts.size() > at + 1 && parts[at] == d) return std::string(l) + "." + join(parts, at + 1);
  return std::nullopt;
}

std::optional<std::string> unet_key(const std::string& key, const KeyLayout& layout) {
  const auto p = split(key);
  const int64_t L = layout.unet_layers_per_block;
  auto block = [](const char* name, int64_t n) { return fmt::format("{}.{}.", name, n); };
  // Top level.
  static const std::pair<std::vector<std::string>, const char*> kTop[] = {
      {{"time_embedding", "linear_1"}, "time_embed.0"},
      {{"time_embedding", "linear_2"}, "time_embed.2"},
      {{"conv_in"}, "input_blocks.0.0"},
      {{"conv_norm_out"}, "out.0"},
      {{"conv_out"}, "out.2"},
  };
  for (const auto& [pattern, to] : kTop)
    if (starts(p, pattern)) return std::string(to) + "." + join(p, pattern.size());
  // down_blocks.i.resnets.j        → input_blocks.{1 + i(L+1) + j}.0
  // down_blocks.i.attentions.j     → input_blocks.{1 + i(L+1) + j}.1
  // down_blocks.i.downsamplers.0.conv → input_blocks.{(i+1)(L+1)}.0.op
  if (starts(p, {"down_blocks", "#", "resnets", "#"})) {
    const auto r = unet_resnet(p, 4);
    if (r) return block("input_blocks", 1 + idx(p, 1) * (L + 1) + idx(p, 3)) + "0." + *r;
  }
  if (starts(p, {"down_blocks", "#", "attentions", "#"}))
    return block("input_blocks", 1 + idx(p, 1) * (L + 1) + idx(p, 3)) + "1." + join(p, 4);
  if (starts(p, {"down_blocks", "#", "downsamplers", "0", "conv"}))
    return block("input_blocks", (idx(p, 1) + 1) * (L + 1)) + "0.op." + join(p, 5);
  // mid_block.resnets.0 / attentions.0 / resnets.1 → middle_block.0 / 1 / 2
  if (starts(p, {"mid_block", "resnets", "#"}) && idx(p, 2) < 2) {
    const auto r = unet_resnet(p, 3);
    if (r) return block("middle_block", idx(p, 2) * 2) + *r;
  }
  if (starts(p, {"mid_block", "attentions", "0"})) return "middle_block.1." + join(p, 3);
  // up_blocks.i.resnets.j (j ≤ L)  → output_blocks.{i(L+1) + j}.0
  // up_blocks.i.attentions.j       → output_blocks.{i(L+1) + j}.1
  // up_blocks.i.upsamplers.0.conv  → output_blocks.{i(L+1) + L}.{2 with attention, else 1}.conv
  if (starts(p, {"up_blocks", "#", "resnets", "#"})) {
    const auto r = unet_resnet(p, 4);
    if (r) return block("output_blocks", idx(p, 1) * (L + 1) + idx(p, 3)) + "0." + *r;
  }
  if (starts(p, {"up_blocks", "#", "attentions", "#"}))
    return block("output_blocks", idx(p, 1) * (L + 1) + idx(p, 3)) + "1." + join(p, 4);
  if (starts(p, {"up_blocks", "#", "upsamplers", "0", "conv"})) {
    const auto i = static_cast<size_t>(idx(p, 1));
    const bool attention = i < layout.unet_up_attention.size() && layout.unet_up_attention[i];
    return block("output_blocks", idx(p, 1) * (L + 1) + L) + (attention ? "2" : "1") + ".conv." + join(p, 5);
  }
  return std::nullopt;
}

// ---- VAE (first_stage_model.) --------------------------------------------------------------------

/// Inside a VAE ResNet the names are LDM's except conv_shortcut ↔ nin_shortcut.
std::string vae_resnet(const std::vector<std::string>& parts, size_t at) {
  const std::string rest = join(parts, at);
  return parts[at] == "conv_shortcut" ? "nin_shortcut." + join(parts, at + 1) : rest;
}

std::optional<LdmKey> vae_key(const std::string& key, const KeyLayout& layout) {
  const auto p = split(key);
  for (const char* same : {"quant_conv", "post_quant_conv"})
    if (starts(p, {same})) return LdmKey{key};
  if (p[0] != "encoder" && p[0] != "decoder") return std::nullopt;
  const std::string& e = p[0];
  if (starts(p, {e, "conv_in"}) || starts(p, {e, "conv_out"})) return LdmKey{key};
  if (starts(p, {e, "conv_norm_out"})) return LdmKey{e + ".norm_out." + join(p, 2)};
  // encoder.down_blocks.i.resnets.j → encoder.down.i.block.j; downsamplers.0.conv → down.i.downsample.conv
  if (e == "encoder" && starts(p, {e, "down_blocks", "#", "resnets", "#"}))
    return LdmKey{fmt::format("encoder.down.{}.block.{}.", idx(p, 2), idx(p, 4)) + vae_resnet(p, 5)};
  if (e == "encoder" && starts(p, {e, "down_blocks", "#", "downsamplers", "0", "conv"}))
    return LdmKey{fmt::format("encoder.down.{}.downsample.conv.", idx(p, 2)) + join(p, 6)};
  // decoder.up_blocks.i → decoder.up.{levels − 1 − i}: the LDM decoder numbers its levels backwards
  if (e == "decoder" && starts(p, {e, "up_blocks", "#", "resnets", "#"}))
    return LdmKey{fmt::format("decoder.up.{}.block.{}.", layout.vae_levels - 1 - idx(p, 2), idx(p, 4)) +
                  vae_resnet(p, 5)};
  if (e == "decoder" && starts(p, {e, "up_blocks", "#", "upsamplers", "0", "conv"}))
    return LdmKey{fmt::format("decoder.up.{}.upsample.conv.", layout.vae_levels - 1 - idx(p, 2)) + join(p, 6)};
  // mid_block.resnets.0 / 1 → mid.block_1 / block_2
  if (starts(p, {e, "mid_block", "resnets", "#"}) && idx(p, 3) < 2)
    return LdmKey{fmt::format("{}.mid.block_{}.", e, idx(p, 3) + 1) + vae_resnet(p, 4)};
  // mid_block.attentions.0: group_norm → norm; to_q/to_k/to_v/to_out.0 → q/k/v/proj_out, whose
  // weights are 1×1 convs [C, C, 1, 1] in LDM and Linear [C, C] in diffusers.
  if (starts(p, {e, "mid_block", "attentions", "0", "group_norm"}))
    return LdmKey{e + ".mid.attn_1.norm." + join(p, 5)};
  static const std::pair<std::vector<std::string>, const char*> kAttn[] = {
      {{"to_q"}, "q"}, {{"to_k"}, "k"}, {{"to_v"}, "v"}, {{"to_out", "0"}, "proj_out"}};
  for (const auto& [d, l] : kAttn) {
    std::vector<std::string> pattern{e, "mid_block", "attentions", "0"};
    pattern.insert(pattern.end(), d.begin(), d.end());
    if (starts(p, pattern) && p.size() == pattern.size() + 1) {
      const std::string& leaf = p.back();
      return LdmKey{fmt::format("{}.mid.attn_1.{}.{}", e, l, leaf),
                    leaf == "weight" ? Transform::conv1x1_to_linear : Transform::none};
    }
  }
  return std::nullopt;
}

// ---- SD 2.x text encoder (cond_stage_model.model., OpenCLIP) -------------------------------------

std::optional<LdmKey> open_clip_key(const std::string& key) {
  const auto p = split(key);
  if (key == "text_model.embeddings.token_embedding.weight") return LdmKey{"token_embedding.weight"};
  if (key == "text_model.embeddings.position_embedding.weight") return LdmKey{"positional_embedding"};  // no .weight
  if (starts(p, {"text_model", "final_layer_norm"})) return LdmKey{"ln_final." + join(p, 2)};
  if (!starts(p, {"text_model", "encoder", "layers", "#"}) || p.size() < 6) return std::nullopt;
  const std::string block = fmt::format("transformer.resblocks.{}.", idx(p, 3));
  static const std::pair<std::vector<std::string>, const char*> kRows[] = {
      {{"layer_norm1"}, "ln_1"},
      {{"self_attn", "out_proj"}, "attn.out_proj"},
      {{"layer_norm2"}, "ln_2"},
      {{"mlp", "fc1"}, "mlp.c_fc"},
      {{"mlp", "fc2"}, "mlp.c_proj"},
  };
  for (const auto& [d, l] : kRows) {
    std::vector<std::string> pattern{"text_model", "encoder", "layers", p[3]};
    pattern.insert(pattern.end(), d.begin(), d.end());
    if (starts(p, pattern)) return LdmKey{block + l + "." + join(p, pattern.size())};
  }
  // q/k/v_proj.{weight,bias} are rows 0..D−1, D..2D−1, 2D..3D−1 of attn.in_proj_{weight,bias}
  // (torch.nn.MultiheadAttention's packed layout, in the order q, k, v).
  static const char* kQkv[] = {"q_proj", "k_proj", "v_proj"};
  for (int part = 0; part < 3; ++part)
    if (p.size() == 7 && p[4] == "self_attn" && p[5] == kQkv[part] && (p[6] == "weight" || p[6] == "bias"))
      return LdmKey{block + "attn.in_proj_" + p[6], Transform::qkv_rows, part};
  return std::nullopt;
}

}  // namespace

const char* component_name(Component component) {
  switch (component) {
    case Component::unet: return "unet";
    case Component::vae: return "vae";
    case Component::text_encoder: return "text_encoder";
  }
  return "?";
}

LdmKey ldm_key(Component component, const std::string& key, const KeyLayout& layout) {
  std::optional<LdmKey> out;
  switch (component) {
    case Component::unet:
      if (auto k = unet_key(key, layout)) out = LdmKey{kUNetPrefix + *k};
      break;
    case Component::vae:
      if ((out = vae_key(key, layout))) out->key = kVaePrefix + out->key;
      break;
    case Component::text_encoder:
      if (layout.text == TextLayout::clip) {
        out = LdmKey{kClipPrefix + key};  // the Hugging Face names, unchanged
      } else if ((out = open_clip_key(key))) {
        out->key = kOpenClipPrefix + out->key;
      }
      break;
  }
  if (!out)
    throw ModelLoadError(fmt::format("{} key '{}' has no counterpart in the original single-file layout",
                                     component_name(component), key));
  return *out;
}

}  // namespace dragd3d::ldm
