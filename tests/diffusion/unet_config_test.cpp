// config.json parsing for the UNet and the VAE (diffusers v0.24 defaults, the head-count meaning of
// attention_head_dim) and their loading errors, on files the tests write.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <fstream>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/autoencoder_kl.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/diffusion/unet_2d_condition.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

std::string unet_json(const std::string& extra = "") {
  return R"({"_class_name": "UNet2DConditionModel", "block_out_channels": [16, 32, 32, 32],
             "attention_head_dim": [2, 4, 8, 8], "norm_num_groups": 8, "cross_attention_dim": 32,
             "use_linear_projection": true, "sample_size": 16)" + extra + "}";
}

template <typename F>
std::string error_of(F&& f) {
  try {
    f();
  } catch (const ModelLoadError& e) {
    return e.what();
  }
  return "(no ModelLoadError)";
}

TEST(UNetConfig, DefaultsAreDiffusersV024) {
  auto c = UNet2DConditionConfig::from_json_string("{}", "mem");
  EXPECT_EQ(c.block_out_channels, (std::vector<int64_t>{320, 640, 1280, 1280}));
  EXPECT_EQ(c.attention_head_dim, (std::vector<int64_t>{8, 8, 8, 8}));
  EXPECT_EQ(c.cross_attention_dim, 1280);
  EXPECT_EQ(c.norm_num_groups, 32);
  EXPECT_DOUBLE_EQ(c.norm_eps, 1e-5);
  EXPECT_TRUE(c.flip_sin_to_cos);
  EXPECT_FALSE(c.use_linear_projection);
  EXPECT_EQ(c.down_block_types[3], "DownBlock2D");
  EXPECT_EQ(c.up_block_types[0], "UpBlock2D");
  EXPECT_EQ(c.transformer_layers_per_block, (std::vector<int64_t>{1, 1, 1, 1}));
}

TEST(UNetConfig, AttentionHeadDimIsAHeadCountListOrInt) {
  auto c = UNet2DConditionConfig::from_json_string(unet_json(), "mem");
  EXPECT_EQ(c.attention_head_dim, (std::vector<int64_t>{2, 4, 8, 8}));
  auto d = UNet2DConditionConfig::from_json_string(R"({"attention_head_dim": 4, "norm_num_groups": 8})", "mem");
  EXPECT_EQ(d.attention_head_dim, (std::vector<int64_t>{4, 4, 4, 4}));
  auto sd21 = UNet2DConditionConfig::sd21_base();
  for (size_t i = 0; i < 4; ++i) EXPECT_EQ(sd21.block_out_channels[i] / sd21.attention_head_dim[i], 64);
}

TEST(UNetConfig, GoldenConfigsParse) {
  const auto s = test::shared_dir();
  DRAGD3D_REQUIRE_DATA(s, "golden SD data");
  const auto m = s / "golden" / "sd" / "models";
  auto sd2 = UNet2DConditionConfig::from_json_file(m / "tiny-sd2" / "unet" / "config.json");
  EXPECT_TRUE(sd2.use_linear_projection);
  EXPECT_EQ(sd2.attention_head_dim, (std::vector<int64_t>{2, 4, 8, 8}));
  auto sd15 = UNet2DConditionConfig::from_json_file(m / "tiny-sd15" / "unet" / "config.json");
  EXPECT_FALSE(sd15.use_linear_projection);
  EXPECT_EQ(sd15.attention_head_dim, (std::vector<int64_t>{4, 4, 4, 4}));
  auto vae = AutoencoderKLConfig::from_json_file(m / "tiny-sd15" / "vae" / "config.json");
  EXPECT_EQ(vae.block_out_channels, (std::vector<int64_t>{8, 16, 16, 16}));
  EXPECT_EQ(vae.norm_num_groups, 4);
  EXPECT_DOUBLE_EQ(vae.scaling_factor, 0.18215);
}

TEST(UNetConfig, UnknownBlockTypeNamesFileAndField) {
  auto dir = test::temp_dir("unet-bad-block");
  std::ofstream(dir / "config.json")
      << unet_json(R"(, "down_block_types": ["CrossAttnDownBlock2D", "SimpleCrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"])");
  auto msg = error_of([&] { UNet2DConditionModel::from_pretrained(dir); });
  EXPECT_NE(msg.find((dir / "config.json").string()), std::string::npos) << msg;
  EXPECT_NE(msg.find("down_block_types[1]"), std::string::npos) << msg;
  EXPECT_NE(msg.find("SimpleCrossAttnDownBlock2D"), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos);

  auto up = error_of([] { UNet2DConditionConfig::from_json_string(R"({"up_block_types": ["UpBlock2D", "X", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"]})", "cfg"); });
  EXPECT_NE(up.find("up_block_types[1]"), std::string::npos) << up;
  auto mid = error_of([] { UNet2DConditionConfig::from_json_string(R"({"mid_block_type": "UNetMidBlock2DSimpleCrossAttn"})", "cfg"); });
  EXPECT_NE(mid.find("mid_block_type"), std::string::npos) << mid;
  auto vae = error_of([] { AutoencoderKLConfig::from_json_string(R"({"down_block_types": ["DownBlock2D"]})", "vae.json"); });
  EXPECT_NE(vae.find("vae.json: field 'down_block_types[0]'"), std::string::npos) << vae;
}

