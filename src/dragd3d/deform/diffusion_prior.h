// The diffusion prior of a DragD3D edit (DESIGN §1.4–1.6; paper §3.2–3.3): each iteration renders
// the deformed and the undeformed mesh from the same random cameras, encodes both through the
// Stable Diffusion VAE (the deformed renders with autograd), scores them with DDS or SDS over
// Perp-Neg view-dependent prompts (diffusion/guidance.h) and returns a loss whose gradient w.r.t.
// the deformed latents is weight·g, so g flows back through the VAE encoder, the renderer and the
// Poisson solve to the rotations and stretches. It plugs into Edit through EditSettings::prior.
#pragma once

#include <ATen/core/Tensor.h>

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "dragd3d/deform/edit.h"
#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/guidance.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/perp_neg.h"
#include "dragd3d/diffusion/single_file.h"
#include "dragd3d/diffusion/unet_2d_condition.h"
#include "dragd3d/render/camera.h"
#include "dragd3d/render/renderer.h"

namespace dragd3d {

struct Mesh;

struct DiffusionPriorSettings {
  std::filesystem::path model_dir;  ///< a diffusers folder (diffusion/model_dir.h resolves ids) or a single-file checkpoint
  ModelOptions model_options;       ///< what a single file lacks (--model-config, --tokenizer, --prediction)
  std::string prompt, negative_prompt;
  GuidanceOptions guidance;
  PerpNegOptions perp_neg;
  double weight = 1;               ///< scales g (0: the gradient is exactly zero)
  int views = 4;                   ///< cameras per iteration
  int resolution = 512;            ///< render size (a multiple of the VAE's scale factor: 8 for SD)
  double front_azimuth_deg = 0;    ///< the camera azimuth that sees the object's front
  std::string device = "cpu";      ///< "cpu", "cuda" or "cuda:N"
  std::string dtype = "float32";   ///< float32; float16 / bfloat16 on CUDA; float64 (CPU, for gradient checks)
  bool vae_checkpointing = false;  ///< recompute the encoder in backward, one view at a time
  std::uint64_t seed = 0;          ///< cameras, timesteps, noise and posterior samples
  RandomViewOptions cameras;       ///< DESIGN §1.6 (resolution is overridden by `resolution`)
  /// The paper's ablation (§4, "the camera was fixed on four canonical views, front, back, and
  /// sides, and without any change in the elevation angle"): every iteration the same `views`
  /// cameras, evenly spaced in azimuth from the front, elevation 0, the middle of the distance
  /// range. false: random cameras (DESIGN §1.6).
  bool fixed_views = false;
  /// false: renders show each face's base colour (material Kd, vertex colours) and no texture, the
  /// paper's "without texture" ablation.
  bool texture = true;
  RenderOptions render;            ///< training renders: black background, antialiased
};

/// The networks of a prior built by the caller instead of loaded from settings.model_dir: the
/// benchmarks' random weights on the full SD 2.1-base architecture, which no folder on disk holds.
struct DiffusionPriorModels {
  UNet2DConditionModel unet;
  AutoencoderKL vae;
  SchedulerConfig scheduler;
  ViewPromptEmbeddings embeddings;  ///< the five view prompts' text states, [77, D] each
};

/// What the last evaluation did (for logs and previews).
struct PriorReport {
  std::vector<Camera> cameras;
  std::vector<int64_t> timesteps;
  int64_t unet_batch = 0;
  double grad_norm = 0;  ///< ‖weight·g‖ over all views
  at::Tensor renders;    ///< [B, H, W, 3] the deformed renders, sRGB, detached, on the prior's device (float32, float64 for a float64 prior)
};

class DiffusionPrior {
 public:
  /// Loads the model (tokenizer, text encoder, UNet, VAE, scheduler) onto the device in the dtype,
  /// encodes the view prompts once and prepares the undeformed mesh for the reference renders.
  /// \throw ModelLoadError for a missing or broken model folder; \throw InvalidInput for a dtype
  /// the device cannot run, a resolution that is not a multiple of the VAE's scale factor
  /// (AutoencoderKLConfig::scale_factor, 8 for SD), or an unknown device.
  DiffusionPrior(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorSettings settings);
  /// The same prior on networks already built: moved to the settings' device and dtype and frozen
  /// here; settings.model_dir and settings.prompt are not read. \throw InvalidInput as above.
  DiffusionPrior(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorSettings settings,
                 DiffusionPriorModels models);
  ~DiffusionPrior();

  /// The checks the constructor makes before loading anything (dtype against device, device,
  /// resolution, views, weight), so a caller can fail fast; the resolution is checked against the
  /// VAE factor of model_dir/vae/config.json when that file exists. \throw InvalidInput
  /// (ModelLoadError for an unreadable VAE config).
  static void check_settings(const DiffusionPriorSettings& settings);
  DiffusionPrior(const DiffusionPrior&) = delete;
  DiffusionPrior& operator=(const DiffusionPrior&) = delete;

  /// The loss of one iteration (see the file comment); fills `in.times` when given.
  at::Tensor operator()(const PriorInput& in);
  /// A PriorTerm that calls this object (which must outlive the Edit using it).
  PriorTerm term();

  /// The differentiable half of the chain: renders the full normalised mesh `full_vertices`
  /// [n, 3] from `cameras` and encodes the images to scaled latents z = s·(mean + std·eps),
  /// eps [B, C, R/f, R/f] (f the VAE's scale factor). What operator() injects g into (tests check it against finite differences).
  at::Tensor latents(const at::Tensor& full_vertices, const std::vector<Camera>& cameras, const at::Tensor& eps,
                     StageTimes* times = nullptr);
  /// [B, C, R/f, R/f]: the latents' shape for B cameras (f the VAE's scale factor).
  std::vector<int64_t> latent_shape(int64_t cameras) const;

  const PriorReport& last() const { return last_; }
  const DiffusionPriorSettings& settings() const { return settings_; }

 private:
  struct Impl;
  void init(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorModels models);
  std::unique_ptr<Impl> impl_;
  DiffusionPriorSettings settings_;
  PriorReport last_;
};

}  // namespace dragd3d
