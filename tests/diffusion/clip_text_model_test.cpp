// CLIPTextModel against the golden transformers outputs of both tiny text encoders (gelu and
// quick_gelu), and structural checks on random weights.
#include "dragd3d/diffusion/clip_text_model.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

fs::path golden() { return test::golden_sd_dir(); }

void check(const std::string& model) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  const auto results = check_case(golden() / "models" / model, golden() / "cases" / ("text_encoder_" + model + ".safetensors"));
  ASSERT_EQ(results.size(), 2u + 4u + 2u);  // last, pooled, 4 hidden states, random last + pooled
  for (const auto& r : results) {
    EXPECT_TRUE(r.passed()) << model << " " << r.name << ": " << r.rel_error;
    EXPECT_LE(r.rel_error, 1e-5) << r.name;
  }
}

TEST(CLIPTextModel, GoldenTinySd2Gelu) { check("tiny-sd2"); }
TEST(CLIPTextModel, GoldenTinySd15QuickGeluWithPositionIds) { check("tiny-sd15"); }

TEST(CLIPTextModel, ConfigFromJson) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  const auto c = CLIPTextConfig::from_json_file(golden() / "models/tiny-sd15/text_encoder/config.json");
  EXPECT_EQ(c.hidden_size, 32);
  EXPECT_EQ(c.num_hidden_layers, 3);
  EXPECT_EQ(c.hidden_act, "quick_gelu");
  EXPECT_EQ(c.vocab_size, 610);
}

TEST(CLIPTextModel, CausalAndPooledAtArgmax) {
  CLIPTextConfig c;
  c.vocab_size = 50;
  c.hidden_size = 16;
  c.intermediate_size = 32;
  c.num_hidden_layers = 2;
  c.num_attention_heads = 2;
  c.max_position_embeddings = 8;
  auto m = CLIPTextModel::from_config(c, 3);
  torch::NoGradGuard ng;
  auto ids = torch::tensor({1, 2, 49, 3, 4, 5}, torch::kInt64).unsqueeze(0);
  auto ids2 = ids.clone();
  ids2[0][4] = 7;  // a later token must not change earlier positions (causal mask)
  auto a = m.forward(ids, true), b = m.forward(ids2);
  EXPECT_TRUE(torch::allclose(a.last_hidden_state.slice(1, 0, 4), b.last_hidden_state.slice(1, 0, 4)));
  EXPECT_FALSE(torch::allclose(a.last_hidden_state.slice(1, 4, 5), b.last_hidden_state.slice(1, 4, 5)));
  EXPECT_TRUE(torch::equal(a.pooler_output, a.last_hidden_state[0][2].unsqueeze(0)));  // argmax(ids) = 2
  EXPECT_EQ(a.hidden_states.size(), 3u);
  EXPECT_TRUE(torch::isfinite(a.last_hidden_state).all().item<bool>());
}

TEST(CLIPTextModel, Sd21BaseArchitectureFacts) {
  const auto c = CLIPTextConfig::sd21_base();
  EXPECT_EQ(c.num_hidden_layers, 23);
  EXPECT_EQ(c.hidden_size, 1024);
  EXPECT_EQ(c.num_attention_heads, 16);
  EXPECT_EQ(c.hidden_act, "gelu");
}

}  // namespace
}  // namespace dragd3d
