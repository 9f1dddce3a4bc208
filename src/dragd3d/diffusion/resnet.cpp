// Ref: diffusers v0.24 src/diffusers/models/resnet.py
#include "dragd3d/diffusion/resnet.h"

#include <torch/torch.h>

#include "dragd3d/diffusion/conv2d.h"
#include "dragd3d/diffusion/interrupt_point.h"
#include "dragd3d/diffusion/linear.h"

namespace dragd3d::diffusers {

namespace F = torch::nn::functional;

ResnetBlock2DImpl::ResnetBlock2DImpl(int64_t in_channels, int64_t out_channels, int64_t temb_channels,
                                     int64_t groups, double eps, double output_scale_factor)
    : output_scale_factor_(output_scale_factor) {
  using torch::nn::Conv2dOptions;
  using torch::nn::GroupNormOptions;
  norm1 = register_module("norm1", torch::nn::GroupNorm(GroupNormOptions(groups, in_channels).eps(eps)));
  conv1 = register_module("conv1", torch::nn::Conv2d(Conv2dOptions(in_channels, out_channels, 3).padding(1)));
  if (temb_channels > 0)
    time_emb_proj = register_module("time_emb_proj", torch::nn::Linear(temb_channels, out_channels));
  norm2 = register_module("norm2", torch::nn::GroupNorm(GroupNormOptions(groups, out_channels).eps(eps)));
  conv2 = register_module("conv2", torch::nn::Conv2d(Conv2dOptions(out_channels, out_channels, 3).padding(1)));
  if (in_channels != out_channels)
    conv_shortcut = register_module("conv_shortcut", torch::nn::Conv2d(Conv2dOptions(in_channels, out_channels, 1)));
}

at::Tensor ResnetBlock2DImpl::forward(const at::Tensor& x, const at::Tensor& temb) {
  // 1. norm1 → SiLU → conv1                                    // [B, Cout, H, W]
  auto h = conv2d(conv1, torch::silu(norm1(x)));
  // 2. time embedding added per channel ("default" time_embedding_norm)
  if (time_emb_proj && temb.defined()) {
    auto t = linear(time_emb_proj, torch::silu(temb));                // [B, Cout]
    h = h + t.unsqueeze(-1).unsqueeze(-1);
  }
  // 3. norm2 → SiLU → (dropout 0) → conv2
  h = conv2d(conv2, torch::silu(norm2(h)));
  // 4. shortcut and residual
  auto shortcut = conv_shortcut ? conv_shortcut(x) : x;
  auto out = shortcut + h;
  if (output_scale_factor_ != 1.0) out = out / output_scale_factor_;
  return interrupt_point(out);  // Ctrl-C between blocks, forward and backward
}

Downsample2DImpl::Downsample2DImpl(int64_t channels, int64_t padding) : padding_(padding) {
  conv = register_module(
      "conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, channels, 3).stride(2).padding(padding)));
}

at::Tensor Downsample2DImpl::forward(const at::Tensor& x) {
  if (padding_ == 0) {
    // The VAE's asymmetric padding: right and bottom only.
    return conv(F::pad(x, F::PadFuncOptions({0, 1, 0, 1}).mode(torch::kConstant).value(0)));
  }
  return conv(x);
}

Upsample2DImpl::Upsample2DImpl(int64_t channels) {
  conv = register_module("conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(channels, channels, 3).padding(1)));
}

at::Tensor Upsample2DImpl::forward(const at::Tensor& x, std::optional<std::vector<int64_t>> output_size) {
  // Upstream casts bfloat16 to float32 around the nearest interpolation (not supported for bf16
  // in older torch); done here too so both builds behave alike.
  auto h = x.scalar_type() == torch::kBFloat16 ? x.to(torch::kFloat32) : x;
  auto opts = F::InterpolateFuncOptions().mode(torch::kNearest);
  if (output_size)
    opts.size(*output_size);
  else
    opts.scale_factor(std::vector<double>{2.0, 2.0});
  h = F::interpolate(h, opts);                                 // [B, C, 2H, 2W]
  if (x.scalar_type() == torch::kBFloat16) h = h.to(torch::kBFloat16);
  return conv2d(conv, h);
}

}  // namespace dragd3d::diffusers
