// Ref: diffusers v0.24 src/diffusers/pipelines/stable_diffusion/pipeline_stable_diffusion.py
// Text-to-image with a Stable Diffusion model folder: tokenize → CLIP text encoder → DDIM loop
// with classifier-free guidance (batch [uncond, cond]) → VAE decode. The pipeline behind
// `dragd3d txt2img`, and the check that the components agree end to end.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/clip_tokenizer.h"
#include "dragd3d/diffusion/ddim.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

class ModelSource;

struct Txt2ImgOptions {
  std::string prompt;
  std::string negative_prompt;  ///< "" as diffusers' None
  int64_t num_inference_steps = 30;
  double guidance_scale = 7.5;  ///< classifier-free guidance when > 1
  uint64_t seed = 0;            ///< initial latents ~ N(0, 1) from a CPU generator with this seed
  int64_t height = 512, width = 512;
  double eta = 0.0;  ///< DDIM η (0: deterministic)
  /// Initial latents [1, latent, H/f, W/f] (f = vae_scale_factor()) instead of drawing them (reproducing a golden run).
  std::optional<at::Tensor> latents;
  /// Called after each denoising step with (step index from 0, number of steps, timestep).
  std::function<void(int64_t, int64_t, int64_t)> on_step;
};

struct Txt2ImgResult {
  at::Tensor image;                            ///< [1, 3, H, W] float32 in [0, 1], CPU
  std::vector<int64_t> timesteps;              ///< the DDIM timesteps used
  std::vector<at::Tensor> latents_after_step;  ///< [1, latent, H/f, W/f] after each step
  at::Tensor prompt_embeds, negative_prompt_embeds;  ///< [1, 77, D]
};

class StableDiffusionPipeline {
 public:
  /// Loads tokenizer/, text_encoder/, unet/, vae/ and scheduler/ of a diffusers folder (the
  /// scheduler config is read as a DDIMScheduler's). \throw ModelLoadError naming the file and key.
  /// A regular file is read as a single-file checkpoint with the presets (ModelSource).
  static StableDiffusionPipeline from_pretrained(const std::filesystem::path& model_dir);
  /// The five parts from wherever `source` finds them (a diffusers folder or a single file).
  static StableDiffusionPipeline from_source(const ModelSource& source);

  /// The text encoder's last_hidden_state for `prompt`, tokenized to 77 ids (truncated, padded).
  at::Tensor encode_prompt(const std::string& prompt) const;
  /// Runs the whole pipeline. \throw InvalidInput for sizes not divisible by the VAE factor, a
  /// latents tensor of the wrong shape, or a non-finite result.
  Txt2ImgResult txt2img(const Txt2ImgOptions& options);

  /// Moves every model: float32 on the CPU; float16/bfloat16 on CUDA.
  void to(c10::Device device, c10::ScalarType dtype);
  /// 2^(VAE levels − 1): image side / latent side (AutoencoderKLConfig::scale_factor).
  int64_t vae_scale_factor() const;

  const CLIPTokenizer& tokenizer() const { return tokenizer_; }
  const CLIPTextModel& text_encoder() const { return text_encoder_; }
  const UNet2DConditionModel& unet() const { return unet_; }
  const AutoencoderKL& vae() const { return vae_; }
  DDIMScheduler& scheduler() { return scheduler_; }

 private:
  StableDiffusionPipeline(CLIPTokenizer tokenizer, CLIPTextModel text_encoder, UNet2DConditionModel unet,
                          AutoencoderKL vae, DDIMScheduler scheduler);
  CLIPTokenizer tokenizer_;
  CLIPTextModel text_encoder_;
  UNet2DConditionModel unet_;
  AutoencoderKL vae_;
  DDIMScheduler scheduler_;
};

}  // namespace dragd3d
