// Score distillation with a Stable Diffusion UNet (DESIGN §1.4; paper §3.2–3.3): Delta Denoising
// Score (DDS, the default: the difference of the guided predictions for the edited and the
// reference latents) and Score Distillation Sampling (SDS, the ablation: guided prediction minus
// the noise), each with classifier-free guidance over Perp-Neg conditionings (perp_neg.h), the
// timestep weight w(t) = 1 − ā_t and grad_scale. One UNet call per step holds every sample
// (views × {edited, reference} × (1 + K) conditionings) except the negatives whose weight is
// skipped. The gradient g goes back to the latents through inject_gradient().
#pragma once

#include <ATen/core/Generator.h>
#include <ATen/core/Tensor.h>

#include <cstdint>
#include <string>

#include "dragd3d/diffusion/perp_neg.h"

namespace dragd3d {

class NoiseSchedule;
class UNet2DConditionModel;

enum class ScoreDistillation { DDS, SDS };

/// "dds" / "sds". \throw InvalidInput naming `field` otherwise.
ScoreDistillation parse_score_distillation(const std::string& name, const std::string& field = "prior");

struct GuidanceOptions {
  ScoreDistillation mode = ScoreDistillation::DDS;
  double guidance_scale = 100;  ///< classifier-free guidance scale s
  double grad_scale = 2e-5;
  double t_min = 0.02, t_max = 0.98;  ///< t ~ U{⌊T·t_min⌋ … ⌊T·t_max⌋}
  double skip_weight = 1e-4;          ///< Perp-Neg negatives with |w| ≤ this are not run
};

/// One step's inputs for B views; every latent tensor [B, C, h, w] (any float dtype, used detached).
struct GuidanceInputs {
  at::Tensor latents;      ///< z of the edited renders
  at::Tensor latents_ref;  ///< z of the reference renders (DDS only)
  at::Tensor noise;        ///< ε, shared by the edited and reference latents
  at::Tensor timesteps;    ///< [B] int64
  at::Tensor text_embeddings;  ///< [(1 + K)·B, S, D], layout of perp_neg_batch()
  at::Tensor weights;          ///< [K·B], layout of perp_neg_batch()
};

struct GuidanceResult {
  at::Tensor grad;            ///< g [B, C, h, w] float32, NaNs replaced by 0
  at::Tensor noise_pred;      ///< guided ε̂ for the edited latents [B, C, h, w] float32
  at::Tensor noise_pred_ref;  ///< the same for the reference latents (DDS; undefined for SDS)
  at::Tensor aggregated, aggregated_ref;  ///< δ_0 + Σ w_k·perp(δ_k, δ_0) per side
  at::Tensor w_t;             ///< [B] 1 − ā_t
  int64_t unet_batch = 0;     ///< samples in the one UNet call
};

/// ε̂ = ε̂_uncond + s·perp_neg_aggregate(ε̂_k − ε̂_uncond): `unet_out` [(1 + K)·B, C, h, w] in
/// the layout of perp_neg_batch (rows of skipped negatives are not read). `aggregated`, when
/// given, receives the aggregation [B, C, h, w].
at::Tensor guided_noise_prediction(const at::Tensor& unet_out, const at::Tensor& weights, double guidance_scale,
                                   double skip_weight = 1e-4, at::Tensor* aggregated = nullptr);

/// One DDS or SDS step: noises the latents at t (z_t = √ā_t·z + √(1−ā_t)·ε), runs the UNet once
/// without autograd in its dtype on its device (v-prediction outputs converted to ε), guides and
/// returns g = grad_scale·w(t)·(ε̂(z_edit) − ε̂(z_ref)) for DDS or grad_scale·w(t)·(ε̂(z_edit) − ε)
/// for SDS. \throw InvalidInput on inconsistent shapes.
GuidanceResult score_distillation(const UNet2DConditionModel& unet, const NoiseSchedule& schedule,
                                  const GuidanceInputs& inputs, const GuidanceOptions& options);

/// The sample indices of score_distillation's UNet batch for one side: uncond rows 0..B−1, then
/// the rows B + k·B + b with k = 0 or |weights[k·B + b]| > skip_weight, ascending.
at::Tensor unet_batch_rows(const at::Tensor& weights, int64_t views, double skip_weight = 1e-4);

/// B timesteps ~ U{⌊T·t_min⌋ … ⌊T·t_max⌋} from `generator` (int64, CPU). \throw InvalidInput on a bad range.
at::Tensor sample_timesteps(int64_t count, int64_t num_train_timesteps, const GuidanceOptions& options,
                            at::Generator generator);

/// A loss of z whose gradient w.r.t. z is exactly g (the gradient injection: nothing differentiates
/// the UNet); its value is ½‖g‖², for logging. g is moved to z's device and dtype.
at::Tensor inject_gradient(const at::Tensor& z, const at::Tensor& g);

}  // namespace dragd3d
