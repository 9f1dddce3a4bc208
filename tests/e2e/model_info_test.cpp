// `dragd3d model-info` on the real SD 2.1-base, SD 2.1-768-v and SD 1.5 single-file key sets,
// built here from the public architecture facts as safetensors headers over sparse files (shapes
// only: no GBs written, and model-info reads no weights); single files through model-check and
// txt2img; and the one-line errors (exit 1, nothing written) for files that are not SD 1.x / 2.x.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "dragd3d/diffusion/safetensors.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using Shape = std::vector<int64_t>;
using KeyShapes = std::vector<std::pair<std::string, Shape>>;

// ---- the original (LDM) key sets, from the LDM code's structure and the public configs ----------

struct Family {
  int64_t context_dim;  // 768 (SD 1.x, CLIP ViT-L) or 1024 (SD 2.x, OpenCLIP ViT-H)
  bool linear_proj;     // use_linear_in_transformer
  bool open_clip;
};

void resblock(KeyShapes& k, const std::string& p, int64_t cin, int64_t cout, int64_t temb) {
  k.push_back({p + "in_layers.0.weight", {cin}});
  k.push_back({p + "in_layers.0.bias", {cin}});
  k.push_back({p + "in_layers.2.weight", {cout, cin, 3, 3}});
  k.push_back({p + "in_layers.2.bias", {cout}});
  k.push_back({p + "emb_layers.1.weight", {cout, temb}});
  k.push_back({p + "emb_layers.1.bias", {cout}});
  k.push_back({p + "out_layers.0.weight", {cout}});
  k.push_back({p + "out_layers.0.bias", {cout}});
  k.push_back({p + "out_layers.3.weight", {cout, cout, 3, 3}});
  k.push_back({p + "out_layers.3.bias", {cout}});
  if (cin != cout) {
    k.push_back({p + "skip_connection.weight", {cout, cin, 1, 1}});
    k.push_back({p + "skip_connection.bias", {cout}});
  }
}

void spatial_transformer(KeyShapes& k, const std::string& p, int64_t c, const Family& f) {
  const Shape proj = f.linear_proj ? Shape{c, c} : Shape{c, c, 1, 1};
  k.push_back({p + "norm.weight", {c}});
  k.push_back({p + "norm.bias", {c}});
  k.push_back({p + "proj_in.weight", proj});
  k.push_back({p + "proj_in.bias", {c}});
  const std::string b = p + "transformer_blocks.0.";
  for (const char* n : {"norm1", "norm2", "norm3"}) {
    k.push_back({b + n + ".weight", {c}});
    k.push_back({b + n + ".bias", {c}});
  }
  for (const char* a : {"attn1", "attn2"}) {
    const int64_t kv = std::string(a) == "attn1" ? c : f.context_dim;
    k.push_back({b + a + ".to_q.weight", {c, c}});
    k.push_back({b + a + ".to_k.weight", {c, kv}});
    k.push_back({b + a + ".to_v.weight", {c, kv}});
    k.push_back({b + a + ".to_out.0.weight", {c, c}});
    k.push_back({b + a + ".to_out.0.bias", {c}});
  }
  k.push_back({b + "ff.net.0.proj.weight", {8 * c, c}});  // GEGLU: 2 × 4c
  k.push_back({b + "ff.net.0.proj.bias", {8 * c}});
  k.push_back({b + "ff.net.2.weight", {c, 4 * c}});
  k.push_back({b + "ff.net.2.bias", {c}});
  k.push_back({p + "proj_out.weight", proj});
  k.push_back({p + "proj_out.bias", {c}});
}

