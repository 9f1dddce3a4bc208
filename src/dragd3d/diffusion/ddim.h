// Ref: diffusers v0.24 src/diffusers/schedulers/scheduling_ddim.py (DDIMScheduler)
// The DDIM sampler (Song et al. 2021) for ε-, v- and x0-prediction models: timestep spacing
// ("leading" with steps_offset by default, as diffusers 0.24) and the step of eq. (12).
#pragma once

#include <ATen/core/Tensor.h>
#include <cstdint>
#include <optional>
#include <vector>

#include "dragd3d/diffusion/noise_schedule.h"

namespace dragd3d {

class DDIMScheduler {
 public:
  explicit DDIMScheduler(const SchedulerConfig& config);
  /// Reads `<scheduler_dir>/scheduler_config.json`. \throw ModelLoadError naming the file/field.
  static DDIMScheduler from_pretrained(const std::filesystem::path& scheduler_dir);

  const NoiseSchedule& schedule() const { return schedule_; }
  const SchedulerConfig& config() const { return schedule_.config(); }
  double init_noise_sigma() const { return 1.0; }

  /// Chooses `num_inference_steps` timesteps, descending (leading: (0..n−1)·(T/n) reversed, plus
  /// steps_offset; trailing; linspace). \throw InvalidInput when n is not in [1, T].
  void set_timesteps(int64_t num_inference_steps);
  const std::vector<int64_t>& timesteps() const { return timesteps_; }
  int64_t num_inference_steps() const { return num_inference_steps_; }

  struct StepOutput {
    at::Tensor prev_sample;           ///< x_{t−Δ}
    at::Tensor pred_original_sample;  ///< predicted x0
  };
  /// One DDIM step from `timestep` to timestep − T/n (ā_prev = final_alpha_cumprod below 0).
  /// model_output, sample [B, C, H, W]. eta > 0 adds σ_t·`variance_noise` (required then).
  StepOutput step(const at::Tensor& model_output, int64_t timestep, const at::Tensor& sample, double eta = 0.0,
                  const std::optional<at::Tensor>& variance_noise = std::nullopt) const;

 private:
  NoiseSchedule schedule_;
  int64_t num_inference_steps_ = 0;
  std::vector<int64_t> timesteps_;
};

}  // namespace dragd3d
