// Ref: diffusers v0.24 src/diffusers/schedulers/scheduling_ddim.py (__init__, add_noise,
//      get_velocity) and scheduling_utils.py (betas_for_alpha_bar)
// The discrete noise schedule of Stable Diffusion, read from scheduler/scheduler_config.json:
// betas, alphas, ā (alphas_cumprod, a float32 cumprod as upstream), the forward process
// z_t = √ā_t·x0 + √(1−ā_t)·ε, and the v-parameterisation conversions.
#pragma once

#include <ATen/core/Tensor.h>
#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace dragd3d {

/// scheduler_config.json fields (DDIMScheduler defaults of diffusers v0.24). The hub's SD configs
/// name PNDMScheduler; its extra fields (skip_prk_steps) are ignored, as DDIM does.
struct SchedulerConfig {
  int64_t num_train_timesteps = 1000;
  double beta_start = 0.0001;
  double beta_end = 0.02;
  std::string beta_schedule = "linear";  ///< "linear", "scaled_linear" or "squaredcos_cap_v2"
  std::vector<double> trained_betas;     ///< used instead of beta_schedule when non-empty
  std::string prediction_type = "epsilon";  ///< "epsilon", "v_prediction" or "sample"
  bool clip_sample = true;
  double clip_sample_range = 1.0;
  bool set_alpha_to_one = true;
  int64_t steps_offset = 0;
  std::string timestep_spacing = "leading";  ///< "leading", "trailing" or "linspace"

  /// \throw ModelLoadError naming the file and field (unknown schedule, thresholding, ...).
  static SchedulerConfig from_json_file(const std::filesystem::path& path);
  /// The SD 2.1-base / 1.5 scheduler: scaled_linear 0.00085..0.012, steps_offset 1,
  /// set_alpha_to_one false, clip_sample false.
  static SchedulerConfig stable_diffusion();
};

class NoiseSchedule {
 public:
  explicit NoiseSchedule(const SchedulerConfig& config);

  const SchedulerConfig& config() const { return config_; }
  int64_t num_train_timesteps() const { return config_.num_train_timesteps; }
  const at::Tensor& betas() const { return betas_; }                    ///< [T] float32
  const at::Tensor& alphas() const { return alphas_; }                  ///< [T] float32, 1 − β
  const at::Tensor& alphas_cumprod() const { return alphas_cumprod_; }  ///< [T] float32, ā
  /// ā used past the last step: 1 when set_alpha_to_one, else ā[0]. 0-d float32.
  const at::Tensor& final_alpha_cumprod() const { return final_alpha_cumprod_; }

  /// z_t = √ā_t·x0 + √(1−ā_t)·ε. x0, noise [B, ...]; t [B] (or 0-d) int64 in [0, T).
  at::Tensor add_noise(const at::Tensor& x0, const at::Tensor& noise, const at::Tensor& t) const;
  /// v = √ā_t·ε − √(1−ā_t)·x0 (get_velocity).
  at::Tensor get_velocity(const at::Tensor& x0, const at::Tensor& noise, const at::Tensor& t) const;
  /// ε = √ā_t·v + √(1−ā_t)·z_t: a v-prediction model's output as an ε prediction.
  at::Tensor v_to_epsilon(const at::Tensor& v, const at::Tensor& z_t, const at::Tensor& t) const;
  /// x0 = √ā_t·z_t − √(1−ā_t)·v.
  at::Tensor v_to_x0(const at::Tensor& v, const at::Tensor& z_t, const at::Tensor& t) const;
  /// ā_t as [B, 1, 1, ...] broadcastable against a tensor of `ndim` dims, in `like`'s dtype/device.
  at::Tensor alpha_cumprod_at(const at::Tensor& t, const at::Tensor& like) const;

 private:
  SchedulerConfig config_;
  at::Tensor betas_, alphas_, alphas_cumprod_, final_alpha_cumprod_;
};

}  // namespace dragd3d
