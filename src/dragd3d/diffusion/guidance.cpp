#include "dragd3d/diffusion/guidance.h"

#include <torch/torch.h>

#include <cmath>
#include <vector>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

ScoreDistillation parse_score_distillation(const std::string& name, const std::string& field) {
  if (name == "dds") return ScoreDistillation::DDS;
  if (name == "sds") return ScoreDistillation::SDS;
  throw InvalidInput(fmt::format("{} = \"{}\": expected \"dds\" or \"sds\"", field, name));
}

at::Tensor guided_noise_prediction(const at::Tensor& unet_out, const at::Tensor& weights, double guidance_scale,
                                   double skip_weight, at::Tensor* aggregated) {
  const int64_t rows = unet_out.size(0), KB = weights.size(0);
  DRAGD3D_CHECK(KB > 0 && rows > KB && (rows - KB) > 0 && KB % (rows - KB) == 0,
                "guided_noise_prediction: unet_out has {} rows, expected (1 + K)·B for {} weights", rows, KB);
  const int64_t B = rows - KB, K = KB / B;
  const at::Tensor uncond = unet_out.slice(0, 0, B);
  const at::Tensor delta = unet_out.slice(0, B) - uncond.repeat({K, 1, 1, 1});  // [K·B, ...]
  const at::Tensor agg = perp_neg_aggregate(delta, weights, K, skip_weight);
  if (aggregated) *aggregated = agg;
  return uncond + guidance_scale * agg;
}

at::Tensor unet_batch_rows(const at::Tensor& weights, int64_t views, double skip_weight) {
  DRAGD3D_CHECK(views > 0 && weights.dim() == 1 && weights.size(0) % views == 0,
                "unet_batch_rows: {} weights are not K·B for B = {} views", weights.size(0), views);
  const auto w = weights.to(torch::kCPU, torch::kFloat64).contiguous();
  const double* wp = w.data_ptr<double>();
  const int64_t K = weights.size(0) / views;
  std::vector<int64_t> rows;
  for (int64_t b = 0; b < views; ++b) rows.push_back(b);
  for (int64_t k = 0; k < K; ++k)
    for (int64_t b = 0; b < views; ++b)
      if (k == 0 || std::abs(wp[k * views + b]) > skip_weight) rows.push_back(views + k * views + b);
  return torch::tensor(rows, torch::kInt64);
}

