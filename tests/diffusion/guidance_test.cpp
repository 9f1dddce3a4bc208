// Score distillation (guidance.h) and Perp-Neg (perp_neg.h): the golden sds_step case (both
// weight sets, DDS and SDS, both grad scales), the UNet batch's skipping rule and size, the
// Perp-Neg weights of DESIGN §1.5 at known azimuths, and the gradient injection.
#include "dragd3d/diffusion/guidance.h"

#include <gtest/gtest.h>

#include <ATen/CPUGeneratorImpl.h>
#include <torch/torch.h>

#include <cmath>
#include <cstdio>
#include <map>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/diffusion/unet_2d_condition.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

std::filesystem::path sds_case() { return test::golden_sd_dir() / "cases" / "sds_step_tiny-sd2.safetensors"; }
std::filesystem::path tiny_sd2() { return test::golden_sd_dir() / "models" / "tiny-sd2"; }

TEST(GuidanceGolden, SdsStepBothWeightSetsDdsAndSdsBothGradScales) {
  DRAGD3D_REQUIRE_DATA(test::golden_sd_dir(), "golden SD data");
  const auto results = check_case(tiny_sd2(), sds_case());
  std::map<std::string, double> by_name;
  for (const auto& r : results) {
    EXPECT_TRUE(r.passed()) << r.name << ": " << r.rel_error << " > " << r.tolerance;
    by_name[r.name] = r.rel_error;
  }
  // Every golden output the case holds is compared (everything but the inputs).
  SafeTensorsFile c(sds_case());
  for (const auto& k : c.keys()) {
    if (k == "latents_pred" || k == "latents_ref" || k == "noise" || k == "t" || k.find(".weights") != std::string::npos)
      continue;
    EXPECT_TRUE(by_name.count(k)) << k << " is not checked";
  }
  for (const char* k : {"wA.grad_dds.gs2e-5", "wA.grad_dds.gs1", "wB.grad_dds.gs2e-5", "wB.grad_dds.gs1"})
    std::printf("%s: %.2e\n", k, by_name[k]);
  for (const char* k : {"wA.grad_sds.gs1", "wB.grad_sds.gs1", "text_embeddings"}) std::printf("%s: %.2e\n", k, by_name[k]);
}

// Issue 38 row 12: the guidance sum ε_u + s·Σ w·δ with s = 100 cancels to a result far smaller
// than its terms (the case: max UNet output 3.16, max result 0.74), so float32 rounding of
// the UNet outputs alone leaves the result off by more than a fixed 1e-5 of it; the tolerance
// scaled by the largest term accepts that, and still fails a real error (one UNet output off by
// 1e-3 of the largest).
TEST(ModelCheckTolerance, TheGuidanceSumIsHeldToItsLargestTerm) {
  torch::manual_seed(0);
  const int64_t B = 2;
  const double s = 100;
  // ε_0 = ε_u + (r − ε_u)/s, so ε̂ = ε_u + s·δ_0 = r: UNet outputs up to 3.16, a result up to 0.74.
  at::Tensor eps_u = torch::randn({B, 4, 8, 8}, torch::kFloat64);
  eps_u = eps_u * (3.16 / eps_u.abs().max().item<double>());
  at::Tensor r = torch::randn({B, 4, 8, 8}, torch::kFloat64);
  r = r * (0.74 / r.abs().max().item<double>());
  const at::Tensor eps_0 = eps_u + (r - eps_u) / s;
  const at::Tensor out = torch::cat({eps_u, eps_0, eps_u, eps_u});  // [(1 + K)·B, ...]
  const at::Tensor weights = torch::tensor({1.0, 1.0, 0.0, 0.0, 0.0, 0.0}, torch::kFloat64);
  const at::Tensor golden = guided_noise_prediction(out, weights, s);  // float64
  ASSERT_NEAR(golden.abs().max().item<double>(), 0.74, 1e-9);
  // The same in float32 from the outputs rounded to float32: what an exact port in float32 gives.
  const at::Tensor actual = guided_noise_prediction(out.to(torch::kFloat32), weights.to(torch::kFloat32), s);
  const double terms = guidance_sum_terms(out, weights, s);
  EXPECT_NEAR(terms, 316, 1e-6);
  const CheckResult fixed{"noise_pred", relative_error(actual, golden), 1e-5};
  const CheckResult scaled = compare_output("noise_pred", actual, golden, 1e-5, terms);
  EXPECT_FALSE(fixed.passed()) << "the sum must cancel for this test: " << fixed.rel_error;
  EXPECT_TRUE(scaled.passed()) << scaled.rel_error << " > " << scaled.tolerance << " (scale " << scaled.scale << ")";
  EXPECT_NEAR(scaled.scale, 316 / 0.74, 1e-6);
  // A real error: one UNet output off by 1e-3 of the largest.
  at::Tensor wrong = out.clone();
  wrong[B][0][3][3] += 1e-3 * 3.16;
  const CheckResult bad = compare_output("noise_pred", guided_noise_prediction(wrong.to(torch::kFloat32), weights, s),
                                         golden, 1e-5, terms);
  EXPECT_FALSE(bad.passed()) << bad.rel_error << " <= " << bad.tolerance;
  // A network's own output (no terms) keeps the plain tolerance.
  EXPECT_EQ(compare_output("x", actual, golden).tolerance, 1e-5);
}

