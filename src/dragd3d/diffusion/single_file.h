// Single-file Stable Diffusion checkpoints in the original CompVis / Stability ("LDM") layout,
// e.g. v1-5-pruned-emaonly.safetensors or v2-1_512-ema-pruned.safetensors: the family and the
// architecture read from the tensor shapes (the header only), what shapes cannot tell (attention
// heads, GroupNorm groups, ε vs v, the scheduler) from built-in presets or from --model-config,
// the tokenizer from --tokenizer or a tokenizer/ folder beside the file, and the networks loaded
// through the key table of ldm_checkpoint_keys.h. `.ckpt` zip pickles go through LibTorch's
// restricted unpickler (it runs no code). Never any Python, never any network.
#pragma once

#include <ATen/core/Tensor.h>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/clip_tokenizer.h"
#include "dragd3d/diffusion/ldm_checkpoint_keys.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

/// What a single file does not hold, as the user points at it (`--model-config`, `--tokenizer`,
/// `--prediction`).
struct ModelOptions {
  /// A folder with diffusers config files: unet/config.json, vae/config.json,
  /// text_encoder/config.json, scheduler/scheduler_config.json (any SD diffusers folder). Each one
  /// present replaces the preset of its component.
  std::filesystem::path model_config;
  /// A tokenizer folder: an SD diffusers folder's tokenizer/ (or the diffusers folder itself), or
  /// a folder with the CLIP BPE vocab.json + merges.txt.
  std::filesystem::path tokenizer;
  /// "" (the config's or preset's), "epsilon" or "v" ("v_prediction").
  std::string prediction;
};

/// What a single-file checkpoint was found to be (`dragd3d model-info`).
struct SingleFileInfo {
  std::filesystem::path path;
  std::string format;  ///< "safetensors", "ckpt" or "memory"
  std::string family;  ///< "SD 1.x", "SD 2.x-base (512)" or "SD 2.x (768-v)"
  std::string family_reason;   ///< what told it
  std::string config_source;   ///< "preset ..." or "--model-config DIR"
  std::string prediction_source;
  std::vector<std::string> dtypes;  ///< of the tensors loaded, e.g. {"F16"}
  ldm::TextLayout text_layout = ldm::TextLayout::clip;
  int64_t text_blocks_in_file = 0;
  UNet2DConditionConfig unet;
  AutoencoderKLConfig vae;
  CLIPTextConfig text_encoder;
  SchedulerConfig scheduler;
  std::filesystem::path tokenizer_dir;  ///< empty: none found
  std::string tokenizer_source;         ///< where it came from, or where it was looked for
  std::map<std::string, int64_t> parameters;  ///< "unet", "vae", "text_encoder" → elements loaded
  std::vector<std::string> ignored;           ///< one line per group of ignored tensors
  int64_t ignored_tensors = 0;
};

class SingleFileCheckpoint {
 public:
  /// Reads the header (safetensors) or unpickles (.ckpt), detects the family and the
  /// architecture and settles every config; reads no weights of a safetensors file.
  /// \throw ModelLoadError in one line saying what was found and what is supported (another
  /// family, a LoRA, a VAE-only file, mixed prefixes, a truncated or unreadable file, ...).
  static std::shared_ptr<const SingleFileCheckpoint> open(const std::filesystem::path& path,
                                                          const ModelOptions& options = {});
  /// The same on tensors in memory under LDM keys; `origin` names them in messages.
  static std::shared_ptr<const SingleFileCheckpoint> from_tensors(std::vector<std::pair<std::string, at::Tensor>> tensors,
                                                                  const std::filesystem::path& origin,
                                                                  const ModelOptions& options = {});
  ~SingleFileCheckpoint();

  const SingleFileInfo& info() const;
  /// Each network built from its config and loaded strictly (float32, CPU).
  /// \throw ModelLoadError listing every missing, unexpected or mis-shaped key by its LDM name.
  UNet2DConditionModel unet() const;
  AutoencoderKL vae() const;
  CLIPTextModel text_encoder() const;
  /// \throw ModelLoadError saying that a single file holds no tokenizer and where it looked.
  CLIPTokenizer tokenizer() const;

  struct Impl;

 private:
  explicit SingleFileCheckpoint(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

/// The inverse mapping: the three networks' weights under their LDM keys, as diffusers' export
/// script writes them (q/k/v fused for open_clip, VAE attention as [C, C, 1, 1], SD 1.x
/// position_ids added). For tests and conversions.
std::vector<std::pair<std::string, at::Tensor>> to_single_file_state_dict(const UNet2DConditionModel& unet,
                                                                          const AutoencoderKL& vae,
                                                                          const CLIPTextModel& text_encoder,
                                                                          ldm::TextLayout text_layout);

/// The key layout the table needs, from the configs.
ldm::KeyLayout key_layout(const UNet2DConditionConfig& unet, const AutoencoderKLConfig& vae, ldm::TextLayout text);

}  // namespace dragd3d
