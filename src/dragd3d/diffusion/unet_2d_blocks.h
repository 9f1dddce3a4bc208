// Ref: diffusers v0.24 src/diffusers/models/unet_2d_blocks.py
// The down/mid/up blocks of UNet2DConditionModel (CrossAttnDownBlock2D, DownBlock2D,
// UNetMidBlock2DCrossAttn, CrossAttnUpBlock2D, UpBlock2D) and of the VAE (DownEncoderBlock2D,
// UNetMidBlock2D, UpDecoderBlock2D). Internal to the diffusion module.
#pragma once

#include <optional>
#include <utility>
#include <vector>

#include <torch/nn/module.h>
#include <torch/nn/modules/container/modulelist.h>

#include "dragd3d/diffusion/attention.h"
#include "dragd3d/diffusion/resnet.h"

namespace dragd3d::diffusers {

/// Settings shared by every UNet block (from UNet2DConditionConfig).
struct UNetBlockOptions {
  int64_t num_layers = 2;
  int64_t in_channels = 0, out_channels = 0, prev_output_channels = 0, temb_channels = 0;
  int64_t resnet_groups = 32;
  double resnet_eps = 1e-5;
  bool add_sample = true;  ///< add_downsample / add_upsample
  int64_t downsample_padding = 1;
  int64_t num_attention_heads = 8;
  int64_t transformer_layers = 1;
  int64_t cross_attention_dim = 1280;
  bool use_linear_projection = false;
  bool upcast_attention = false;
  double output_scale_factor = 1.0;
};

/// A UNet down block: returns the hidden state and the skip tensors it adds to the down path.
class UNetDownBlock : public torch::nn::Module {
 public:
  virtual std::pair<at::Tensor, std::vector<at::Tensor>> forward(const at::Tensor& x, const at::Tensor& temb,
                                                                 const at::Tensor& context) = 0;
};

/// A UNet up block: consumes skip tensors from the back of `skips` (one per resnet).
class UNetUpBlock : public torch::nn::Module {
 public:
  /// upsample_size: spatial size the upsampler produces (that of the next skip), if it has one.
  virtual at::Tensor forward(const at::Tensor& x, std::vector<at::Tensor>& skips, const at::Tensor& temb,
                             const at::Tensor& context, std::optional<std::vector<int64_t>> upsample_size) = 0;
};

class CrossAttnDownBlock2DImpl : public UNetDownBlock {
 public:
  explicit CrossAttnDownBlock2DImpl(const UNetBlockOptions& o);
  std::pair<at::Tensor, std::vector<at::Tensor>> forward(const at::Tensor& x, const at::Tensor& temb,
                                                         const at::Tensor& context) override;
  torch::nn::ModuleList resnets{nullptr}, attentions{nullptr}, downsamplers{nullptr};
};

class DownBlock2DImpl : public UNetDownBlock {
 public:
  explicit DownBlock2DImpl(const UNetBlockOptions& o);
  std::pair<at::Tensor, std::vector<at::Tensor>> forward(const at::Tensor& x, const at::Tensor& temb,
                                                         const at::Tensor& context) override;
  torch::nn::ModuleList resnets{nullptr}, downsamplers{nullptr};
};

class CrossAttnUpBlock2DImpl : public UNetUpBlock {
 public:
  explicit CrossAttnUpBlock2DImpl(const UNetBlockOptions& o);
  at::Tensor forward(const at::Tensor& x, std::vector<at::Tensor>& skips, const at::Tensor& temb,
                     const at::Tensor& context, std::optional<std::vector<int64_t>> upsample_size) override;
  torch::nn::ModuleList resnets{nullptr}, attentions{nullptr}, upsamplers{nullptr};
};

class UpBlock2DImpl : public UNetUpBlock {
 public:
  explicit UpBlock2DImpl(const UNetBlockOptions& o);
  at::Tensor forward(const at::Tensor& x, std::vector<at::Tensor>& skips, const at::Tensor& temb,
                     const at::Tensor& context, std::optional<std::vector<int64_t>> upsample_size) override;
  torch::nn::ModuleList resnets{nullptr}, upsamplers{nullptr};
};

/// UNetMidBlock2DCrossAttn: resnets.0, then (attentions.i, resnets.i+1) per transformer layer.
class UNetMidBlock2DCrossAttnImpl : public torch::nn::Module {
 public:
  explicit UNetMidBlock2DCrossAttnImpl(const UNetBlockOptions& o);  // uses in_channels, num_layers = 1
  at::Tensor forward(const at::Tensor& x, const at::Tensor& temb, const at::Tensor& context);
  torch::nn::ModuleList resnets{nullptr}, attentions{nullptr};
};
TORCH_MODULE(UNetMidBlock2DCrossAttn);

/// DownEncoderBlock2D (VAE): resnets without time embedding, then the padded Downsample2D.
class DownEncoderBlock2DImpl : public torch::nn::Module {
 public:
  DownEncoderBlock2DImpl(int64_t num_layers, int64_t in_channels, int64_t out_channels, int64_t groups,
                         double eps, bool add_downsample, int64_t downsample_padding);
  at::Tensor forward(const at::Tensor& x);
  torch::nn::ModuleList resnets{nullptr}, downsamplers{nullptr};
};
TORCH_MODULE(DownEncoderBlock2D);

/// UpDecoderBlock2D (VAE): resnets without time embedding, then Upsample2D.
class UpDecoderBlock2DImpl : public torch::nn::Module {
 public:
  UpDecoderBlock2DImpl(int64_t num_layers, int64_t in_channels, int64_t out_channels, int64_t groups,
                       double eps, bool add_upsample);
  at::Tensor forward(const at::Tensor& x);
  torch::nn::ModuleList resnets{nullptr}, upsamplers{nullptr};
};
TORCH_MODULE(UpDecoderBlock2D);

/// UNetMidBlock2D (VAE): resnets.0, attentions.0 (one head over all channels, GroupNorm, residual,
/// biases on all projections, upcast softmax), resnets.1.
class UNetMidBlock2DImpl : public torch::nn::Module {
 public:
  UNetMidBlock2DImpl(int64_t in_channels, int64_t groups, double eps, int64_t attention_head_dim);
  at::Tensor forward(const at::Tensor& x);
  torch::nn::ModuleList resnets{nullptr}, attentions{nullptr};
};
TORCH_MODULE(UNetMidBlock2D);

}  // namespace dragd3d::diffusers