TEST(GuidanceGolden, UnetBatchLeavesOutExactlyTheSkippedNegatives) {
  DRAGD3D_REQUIRE_DATA(test::golden_sd_dir(), "golden SD data");
  SafeTensorsFile c(sds_case());
  // wA = [[1, 0, -1.2], [1, -2, 5e-5]] interleaved: slot 1 of view 0 (0) and slot 2 of view 1 (5e-5)
  // are skipped; rows B + k·B + b.
  const auto rows_a = unet_batch_rows(c.tensor("wA.weights"), 2);
  EXPECT_TRUE(torch::equal(rows_a, torch::tensor(std::vector<int64_t>{0, 1, 2, 3, 5, 6}, torch::kInt64))) << rows_a;
  const auto rows_b = unet_batch_rows(c.tensor("wB.weights"), 2);
  EXPECT_EQ(rows_b.size(0), 8);
  const auto unet = UNet2DConditionModel::from_pretrained(tiny_sd2() / "unet");
  const NoiseSchedule schedule(SchedulerConfig::from_json_file(tiny_sd2() / "scheduler" / "scheduler_config.json"));
  GuidanceInputs in{c.tensor("latents_pred"), c.tensor("latents_ref"), c.tensor("noise"), c.tensor("t"),
                    c.tensor("text_embeddings"), c.tensor("wA.weights")};
  GuidanceOptions o;
  EXPECT_EQ(score_distillation(unet, schedule, in, o).unet_batch, 12);  // 2 sides × 6
  o.mode = ScoreDistillation::SDS;
  EXPECT_EQ(score_distillation(unet, schedule, in, o).unet_batch, 6);
  in.weights = c.tensor("wB.weights");
  o.mode = ScoreDistillation::DDS;
  EXPECT_EQ(score_distillation(unet, schedule, in, o).unet_batch, 16);
}

