// Ref: diffusers v0.24 src/diffusers/models/embeddings.py
#include "dragd3d/diffusion/embeddings.h"

#include <torch/torch.h>

#include <cmath>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/linear.h"

namespace dragd3d::diffusers {

at::Tensor get_timestep_embedding(const at::Tensor& timesteps, int64_t dim, bool flip_sin_to_cos,
                                  double downscale_freq_shift, double scale, double max_period) {
  DRAGD3D_CHECK(timesteps.dim() == 1, "get_timestep_embedding: timesteps must be 1-D, got {}-D",
                timesteps.dim());
  const int64_t half = dim / 2;
  // 1. frequencies, in float32 as upstream: exp(−ln(max_period)·i / (half − shift))
  auto opts = torch::TensorOptions().dtype(torch::kFloat32).device(timesteps.device());
  auto exponent = torch::arange(0, half, opts) * (-std::log(max_period));
  exponent = exponent / (static_cast<double>(half) - downscale_freq_shift);
  auto freqs = torch::exp(exponent);                                       // [half]
  // 2. arguments t·freq
  auto args = timesteps.unsqueeze(1).to(torch::kFloat32) * freqs.unsqueeze(0);  // [B, half]
  args = scale * args;
  // 3. [sin, cos], flipped to [cos, sin]
  auto emb = flip_sin_to_cos ? torch::cat({torch::cos(args), torch::sin(args)}, -1)
                             : torch::cat({torch::sin(args), torch::cos(args)}, -1);  // [B, 2·half]
  if (dim % 2 == 1) emb = torch::nn::functional::pad(emb, torch::nn::functional::PadFuncOptions({0, 1}));
  return emb;
}

TimestepsImpl::TimestepsImpl(int64_t num_channels, bool flip_sin_to_cos, double downscale_freq_shift)
    : num_channels_(num_channels),
      flip_sin_to_cos_(flip_sin_to_cos),
      downscale_freq_shift_(downscale_freq_shift) {}

at::Tensor TimestepsImpl::forward(const at::Tensor& timesteps) {
  return get_timestep_embedding(timesteps, num_channels_, flip_sin_to_cos_, downscale_freq_shift_);
}

TimestepEmbeddingImpl::TimestepEmbeddingImpl(int64_t in_channels, int64_t time_embed_dim) {
  linear_1 = register_module("linear_1", torch::nn::Linear(in_channels, time_embed_dim));
  linear_2 = register_module("linear_2", torch::nn::Linear(time_embed_dim, time_embed_dim));
}

at::Tensor TimestepEmbeddingImpl::forward(const at::Tensor& sample) {
  return linear(linear_2, torch::silu(linear(linear_1, sample)));
}

}  // namespace dragd3d::diffusers
