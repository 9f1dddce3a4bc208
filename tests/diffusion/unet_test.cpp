// UNet2DConditionModel against the golden cases of ../shared/golden/sd (tiny-sd2: linear
// projections, per-block head counts; tiny-sd15: conv projections, one head count), through the
// same check_case path as `dragd3d model-check`, plus shape/odd-size/dtype behaviour on random weights.
#include "dragd3d/diffusion/unet_2d_condition.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <algorithm>
#include <cstdio>
#include <set>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

std::filesystem::path golden_dir() {
  const auto s = test::shared_dir();
  return s.empty() ? s : s / "golden" / "sd";
}

/// Every golden output the UNet case holds (everything but the inputs).
std::set<std::string> expected_outputs(const std::filesystem::path& case_file) {
  SafeTensorsFile c(case_file);
  std::set<std::string> out;
  for (const auto& k : c.keys())
    if (k != "sample" && k != "encoder_hidden_states" && k != "timesteps") out.insert(k);
  return out;
}

void check_golden(const std::string& model, std::optional<AttentionBackend> backend) {
  const auto case_file = golden_dir() / "cases" / ("unet_" + model + ".safetensors");
  const auto before = default_attention_backend();
  if (backend) set_default_attention_backend(*backend);
  const auto results = check_case(golden_dir() / "models" / model, case_file);
  set_default_attention_backend(before);
  std::set<std::string> checked;
  double worst = 0;
  for (const auto& r : results) {
    EXPECT_LE(r.rel_error, 1e-5) << model << " " << r.name;
    checked.insert(r.name);
    worst = std::max(worst, r.rel_error);
  }
  std::printf("%s: %zu outputs, worst max|d|/max|golden| = %.2e\n", case_file.filename().c_str(), results.size(), worst);
  // All of them: batched.out, 13 intermediates, single_{0,1,2}, sample0_t{1,250,999}.
  EXPECT_EQ(checked, expected_outputs(case_file));
  EXPECT_EQ(checked.size(), 20u);
}

TEST(UNetGolden, TinySd2LinearProjectionPerBlockHeads) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd2", AttentionBackend::kClassic);
}

TEST(UNetGolden, TinySd15ConvProjection) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd15", AttentionBackend::kClassic);
}

TEST(UNetGolden, FusedAttentionMatchesGoldenToo) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd2", AttentionBackend::kSdpa);
  check_golden("tiny-sd15", AttentionBackend::kSdpa);
}

UNet2DConditionConfig tiny_config() {
  UNet2DConditionConfig c;
  c.block_out_channels = {16, 32, 32, 32};
  c.attention_head_dim = {2, 4, 8, 8};
  c.norm_num_groups = 8;
  c.cross_attention_dim = 32;
  c.use_linear_projection = true;
  return c;
}

TEST(UNet, RandomWeightsAreSeededAndFinite) {
  auto a = UNet2DConditionModel::from_config(tiny_config(), 7);
  auto b = UNet2DConditionModel::from_config(tiny_config(), 7);
  auto c = UNet2DConditionModel::from_config(tiny_config(), 8);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({2, 4, 16, 16});
  auto ehs = torch::randn({2, 77, 32});
  auto ya = a.forward(x, torch::tensor({10, 900}), ehs);
  EXPECT_EQ(ya.sizes(), x.sizes());
  EXPECT_TRUE(torch::isfinite(ya).all().item<bool>());
  EXPECT_TRUE(torch::equal(ya, b.forward(x, torch::tensor({10, 900}), ehs)));
  EXPECT_FALSE(torch::allclose(ya, c.forward(x, torch::tensor({10, 900}), ehs)));
  // O(1) activations at any width, as the golden weights' scheme promises.
  const double sd = ya.std().item<double>();
  EXPECT_GT(sd, 0.05);
  EXPECT_LT(sd, 20.0);
}

TEST(UNet, PerSampleTimestepsMatchSeparateCallsAndScalarBroadcasts) {
  auto unet = UNet2DConditionModel::from_config(tiny_config(), 3);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({2, 4, 16, 16});
  auto ehs = torch::randn({2, 77, 32});
  auto batched = unet.forward(x, torch::tensor({5, 700}), ehs);
  auto first = unet.forward(x.narrow(0, 0, 1), 5, ehs.narrow(0, 0, 1));
  auto second = unet.forward(x.narrow(0, 1, 1), torch::tensor(700.0f), ehs.narrow(0, 1, 1));  // float timestep
  EXPECT_LT(relative_error(batched.narrow(0, 0, 1), first), 1e-5);
  EXPECT_LT(relative_error(batched.narrow(0, 1, 1), second), 1e-5);
  auto scalar = unet.forward(x, torch::tensor(5), ehs);
  EXPECT_LT(relative_error(scalar.narrow(0, 0, 1), first), 1e-5);
  // Different timesteps change the output.
  EXPECT_GT(relative_error(scalar.narrow(0, 1, 1), second), 1e-3);
}

TEST(UNet, OddLatentSizesUpsampleToTheSkipSize) {
  auto unet = UNet2DConditionModel::from_config(tiny_config(), 1);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({1, 4, 18, 14});  // 18 → 9 → 5 → 3 and back
  auto y = unet.forward(x, 400, torch::randn({1, 77, 32}));
  EXPECT_EQ(y.sizes(), x.sizes());
  EXPECT_TRUE(torch::isfinite(y).all().item<bool>());
}

TEST(UNet, BFloat16WeightsAndActivationsOnCpu) {
  auto unet = UNet2DConditionModel::from_config(tiny_config(), 2);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({1, 4, 16, 16});
  auto ehs = torch::randn({1, 77, 32});
  auto ref = unet.forward(x, 300, ehs);
  unet.to(torch::kCPU, torch::kBFloat16);
  EXPECT_EQ(unet.dtype(), torch::kBFloat16);
  auto y = unet.forward(x.to(torch::kBFloat16), 300, ehs.to(torch::kBFloat16));
  EXPECT_EQ(y.scalar_type(), torch::kBFloat16);
  EXPECT_LT(relative_error(y.to(torch::kFloat32), ref), 0.1);  // bfloat16 has 8 mantissa bits
}

TEST(UNet, ChannelsLastWeightsGiveTheSameResult) {
  auto unet = UNet2DConditionModel::from_config(tiny_config(), 5);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({2, 4, 16, 16});
  auto ehs = torch::randn({2, 77, 32});
  auto ref = unet.forward(x, torch::tensor({3, 600}), ehs);
  unet.set_channels_last(true);
  auto y = unet.forward(x.contiguous(at::MemoryFormat::ChannelsLast), torch::tensor({3, 600}), ehs);
  EXPECT_LT(relative_error(y, ref), 1e-5);
  unet.set_channels_last(false);
  EXPECT_LT(relative_error(unet.forward(x, torch::tensor({3, 600}), ehs), ref), 1e-6);
}

TEST(UNet, ShapeErrorsNameTheArgument) {
  auto unet = UNet2DConditionModel::from_config(tiny_config(), 2);
  torch::NoGradGuard no_grad;
  EXPECT_THROW(unet.forward(torch::randn({1, 3, 16, 16}), 1, torch::randn({1, 77, 32})), InvalidInput);
  EXPECT_THROW(unet.forward(torch::randn({1, 4, 16, 16}), 1, torch::randn({1, 77, 16})), InvalidInput);
  EXPECT_THROW(unet.forward(torch::randn({2, 4, 16, 16}), torch::tensor({1, 2, 3}), torch::randn({2, 77, 32})),
               InvalidInput);
}

}  // namespace
}  // namespace dragd3d