/// openaimodel.UNetModel: model_channels 320, channel_mult [1, 2, 4, 4], num_res_blocks 2,
/// attention at the first three levels, transformer depth 1.
void unet(KeyShapes& k, const Family& f) {
  const std::string P = "model.diffusion_model.";
  const std::vector<int64_t> ch{320, 640, 1280, 1280};
  const int64_t temb = 1280;
  k.push_back({P + "time_embed.0.weight", {temb, 320}});
  k.push_back({P + "time_embed.0.bias", {temb}});
  k.push_back({P + "time_embed.2.weight", {temb, temb}});
  k.push_back({P + "time_embed.2.bias", {temb}});
  k.push_back({P + "input_blocks.0.0.weight", {320, 4, 3, 3}});
  k.push_back({P + "input_blocks.0.0.bias", {320}});
  std::vector<int64_t> skips{320};
  int64_t cur = 320, n = 1;
  for (size_t level = 0; level < 4; ++level) {
    for (int j = 0; j < 2; ++j, ++n) {
      const std::string b = P + "input_blocks." + std::to_string(n) + ".";
      resblock(k, b + "0.", cur, ch[level], temb);
      cur = ch[level];
      if (level < 3) spatial_transformer(k, b + "1.", cur, f);
      skips.push_back(cur);
    }
    if (level < 3) {
      const std::string b = P + "input_blocks." + std::to_string(n++) + ".0.op.";
      k.push_back({b + "weight", {cur, cur, 3, 3}});
      k.push_back({b + "bias", {cur}});
      skips.push_back(cur);
    }
  }
  resblock(k, P + "middle_block.0.", cur, cur, temb);
  spatial_transformer(k, P + "middle_block.1.", cur, f);
  resblock(k, P + "middle_block.2.", cur, cur, temb);
  n = 0;
  for (int level = 3; level >= 0; --level) {
    for (int j = 0; j < 3; ++j, ++n) {
      const std::string b = P + "output_blocks." + std::to_string(n) + ".";
      const int64_t skip = skips.back();
      skips.pop_back();
      resblock(k, b + "0.", cur + skip, ch[static_cast<size_t>(level)], temb);
      cur = ch[static_cast<size_t>(level)];
      const bool attn = level < 3;
      if (attn) spatial_transformer(k, b + "1.", cur, f);
      if (level > 0 && j == 2) {
        k.push_back({b + (attn ? "2" : "1") + ".conv.weight", {cur, cur, 3, 3}});
        k.push_back({b + (attn ? "2" : "1") + ".conv.bias", {cur}});
      }
    }
  }
  k.push_back({P + "out.0.weight", {320}});
  k.push_back({P + "out.0.bias", {320}});
  k.push_back({P + "out.2.weight", {4, 320, 3, 3}});
  k.push_back({P + "out.2.bias", {4}});
}

void vae_resnet(KeyShapes& k, const std::string& p, int64_t cin, int64_t cout) {
  k.push_back({p + "norm1.weight", {cin}});
  k.push_back({p + "norm1.bias", {cin}});
  k.push_back({p + "conv1.weight", {cout, cin, 3, 3}});
  k.push_back({p + "conv1.bias", {cout}});
  k.push_back({p + "norm2.weight", {cout}});
  k.push_back({p + "norm2.bias", {cout}});
  k.push_back({p + "conv2.weight", {cout, cout, 3, 3}});
  k.push_back({p + "conv2.bias", {cout}});
  if (cin != cout) {
    k.push_back({p + "nin_shortcut.weight", {cout, cin, 1, 1}});
    k.push_back({p + "nin_shortcut.bias", {cout}});
  }
}

void vae_mid(KeyShapes& k, const std::string& p, int64_t c) {
  vae_resnet(k, p + "mid.block_1.", c, c);
  k.push_back({p + "mid.attn_1.norm.weight", {c}});
  k.push_back({p + "mid.attn_1.norm.bias", {c}});
  for (const char* n : {"q", "k", "v", "proj_out"}) {
    k.push_back({p + "mid.attn_1." + n + ".weight", {c, c, 1, 1}});
    k.push_back({p + "mid.attn_1." + n + ".bias", {c}});
  }
  vae_resnet(k, p + "mid.block_2.", c, c);
}

