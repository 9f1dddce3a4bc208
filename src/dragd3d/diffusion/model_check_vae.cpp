// model-check for vae_* cases: encoder (pre-quant output, moments, the posterior's mean, logvar,
// std and sample with the stored eps), both VJPs through the encoder, decode of z and of
// z / scaling_factor, and the encoder/decoder block intermediates.
#include <torch/torch.h>

#include <nlohmann/json.hpp>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

std::vector<CheckResult> check_vae_case(const ModelSource& model, const SafeTensorsFile& c) {
  auto vae = model.vae();
  vae.set_requires_grad(false);  // only d/dx is checked
  std::vector<CheckResult> results;
  auto compare = [&](const std::string& key, const at::Tensor& actual) {
    if (c.contains(key)) results.push_back({key, relative_error(actual.detach(), c.tensor(key))});
  };
  // The scaling factor comes from the case, falling back to the model's config.
  double scaling = vae.scaling_factor();
  const auto& md = c.metadata();
  if (auto it = md.find("case_info"); it != md.end()) {
    const auto info = nlohmann::json::parse(it->second, nullptr, /*allow_exceptions=*/false);
    if (info.is_object() && info.contains("scaling_factor") && info["scaling_factor"].is_number())
      scaling = info["scaling_factor"].get<double>();
  }

  // 1. encode with gradient w.r.t. x
  const auto x = c.tensor("x").requires_grad_(true);             // [B, 3, H, W]
  TensorMap enc;
  const auto dist = vae.encode(x, &enc);
  for (const auto& [name, t] : enc) compare("enc.intermediate." + name, t);
  compare("latent_mean", dist.mean);
  compare("latent_logvar", dist.logvar);
  compare("latent_std", dist.std);
  at::Tensor sample;
  if (c.contains("eps")) {
    sample = dist.sample(c.tensor("eps"));
    compare("latent_sample", sample);
  }
  // 2. VJPs with the cotangent g: d/dx Σ(mean·g) and d/dx Σ(scaling·(mean + std·eps)·g)
  if (c.contains("cotangent_g")) {
    const auto g = c.tensor("cotangent_g");
    if (c.contains("vjp_mean")) {
      auto grads = torch::autograd::grad({(dist.mean * g).sum()}, {x}, {}, /*retain_graph=*/true);
      compare("vjp_mean", grads[0]);
    }
    if (c.contains("vjp_scaled_sample") && sample.defined()) {
      auto grads = torch::autograd::grad({(scaling * sample * g).sum()}, {x}, {}, /*retain_graph=*/false);
      compare("vjp_scaled_sample", grads[0]);
    }
  }

  // 3. decode
  if (c.contains("z")) {
    torch::NoGradGuard no_grad;
    const auto z = c.tensor("z");                                // [B, 4, h, w]
    TensorMap dec;
    compare("decoded", vae.decode(z, &dec));
    for (const auto& [name, t] : dec) compare("dec.intermediate." + name, t);
    compare("decoded_from_z_over_scaling", vae.decode(z / scaling));
  }
  DRAGD3D_CHECK(!results.empty(), "{}: no VAE outputs found in the case file", c.path().string());
  return results;
}

}  // namespace dragd3d
