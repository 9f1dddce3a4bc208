// Noise schedule and v conversions against diffusers' DDIMScheduler (scheduler_sd21base case),
// and the identities between them.
#include "dragd3d/diffusion/noise_schedule.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

fs::path golden() { return test::golden_sd_dir(); }

TEST(NoiseSchedule, GoldenSchedulerCaseEpsAndV) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  const auto results = check_case(golden() / "models/tiny-sd2", golden() / "cases/scheduler_sd21base.safetensors");
  EXPECT_EQ(results.size(), 9u + 12u);
  for (const auto& r : results) EXPECT_TRUE(r.passed()) << r.name << ": " << r.rel_error << " > " << r.tolerance;
}

TEST(NoiseSchedule, StableDiffusionFacts) {
  NoiseSchedule s(SchedulerConfig::stable_diffusion());
  EXPECT_NEAR(s.alphas_cumprod()[0].item<double>(), 0.99915, 1e-6);
  EXPECT_NEAR(s.alphas_cumprod()[999].item<double>(), 0.0046601, 1e-6);
  EXPECT_EQ(s.final_alpha_cumprod().item<float>(), s.alphas_cumprod()[0].item<float>());  // set_alpha_to_one false
  EXPECT_EQ(s.alphas_cumprod().scalar_type(), torch::kFloat32);
}

TEST(NoiseSchedule, VConversionsInvertAddNoise) {
  NoiseSchedule s(SchedulerConfig::stable_diffusion());
  auto x0 = torch::randn({2, 4, 3, 3}), eps = torch::randn({2, 4, 3, 3});
  auto t = torch::tensor({10, 900}, torch::kInt64);
  auto zt = s.add_noise(x0, eps, t);
  auto v = s.get_velocity(x0, eps, t);
  EXPECT_TRUE(torch::allclose(s.v_to_epsilon(v, zt, t), eps, 1e-4, 1e-5));
  EXPECT_TRUE(torch::allclose(s.v_to_x0(v, zt, t), x0, 1e-4, 1e-5));
}

TEST(NoiseSchedule, OtherSchedules) {
  SchedulerConfig c;
  c.beta_schedule = "squaredcos_cap_v2";
  NoiseSchedule cos(c);
  EXPECT_LE(cos.betas().max().item<double>(), 0.999 + 1e-6);
  EXPECT_TRUE((cos.alphas_cumprod().slice(0, 1) <= cos.alphas_cumprod().slice(0, 0, -1)).all().item<bool>());
  c.beta_schedule = "linear";
  NoiseSchedule lin(c);
  EXPECT_NEAR(lin.betas()[0].item<double>(), 1e-4, 1e-9);
  EXPECT_NEAR(lin.betas()[999].item<double>(), 0.02, 1e-8);
  EXPECT_EQ(lin.final_alpha_cumprod().item<float>(), 1.0f);
}

}  // namespace
}  // namespace dragd3d