/// ldm AutoencoderKL: ch 128, ch_mult [1, 2, 4, 4], num_res_blocks 2, z_channels 4.
void vae(KeyShapes& k) {
  const std::string P = "first_stage_model.";
  const std::vector<int64_t> ch{128, 256, 512, 512};
  k.push_back({P + "encoder.conv_in.weight", {128, 3, 3, 3}});
  k.push_back({P + "encoder.conv_in.bias", {128}});
  int64_t cur = 128;
  for (size_t i = 0; i < 4; ++i) {
    for (int j = 0; j < 2; ++j) {
      vae_resnet(k, P + "encoder.down." + std::to_string(i) + ".block." + std::to_string(j) + ".", cur, ch[i]);
      cur = ch[i];
    }
    if (i < 3) {
      k.push_back({P + "encoder.down." + std::to_string(i) + ".downsample.conv.weight", {cur, cur, 3, 3}});
      k.push_back({P + "encoder.down." + std::to_string(i) + ".downsample.conv.bias", {cur}});
    }
  }
  vae_mid(k, P + "encoder.", cur);
  k.push_back({P + "encoder.norm_out.weight", {cur}});
  k.push_back({P + "encoder.norm_out.bias", {cur}});
  k.push_back({P + "encoder.conv_out.weight", {8, cur, 3, 3}});
  k.push_back({P + "encoder.conv_out.bias", {8}});
  k.push_back({P + "quant_conv.weight", {8, 8, 1, 1}});
  k.push_back({P + "quant_conv.bias", {8}});
  k.push_back({P + "post_quant_conv.weight", {4, 4, 1, 1}});
  k.push_back({P + "post_quant_conv.bias", {4}});
  k.push_back({P + "decoder.conv_in.weight", {512, 4, 3, 3}});
  k.push_back({P + "decoder.conv_in.bias", {512}});
  cur = 512;
  vae_mid(k, P + "decoder.", cur);
  for (int i = 3; i >= 0; --i) {
    for (int j = 0; j < 3; ++j) {
      vae_resnet(k, P + "decoder.up." + std::to_string(i) + ".block." + std::to_string(j) + ".", cur,
                 ch[static_cast<size_t>(i)]);
      cur = ch[static_cast<size_t>(i)];
    }
    if (i > 0) {
      k.push_back({P + "decoder.up." + std::to_string(i) + ".upsample.conv.weight", {cur, cur, 3, 3}});
      k.push_back({P + "decoder.up." + std::to_string(i) + ".upsample.conv.bias", {cur}});
    }
  }
  k.push_back({P + "decoder.norm_out.weight", {128}});
  k.push_back({P + "decoder.norm_out.bias", {128}});
  k.push_back({P + "decoder.conv_out.weight", {3, 128, 3, 3}});
  k.push_back({P + "decoder.conv_out.bias", {3}});
}

/// SD 1.x: CLIP ViT-L/14 text model (HF names), 12 layers × 768. SD 2.x: OpenCLIP ViT-H/14 text
/// tower, 24 blocks × 1024, text_projection and logit_scale.
void text(KeyShapes& k, const Family& f) {
  if (!f.open_clip) {
    const std::string P = "cond_stage_model.transformer.text_model.";
    k.push_back({P + "embeddings.token_embedding.weight", {49408, 768}});
    k.push_back({P + "embeddings.position_embedding.weight", {77, 768}});
    for (int l = 0; l < 12; ++l) {
      const std::string b = P + "encoder.layers." + std::to_string(l) + ".";
      for (const char* n : {"q_proj", "k_proj", "v_proj", "out_proj"}) {
        k.push_back({b + "self_attn." + n + ".weight", {768, 768}});
        k.push_back({b + "self_attn." + n + ".bias", {768}});
      }
      for (const char* n : {"layer_norm1", "layer_norm2"}) {
        k.push_back({b + n + ".weight", {768}});
        k.push_back({b + n + ".bias", {768}});
      }
      k.push_back({b + "mlp.fc1.weight", {3072, 768}});
      k.push_back({b + "mlp.fc1.bias", {3072}});
      k.push_back({b + "mlp.fc2.weight", {768, 3072}});
      k.push_back({b + "mlp.fc2.bias", {768}});
    }
    k.push_back({P + "final_layer_norm.weight", {768}});
    k.push_back({P + "final_layer_norm.bias", {768}});
    k.push_back({P + "embeddings.position_ids", {1, 77}});  // int64, as in real SD 1.x files
    return;
  }
  const std::string P = "cond_stage_model.model.";
  k.push_back({P + "token_embedding.weight", {49408, 1024}});
  k.push_back({P + "positional_embedding", {77, 1024}});
  for (int l = 0; l < 24; ++l) {
    const std::string b = P + "transformer.resblocks." + std::to_string(l) + ".";
    for (const char* n : {"ln_1", "ln_2"}) {
      k.push_back({b + n + ".weight", {1024}});
      k.push_back({b + n + ".bias", {1024}});
    }
    k.push_back({b + "attn.in_proj_weight", {3072, 1024}});
    k.push_back({b + "attn.in_proj_bias", {3072}});
    k.push_back({b + "attn.out_proj.weight", {1024, 1024}});
    k.push_back({b + "attn.out_proj.bias", {1024}});
    k.push_back({b + "mlp.c_fc.weight", {4096, 1024}});
    k.push_back({b + "mlp.c_fc.bias", {4096}});
    k.push_back({b + "mlp.c_proj.weight", {1024, 4096}});
    k.push_back({b + "mlp.c_proj.bias", {1024}});
  }
  k.push_back({P + "ln_final.weight", {1024}});
  k.push_back({P + "ln_final.bias", {1024}});
  k.push_back({P + "text_projection", {1024, 1024}});
  k.push_back({P + "logit_scale", {}});
}