GuidanceResult score_distillation(const UNet2DConditionModel& unet, const NoiseSchedule& schedule,
                                  const GuidanceInputs& in, const GuidanceOptions& o) {
  torch::NoGradGuard no_grad;
  const bool dds = o.mode == ScoreDistillation::DDS;
  DRAGD3D_CHECK(in.latents.defined() && in.latents.dim() == 4, "score_distillation: latents must be [B, C, h, w]");
  const int64_t B = in.latents.size(0);
  DRAGD3D_CHECK(in.noise.defined() && in.noise.sizes() == in.latents.sizes(),
                "score_distillation: noise must have the latents' shape");
  DRAGD3D_CHECK(!dds || (in.latents_ref.defined() && in.latents_ref.sizes() == in.latents.sizes()),
                "score_distillation: DDS needs reference latents of the latents' shape");
  DRAGD3D_CHECK(in.timesteps.defined() && in.timesteps.dim() == 1 && in.timesteps.size(0) == B,
                "score_distillation: timesteps must be [B] = [{}]", B);
  DRAGD3D_CHECK(in.weights.defined() && in.weights.dim() == 1 && in.weights.size(0) % B == 0 &&
                    in.text_embeddings.defined() && in.text_embeddings.dim() == 3 &&
                    in.text_embeddings.size(0) == B + in.weights.size(0),
                "score_distillation: text_embeddings must be [(1 + K)·B, S, D] and weights [K·B] for B = {}", B);
  const std::string& prediction = schedule.config().prediction_type;
  DRAGD3D_CHECK(prediction == "epsilon" || prediction == "v_prediction",
                "score_distillation: prediction_type \"{}\" is not supported (epsilon or v_prediction)", prediction);

  // 1. noise both sides with the same ε and t (DESIGN §1.4)
  const auto f32 = in.latents.options().dtype(torch::kFloat32);
  const at::Tensor t = in.timesteps.to(torch::kCPU, torch::kInt64);
  const at::Tensor noise = in.noise.detach().to(f32);
  const at::Tensor zt = schedule.add_noise(in.latents.detach().to(f32), noise, t);
  const at::Tensor zt_ref = dds ? schedule.add_noise(in.latents_ref.detach().to(f32), noise, t) : at::Tensor();

  // 2. one UNet batch: per side the uncond rows and the active conditionings, edited then reference
  const at::Tensor rows = unet_batch_rows(in.weights, B, o.skip_weight);
  const at::Tensor view_of = rows.remainder(B);  // row B + k·B + b belongs to view b
  const at::Tensor dev_rows = rows.to(zt.device()), dev_view = view_of.to(zt.device());
  at::Tensor x = zt.index_select(0, dev_view);
  at::Tensor tt = t.index_select(0, view_of);
  at::Tensor emb = in.text_embeddings.index_select(0, rows.to(in.text_embeddings.device()));
  if (dds) {
    x = torch::cat({x, zt_ref.index_select(0, dev_view)});
    tt = torch::cat({tt, tt});
    emb = torch::cat({emb, emb});
  }
  const int64_t n = rows.size(0);
  at::Tensor out = unet.forward(x.to(unet.device(), unet.dtype()), tt.to(unet.device()),
                                emb.to(unet.device(), unet.dtype()))
                       .to(zt.device(), torch::kFloat32);
  if (prediction == "v_prediction") out = schedule.v_to_epsilon(out, x, tt);

  // 3. guidance per side (skipped rows stay zero and are never read)
  auto guide = [&](const at::Tensor& side_out, at::Tensor* aggregated) {
    at::Tensor full = torch::zeros({in.text_embeddings.size(0), zt.size(1), zt.size(2), zt.size(3)}, f32);
    full.index_copy_(0, dev_rows, side_out);
    return guided_noise_prediction(full, in.weights, o.guidance_scale, o.skip_weight, aggregated);
  };
  GuidanceResult r;
  r.unet_batch = out.size(0);
  r.noise_pred = guide(out.slice(0, 0, n), &r.aggregated);
  if (dds) r.noise_pred_ref = guide(out.slice(0, n, 2 * n), &r.aggregated_ref);

  // 4. g = grad_scale·w(t)·(ε̂ − target), w(t) = 1 − ā_t
  const at::Tensor a = schedule.alpha_cumprod_at(t, zt);
  r.w_t = (1 - a).flatten();
  const at::Tensor target = dds ? r.noise_pred_ref : noise;
  r.grad = torch::nan_to_num(o.grad_scale * (1 - a) * (r.noise_pred - target));
  return r;
}

at::Tensor sample_timesteps(int64_t count, int64_t num_train_timesteps, const GuidanceOptions& o,
                            at::Generator generator) {
  DRAGD3D_CHECK(o.t_min >= 0 && o.t_min <= o.t_max && o.t_max <= 1,
                "t_range = [{}, {}]: expected 0 <= t_min <= t_max <= 1", o.t_min, o.t_max);
  const auto lo = static_cast<int64_t>(std::floor(num_train_timesteps * o.t_min));
  const auto hi = std::min<int64_t>(static_cast<int64_t>(std::floor(num_train_timesteps * o.t_max)),
                                    num_train_timesteps - 1);
  return torch::randint(lo, std::max(lo, hi) + 1, {count}, generator, torch::TensorOptions().dtype(torch::kInt64));
}

at::Tensor inject_gradient(const at::Tensor& z, const at::Tensor& g) {
  DRAGD3D_CHECK(z.sizes() == g.sizes(), "inject_gradient: g must have z's shape");
  const at::Tensor gd = g.detach().to(z.device(), z.scalar_type());
  // d/dz (z·g) = g exactly; the constant terms only set the logged value to ½‖g‖².
  return (z * gd).sum() - (z.detach() * gd).sum() + 0.5 * gd.square().sum();
}

}  // namespace dragd3d
