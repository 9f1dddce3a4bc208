// Ref: diffusers v0.24 src/diffusers/schedulers/scheduling_ddim.py (set_timesteps, step)
#include "dragd3d/diffusion/ddim.h"

#include <cmath>
#include <torch/torch.h>

#include "dragd3d/core/check.h"

namespace dragd3d {

DDIMScheduler::DDIMScheduler(const SchedulerConfig& config) : schedule_(config) {}

DDIMScheduler DDIMScheduler::from_pretrained(const std::filesystem::path& scheduler_dir) {
  return DDIMScheduler(SchedulerConfig::from_json_file(scheduler_dir / "scheduler_config.json"));
}

void DDIMScheduler::set_timesteps(int64_t n) {
  const int64_t T = config().num_train_timesteps;
  DRAGD3D_CHECK(n >= 1 && n <= T, "DDIMScheduler: num_inference_steps = {} must be in [1, {}]", n, T);
  num_inference_steps_ = n;
  timesteps_.clear();
  const auto& spacing = config().timestep_spacing;
  if (spacing == "leading") {
    const int64_t ratio = T / n;
    for (int64_t i = n - 1; i >= 0; --i) timesteps_.push_back(i * ratio + config().steps_offset);
  } else if (spacing == "trailing") {
    // np.round(np.arange(T, 0, -T/n)) − 1
    const double ratio = static_cast<double>(T) / static_cast<double>(n);
    for (int64_t i = 0; i < n; ++i)
      timesteps_.push_back(static_cast<int64_t>(std::nearbyint(static_cast<double>(T) - static_cast<double>(i) * ratio)) - 1);
  } else {  // linspace: np.linspace(0, T − 1, n).round() reversed
    for (int64_t i = n - 1; i >= 0; --i) {
      const double v = n == 1 ? 0.0 : static_cast<double>(T - 1) * static_cast<double>(i) / static_cast<double>(n - 1);
      timesteps_.push_back(static_cast<int64_t>(std::nearbyint(v)));
    }
  }
}

DDIMScheduler::StepOutput DDIMScheduler::step(const at::Tensor& model_output, int64_t timestep, const at::Tensor& sample,
                                              double eta, const std::optional<at::Tensor>& variance_noise) const {
  DRAGD3D_CHECK(num_inference_steps_ > 0, "DDIMScheduler::step: call set_timesteps first");
  const int64_t T = config().num_train_timesteps;
  DRAGD3D_CHECK(timestep >= 0 && timestep < T, "DDIMScheduler::step: timestep {} is not in [0, {})", timestep, T);
  // 1. previous step value (= t − T/n)
  const int64_t prev_timestep = timestep - T / num_inference_steps_;
  // 2. ā_t, ā_prev as 0-d float32 tensors, so the arithmetic rounds as upstream's
  const auto& ac = schedule_.alphas_cumprod();
  const auto alpha_prod_t = ac[timestep];
  const auto alpha_prod_t_prev = prev_timestep >= 0 ? ac[prev_timestep] : schedule_.final_alpha_cumprod();
  const auto beta_prod_t = 1 - alpha_prod_t;
  auto cast = [&](const at::Tensor& s) { return s.to(sample.device(), sample.scalar_type()); };
  const auto a_t = cast(alpha_prod_t), a_prev = cast(alpha_prod_t_prev), b_t = cast(beta_prod_t);
  // 3. predicted x0 and ε ("predicted x_0" and "direction pointing to x_t" of eq. (12))
  at::Tensor pred_original_sample, pred_epsilon;
  const auto& type = config().prediction_type;
  if (type == "epsilon") {
    pred_original_sample = (sample - b_t.pow(0.5) * model_output) / a_t.pow(0.5);
    pred_epsilon = model_output;
  } else if (type == "sample") {
    pred_original_sample = model_output;
    pred_epsilon = (sample - a_t.pow(0.5) * pred_original_sample) / b_t.pow(0.5);
  } else if (type == "v_prediction") {
    pred_original_sample = a_t.pow(0.5) * sample - b_t.pow(0.5) * model_output;
    pred_epsilon = a_t.pow(0.5) * model_output + b_t.pow(0.5) * sample;
  } else {
    throw InvalidInput(fmt::format("DDIMScheduler: prediction_type '{}' is not supported", type));
  }
  // 4. clip x0
  if (config().clip_sample)
    pred_original_sample = pred_original_sample.clamp(-config().clip_sample_range, config().clip_sample_range);
  // 5. σ_t = η·√((1−ā_prev)/(1−ā_t)·(1 − ā_t/ā_prev)), eq. (16)
  const auto beta_prod_t_prev = 1 - a_prev;
  const auto variance = (beta_prod_t_prev / b_t) * (1 - a_t / a_prev);
  const auto std_dev_t = eta * variance.pow(0.5);
  // 6. direction pointing to x_t, then x_{t−1} of eq. (12)
  const auto pred_sample_direction = (1 - a_prev - std_dev_t.pow(2)).pow(0.5) * pred_epsilon;
  auto prev_sample = a_prev.pow(0.5) * pred_original_sample + pred_sample_direction;
  if (eta > 0) {
    DRAGD3D_CHECK(variance_noise.has_value(), "DDIMScheduler::step: eta = {} > 0 needs variance_noise", eta);
    prev_sample = prev_sample + std_dev_t * *variance_noise;
  }
  return {prev_sample, pred_original_sample};
}

}  // namespace dragd3d