TEST(PerpNeg, WeightsFollowTheFormulaAtKnownAzimuths) {
  // Front view: the positive is the front prompt, the front negative is off (r > 0.8), the side
  // one too (r = 1: exp(-10·0)·(-2) would be -2, but r ≥ 0.2 keeps it: -2).
  PerpNegWeights w = perp_neg_weights(0);
  EXPECT_DOUBLE_EQ(w.r, 1);
  EXPECT_EQ(w.mix, (std::array<double, 3>{1, 0, 0}));
  EXPECT_EQ(w.weights[1], 0.0);
  EXPECT_DOUBLE_EQ(w.weights[2], -2.0);
  // 45°: r = 0.5, positive = ½ front + ½ side, front −2·e^{−1}, side −2·e^{−5}.
  w = perp_neg_weights(-45);
  EXPECT_DOUBLE_EQ(w.r, 0.5);
  EXPECT_DOUBLE_EQ(w.mix[0], 0.5);
  EXPECT_DOUBLE_EQ(w.mix[1], 0.5);
  EXPECT_DOUBLE_EQ(w.weights[1], -2 * std::exp(-1.0));
  EXPECT_DOUBLE_EQ(w.weights[2], -2 * std::exp(-5.0));
  EXPECT_EQ(w.negative_view, (std::array<int, 2>{0, 1}));
  // 80°: r = 1/9 < 0.2, the side negative is off.
  EXPECT_EQ(perp_neg_weights(80).weights[2], 0.0);
  // Back (180 ≡ −180): r = 0, positive = back, side −e^{0}·2/2 = −1, front −2.
  w = perp_neg_weights(180);
  EXPECT_DOUBLE_EQ(w.azimuth_deg, -180);
  EXPECT_DOUBLE_EQ(w.r, 0);
  EXPECT_EQ(w.mix, (std::array<double, 3>{0, 0, 1}));
  EXPECT_EQ(w.negative_view, (std::array<int, 2>{1, 0}));
  EXPECT_DOUBLE_EQ(w.weights[1], -1);
  EXPECT_DOUBLE_EQ(w.weights[2], -2);
  // Side from behind (|a| = 90): r = 1, positive = side, the side negative off.
  w = perp_neg_weights(90);
  EXPECT_EQ(w.mix, (std::array<double, 3>{0, 1, 0}));
  EXPECT_EQ(w.weights[1], 0.0);
  // Wrapping: 30 + 360 = 30, −330 = 30.
  EXPECT_DOUBLE_EQ(perp_neg_weights(390).weights[1], perp_neg_weights(30).weights[1]);
  EXPECT_DOUBLE_EQ(perp_neg_weights(-330).azimuth_deg, 30);
}

TEST(PerpNeg, AggregationRemovesTheComponentAlongTheMainDirection) {
  // B = 1, K = 3: δ_0 = e_0, δ_1 = e_0 + e_1 (its perpendicular part is e_1), δ_2 = 3·e_0 (none).
  at::Tensor delta = torch::zeros({3, 1, 2, 2});
  delta[0][0][0][0] = 1;
  delta[1][0][0][0] = 1;
  delta[1][0][0][1] = 1;
  delta[2][0][0][0] = 3;
  const at::Tensor w = torch::tensor({1.0f, -2.0f, -5.0f});
  const at::Tensor a = perp_neg_aggregate(delta, w, 3);
  EXPECT_FLOAT_EQ(a[0][0][0][0].item<float>(), 1);
  EXPECT_FLOAT_EQ(a[0][0][0][1].item<float>(), -2);
  EXPECT_FLOAT_EQ(a.abs().sum().item<float>(), 3);
  // A weight at the skip threshold is left out, one just above is not.
  EXPECT_FLOAT_EQ(perp_neg_aggregate(delta, torch::tensor({1.0f, 1e-4f, 0.0f}), 3)[0][0][0][1].item<float>(), 0);
  EXPECT_NEAR(perp_neg_aggregate(delta, torch::tensor({1.0f, 2e-4f, 0.0f}), 3)[0][0][0][1].item<float>(), 2e-4, 1e-9);
}

TEST(Guidance, InjectionGradientIsExactlyG) {
  const at::Tensor z = torch::randn({2, 4, 3, 3}, torch::kFloat64).requires_grad_();
  const at::Tensor g = torch::randn({2, 4, 3, 3}, torch::kFloat64);
  const at::Tensor loss = inject_gradient(z * 1.0, g);
  loss.backward();
  EXPECT_TRUE(torch::equal(z.grad(), g));
  EXPECT_NEAR(loss.item<double>(), 0.5 * g.square().sum().item<double>(), 1e-9);
}

TEST(Guidance, TimestepsStayInTheRangeAndFollowTheSeed) {
  GuidanceOptions o;
  auto gen = at::make_generator<at::CPUGeneratorImpl>(7);
  const at::Tensor t = sample_timesteps(20000, 1000, o, gen);
  EXPECT_EQ(t.min().item<int64_t>(), 20);
  EXPECT_EQ(t.max().item<int64_t>(), 980);
  auto gen2 = at::make_generator<at::CPUGeneratorImpl>(7);
  EXPECT_TRUE(torch::equal(sample_timesteps(20000, 1000, o, gen2), t));
  o.t_min = o.t_max = 0.5;
  EXPECT_EQ(sample_timesteps(10, 1000, o, gen).eq(500).sum().item<int64_t>(), 10);
  o.t_min = 0.9;
  EXPECT_THROW(sample_timesteps(1, 1000, o, gen), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
