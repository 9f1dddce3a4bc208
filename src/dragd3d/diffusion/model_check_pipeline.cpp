// model-check for pipeline_*.safetensors: the StableDiffusionPipeline run from the stored
// latents_init (prompt, steps, guidance and size from case_info / the stored tensors).
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/pipeline.h"

namespace dragd3d {

std::vector<CheckResult> check_pipeline_case(const ModelSource& model, const SafeTensorsFile& c) {
  const auto info = nlohmann::json::parse(c.metadata().at("case_info"));
  auto pipe = StableDiffusionPipeline::from_source(model);
  Txt2ImgOptions o;
  o.prompt = info.at("prompt").get<std::string>();
  o.negative_prompt = "";
  o.guidance_scale = 7.5;
  const auto call = info.value("call", std::string());
  // Scalars from the recorded call "(prompt, height=128, width=128, num_inference_steps=3, guidance_scale=7.5, ...)"
  auto scalar = [&](const std::string& key, double fallback) {
    const auto p = call.find(key + "=");
    return p == std::string::npos ? fallback : std::stod(call.substr(p + key.size() + 1));
  };
  const auto image = c.tensor("image");
  o.height = static_cast<int64_t>(scalar("height", static_cast<double>(image.size(2))));
  o.width = static_cast<int64_t>(scalar("width", static_cast<double>(image.size(3))));
  o.num_inference_steps = static_cast<int64_t>(scalar("num_inference_steps", static_cast<double>(c.tensor("timesteps").size(0))));
  o.guidance_scale = scalar("guidance_scale", 7.5);
  o.latents = c.tensor("latents_init");
  const auto r = pipe.txt2img(o);

  std::vector<CheckResult> results;
  auto add = [&](const std::string& name, const at::Tensor& actual, double tol = 1e-5) {
    results.push_back({name, relative_error(actual, c.tensor(name)), tol});
  };
  add("prompt_input_ids", pipe.tokenizer().encode_batch({o.prompt}), 0);
  add("negative_input_ids", pipe.tokenizer().encode_batch({o.negative_prompt}), 0);
  add("prompt_embeds", r.prompt_embeds);
  add("negative_prompt_embeds", r.negative_prompt_embeds);
  add("timesteps", torch::tensor(r.timesteps, torch::kInt64), 0);
  for (size_t i = 0; i < r.latents_after_step.size(); ++i)
    if (c.contains(fmt::format("latents_after_step{}", i)))
      add(fmt::format("latents_after_step{}", i), r.latents_after_step[i]);
  add("image", r.image);
  return results;
}

}  // namespace dragd3d
