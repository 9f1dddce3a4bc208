// Ref: diffusers v0.24 src/diffusers/models/resnet.py (ResnetBlock2D, Downsample2D, Upsample2D)
// Internal to the diffusion module: included only by its .cpp files.
#pragma once

#include <optional>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/conv.h>
#include <torch/nn/modules/linear.h>
#include <torch/nn/modules/normalization.h>

namespace dragd3d::diffusers {

/// ResnetBlock2D with time_embedding_norm "default", SiLU, no up/down sampling inside:
/// h = conv1(SiLU(norm1(x))) [+ time_emb_proj(SiLU(temb))[:, :, None, None]];
/// h = conv2(SiLU(norm2(h))); out = (shortcut(x) + h) / output_scale_factor.
/// conv_shortcut (1×1) exists iff in_channels != out_channels.
class ResnetBlock2DImpl : public torch::nn::Module {
 public:
  /// temb_channels 0: no time embedding (the VAE).
  ResnetBlock2DImpl(int64_t in_channels, int64_t out_channels, int64_t temb_channels, int64_t groups,
                    double eps, double output_scale_factor = 1.0);
  /// x [B, Cin, H, W], temb [B, T] or undefined → [B, Cout, H, W]
  at::Tensor forward(const at::Tensor& x, const at::Tensor& temb = {});

  torch::nn::GroupNorm norm1{nullptr}, norm2{nullptr};
  torch::nn::Conv2d conv1{nullptr}, conv2{nullptr}, conv_shortcut{nullptr};
  torch::nn::Linear time_emb_proj{nullptr};

 private:
  double output_scale_factor_;
};
TORCH_MODULE(ResnetBlock2D);

/// Downsample2D with a 3×3 stride-2 conv. padding 1: the UNet's. padding 0: the VAE encoder's,
/// which first pads (0, 1, 0, 1) (right and bottom only).
class Downsample2DImpl : public torch::nn::Module {
 public:
  Downsample2DImpl(int64_t channels, int64_t padding);
  at::Tensor forward(const at::Tensor& x);  // [B, C, H, W] → [B, C, H/2, W/2]

  torch::nn::Conv2d conv{nullptr};

 private:
  int64_t padding_;
};
TORCH_MODULE(Downsample2D);

/// Upsample2D: nearest ×2 (or to `output_size`), then a 3×3 conv.
class Upsample2DImpl : public torch::nn::Module {
 public:
  explicit Upsample2DImpl(int64_t channels);
  /// x [B, C, H, W] → [B, C, 2H, 2W] (or output_size)
  at::Tensor forward(const at::Tensor& x, std::optional<std::vector<int64_t>> output_size = std::nullopt);

  torch::nn::Conv2d conv{nullptr};
};
TORCH_MODULE(Upsample2D);

}  // namespace dragd3d::diffusers
