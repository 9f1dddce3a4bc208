// A diffusers Stable Diffusion folder whose VAE has three levels (latents H/4 × W/4, diffusers'
// vae_scale_factor = 2^(len(block_out_channels) − 1) = 4), built by the test: the golden tiny-sd2
// tokenizer, text encoder, UNet and scheduler, and a VAE with block_out_channels [8, 16, 16] and
// seeded random weights written as diffusion_pytorch_model.safetensors. Every shared model has
// four VAE levels, so this is the case that catches a hard-coded H/8. Header-only: the test
// modules that use it link dragd3d_diffusion.
#pragma once

#include <filesystem>
#include <fstream>
#include <string>
#include <utility>
#include <vector>

#include <torch/nn/module.h>

#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/safetensors.h"
#include "support/fixtures.h"

namespace dragd3d::test {

inline constexpr const char* kThreeLevelVaeConfig = R"({
  "_class_name": "AutoencoderKL",
  "_diffusers_version": "0.24.0",
  "act_fn": "silu",
  "block_out_channels": [8, 16, 16],
  "down_block_types": ["DownEncoderBlock2D", "DownEncoderBlock2D", "DownEncoderBlock2D"],
  "up_block_types": ["UpDecoderBlock2D", "UpDecoderBlock2D", "UpDecoderBlock2D"],
  "force_upcast": true,
  "in_channels": 3,
  "latent_channels": 4,
  "layers_per_block": 1,
  "norm_num_groups": 4,
  "out_channels": 3,
  "sample_size": 64,
  "scaling_factor": 0.18215
})";

/// The model folder under a fresh temp folder, or empty when the golden tiny-sd2 is absent.
inline std::filesystem::path make_three_level_vae_model(const std::string& name) {
  namespace fs = std::filesystem;
  const fs::path golden = golden_sd_dir();
  if (golden.empty() || !fs::is_directory(golden / "models" / "tiny-sd2")) return {};
  const fs::path dir = temp_dir(name) / "tiny-sd2-vae3";
  fs::copy(golden / "models" / "tiny-sd2", dir, fs::copy_options::recursive);
  fs::remove_all(dir / "vae");
  fs::create_directories(dir / "vae");
  std::ofstream(dir / "vae" / "config.json") << kThreeLevelVaeConfig;
  const AutoencoderKL vae =
      AutoencoderKL::from_config(AutoencoderKLConfig::from_json_string(kThreeLevelVaeConfig, "three-level VAE"), 3);
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  for (const auto& p : vae.module().named_parameters()) tensors.emplace_back(p.key(), p.value().detach());
  write_safetensors(dir / "vae" / "diffusion_pytorch_model.safetensors", tensors);
  return dir;
}

}  // namespace dragd3d::test