TEST(UNetConfig, UnsupportedAndMalformedFieldsAreErrors) {
  auto cls = error_of([] { UNet2DConditionConfig::from_json_string(R"({"class_embed_type": "timestep"})", "cfg"); });
  EXPECT_NE(cls.find("'class_embed_type'"), std::string::npos) << cls;
  auto heads = error_of([] { UNet2DConditionConfig::from_json_string(R"({"num_attention_heads": 8})", "cfg"); });
  EXPECT_NE(heads.find("'num_attention_heads'"), std::string::npos) << heads;
  auto type = error_of([] { UNet2DConditionConfig::from_json_string(R"({"layers_per_block": "two"})", "cfg"); });
  EXPECT_NE(type.find("'layers_per_block'"), std::string::npos) << type;
  auto len = error_of([] { UNet2DConditionConfig::from_json_string(R"({"attention_head_dim": [8, 8]})", "cfg"); });
  EXPECT_NE(len.find("'attention_head_dim'"), std::string::npos) << len;
  auto div = error_of([] { UNet2DConditionConfig::from_json_string(R"({"attention_head_dim": 7})", "cfg"); });
  EXPECT_NE(div.find("7 heads"), std::string::npos) << div;
  auto json = error_of([] { UNet2DConditionConfig::from_json_string("{", "cfg"); });
  EXPECT_NE(json.find("cfg: invalid JSON"), std::string::npos) << json;
}

TEST(UNetLoad, MissingConfigAndCheckpointNameTheFile) {
  auto dir = test::temp_dir("unet-missing");
  auto msg = error_of([&] { UNet2DConditionModel::from_pretrained(dir); });
  EXPECT_NE(msg.find((dir / "config.json").string()), std::string::npos) << msg;
  std::ofstream(dir / "config.json") << unet_json();
  msg = error_of([&] { UNet2DConditionModel::from_pretrained(dir); });
  EXPECT_NE(msg.find("diffusion_pytorch_model.safetensors"), std::string::npos) << msg;
  auto vmsg = error_of([&] { AutoencoderKL::from_pretrained(dir / "nope"); });
  EXPECT_NE(vmsg.find("config.json"), std::string::npos) << vmsg;
}

TEST(UNetLoad, StrictLoadingReportsMissingExtraAndMisshapedKeys) {
  UNet2DConditionConfig c = UNet2DConditionConfig::from_json_string(unet_json(), "mem");
  auto model = UNet2DConditionModel::from_config(c, 0);
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  for (const auto& p : model.module().named_parameters()) {
    if (p.key() == "conv_in.bias") continue;                                          // missing
    if (p.key() == "conv_out.weight") {
      tensors.emplace_back(p.key(), torch::zeros({4, 16, 1, 1}));                      // wrong shape
      continue;
    }
    tensors.emplace_back(p.key(), p.value().detach());
  }
  tensors.emplace_back("mid_block.attentions.0.extra.weight", torch::zeros({2}));      // unexpected
  auto dir = test::temp_dir("unet-strict");
  std::ofstream(dir / "config.json") << unet_json();
  write_safetensors(dir / "diffusion_pytorch_model.safetensors", tensors);
  auto msg = error_of([&] { UNet2DConditionModel::from_pretrained(dir); });
  EXPECT_NE(msg.find("conv_in.bias"), std::string::npos) << msg;
  EXPECT_NE(msg.find("conv_out.weight"), std::string::npos) << msg;
  EXPECT_NE(msg.find("mid_block.attentions.0.extra.weight"), std::string::npos) << msg;
  EXPECT_NE(msg.find("diffusion_pytorch_model.safetensors"), std::string::npos) << msg;

  // The complete set loads and reproduces the model.
  tensors.clear();
  for (const auto& p : model.module().named_parameters()) tensors.emplace_back(p.key(), p.value().detach());
  write_safetensors(dir / "diffusion_pytorch_model.safetensors", tensors);
  auto loaded = UNet2DConditionModel::from_pretrained(dir);
  torch::NoGradGuard no_grad;
  auto x = torch::randn({1, 4, 16, 16}), e = torch::randn({1, 7, 32});
  EXPECT_TRUE(torch::equal(loaded.forward(x, 10, e), model.forward(x, 10, e)));
}

}  // namespace
}  // namespace dragd3d
