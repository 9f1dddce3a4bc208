// model-check for sds_step_* cases: one score-distillation step of guidance.h on the stored
// latents, noise, timesteps and interleaved text embeddings, with both weight sets, DDS and SDS,
// both grad scales. The Perp-Neg aggregation is checked twice: on the stored UNet outputs (every
// row, so delta is complete) and through score_distillation's own UNet batch, which leaves out the
// skipped negatives. The conditioning layout is checked by rebuilding text_embeddings from the
// case's prompts with perp_neg_batch.
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include <algorithm>
#include <cmath>
#include <regex>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/clip_tokenizer.h"
#include "dragd3d/diffusion/guidance.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

namespace {

// The case's mixing: emb[0] = [2/3·front + 1/3·side, front, side] is a front-half camera with
// r = 2/3 (|a| = 30°); emb[1] = [0.25·side + 0.75·back, side, front] a back-half camera with
// r = 0.25 (|a| = 90 + 0.75·90 = 157.5°).
constexpr double kCaseAzimuths[2] = {30.0, 157.5};

}  // namespace

std::vector<CheckResult> check_sds_step_case(const ModelSource& model, const SafeTensorsFile& c) {
  const auto info = nlohmann::json::parse(c.metadata().at("case_info"));
  const auto unet = model.unet();
  const NoiseSchedule schedule(model.scheduler_config());
  torch::NoGradGuard no_grad;
  const int64_t B = info.at("B").get<int64_t>(), K = info.at("K").get<int64_t>();
  const double guidance_scale = info.at("guidance_scale").get<double>();
  DRAGD3D_CHECK(K == kPerpNegSlots, "{}: K = {}, expected {}", c.path().string(), K, kPerpNegSlots);
  std::vector<CheckResult> results;
  // `terms`: the largest term the output is a sum of, on the golden values (compare_output).
  auto add = [&](const std::string& key, const at::Tensor& actual, double terms = 0) {
    results.push_back(compare_output(key, actual, c.tensor(key), 1e-5, terms));
  };

  // The schedule, the noised latents and the full UNet batch as the reference ran it.
  add("alphas_cumprod", schedule.alphas_cumprod());
  const auto t = c.tensor("t"), noise = c.tensor("noise"), emb = c.tensor("text_embeddings");
  for (const std::string side : {"pred", "ref"}) {
    const auto z = c.tensor("latents_" + side);
    const auto zt = schedule.add_noise(z, noise, t);
    add(side + ".latents_noisy", zt, std::max(max_abs(z), max_abs(noise)));  // √ā·z + √(1−ā)·ε, ā ≤ 1
    add(side + ".unet_out", unet.forward(zt.repeat({1 + K, 1, 1, 1}), t.repeat({1 + K}), emb));
  }

  // The conditioning layout from the case's prompts (B = 2 cameras at the azimuths above).
  if (B == 2 && info.contains("prompts")) {
    const CLIPTokenizer tokenizer = model.tokenizer();
    const auto encoder = model.text_encoder();
    const auto& p = info.at("prompts");
    std::string subject = p.at("front").get<std::string>();
    subject = subject.substr(0, subject.rfind(", front view"));
    const ViewPromptEmbeddings e = encode_view_prompts(tokenizer, encoder, subject, p.at("uncond").get<std::string>());
    add("text_embeddings", perp_neg_batch(e, {perp_neg_weights(kCaseAzimuths[0]), perp_neg_weights(kCaseAzimuths[1])})
                               .text_embeddings);
  }

  const double w_t_max = max_abs(1 - schedule.alpha_cumprod_at(t, c.tensor("latents_pred")));
  for (const std::string set : {"wA", "wB"}) {
    const auto weights = c.tensor(set + ".weights");
    // The magnitudes of each side's sums, from the golden UNet outputs (docs/diffusion.md): δ =
    // ε_k − ε_u has terms of |ε|; the aggregation δ_0 + Σ w_k·perp(δ_k, δ_0) terms of Σ|w|·|ε|;
    // the guided ε̂ = ε_u + s·aggregation terms of s·Σ|w|·|ε| (guidance_sum_terms).
    double guided_terms = 0;
    for (const std::string side : {"pred", "ref"}) {
      const auto out = c.tensor(side + ".unet_out");
      const double eps_terms = std::max(max_abs(out), guidance_sum_terms(out, weights, guidance_scale));
      guided_terms = std::max(guided_terms, eps_terms);
      add(set + "." + side + ".delta", out.slice(0, B) - out.slice(0, 0, B).repeat({K, 1, 1, 1}), max_abs(out));
      at::Tensor aggregated;
      add(set + "." + side + ".noise_pred", guided_noise_prediction(out, weights, guidance_scale, 1e-4, &aggregated),
          eps_terms);
      add(set + "." + side + ".aggregated", aggregated, guidance_sum_terms(out, weights, 1.0));
    }
    // The whole step, with its own (skipping) UNet batch: every "<set>.grad_<mode>.gs<scale>" key.
    static const std::regex grad_re(R"((dds|sds)\.gs(.+))");
    for (const auto& key : c.keys()) {
      std::smatch m;
      const std::string rest = key.rfind(set + ".grad_", 0) == 0 ? key.substr(set.size() + 6) : "";
      if (!std::regex_match(rest, m, grad_re)) continue;
      GuidanceOptions o;
      o.mode = parse_score_distillation(m[1]);
      o.guidance_scale = guidance_scale;
      o.grad_scale = std::stod(m[2]);
      GuidanceInputs in{c.tensor("latents_pred"), c.tensor("latents_ref"), noise, t, emb, weights};
      const GuidanceResult r = score_distillation(unet, schedule, in, o);
      const bool dds = o.mode == ScoreDistillation::DDS;
      // g = grad_scale·w(t)·(ε̂ − target): terms of grad_scale·w(t)·max(|ε̂|'s terms, |ε|).
      add(key, r.grad, std::abs(o.grad_scale) * w_t_max * std::max(guided_terms, max_abs(noise)));
      if (dds && o.grad_scale == 1.0) {
        for (const std::string side : {"pred", "ref"})
          results.push_back(compare_output(set + "." + side + ".aggregated (own batch)",
                                           side == "pred" ? r.aggregated : r.aggregated_ref,
                                           c.tensor(set + "." + side + ".aggregated"), 1e-5,
                                           guidance_sum_terms(c.tensor(side + ".unet_out"), weights, 1.0)));
        add("w_t", r.w_t);
      }
    }
  }
  return results;
}

}  // namespace dragd3d
