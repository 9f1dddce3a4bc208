// Loading errors on model folders the test writes: each a one-line ModelLoadError naming the
// file and the key. A random tiny CLIP text encoder is saved, then broken one way at a time.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/diffusion/unet_2d_condition.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

constexpr const char* kConfig = R"({"architectures": ["CLIPTextModel"], "hidden_act": "gelu", "hidden_size": 8,
  "intermediate_size": 16, "max_position_embeddings": 77, "num_attention_heads": 2, "num_hidden_layers": 1,
  "vocab_size": 20})";

using Tensors = std::vector<std::pair<std::string, at::Tensor>>;

Tensors random_state() {
  CLIPTextConfig c;
  c.hidden_act = "gelu";
  c.hidden_size = 8;
  c.intermediate_size = 16;
  c.num_attention_heads = 2;
  c.num_hidden_layers = 1;
  c.vocab_size = 20;
  auto m = CLIPTextModel::from_config(c, 1);
  Tensors t;
  for (const auto& p : m.module().named_parameters()) t.emplace_back(p.key(), p.value().detach().clone());
  return t;
}

fs::path write_model(const std::string& name, const Tensors& tensors, bool config = true) {
  auto dir = test::temp_dir("loaderr-" + name);
  if (config) std::ofstream(dir / "config.json") << kConfig;
  write_safetensors(dir / "model.safetensors", tensors);
  return dir;
}

std::string load_error(const fs::path& dir) {
  try {
    CLIPTextModel::from_pretrained(dir);
  } catch (const ModelLoadError& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    EXPECT_NE(msg.find(dir.string()), std::string::npos) << "message must name the file: " << msg;
    return msg;
  }
  ADD_FAILURE() << "no ModelLoadError for " << dir;
  return "";
}

void replace(Tensors& t, const std::string& key, const at::Tensor& value) {
  for (auto& [k, v] : t)
    if (k == key) v = value;
}

TEST(LoadErrors, ValidModelLoads) {
  auto t = random_state();
  t.emplace_back("text_model.embeddings.position_ids", torch::arange(77).unsqueeze(0));  // int64, accepted
  EXPECT_NO_THROW(CLIPTextModel::from_pretrained(write_model("valid", t)));
}

TEST(LoadErrors, TruncatedSafetensors) {
  auto dir = write_model("truncated", random_state());
  const auto p = dir / "model.safetensors";
  fs::resize_file(p, fs::file_size(p) - 64);
  auto msg = load_error(dir);
  EXPECT_NE(msg.find("model.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find("past the end"), std::string::npos) << msg;
  EXPECT_NE(msg.find("'text_model."), std::string::npos) << "names the tensor: " << msg;
}

TEST(LoadErrors, HeaderOffsetPastTheEnd) {
  auto dir = test::temp_dir("loaderr-offset");
  std::ofstream(dir / "config.json") << kConfig;
  const std::string header = R"({"text_model.final_layer_norm.weight":{"dtype":"F32","shape":[8],"data_offsets":[4096,4128]}})";
  std::ofstream os(dir / "model.safetensors", std::ios::binary);
  const uint64_t n = header.size();
  for (int i = 0; i < 8; ++i) os.put(static_cast<char>((n >> (8 * i)) & 0xff));
  os << header << std::string(32, '\0');
  os.close();
  auto msg = load_error(dir);
  EXPECT_NE(msg.find("'text_model.final_layer_norm.weight'"), std::string::npos) << msg;
  EXPECT_NE(msg.find("past the end"), std::string::npos) << msg;
}

TEST(LoadErrors, WrongDtype) {
  auto t = random_state();
  replace(t, "text_model.final_layer_norm.bias", torch::zeros({8}, torch::kInt64));
  auto msg = load_error(write_model("dtype", t));
  EXPECT_NE(msg.find("text_model.final_layer_norm.bias (dtype I64"), std::string::npos) << msg;
}

TEST(LoadErrors, MissingExtraAndWrongShapeAllInOneMessage) {
  auto t = random_state();
  t.erase(std::remove_if(t.begin(), t.end(), [](auto& kv) { return kv.first == "text_model.final_layer_norm.weight"; }), t.end());
  t.emplace_back("text_model.encoder.layers.1.mlp.fc1.weight", torch::zeros({16, 8}));
  replace(t, "text_model.encoder.layers.0.mlp.fc1.weight", torch::zeros({16, 9}));
  auto msg = load_error(write_model("keys", t));
  EXPECT_NE(msg.find("missing key(s): text_model.final_layer_norm.weight"), std::string::npos) << msg;
  EXPECT_NE(msg.find("unexpected key(s): text_model.encoder.layers.1.mlp.fc1.weight"), std::string::npos) << msg;
  EXPECT_NE(msg.find("text_model.encoder.layers.0.mlp.fc1.weight (checkpoint [16, 9], module [16, 8])"), std::string::npos)
      << msg;
}

TEST(LoadErrors, MissingConfigJson) {
  auto msg = load_error(write_model("noconfig", random_state(), /*config=*/false));
  EXPECT_NE(msg.find("config.json"), std::string::npos) << msg;
}

TEST(LoadErrors, BadConfigField) {
  auto dir = write_model("badact", random_state());
  std::ofstream(dir / "config.json") << R"({"hidden_act": "swish", "hidden_size": 8})";
  auto msg = load_error(dir);
  EXPECT_NE(msg.find("hidden_act"), std::string::npos) << msg;
}

TEST(LoadErrors, UnknownUNetBlockType) {
  // The UNet config parser (diffusion-unet's) rejects a block type it does not implement.
  const std::string json = R"({"down_block_types": ["CrossAttnDownBlock2D", "FancyDownBlock3D"],
    "up_block_types": ["UpBlock2D", "CrossAttnUpBlock2D"], "block_out_channels": [8, 16], "norm_num_groups": 4, "attention_head_dim": 2})";
  try {
    UNet2DConditionConfig::from_json_string(json, "generated/unet/config.json");
    FAIL() << "expected ModelLoadError";
  } catch (const ModelLoadError& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find("generated/unet/config.json"), std::string::npos) << msg;
    EXPECT_NE(msg.find("FancyDownBlock3D"), std::string::npos) << msg;
  }
}

}  // namespace
}  // namespace dragd3d