/// A float16 safetensors file with these keys: the header is written, the data section is a hole
/// (fs::resize_file makes it sparse), so a 2 GB checkpoint costs a few hundred kB of disk.
void write_header_only(const fs::path& path, const KeyShapes& keys, bool with_extras) {
  nlohmann::ordered_json h;
  h["__metadata__"] = {{"format", "pt"}};
  uint64_t offset = 0;
  auto add = [&](const std::string& key, const Shape& shape, const char* dtype, uint64_t esize) {
    uint64_t n = 1;
    for (auto d : shape) n *= static_cast<uint64_t>(d);
    h[key] = {{"dtype", dtype}, {"shape", shape}, {"data_offsets", {offset, offset + n * esize}}};
    offset += n * esize;
  };
  for (const auto& [k, s] : keys) {
    const bool ids = k.size() > 12 && k.compare(k.size() - 12, 12, "position_ids") == 0;
    add(k, s, ids ? "I64" : "F16", ids ? 8 : 2);
  }
  if (with_extras) {
    for (const char* b : {"betas", "alphas_cumprod", "alphas_cumprod_prev", "sqrt_alphas_cumprod",
                          "sqrt_one_minus_alphas_cumprod", "log_one_minus_alphas_cumprod", "sqrt_recip_alphas_cumprod",
                          "sqrt_recipm1_alphas_cumprod", "posterior_variance", "posterior_log_variance_clipped",
                          "posterior_mean_coef1", "posterior_mean_coef2"})
      add(b, {1000}, "F32", 4);
    add("model_ema.decay", {}, "F32", 4);
    add("model_ema.num_updates", {}, "I64", 8);
  }
  std::string text = h.dump();
  while (text.size() % 8 != 0) text.push_back(' ');
  {
    std::ofstream os(path, std::ios::binary);
    const uint64_t n = text.size();
    for (int i = 0; i < 8; ++i) os.put(static_cast<char>((n >> (8 * i)) & 0xff));
    os << text;
  }
  fs::resize_file(path, 8 + text.size() + offset);
}

KeyShapes sd_keys(const Family& f) {
  KeyShapes k;
  unet(k, f);
  vae(k);
  text(k, f);
  return k;
}

nlohmann::json model_info_json(const fs::path& file) {
  auto r = test::run_command(test::quote(test::dragd3d_binary()) + " model-info " + test::quote(file) + " --json");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  const auto a = r.out.find('{'), b = r.out.rfind('}');
  if (a == std::string::npos || b == std::string::npos) return {};
  return nlohmann::json::parse(r.out.substr(a, b - a + 1));
}

