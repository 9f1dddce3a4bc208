// Ref: diffusers v0.24 src/diffusers/pipelines/stable_diffusion/pipeline_stable_diffusion.py
#include "dragd3d/diffusion/pipeline.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/core/threads.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

namespace fs = std::filesystem;

StableDiffusionPipeline::StableDiffusionPipeline(CLIPTokenizer tokenizer, CLIPTextModel text_encoder,
                                                 UNet2DConditionModel unet, AutoencoderKL vae, DDIMScheduler scheduler)
    : tokenizer_(std::move(tokenizer)),
      text_encoder_(std::move(text_encoder)),
      unet_(std::move(unet)),
      vae_(std::move(vae)),
      scheduler_(std::move(scheduler)) {}

StableDiffusionPipeline StableDiffusionPipeline::from_pretrained(const fs::path& model_dir) {
  if (fs::is_regular_file(model_dir)) return from_source(ModelSource::open(model_dir.string()));
  if (!fs::is_directory(model_dir))
    throw ModelLoadError(fmt::format("{}: not a folder (expected a diffusers model folder)", model_dir.string()));
  for (const char* sub : {"tokenizer", "text_encoder", "unet", "vae", "scheduler"})
    if (!fs::is_directory(model_dir / sub))
      throw ModelLoadError(fmt::format("{}: missing the {}/ folder of a diffusers Stable Diffusion model",
                                       (model_dir / sub).string(), sub));
  return StableDiffusionPipeline(CLIPTokenizer(model_dir / "tokenizer"), CLIPTextModel::from_pretrained(model_dir / "text_encoder"),
                                 UNet2DConditionModel::from_pretrained(model_dir / "unet"),
                                 AutoencoderKL::from_pretrained(model_dir / "vae"),
                                 DDIMScheduler::from_pretrained(model_dir / "scheduler"));
}

StableDiffusionPipeline StableDiffusionPipeline::from_source(const ModelSource& source) {
  if (source.single_file() == nullptr) {
    const auto& dir = source.path();
    for (const char* sub : {"text_encoder", "unet", "vae", "scheduler"})
      if (!fs::is_directory(dir / sub))
        throw ModelLoadError(fmt::format("{}: missing the {}/ folder of a diffusers Stable Diffusion model",
                                         (dir / sub).string(), sub));
  }
  return StableDiffusionPipeline(source.tokenizer(), source.text_encoder(), source.unet(), source.vae(),
                                 DDIMScheduler(source.scheduler_config()));
}

void StableDiffusionPipeline::to(c10::Device device, c10::ScalarType dtype) {
  text_encoder_.to(device, dtype);
  unet_.to(device, dtype);
  vae_.to(device, dtype);
}

int64_t StableDiffusionPipeline::vae_scale_factor() const {
  return vae_.config().scale_factor();
}

at::Tensor StableDiffusionPipeline::encode_prompt(const std::string& prompt) const {
  torch::NoGradGuard no_grad;
  const auto ids = tokenizer_.encode_batch({prompt}, tokenizer_.model_max_length());
  // No attention mask: the SD text encoders' configs do not ask for one (use_attention_mask).
  return text_encoder_.forward(ids.to(text_encoder_.device())).last_hidden_state;
}

Txt2ImgResult StableDiffusionPipeline::txt2img(const Txt2ImgOptions& o) {
  torch::NoGradGuard no_grad;
  const int64_t f = vae_scale_factor();
  DRAGD3D_CHECK(o.height > 0 && o.width > 0 && o.height % f == 0 && o.width % f == 0,
                "txt2img: size {}x{} must be positive multiples of {} (the VAE's scale factor, 2^({} levels − 1))",
                o.width, o.height, f, vae_.config().block_out_channels.size());
  DRAGD3D_CHECK(o.num_inference_steps >= 1, "txt2img: steps = {} must be at least 1", o.num_inference_steps);
  const auto device = unet_.device();
  const auto dtype = unet_.dtype();
  Txt2ImgResult r;
  // 1. prompt embeddings; the batch is [uncond, cond] so chunk(2) gives uncond first
  r.prompt_embeds = encode_prompt(o.prompt);
  const bool cfg = o.guidance_scale > 1.0;
  at::Tensor embeds = r.prompt_embeds;
  if (cfg) {
    r.negative_prompt_embeds = encode_prompt(o.negative_prompt);
    embeds = torch::cat({r.negative_prompt_embeds, r.prompt_embeds});
  }
  embeds = embeds.to(device, dtype);
  // 2. timesteps
  scheduler_.set_timesteps(o.num_inference_steps);
  r.timesteps = scheduler_.timesteps();
  // 3. initial latents [1, C, H/f, W/f]
  const std::vector<int64_t> shape{1, unet_.config().in_channels, o.height / f, o.width / f};
  at::Tensor latents;
  if (o.latents) {
    DRAGD3D_CHECK(o.latents->sizes() == at::IntArrayRef(shape), "txt2img: latents must have shape [{}], got [{}]",
                  fmt::join(shape, ", "), fmt::join(o.latents->sizes(), ", "));
    latents = o.latents->to(torch::kFloat32);
  } else {
    auto gen = at::make_generator<at::CPUGeneratorImpl>(o.seed);
    latents = torch::randn(shape, gen, torch::kFloat32);
  }
  latents = (latents * scheduler_.init_noise_sigma()).to(device, dtype);
  // 4. denoising loop
  const int64_t n = static_cast<int64_t>(r.timesteps.size());
  for (int64_t i = 0; i < n; ++i) {
    adapt_threads();  // fewer threads while other processes keep cores busy (core/threads.h)
    const int64_t t = r.timesteps[static_cast<size_t>(i)];
    const auto model_input = cfg ? torch::cat({latents, latents}) : latents;
    auto noise_pred = unet_.forward(model_input, torch::tensor(t, torch::kInt64).to(device), embeds);
    if (cfg) {
      auto chunks = noise_pred.chunk(2);
      noise_pred = chunks[0] + o.guidance_scale * (chunks[1] - chunks[0]);
    }
    std::optional<at::Tensor> variance_noise;
    if (o.eta > 0) {
      auto gen = at::make_generator<at::CPUGeneratorImpl>(o.seed + 1 + static_cast<uint64_t>(i));
      variance_noise = torch::randn(shape, gen, torch::kFloat32).to(device, dtype);
    }
    latents = scheduler_.step(noise_pred, t, latents, o.eta, variance_noise).prev_sample;
    DRAGD3D_CHECK(torch::isfinite(latents).all().item<bool>(), "txt2img: non-finite latents after step {} (t = {})", i, t);
    r.latents_after_step.push_back(latents.to(torch::kCPU, torch::kFloat32));
    if (o.on_step) o.on_step(i, n, t);
  }
  // 5. decode and denormalise to [0, 1]
  const auto decoded = vae_.decode(latents / vae_.scaling_factor());
  r.image = (decoded / 2 + 0.5).clamp(0, 1).to(torch::kCPU, torch::kFloat32);
  DRAGD3D_CHECK(torch::isfinite(r.image).all().item<bool>(), "txt2img: non-finite image");
  return r;
}

}  // namespace dragd3d
