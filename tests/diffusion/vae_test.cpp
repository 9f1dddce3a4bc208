// AutoencoderKL against the golden cases (tiny-sd2; tiny-sd15 with the deprecated attention names)
// through check_case, plus the posterior's clamping, LDM-style 1×1-conv attention weights and
// the gradient flow the prior relies on.
#include "dragd3d/diffusion/autoencoder_kl.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <tuple>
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

void check_golden(const std::string& model, AttentionBackend backend) {
  const auto case_file = golden_dir() / "cases" / ("vae_" + model + ".safetensors");
  const auto before = default_attention_backend();
  set_default_attention_backend(backend);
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
  SafeTensorsFile c(case_file);
  std::set<std::string> expected;
  const std::set<std::string> inputs{"x", "z", "eps", "cotangent_g"};
  for (const auto& k : c.keys())
    if (!inputs.count(k)) expected.insert(k);
  EXPECT_EQ(checked, expected);
  // pre-quant, moments, mean/logvar/std/sample, 2 VJPs, 2 decodes, 6 + 7 block intermediates
  EXPECT_EQ(checked.size(), 23u);
}

TEST(VaeGolden, TinySd2) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd2", AttentionBackend::kClassic);
}

TEST(VaeGolden, TinySd15DeprecatedAttentionNames) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd15", AttentionBackend::kClassic);
}

TEST(VaeGolden, FusedAttentionMatchesGoldenToo) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  check_golden("tiny-sd2", AttentionBackend::kSdpa);
}

TEST(VaeGolden, LdmStyleConvAttentionWeightsLoad) {
  DRAGD3D_REQUIRE_DATA(golden_dir(), "golden SD data");
  // Rewrite tiny-sd2's VAE with the old names and [C, C, 1, 1] conv-shaped attention weights.
  const auto src = golden_dir() / "models" / "tiny-sd2" / "vae";
  const auto dir = test::temp_dir("vae-ldm-attn");
  std::filesystem::copy_file(src / "config.json", dir / "config.json");
  SafeTensorsFile f(src / "diffusion_pytorch_model.safetensors");
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  int renamed = 0;
  for (const auto& k : f.keys()) {
    auto key = k;
    auto t = f.tensor(k);
    for (auto [from, to] : {std::pair{".to_q.", ".query."}, {".to_k.", ".key."}, {".to_v.", ".value."},
                            {".to_out.0.", ".proj_attn."}}) {
      if (auto pos = key.find(from); pos != std::string::npos) {
        key = key.substr(0, pos) + to + key.substr(pos + std::strlen(from));
        if (t.dim() == 2) t = t.reshape({t.size(0), t.size(1), 1, 1});
        ++renamed;
      }
    }
    tensors.emplace_back(key, t);
  }
  EXPECT_EQ(renamed, 16);  // 2 mid blocks × 4 layers × (weight, bias)
  write_safetensors(dir / "diffusion_pytorch_model.safetensors", tensors);
  auto a = AutoencoderKL::from_pretrained(src);
  auto b = AutoencoderKL::from_pretrained(dir);
  torch::NoGradGuard no_grad;
  auto x = torch::rand({1, 3, 32, 32}) * 2 - 1;
  EXPECT_TRUE(torch::equal(a.encode(x).mean, b.encode(x).mean));
  auto z = torch::randn({1, 4, 4, 4});
  EXPECT_TRUE(torch::equal(a.decode(z), b.decode(z)));
}

TEST(DiagonalGaussian, ClampsLogvarAndSamples) {
  auto moments = torch::zeros({1, 8, 1, 2});
  moments.index_put_({0, 4, 0, 0}, -40.0);
  moments.index_put_({0, 4, 0, 1}, 25.0);
  moments.index_put_({0, 0, 0, 1}, 3.0);
  DiagonalGaussianDistribution d(moments);
  EXPECT_FLOAT_EQ(d.logvar[0][0][0][0].item<float>(), -30.0f);
  EXPECT_FLOAT_EQ(d.logvar[0][0][0][1].item<float>(), 20.0f);
  EXPECT_FLOAT_EQ(d.std[0][0][0][1].item<float>(), std::exp(10.0f));
  EXPECT_FLOAT_EQ(d.var[0][1][0][0].item<float>(), 1.0f);
  auto eps = torch::full({1, 4, 1, 2}, 0.5f);
  EXPECT_FLOAT_EQ(d.sample(eps)[0][0][0][1].item<float>(), 3.0f + 0.5f * std::exp(10.0f));
  EXPECT_TRUE(torch::equal(d.mode(), d.mean));
  auto gen1 = at::detail::createCPUGenerator(5), gen2 = at::detail::createCPUGenerator(5);
  EXPECT_TRUE(torch::equal(d.sample(gen1), d.sample(gen2)));
  EXPECT_THROW(d.sample(torch::zeros({1, 4, 2, 2})), InvalidInput);
}

AutoencoderKLConfig tiny_vae() {
  AutoencoderKLConfig c;
  c.block_out_channels = {8, 16, 16, 16};
  c.down_block_types.assign(4, "DownEncoderBlock2D");
  c.up_block_types.assign(4, "UpDecoderBlock2D");
  c.layers_per_block = 2;
  c.norm_num_groups = 4;
  return c;
}

TEST(Vae, FrozenWeightsStillGiveImageGradients) {
  auto vae = AutoencoderKL::from_config(tiny_vae(), 4);
  vae.set_requires_grad(false);
  auto x = (torch::rand({1, 3, 32, 32}) * 2 - 1).requires_grad_(true);
  auto d = vae.encode(x);
  EXPECT_EQ(d.mean.sizes(), (std::vector<int64_t>{1, 4, 4, 4}));
  (d.sample(torch::randn_like(d.mean)) * vae.scaling_factor()).sum().backward();
  ASSERT_TRUE(x.grad().defined());
  EXPECT_TRUE(torch::isfinite(x.grad()).all().item<bool>());
  EXPECT_GT(x.grad().abs().max().item<float>(), 0.0f);
  for (const auto& p : vae.module().parameters()) EXPECT_FALSE(p.grad().defined());
  torch::NoGradGuard no_grad;
  EXPECT_EQ(vae.decode(d.mean).sizes(), x.sizes());
}

TEST(Vae, ChannelsLastWeightsGiveTheSameValuesAndImageGradients) {
  auto vae = AutoencoderKL::from_config(tiny_vae(), 6);
  vae.set_requires_grad(false);
  auto x = torch::rand({1, 3, 32, 32}) * 2 - 1;
  auto g = torch::randn({1, 4, 4, 4});
  auto run = [&](bool cl) {
    vae.set_channels_last(cl);
    auto xi = (cl ? x.contiguous(at::MemoryFormat::ChannelsLast) : x).clone().requires_grad_(true);
    auto mean = vae.encode(xi).mean;
    (mean * g).sum().backward();
    torch::NoGradGuard no_grad;
    return std::make_tuple(mean.detach(), xi.grad(), vae.decode(g));
  };
  auto [m0, g0, d0] = run(false);
  auto [m1, g1, d1] = run(true);
  EXPECT_LT(relative_error(m1, m0), 1e-5);
  EXPECT_LT(relative_error(g1, g0), 1e-5);
  EXPECT_LT(relative_error(d1, d0), 1e-5);
}

}  // namespace
}  // namespace dragd3d