TEST(ModelInfoCli, RealSizeSd21BaseSd21VAndSd15) {
  const auto dir = test::temp_dir("model-info-real");
  const Family sd2{1024, true, true}, sd1{768, false, false};
  const auto base = dir / "v2-1_512-ema-pruned.safetensors", v = dir / "v2-1_768-ema-pruned.safetensors",
             sd15 = dir / "v1-5-pruned-emaonly.safetensors";
  write_header_only(base, sd_keys(sd2), true);
  write_header_only(v, sd_keys(sd2), true);
  write_header_only(sd15, sd_keys(sd1), true);
  EXPECT_GT(fs::file_size(base), 2'000'000'000u) << "the real size, as a sparse file";

  for (const auto& [file, is_v] : {std::make_pair(base, false), std::make_pair(v, true)}) {
    const auto j = model_info_json(file);
    ASSERT_FALSE(j.is_null());
    EXPECT_EQ(j["family"], is_v ? "SD 2.x (768-v)" : "SD 2.x-base (512)") << j.dump(1);
    EXPECT_EQ(j["prediction_type"], is_v ? "v_prediction" : "epsilon");
    EXPECT_EQ(j["dtypes"], nlohmann::json::array({"F16"}));
    EXPECT_EQ(j["unet"]["block_out_channels"], nlohmann::json::array({320, 640, 1280, 1280}));
    EXPECT_EQ(j["unet"]["attention_heads"], nlohmann::json::array({5, 10, 20, 20}));
    EXPECT_EQ(j["unet"]["cross_attention_dim"], 1024);
    EXPECT_EQ(j["unet"]["use_linear_projection"], true);
    EXPECT_EQ(j["unet"]["sample_size"], is_v ? 96 : 64);
    EXPECT_EQ(j["unet"]["parameters"], 865910724);  // diffusers' num_parameters of SD 2.1's UNet
    EXPECT_EQ(j["vae"]["block_out_channels"], nlohmann::json::array({128, 256, 512, 512}));
    EXPECT_EQ(j["vae"]["parameters"], 83653863);
    EXPECT_EQ(j["text_encoder"]["hidden_size"], 1024);
    EXPECT_EQ(j["text_encoder"]["num_attention_heads"], 16);
    EXPECT_EQ(j["text_encoder"]["num_hidden_layers"], 23);
    EXPECT_EQ(j["text_encoder"]["blocks_in_file"], 24);
    EXPECT_EQ(j["text_encoder"]["hidden_act"], "gelu");
    EXPECT_EQ(j["text_encoder"]["parameters"], 340387840);  // 23 blocks run
    const std::string ignored = j["ignored"].dump();
    EXPECT_NE(ignored.find("resblocks.23.* (12 tensors) beyond the 23"), std::string::npos) << ignored;
    EXPECT_NE(ignored.find("text_projection"), std::string::npos) << ignored;
    EXPECT_NE(ignored.find("2 EMA tensors"), std::string::npos) << ignored;
    EXPECT_NE(ignored.find("12 DDPM schedule buffers"), std::string::npos) << ignored;
  }
  const auto j = model_info_json(sd15);
  ASSERT_FALSE(j.is_null());
  EXPECT_EQ(j["family"], "SD 1.x") << j.dump(1);
  EXPECT_EQ(j["prediction_type"], "epsilon");
  EXPECT_EQ(j["unet"]["attention_heads"], nlohmann::json::array({8, 8, 8, 8}));
  EXPECT_EQ(j["unet"]["cross_attention_dim"], 768);
  EXPECT_EQ(j["unet"]["use_linear_projection"], false);
  EXPECT_EQ(j["unet"]["parameters"], 859520964);  // SD 1.5's UNet
  EXPECT_EQ(j["text_encoder"]["hidden_size"], 768);
  EXPECT_EQ(j["text_encoder"]["num_attention_heads"], 12);
  EXPECT_EQ(j["text_encoder"]["num_hidden_layers"], 12);
  EXPECT_EQ(j["text_encoder"]["hidden_act"], "quick_gelu");
  EXPECT_EQ(j["text_encoder"]["parameters"], 123060480);  // CLIP ViT-L/14's text model
  EXPECT_NE(j["tokenizer"]["source"].get<std::string>().find("none found"), std::string::npos);

  // --prediction overrides the file-name guess; the table form names the family.
  auto r = test::run_command(test::quote(test::dragd3d_binary()) + " model-info " + test::quote(base) +
                             " --prediction v");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("SD 2.x (768-v)"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("v_prediction (from --prediction)"), std::string::npos) << r.out;
}

// ---- the tiny single files through the CLI --------------------------------------------------------

fs::path golden() { return test::golden_sd_dir(); }

TEST(ModelInfoCli, TinySingleFileNeedsModelConfig) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto file = golden() / "single-file/tiny-sd2-extras.safetensors";
  auto r = test::run_command(test::quote(test::dragd3d_binary()) + " model-info " + test::quote(file));
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_NE(r.out.find("pass --model-config DIR"), std::string::npos) << r.out;
  r = test::run_command(test::quote(test::dragd3d_binary()) + " model-info " + test::quote(file) + " --model-config " +
                        test::quote(golden() / "models/tiny-sd2"));
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("SD 2.x-base (512) layout, non-standard sizes"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("heads [2, 4, 8, 8]"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("runs 3 of 4 blocks"), std::string::npos) << r.out;
}

TEST(ModelCheckCli, SingleFileWithModelConfigPasses) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  for (const std::string c : {"unet_tiny-sd2", "text_encoder_tiny-sd2"}) {
    auto r = test::run_command(test::quote(test::dragd3d_binary()) + " model-check --model " +
                               test::quote(golden() / "single-file/tiny-sd2-extras.safetensors") + " --model-config " +
                               test::quote(golden() / "models/tiny-sd2") + " --case " +
                               test::quote(golden() / "cases" / (c + ".safetensors")));
    EXPECT_EQ(r.exit_code, 0) << r.out;
    EXPECT_EQ(r.out.find("FAIL"), std::string::npos) << r.out;
  }
}

