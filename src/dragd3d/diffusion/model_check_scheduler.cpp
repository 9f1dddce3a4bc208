// model-check for scheduler_*.safetensors: schedule tensors, add_noise, v conversions, DDIM
// timesteps and steps under the ε config (the model's) and the v_prediction config (for a folder the
// sibling tiny-sd2-v folder when present, else the model's config with prediction_type v_prediction).
#include <nlohmann/json.hpp>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/ddim.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

std::vector<CheckResult> check_scheduler_case(const ModelSource& model, const SafeTensorsFile& c) {
  torch::NoGradGuard no_grad;
  const auto eps_config = model.scheduler_config();
  SchedulerConfig v_config = eps_config;
  const auto& model_dir = model.path();
  const auto v_dir = model_dir.parent_path() / (model_dir.filename().string() + "-v") / "scheduler";
  if (model.single_file() == nullptr && std::filesystem::exists(v_dir / "scheduler_config.json"))
    v_config = SchedulerConfig::from_json_file(v_dir / "scheduler_config.json");
  else
    v_config.prediction_type = "v_prediction";
  DRAGD3D_CHECK(v_config.prediction_type == "v_prediction", "{}: prediction_type is '{}', expected v_prediction",
                (v_dir / "scheduler_config.json").string(), v_config.prediction_type);

  std::vector<CheckResult> results;
  auto add = [&](const std::string& name, const at::Tensor& actual, double tol = 1e-5) {
    results.push_back({name, relative_error(actual, c.tensor(name)), tol});
  };
  DDIMScheduler eps(eps_config), v(v_config);
  const auto& s = eps.schedule();
  add("betas", s.betas());
  add("alphas", s.alphas());
  add("alphas_cumprod", s.alphas_cumprod());
  add("final_alpha_cumprod", s.final_alpha_cumprod().reshape({1}));
  const auto x0 = c.tensor("add_noise.original"), noise = c.tensor("add_noise.noise");
  const auto t = c.tensor("add_noise.timesteps"), x_t = c.tensor("add_noise.noisy");
  add("add_noise.noisy", s.add_noise(x0, noise, t));
  add("get_velocity.v_target", s.get_velocity(x0, noise, t));
  const auto vout = c.tensor("v_pred.model_output");
  add("v_pred.eps", s.v_to_epsilon(vout, x_t, t));
  add("v_pred.x0", s.v_to_x0(vout, x_t, t));

  eps.set_timesteps(50);
  v.set_timesteps(50);
  add("ddim50.timesteps", torch::tensor(eps.timesteps(), torch::kInt64), 0);
  // The steps: sample = add_noise.noisy[J], model_output = v_pred.model_output[J], at the
  // timesteps case_info lists.
  const auto info = nlohmann::json::parse(c.metadata().at("case_info"));
  const auto steps = info.at("steps");
  for (size_t j = 0; j < steps.size(); ++j) {
    const std::string p = fmt::format("ddim_step{}.", j);
    const auto ts = steps[j].at("timestep").get<int64_t>();
    const auto mo = c.tensor(p + "model_output"), sample = c.tensor(p + "sample");
    const auto e = eps.step(mo, ts, sample);
    add(p + "eps.prev_sample", e.prev_sample);
    add(p + "eps.pred_original_sample", e.pred_original_sample);
    const auto w = v.step(mo, ts, sample);
    add(p + "v.prev_sample", w.prev_sample);
    add(p + "v.pred_original_sample", w.pred_original_sample);
  }
  return results;
}

}  // namespace dragd3d
