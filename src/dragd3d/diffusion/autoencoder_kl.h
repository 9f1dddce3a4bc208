// Ref: diffusers v0.24 src/diffusers/models/autoencoder_kl.py (AutoencoderKL) and
//      src/diffusers/models/vae.py (Encoder, Decoder, DiagonalGaussianDistribution)
// The Stable Diffusion VAE: config.json with the upstream defaults, loading from a diffusers `vae/`
// folder (including the deprecated attention names query/key/value/proj_attn), random-weight
// construction, the encoder with its diagonal-Gaussian posterior (differentiable w.r.t. the
// image, as the prior needs) and the decoder. A light header: the module tree is in the .cpp.
#pragma once

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/diffusion/unet_2d_condition.h"  // TensorMap

namespace dragd3d {

class TensorSource;

/// AutoencoderKL config.json fields (diffusers v0.24 defaults).
struct AutoencoderKLConfig {
  int64_t in_channels = 3;
  int64_t out_channels = 3;
  std::vector<std::string> down_block_types{"DownEncoderBlock2D"};
  std::vector<std::string> up_block_types{"UpDecoderBlock2D"};
  std::vector<int64_t> block_out_channels{64};
  int64_t layers_per_block = 1;
  int64_t latent_channels = 4;
  int64_t norm_num_groups = 32;
  int64_t sample_size = 32;
  double scaling_factor = 0.18215;
  bool force_upcast = true;

  /// How much smaller the latents are than the image, per side: 2^(len(block_out_channels) − 1)
  /// (diffusers' vae_scale_factor; 8 for the SD VAEs, 4 for a three-level VAE). Image sizes must
  /// be multiples of it.
  int64_t scale_factor() const { return int64_t{1} << (static_cast<int64_t>(block_out_channels.size()) - 1); }

  /// \throw ModelLoadError naming the file and field (e.g. an unknown block type).
  static AutoencoderKLConfig from_json_file(const std::filesystem::path& path);
  static AutoencoderKLConfig from_json_string(const std::string& text, const std::string& origin);
  /// The public SD 1.x/2.x VAE architecture (block_out [128, 256, 512, 512], 2 layers, 32 groups).
  static AutoencoderKLConfig sd_vae();
};

/// The encoder's posterior (vae.py DiagonalGaussianDistribution): moments [B, 2·latent, h, w] split
/// into mean and logvar, logvar clamped to [−30, 20], std = exp(0.5·logvar), var = exp(logvar).
struct DiagonalGaussianDistribution {
  explicit DiagonalGaussianDistribution(const at::Tensor& moments);
  at::Tensor mean, logvar, std, var;
  /// mean + std·eps for a given eps of mean's shape.
  at::Tensor sample(const at::Tensor& eps) const;
  /// mean + std·ε, ε ~ N(0, 1) drawn from `generator` (on mean's device).
  at::Tensor sample(std::optional<at::Generator> generator) const;
  at::Tensor mode() const { return mean; }
};

/// A handle on an AutoencoderKL (copies share the weights).
class AutoencoderKL {
 public:
  /// Loads `<vae_dir>/config.json` and `diffusion_pytorch_model.safetensors` strictly (float32, CPU),
  /// mapping the deprecated attention names query/key/value/proj_attn to to_q/to_k/to_v/to_out.0.
  static AutoencoderKL from_pretrained(const std::filesystem::path& vae_dir);
  /// Builds the model from `config` and loads it strictly from `weights` (current diffusers names,
  /// Linear attention weights). \throw ModelLoadError listing every bad key.
  static AutoencoderKL from_weights(const AutoencoderKLConfig& config, const TensorSource& weights);
  /// Random weights (N(0, 1/fan_in) scheme), float32, CPU.
  static AutoencoderKL from_config(const AutoencoderKLConfig& config, uint64_t seed = 0);

  /// x [B, in, H, W] in [−1, 1] → the posterior over [B, latent, H/f, W/f] (f = 2^(blocks−1)).
  /// Differentiable w.r.t. x. `intermediates`: encoder.conv_in, encoder.down_blocks.i,
  /// encoder.mid_block, encoder_out (before quant_conv), moments.
  DiagonalGaussianDistribution encode(const at::Tensor& x, TensorMap* intermediates = nullptr) const;
  /// Only the encoder (before quant_conv): [B, 2·latent, h, w].
  at::Tensor encoder_forward(const at::Tensor& x) const;
  /// z [B, latent, h, w] (unscaled: callers divide by scaling_factor) → [B, out, H, W].
  /// `intermediates`: post_quant_conv, decoder.conv_in, decoder.mid_block, decoder.up_blocks.i.
  at::Tensor decode(const at::Tensor& z, TensorMap* intermediates = nullptr) const;

  void to(c10::Device device, c10::ScalarType dtype);
  c10::Device device() const;
  c10::ScalarType dtype() const;
  void set_attention_backend(std::optional<AttentionBackend> backend);
  /// Stores the 4-D (conv) weights channels-last, so convolutions and their outputs run in NHWC
  /// (oneDNN's native layout on the CPU; no reliable gain measured on this machine, see
  /// bench/results-diffusion-unet.md).
  /// Results equal the NCHW ones to rounding.
  void set_channels_last(bool channels_last);
  void set_requires_grad(bool requires_grad);
  int64_t num_parameters() const;
  const AutoencoderKLConfig& config() const;
  double scaling_factor() const { return config().scaling_factor; }
  torch::nn::Module& module() const;

  struct Impl;

 private:
  explicit AutoencoderKL(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace dragd3d
