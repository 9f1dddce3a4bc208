// Ref: diffusers v0.24 src/diffusers/schedulers/scheduling_ddim.py, scheduling_utils.py
#include "dragd3d/diffusion/noise_schedule.h"

#include <cmath>
#include <fstream>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/modeling_utils.h"

namespace dragd3d {

SchedulerConfig SchedulerConfig::from_json_file(const std::filesystem::path& path) {
  if (!std::filesystem::exists(path))
    throw ModelLoadError(fmt::format("{}: missing scheduler config", path.string()));
  diffusers::ConfigFile f(path);
  SchedulerConfig c;
  c.num_train_timesteps = f.get_int("num_train_timesteps", c.num_train_timesteps);
  c.beta_start = f.get_double("beta_start", c.beta_start);
  c.beta_end = f.get_double("beta_end", c.beta_end);
  c.beta_schedule = f.get_string("beta_schedule", c.beta_schedule);
  c.prediction_type = f.get_string("prediction_type", c.prediction_type);
  c.clip_sample = f.get_bool("clip_sample", c.clip_sample);
  c.clip_sample_range = f.get_double("clip_sample_range", c.clip_sample_range);
  c.set_alpha_to_one = f.get_bool("set_alpha_to_one", c.set_alpha_to_one);
  c.steps_offset = f.get_int("steps_offset", c.steps_offset);
  c.timestep_spacing = f.get_string("timestep_spacing", c.timestep_spacing);
  if (f.has("trained_betas")) {
    std::ifstream is(path);
    const auto j = nlohmann::json::parse(is);
    if (!j["trained_betas"].is_array()) f.fail("trained_betas", "must be a list of numbers or null");
    for (const auto& b : j["trained_betas"]) {
      if (!b.is_number()) f.fail("trained_betas", "must be a list of numbers or null");
      c.trained_betas.push_back(b.get<double>());
    }
    if (static_cast<int64_t>(c.trained_betas.size()) != c.num_train_timesteps)
      f.fail("trained_betas", fmt::format("has {} entries, num_train_timesteps is {}", c.trained_betas.size(),
                                          c.num_train_timesteps));
  }
  f.require("thresholding", {false}, "dynamic thresholding is not implemented");
  f.require("rescale_betas_zero_snr", {false}, "zero-terminal-SNR rescaling is not implemented");
  if (c.num_train_timesteps <= 0) f.fail("num_train_timesteps", "must be positive");
  if (c.beta_schedule != "linear" && c.beta_schedule != "scaled_linear" && c.beta_schedule != "squaredcos_cap_v2")
    f.fail("beta_schedule", fmt::format("'{}' is not supported (linear, scaled_linear, squaredcos_cap_v2)", c.beta_schedule));
  if (c.prediction_type != "epsilon" && c.prediction_type != "v_prediction" && c.prediction_type != "sample")
    f.fail("prediction_type", fmt::format("'{}' is not supported (epsilon, v_prediction, sample)", c.prediction_type));
  if (c.timestep_spacing != "leading" && c.timestep_spacing != "trailing" && c.timestep_spacing != "linspace")
    f.fail("timestep_spacing", fmt::format("'{}' is not supported (leading, trailing, linspace)", c.timestep_spacing));
  return c;
}

SchedulerConfig SchedulerConfig::stable_diffusion() {
  SchedulerConfig c;
  c.beta_start = 0.00085;
  c.beta_end = 0.012;
  c.beta_schedule = "scaled_linear";
  c.clip_sample = false;
  c.set_alpha_to_one = false;
  c.steps_offset = 1;
  return c;
}

NoiseSchedule::NoiseSchedule(const SchedulerConfig& config) : config_(config) {
  const int64_t T = config.num_train_timesteps;
  DRAGD3D_CHECK(T > 0, "NoiseSchedule: num_train_timesteps must be positive, got {}", T);
  const auto f32 = torch::TensorOptions().dtype(torch::kFloat32);
  if (!config.trained_betas.empty()) {
    betas_ = torch::tensor(config.trained_betas, torch::kFloat64).to(torch::kFloat32);
  } else if (config.beta_schedule == "linear") {
    betas_ = torch::linspace(config.beta_start, config.beta_end, T, f32);
  } else if (config.beta_schedule == "scaled_linear") {
    // Float32 linspace of the square roots, then squared: the latent-diffusion schedule.
    betas_ = torch::linspace(std::sqrt(config.beta_start), std::sqrt(config.beta_end), T, f32).pow(2);
  } else if (config.beta_schedule == "squaredcos_cap_v2") {
    // Glide cosine schedule (betas_for_alpha_bar, max_beta 0.999), computed in float64.
    auto alpha_bar = [](double t) { return std::pow(std::cos((t + 0.008) / 1.008 * M_PI / 2), 2); };
    std::vector<double> b;
    for (int64_t i = 0; i < T; ++i) {
      const double t1 = static_cast<double>(i) / static_cast<double>(T);
      const double t2 = static_cast<double>(i + 1) / static_cast<double>(T);
      b.push_back(std::min(1 - alpha_bar(t2) / alpha_bar(t1), 0.999));
    }
    betas_ = torch::tensor(b, torch::kFloat64).to(torch::kFloat32);
  } else {
    throw InvalidInput(fmt::format("NoiseSchedule: unknown beta_schedule '{}'", config.beta_schedule));
  }
  alphas_ = 1.0 - betas_;
  alphas_cumprod_ = torch::cumprod(alphas_, 0);
  final_alpha_cumprod_ = config.set_alpha_to_one ? torch::tensor(1.0f) : alphas_cumprod_[0].clone();
}

at::Tensor NoiseSchedule::alpha_cumprod_at(const at::Tensor& t, const at::Tensor& like) const {
  auto tt = t.to(torch::kCPU, torch::kInt64).flatten();
  DRAGD3D_CHECK(tt.numel() == 0 || (tt.min().item<int64_t>() >= 0 && tt.max().item<int64_t>() < num_train_timesteps()),
                "NoiseSchedule: timesteps must be in [0, {})", num_train_timesteps());
  auto a = alphas_cumprod_.to(like.device(), like.scalar_type()).index({tt.to(like.device())});
  std::vector<int64_t> shape{a.size(0)};
  for (int64_t d = 1; d < like.dim(); ++d) shape.push_back(1);
  if (a.size(0) == 1 && like.dim() > 0 && like.size(0) != 1) shape[0] = 1;
  return a.view(shape);
}

at::Tensor NoiseSchedule::add_noise(const at::Tensor& x0, const at::Tensor& noise, const at::Tensor& t) const {
  const auto a = alpha_cumprod_at(t, x0);
  return a.pow(0.5) * x0 + (1 - a).pow(0.5) * noise;
}

at::Tensor NoiseSchedule::get_velocity(const at::Tensor& x0, const at::Tensor& noise, const at::Tensor& t) const {
  const auto a = alpha_cumprod_at(t, x0);
  return a.pow(0.5) * noise - (1 - a).pow(0.5) * x0;
}

at::Tensor NoiseSchedule::v_to_epsilon(const at::Tensor& v, const at::Tensor& z_t, const at::Tensor& t) const {
  const auto a = alpha_cumprod_at(t, z_t);
  return a.pow(0.5) * v + (1 - a).pow(0.5) * z_t;
}

at::Tensor NoiseSchedule::v_to_x0(const at::Tensor& v, const at::Tensor& z_t, const at::Tensor& t) const {
  const auto a = alpha_cumprod_at(t, z_t);
  return a.pow(0.5) * z_t - (1 - a).pow(0.5) * v;
}

}  // namespace dragd3d
