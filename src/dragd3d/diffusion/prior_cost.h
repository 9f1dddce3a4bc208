// What one iteration of the diffusion prior will cost on the CPU, before it runs: the FLOPs of the
// UNet and the VAE encoder counted from their configs (each convolution, linear layer and attention
// product, as diffusers builds them; within 0.1 % of BENCHMARKS.md's counted figures for SD
// 2.1-base), their attention scores and activations, at the rates measured per network on this
// machine class (prior_cost.cpp: SD 2.1-base and tiny-sd2; scaled by the thread count), and the
// peak memory from the
// weights, the activations the VAE encoder keeps for its backward (per view, or one view with
// --vae-checkpointing) and the UNet's working set. Issue 38 row 2: `edit` prints it in one line
// and refuses to start when the memory does not fit, naming --res and --views.
#pragma once

#include <cstdint>
#include <string>

#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

/// FLOPs (2 per multiply-add) of one UNet forward of one sample at latents `h`×`w` with a
/// `context`-token text state.
double unet_forward_flops(const UNet2DConditionConfig& c, int64_t h, int64_t w, int64_t context = 77);
/// FLOPs of one VAE encoder forward (encoder + quant_conv) of one image `H`×`W`.
double vae_encoder_flops(const AutoencoderKLConfig& c, int64_t H, int64_t W);
/// Bytes (float32) the VAE encoder's forward keeps for the backward to its input, one image.
double vae_encoder_saved_bytes(const AutoencoderKLConfig& c, int64_t H, int64_t W);
/// Peak bytes (float32) of one UNet forward without autograd for `batch` samples: the skip
/// connections held for the up path plus the largest level's working set.
double unet_forward_peak_bytes(const UNet2DConditionConfig& c, int64_t h, int64_t w, int64_t batch);

struct PriorCostInputs {
  int64_t resolution = 512;  ///< render size (pixels per side)
  int64_t views = 4;
  bool dds = true;            ///< DDS runs the UNet on both sides (edited and reference latents)
  int64_t perp_neg_slots = 3; ///< K: the Perp-Neg conditionings per view besides the unconditional one
  bool vae_checkpointing = false;
  int threads = 2;
  double weight_bytes = 0;    ///< the UNet's and the VAE's weights in memory
};

struct PriorCostEstimate {
  double seconds = 0;      ///< per iteration
  double peak_bytes = 0;   ///< the process's peak, about (measured overheads included)
  /// The least it can be: weights, base and the counted activations alone (the refusal's bound,
  /// so a run that might fit is never refused).
  double min_peak_bytes = 0;
  double unet_seconds = 0, vae_seconds = 0;
  double vae_saved_bytes = 0, unet_peak_bytes = 0, weight_bytes = 0;
  int64_t unet_batch_max = 0;
};

/// The cost model above (rates in prior_cost.cpp); the UNet batch is taken halfway between its
/// least (unconditional and positive per view and side) and its most (all K + 1).
PriorCostEstimate estimate_prior_cost(const UNet2DConditionConfig& unet, const AutoencoderKLConfig& vae,
                                      const PriorCostInputs& in);

/// The one line edit prints: "prior on the CPU: about 171 s per iteration (UNet 104 s, VAE encoder
/// 67 s) and 20.8 GB to 30.1 GB peak memory (...) at --res 512 with --views 4 on 2 threads
/// (estimated from the model's size)".
std::string prior_cost_line(const PriorCostEstimate& e, const PriorCostInputs& in);

/// MemAvailable of /proc/meminfo, bounded by the cgroup's memory.max when there is one; 0 when
/// unknown.
double available_memory_bytes();

/// \throw InvalidInput naming --res and --views (and --vae-checkpointing when it would help) when
/// even `e.min_peak_bytes` exceeds `available_bytes` (> 0; 0 = unknown: no check).
void check_prior_memory(const PriorCostEstimate& e, const PriorCostInputs& in, double available_bytes);

}  // namespace dragd3d
