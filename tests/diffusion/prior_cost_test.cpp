// The prior's cost model (prior_cost.h): its FLOP counts against the ones BENCHMARKS.md counted
// on the SD 2.1-base networks (an observer on every convolution and product), its VAE activations
// against the measured peak, how it scales with --res, --views and --vae-checkpointing, and the
// refusal when the estimate does not fit the memory available (injected here).
#include "dragd3d/diffusion/prior_cost.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>

#include "dragd3d/core/error.h"

namespace dragd3d {
namespace {

TEST(PriorCost, FlopsOfSd21BaseAreTheCountedOnes) {
  // BENCHMARKS.md, diffusion_bench run G: 804.3 GFLOP (UNet, 64×64, batch 1), 272.7 and 1116.7
  // GFLOP (VAE encoder at 256² and 512²).
  EXPECT_NEAR(unet_forward_flops(UNet2DConditionConfig::sd21_base(), 64, 64) / 1e9, 804.3, 804.3 * 2e-3);
  EXPECT_NEAR(vae_encoder_flops(AutoencoderKLConfig::sd_vae(), 256, 256) / 1e9, 272.7, 272.7 * 2e-3);
  EXPECT_NEAR(vae_encoder_flops(AutoencoderKLConfig::sd_vae(), 512, 512) / 1e9, 1116.7, 1116.7 * 2e-3);
}

TEST(PriorCost, VaeActivationsMatchTheMeasuredPeak) {
  // Run G: forward + backward at 512², batch 1, raised the peak RSS from 5.03 to 8.63 GiB.
  const double measured = (8.63 - 5.03) * (1ull << 30);
  const double saved = vae_encoder_saved_bytes(AutoencoderKLConfig::sd_vae(), 512, 512);
  EXPECT_NEAR(saved / measured, 1.0, 0.2) << saved / (1ull << 30) << " GiB";
}

TEST(PriorCost, ScalesWithResolutionViewsAndCheckpointing) {
  const auto unet = UNet2DConditionConfig::sd21_base();
  const auto vae = AutoencoderKLConfig::sd_vae();
  PriorCostInputs in;
  in.weight_bytes = 3.8e9;
  const PriorCostEstimate a = estimate_prior_cost(unet, vae, in);
  in.resolution = 256;
  const PriorCostEstimate half = estimate_prior_cost(unet, vae, in);
  EXPECT_GT(a.vae_saved_bytes / half.vae_saved_bytes, 3.5);
  EXPECT_GT(a.seconds / half.seconds, 3.0);
  in.resolution = 512;
  in.vae_checkpointing = true;
  const PriorCostEstimate ckpt = estimate_prior_cost(unet, vae, in);
  EXPECT_NEAR(ckpt.vae_saved_bytes * in.views, a.vae_saved_bytes, 1);
  EXPECT_GT(ckpt.seconds, a.seconds);
  in.vae_checkpointing = false;
  in.threads = 4;
  EXPECT_NEAR(estimate_prior_cost(unet, vae, in).seconds * 2, a.seconds, 1e-9 * a.seconds);
  EXPECT_EQ(a.unet_batch_max, 32);  // DDS, 4 views, uncond + 3 Perp-Neg conditionings, both sides
  // The default edit at 512² on 2 threads: tens of seconds, and more memory than weights alone.
  EXPECT_GT(a.seconds, 30);
  EXPECT_GT(a.peak_bytes, in.weight_bytes + a.vae_saved_bytes);
  const std::string line = prior_cost_line(a, PriorCostInputs{});
  std::printf("SD 2.1-base, defaults: %s\n", line.c_str());  // the example in docs/edit.md
  EXPECT_NE(line.find("per iteration"), std::string::npos) << line;
  EXPECT_NE(line.find("peak memory"), std::string::npos) << line;
  EXPECT_NE(line.find("--res 512 with --views 4"), std::string::npos) << line;
}

TEST(PriorCost, RefusesWhenTheEstimateDoesNotFitTheAvailableMemory) {
  PriorCostInputs in;
  in.weight_bytes = 3.8e9;
  const PriorCostEstimate e = estimate_prior_cost(UNet2DConditionConfig::sd21_base(), AutoencoderKLConfig::sd_vae(), in);
  try {
    check_prior_memory(e, in, 0.99 * e.min_peak_bytes);
    FAIL() << "expected InvalidInput";
  } catch (const InvalidInput& err) {
    const std::string msg = err.what();
    EXPECT_NE(msg.find("--res 512"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--views 4"), std::string::npos) << msg;
    EXPECT_NE(msg.find("lower --res or --views"), std::string::npos) << msg;
    EXPECT_NE(msg.find("--vae-checkpointing"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
  EXPECT_NO_THROW(check_prior_memory(e, in, 1.01 * e.min_peak_bytes));  // might fit: not refused
  EXPECT_GT(e.peak_bytes, e.min_peak_bytes);
  in.resolution = 1024;
  try {  // the example in docs/edit.md
    check_prior_memory(estimate_prior_cost(UNet2DConditionConfig::sd21_base(), AutoencoderKLConfig::sd_vae(), in), in,
                       31e9);
  } catch (const InvalidInput& err) {
    std::printf("SD 2.1-base at 1024², 31 GB available: %s\n", err.what());
  }
  in.resolution = 512;
  EXPECT_NO_THROW(check_prior_memory(e, in, 0));  // unknown: no check
  EXPECT_GT(available_memory_bytes(), 0);
}

}  // namespace
}  // namespace dragd3d
