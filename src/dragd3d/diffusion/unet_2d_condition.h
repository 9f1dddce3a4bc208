// Ref: diffusers v0.24 src/diffusers/models/unet_2d_condition.py
// UNet2DConditionModel for Stable Diffusion 1.x and 2.x: its config (config.json with the upstream
// defaults), loading from a diffusers `unet/` folder, random-weight construction (benchmarks, the
// prior's tests) and the ε/v prediction forward. A light header: the torch::nn module tree lives in
// the .cpp files, so users need only at::Tensor.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/diffusion/attention_backend.h"

namespace torch::nn {
class Module;
}

namespace dragd3d {

class TensorSource;

/// Module outputs by their diffusers name ("conv_in", "down_blocks.0", ...).
using TensorMap = std::map<std::string, at::Tensor>;

/// The fields of a UNet2DConditionModel config.json this port implements (diffusers v0.24
/// defaults). Fields outside SD 1.x/2.x (class/addition embeddings, other time embeddings, ...)
/// must be absent/null/default or loading fails naming the field.
struct UNet2DConditionConfig {
  int64_t sample_size = 0;  ///< 0: null
  int64_t in_channels = 4;
  int64_t out_channels = 4;
  bool center_input_sample = false;
  bool flip_sin_to_cos = true;
  double freq_shift = 0.0;
  std::vector<std::string> down_block_types{"CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "CrossAttnDownBlock2D",
                                            "DownBlock2D"};
  std::string mid_block_type = "UNetMidBlock2DCrossAttn";
  std::vector<std::string> up_block_types{"UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D",
                                          "CrossAttnUpBlock2D"};
  std::vector<int64_t> block_out_channels{320, 640, 1280, 1280};
  int64_t layers_per_block = 2;
  int64_t downsample_padding = 1;
  double mid_block_scale_factor = 1.0;
  int64_t norm_num_groups = 32;
  double norm_eps = 1e-5;
  int64_t cross_attention_dim = 1280;
  std::vector<int64_t> transformer_layers_per_block{1, 1, 1, 1};  ///< per down block
  /// HEAD COUNTS per down block: diffusers' `attention_head_dim` (num_attention_heads =
  /// num_attention_heads or attention_head_dim, a naming quirk kept for compatibility). The up
  /// blocks use the reversed list, the mid block the last entry; head_dim = channels / heads.
  std::vector<int64_t> attention_head_dim{8, 8, 8, 8};
  bool use_linear_projection = false;
  bool upcast_attention = false;

  /// Parses `path` (a component's config.json). \throw ModelLoadError naming the file and field.
  static UNet2DConditionConfig from_json_file(const std::filesystem::path& path);
  /// Same from JSON text; `origin` names it in errors.
  static UNet2DConditionConfig from_json_string(const std::string& text, const std::string& origin);
  /// The public SD 2.1-base architecture (stabilityai/stable-diffusion-2-1-base unet/config.json).
  static UNet2DConditionConfig sd21_base();
};

/// A handle on a UNet2DConditionModel (cheap to copy; copies share the weights).
class UNet2DConditionModel {
 public:
  /// Loads `<unet_dir>/config.json` and `diffusion_pytorch_model.safetensors` strictly (float32, CPU).
  /// \throw ModelLoadError naming the file and field/key.
  static UNet2DConditionModel from_pretrained(const std::filesystem::path& unet_dir);
  /// Builds the model from `config` and loads it strictly from `weights` (diffusers key names;
  /// stored dtypes are converted to float32). \throw ModelLoadError listing every bad key.
  static UNet2DConditionModel from_weights(const UNet2DConditionConfig& config, const TensorSource& weights);
  /// Random weights (modeling_utils' scheme: N(0, 1/fan_in) weights, O(1) activations), float32, CPU.
  static UNet2DConditionModel from_config(const UNet2DConditionConfig& config, uint64_t seed = 0);

  /// sample [B, in, H, W]; timesteps: a 0-d tensor (broadcast) or [B] per-sample, int or float;
  /// encoder_hidden_states [B, S, cross_attention_dim] → [B, out, H, W].
  /// `intermediates`, when given, receives time_proj, time_embedding, conv_in, down_blocks.i,
  /// mid_block, up_blocks.i and conv_norm_out.
  at::Tensor forward(const at::Tensor& sample, const at::Tensor& timesteps, const at::Tensor& encoder_hidden_states,
                     TensorMap* intermediates = nullptr) const;
  /// A Python-int timestep, broadcast to the batch.
  at::Tensor forward(const at::Tensor& sample, int64_t timestep, const at::Tensor& encoder_hidden_states) const;

  /// Moves weights (module.to(device, dtype)): float32 on the CPU; float16/bfloat16 on CUDA.
  void to(c10::Device device, c10::ScalarType dtype);
  c10::Device device() const;
  c10::ScalarType dtype() const;
  /// Attention kernel of every attention layer; nullopt: the process default.
  void set_attention_backend(std::optional<AttentionBackend> backend);
  /// Stores the 4-D (conv) weights channels-last, so convolutions and their outputs run in NHWC
  /// (oneDNN's native layout on the CPU; no reliable gain measured on this machine, see
  /// bench/results-diffusion-unet.md).
  /// Results equal the NCHW ones to rounding.
  void set_channels_last(bool channels_last);
  /// requires_grad of every parameter (false for a frozen prior).
  void set_requires_grad(bool requires_grad);
  int64_t num_parameters() const;
  const UNet2DConditionConfig& config() const;
  /// The torch::nn module tree (parameter names = checkpoint keys).
  torch::nn::Module& module() const;

  struct Impl;

 private:
  explicit UNet2DConditionModel(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace dragd3d
