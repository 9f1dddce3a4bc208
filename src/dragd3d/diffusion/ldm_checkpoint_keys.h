// Ref: diffusers v0.24 scripts/convert_diffusers_to_original_stable_diffusion.py and
//      src/diffusers/pipelines/stable_diffusion/convert_from_ckpt.py (the same correspondence)
// The key mapping between the diffusers Stable Diffusion modules (the names dragd3d's modules
// use) and the original CompVis / Stability single-file layout ("LDM" layout): UNet under
// model.diffusion_model., VAE under first_stage_model., text encoder under
// cond_stage_model.transformer. (SD 1.x, Hugging Face CLIP names) or cond_stage_model.model.
// (SD 2.x, OpenCLIP names with fused q/k/v). One function, diffusers key → LDM key, is the whole
// table: loading looks up each module key's LDM key, exporting writes each module tensor under it.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dragd3d::ldm {

inline constexpr const char* kUNetPrefix = "model.diffusion_model.";
inline constexpr const char* kVaePrefix = "first_stage_model.";
inline constexpr const char* kClipPrefix = "cond_stage_model.transformer.";  ///< SD 1.x text encoder
inline constexpr const char* kOpenClipPrefix = "cond_stage_model.model.";   ///< SD 2.x text encoder

enum class Component { unet, vae, text_encoder };
enum class TextLayout {
  clip,       ///< SD 1.x: a Hugging Face CLIPTextModel stored with its own names
  open_clip,  ///< SD 2.x: the OpenCLIP text tower (resblocks, fused in_proj)
};

/// What the mapping needs from the architecture (all of it readable from the config).
struct KeyLayout {
  int64_t unet_layers_per_block = 2;
  /// Per diffusers up block: true for CrossAttnUpBlock2D (the upsampler then sits at sub-index 2).
  std::vector<bool> unet_up_attention{false, true, true, true};
  int64_t vae_levels = 4;  ///< len(block_out_channels): the LDM decoder counts its levels backwards
  TextLayout text = TextLayout::clip;
};

/// How the LDM tensor becomes the diffusers one.
enum class Transform {
  none,
  conv1x1_to_linear,  ///< LDM [C, C, 1, 1] → diffusers [C, C] (the VAE mid-block attention)
  qkv_rows,           ///< diffusers q/k/v = rows [part·D, (part+1)·D) of the fused in_proj_{weight,bias}
};

struct LdmKey {
  std::string key;  ///< the full LDM key, prefix included
  Transform transform = Transform::none;
  int part = 0;  ///< qkv_rows: 0 = q, 1 = k, 2 = v
};

/// The LDM key that holds diffusers key `key` of `component`.
/// \throw ModelLoadError for a key outside the table (a module this mapping does not know).
LdmKey ldm_key(Component component, const std::string& key, const KeyLayout& layout);

/// "unet", "vae" or "text_encoder".
const char* component_name(Component component);

}  // namespace dragd3d::ldm
