// Ref: diffusers v0.24 src/diffusers/models/embeddings.py
// The sinusoidal timestep projection (get_timestep_embedding / Timesteps) and the MLP that follows
// it (TimestepEmbedding). Internal to the diffusion module: included only by its .cpp files.
#pragma once

#include <torch/nn/module.h>
#include <torch/nn/modules/linear.h>

namespace dragd3d::diffusers {

/// get_timestep_embedding: timesteps [B] (any numeric dtype) → [B, dim] float32.
/// freq_i = exp(−ln(max_period)·i / (half − freq_shift)), arg = t.float()·freq, out = [sin, cos]
/// (or [cos, sin] when flip_sin_to_cos), zero-padded by one column when dim is odd.
at::Tensor get_timestep_embedding(const at::Tensor& timesteps, int64_t dim, bool flip_sin_to_cos,
                                  double downscale_freq_shift, double scale = 1.0,
                                  double max_period = 10000.0);

/// Timesteps: parameter-free projection module ("time_proj").
class TimestepsImpl : public torch::nn::Module {
 public:
  TimestepsImpl(int64_t num_channels, bool flip_sin_to_cos, double downscale_freq_shift);
  at::Tensor forward(const at::Tensor& timesteps);  // [B] → [B, num_channels] float32

 private:
  int64_t num_channels_;
  bool flip_sin_to_cos_;
  double downscale_freq_shift_;
};
TORCH_MODULE(Timesteps);

/// TimestepEmbedding: linear_1 (in → time_embed_dim), SiLU, linear_2 (time_embed_dim → time_embed_dim).
class TimestepEmbeddingImpl : public torch::nn::Module {
 public:
  TimestepEmbeddingImpl(int64_t in_channels, int64_t time_embed_dim);
  at::Tensor forward(const at::Tensor& sample);  // [B, in] → [B, time_embed_dim]

  torch::nn::Linear linear_1{nullptr}, linear_2{nullptr};
};
TORCH_MODULE(TimestepEmbedding);

}  // namespace dragd3d::diffusers
