// `dragd3d txt2img`: text-to-image with a Stable Diffusion model from disk (a diffusers folder or
// a Hugging Face id in the local cache), DDIM with classifier-free guidance, written as a PNG.
// Lets a user see that their weights load and make images.
#include <ATen/Parallel.h>
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <memory>
#include <string>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/core/log.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/pipeline.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/render/image_io.h"
#include "model_options.h"

namespace dragd3d::app {
namespace {

const Registrar register_txt2img(50, [](CLI::App& parent) {
  struct Args {
    std::string model, prompt, negative, out, latents, device = "cpu", dtype = "auto";
    int64_t steps = 30, size = 512;
    double guidance = 7.5;
    uint64_t seed = 0;
    ModelOptions options;
  };
  auto args = std::make_shared<Args>();
  CLI::App* sub = parent.add_subcommand("txt2img", "Make an image from a text prompt with a Stable Diffusion model");
  sub->add_option("--model", args->model,
                  "Diffusers folder, single-file checkpoint (.safetensors, .ckpt) or Hugging Face id ORG/NAME (local "
                  "cache only)")
      ->required();
  add_model_options(sub, args->options);
  sub->add_option("--prompt", args->prompt, "Text prompt")->required();
  sub->add_option("--negative", args->negative, "Negative prompt")->capture_default_str();
  sub->add_option("--steps", args->steps, "DDIM steps")->capture_default_str();
  sub->add_option("--guidance", args->guidance, "Classifier-free guidance scale (off at <= 1)")->capture_default_str();
  sub->add_option("--seed", args->seed, "Seed of the initial latents")->capture_default_str();
  sub->add_option("--size", args->size, "Image width and height in pixels (a multiple of the model's VAE factor, 8 for SD)")->capture_default_str();
  sub->add_option("--latents", args->latents,
                  "Initial latents from a safetensors file (tensor 'latents_init'), e.g. to reproduce a golden run");
  sub->add_option("--device", args->device, "cpu or cuda")->capture_default_str();
  sub->add_option("--dtype", args->dtype, "auto (float32 on cpu, float16 on cuda), float32, float16 or bfloat16")
      ->capture_default_str();
  sub->add_option("--out", args->out, "Output PNG")->required();
  return std::make_pair(sub, Action([args]() {
    DRAGD3D_CHECK(args->device == "cpu" || args->device == "cuda", "--device must be cpu or cuda, got '{}'", args->device);
    c10::ScalarType dtype = args->device == "cuda" ? torch::kFloat16 : torch::kFloat32;
    if (args->dtype == "float32") dtype = torch::kFloat32;
    else if (args->dtype == "float16") dtype = torch::kFloat16;
    else if (args->dtype == "bfloat16") dtype = torch::kBFloat16;
    else DRAGD3D_CHECK(args->dtype == "auto", "--dtype must be auto, float32, float16 or bfloat16, got '{}'", args->dtype);
    const auto source = ModelSource::open(args->model, args->options);
    log::info("loading {}", source.path().string());
    auto pipe = StableDiffusionPipeline::from_source(source);
    if (args->device == "cuda") {
      DRAGD3D_CHECK(torch::cuda::is_available(), "--device cuda: this build of LibTorch has no CUDA device");
      pipe.to(torch::Device(torch::kCUDA), dtype);
    } else if (dtype != torch::kFloat32) {
      pipe.to(torch::Device(torch::kCPU), dtype);
    }
    Txt2ImgOptions o;
    o.prompt = args->prompt;
    o.negative_prompt = args->negative;
    o.num_inference_steps = args->steps;
    o.guidance_scale = args->guidance;
    o.seed = args->seed;
    o.height = o.width = args->size;
    if (!args->latents.empty()) o.latents = SafeTensorsFile(args->latents).tensor("latents_init");
    const auto start = std::chrono::steady_clock::now();
    o.on_step = [&](int64_t i, int64_t n, int64_t t) {
      const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
      std::printf("step %lld/%lld  t=%lld  %.1fs\n", static_cast<long long>(i + 1), static_cast<long long>(n),
                  static_cast<long long>(t), s);
      std::fflush(stdout);
    };
    const auto r = [&] {
      InterruptibleScope interruptible;  // Ctrl-C between the networks' blocks: exit 130, no PNG
      return pipe.txt2img(o);
    }();
    write_png(args->out, tensor_to_image(r.image[0].permute({1, 2, 0}).contiguous()));
    std::printf("wrote %s (%lldx%lld)\n", args->out.c_str(), static_cast<long long>(r.image.size(3)),
                static_cast<long long>(r.image.size(2)));
    return 0;
  }));
});

}  // namespace
}  // namespace dragd3d::app
