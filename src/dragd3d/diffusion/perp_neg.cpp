#include "dragd3d/diffusion/perp_neg.h"

#include <torch/torch.h>

#include <cmath>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/clip_tokenizer.h"

namespace dragd3d {

ViewPromptEmbeddings encode_view_prompts(const CLIPTokenizer& tokenizer, const CLIPTextModel& text_encoder,
                                         const std::string& prompt, const std::string& negative_prompt) {
  torch::NoGradGuard no_grad;
  const at::Tensor ids = tokenizer.encode_batch({negative_prompt, prompt, prompt + ", front view",
                                                 prompt + ", side view", prompt + ", back view"},
                                                tokenizer.model_max_length());
  const at::Tensor h = text_encoder.forward(ids.to(text_encoder.device())).last_hidden_state;  // [5, S, D]
  return {h[0], h[1], h[2], h[3], h[4]};
}

PerpNegWeights perp_neg_weights(double azimuth_deg, const PerpNegOptions& o) {
  DRAGD3D_CHECK(std::isfinite(azimuth_deg), "perp_neg_weights: the azimuth {} is not finite", azimuth_deg);
  PerpNegWeights w;
  double a = std::fmod(azimuth_deg + 180.0, 360.0);
  if (a < 0) a += 360.0;
  a -= 180.0;  // [−180, 180)
  w.azimuth_deg = a;
  const double abs_a = std::abs(a);
  const double wn = o.negative_weight;
  if (abs_a < 90) {  // front half: slots (positive, front, side)
    const double r = 1 - abs_a / 90;
    w.r = r;
    w.mix = {r, 1 - r, 0};
    w.negative_view = {0, 1};
    w.weights = {1, r > 0.8 ? 0.0 : std::exp(-o.front_decay * r) * wn,
                 r < 0.2 ? 0.0 : std::exp(-o.side_decay * (1 - r)) * wn};
  } else {  // back half: slots (positive, side, front)
    const double r = 1 - (abs_a - 90) / 90;
    w.r = r;
    w.mix = {0, r, 1 - r};
    w.negative_view = {1, 0};
    w.weights = {1, r > 0.8 ? 0.0 : std::exp(-o.side_decay * r) * wn / 2, wn};
  }
  return w;
}

PerpNegBatch perp_neg_batch(const ViewPromptEmbeddings& e, const std::vector<PerpNegWeights>& cameras) {
  DRAGD3D_CHECK(!cameras.empty(), "perp_neg_batch: no cameras");
  DRAGD3D_CHECK(e.uncond.defined() && e.front.defined() && e.side.defined() && e.back.defined(),
                "perp_neg_batch: the view prompt embeddings are not computed");
  const int64_t B = static_cast<int64_t>(cameras.size());
  const at::Tensor views[3] = {e.front, e.side, e.back};
  std::vector<at::Tensor> rows(static_cast<size_t>((1 + kPerpNegSlots) * B));
  std::vector<float> weights(static_cast<size_t>(kPerpNegSlots * B));
  for (int64_t b = 0; b < B; ++b) {
    const PerpNegWeights& c = cameras[b];
    rows[b] = e.uncond;
    rows[B + b] = c.mix[0] * views[0] + c.mix[1] * views[1] + c.mix[2] * views[2];
    for (int k = 1; k < kPerpNegSlots; ++k) rows[B + k * B + b] = views[c.negative_view[k - 1]];
    for (int k = 0; k < kPerpNegSlots; ++k) weights[k * B + b] = static_cast<float>(c.weights[k]);
  }
  return {torch::stack(rows), torch::tensor(weights, torch::kFloat32)};
}

at::Tensor perpendicular_component(const at::Tensor& x, const at::Tensor& y) {
  DRAGD3D_CHECK(x.sizes() == y.sizes() && x.dim() >= 1, "perpendicular_component: x and y must have the same shape");
  const int64_t B = x.size(0);
  const at::Tensor xf = x.reshape({B, -1}), yf = y.reshape({B, -1});
  const at::Tensor dot = (xf * yf).sum(1, true);
  const at::Tensor norm2 = yf.square().sum(1, true).clamp_min(1e-6);
  return (xf - (dot / norm2) * yf).reshape(x.sizes());
}

at::Tensor perp_neg_aggregate(const at::Tensor& delta, const at::Tensor& weights, int64_t slots, double skip_weight) {
  DRAGD3D_CHECK(weights.dim() == 1 && delta.dim() >= 1 && delta.size(0) == weights.size(0),
                "perp_neg_aggregate: delta must be [K·B, ...] and weights [K·B], got {} and {} rows", delta.size(0),
                weights.size(0));
  DRAGD3D_CHECK(slots >= 1 && weights.size(0) % slots == 0,
                "perp_neg_aggregate: {} rows are not a multiple of {} slots", weights.size(0), slots);
  const auto w = weights.to(torch::kCPU, torch::kFloat64).contiguous();
  const double* wp = w.data_ptr<double>();
  const int64_t K = slots, B = weights.size(0) / K;
  const at::Tensor main = delta.slice(0, 0, B);
  at::Tensor out = main.clone();
  for (int64_t k = 1; k < K; ++k)
    for (int64_t b = 0; b < B; ++b) {
      const double wk = wp[k * B + b];
      if (std::abs(wk) <= skip_weight) continue;
      const at::Tensor x = delta.slice(0, k * B + b, k * B + b + 1), y = main.slice(0, b, b + 1);
      out.slice(0, b, b + 1).add_(perpendicular_component(x, y), wk);
    }
  return out;
}

}  // namespace dragd3d