TEST(Txt2ImgCli, SingleFileMakesTheFoldersImage) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto dir = test::temp_dir("txt2img-single");
  const std::string common = " --prompt 'a cat' --steps 2 --size 64 --seed 3 --out ";
  auto a = test::run_command(test::quote(test::dragd3d_binary()) + " txt2img --model " +
                             test::quote(golden() / "models/tiny-sd2") + common + test::quote(dir / "folder.png"));
  ASSERT_EQ(a.exit_code, 0) << a.out;
  auto b = test::run_command(test::quote(test::dragd3d_binary()) + " txt2img --model " +
                             test::quote(golden() / "single-file/tiny-sd2.safetensors") + " --model-config " +
                             test::quote(golden() / "models/tiny-sd2") + common + test::quote(dir / "single.png"));
  ASSERT_EQ(b.exit_code, 0) << b.out;
  EXPECT_EQ(test::read_text(dir / "folder.png"), test::read_text(dir / "single.png"));
}

// ---- errors: one line, exit 1, nothing written --------------------------------------------------

TEST(SingleFileCli, UnsupportedFilesFailInOneLineAndWriteNothing) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto dir = test::temp_dir("single-errors");
  const auto w = torch::zeros({2, 2});
  write_safetensors(dir / "sdxl.safetensors", {{"conditioner.embedders.1.model.ln_final.weight", w},
                                                {"model.diffusion_model.input_blocks.0.0.weight", w}});
  write_safetensors(dir / "lora.safetensors", {{"lora_unet_mid_block_attentions_0_proj_in.lora_up.weight", w}});
  write_safetensors(dir / "vae.safetensors", {{"encoder.conv_in.weight", w}, {"decoder.conv_in.weight", w}});
  std::vector<std::pair<std::string, at::Tensor>> mixed;
  {
    SafeTensorsFile f(golden() / "single-file/tiny-sd15.safetensors");
    for (const auto& k : f.keys()) mixed.emplace_back(k, f.tensor(k));
  }
  mixed.emplace_back("cond_stage_model.model.ln_final.weight", torch::ones({32}));
  write_safetensors(dir / "mixed.safetensors", mixed);
  fs::copy_file(golden() / "single-file/tiny-sd2.safetensors", dir / "truncated.safetensors");
  fs::permissions(dir / "truncated.safetensors", fs::perms::owner_write, fs::perm_options::add);
  fs::resize_file(dir / "truncated.safetensors", 3'000'000);
  std::ofstream(dir / "bad.ckpt", std::ios::binary) << "PK\x03\x04 not really a zip";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"sdxl.safetensors", "an SDXL checkpoint"},
      {"lora.safetensors", "a LoRA adapter"},
      {"vae.safetensors", "a VAE-only file"},
      {"mixed.safetensors", "mixed prefixes"},
      {"truncated.safetensors", "truncated"},
      {"bad.ckpt", "restricted unpickler cannot read"},
  };
  for (const auto& [file, what] : cases) {
    const auto out = dir / (file + ".png");
    auto r = test::run_command(test::quote(test::dragd3d_binary()) + " txt2img --model " + test::quote(dir / file) +
                               " --model-config " + test::quote(golden() / "models/tiny-sd15") +
                               " --prompt x --steps 1 --size 64 --out " + test::quote(out));
    EXPECT_EQ(r.exit_code, 1) << file << ": " << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << file << ": " << r.out;
    EXPECT_EQ(r.out.rfind("dragd3d: error: " + (dir / file).string() + ": ", 0), 0u) << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << file << ": " << r.out;
    EXPECT_FALSE(fs::exists(out)) << file;
    r = test::run_command(test::quote(test::dragd3d_binary()) + " model-info " + test::quote(dir / file));
    EXPECT_EQ(r.exit_code, 1) << file << ": " << r.out;
    EXPECT_NE(r.out.find(what), std::string::npos) << file << ": " << r.out;
  }
}

}  // namespace
}  // namespace dragd3d
