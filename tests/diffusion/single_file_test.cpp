// Single-file checkpoints (diffusion/single_file.h) against ../shared/golden/sd/single-file: every
// golden case of ../cases through the same check_case path as the diffusers folders, the weights
// bit-identical to the folders', the extras ignored, a float16 copy; the key table in both
// directions on every key (exported from the folders, compared with the golden files, loaded
// back); .ckpt through LibTorch's unpickler; and the one-line errors for what is not supported.
#include "dragd3d/diffusion/single_file.h"

#include <gtest/gtest.h>
#include <torch/serialize.h>
#include <torch/torch.h>

#include <algorithm>
#include <cctype>
#include <cstdio>
#include <fstream>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <functional>
#include <nlohmann/json.hpp>
#include <set>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/safetensors.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

fs::path golden() { return test::golden_sd_dir(); }
fs::path single(const std::string& name) { return golden() / "single-file" / (name + ".safetensors"); }
/// "tiny-sd2-extras" → "tiny-sd2"
std::string base_model(const std::string& file) { return file.substr(0, file.find("-extras")); }

ModelOptions with_config(const std::string& model) {
  ModelOptions o;
  o.model_config = golden() / "models" / model;
  return o;
}

std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const std::exception& e) {
    return e.what();
  }
  return "(no error)";
}

std::vector<std::pair<std::string, at::Tensor>> read_all(const fs::path& path) {
  SafeTensorsFile f(path);
  std::vector<std::pair<std::string, at::Tensor>> out;
  for (const auto& k : f.keys()) out.emplace_back(k, f.tensor(k));
  return out;
}

/// Every parameter and buffer of `a` equals `b`'s bit for bit (after `b` passes through `as`).
void expect_same_weights(torch::nn::Module& a, torch::nn::Module& b, const std::string& what,
                         c10::ScalarType as = torch::kFloat32) {
  auto pa = a.named_parameters(true), pb = b.named_parameters(true);
  ASSERT_EQ(pa.size(), pb.size()) << what;
  size_t compared = 0;
  for (const auto& item : pb) {
    const auto* t = pa.find(item.key());
    ASSERT_NE(t, nullptr) << what << " " << item.key();
    EXPECT_TRUE(torch::equal(*t, item.value().to(as).to(torch::kFloat32))) << what << " " << item.key();
    ++compared;
  }
  EXPECT_GT(compared, 10u) << what;  // not an empty module
}

// ---- every golden case, through check_case, at the cases' own tolerances ----------------------

struct GoldenCase {
  std::string file, case_name;
};

std::vector<GoldenCase> golden_cases() {
  std::vector<GoldenCase> out;
  for (const std::string f : {"tiny-sd2", "tiny-sd2-extras"})
    for (const std::string c : {"text_encoder_tiny-sd2", "unet_tiny-sd2", "vae_tiny-sd2", "pipeline_tiny-sd2",
                                "sds_step_tiny-sd2", "scheduler_sd21base", "tokenizer_tiny"})
      out.push_back({f, c});
  for (const std::string f : {"tiny-sd15", "tiny-sd15-extras"})
    for (const std::string c : {"text_encoder_tiny-sd15", "unet_tiny-sd15", "vae_tiny-sd15"}) out.push_back({f, c});
  return out;
}

class SingleFileGolden : public ::testing::TestWithParam<GoldenCase> {};

TEST_P(SingleFileGolden, ReproducesTheCaseLikeTheDiffusersFolder) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto& p = GetParam();
  const std::string ext = p.case_name.rfind("tokenizer_", 0) == 0 ? ".json" : ".safetensors";
  const auto case_file = golden() / "cases" / (p.case_name + ext);
  const auto source = ModelSource::open(single(p.file).string(), with_config(base_model(p.file)));
  ASSERT_NE(source.single_file(), nullptr);
  const auto results = check_case(source, case_file);
  const auto folder = check_case(golden() / "models" / base_model(p.file), case_file);
  ASSERT_EQ(results.size(), folder.size()) << "the same outputs are checked";
  double worst = 0;
  for (size_t i = 0; i < results.size(); ++i) {
    EXPECT_EQ(results[i].name, folder[i].name);
    EXPECT_TRUE(results[i].passed()) << p.file << " " << results[i].name << " " << results[i].rel_error << " > "
                                     << results[i].tolerance;
    worst = std::max(worst, results[i].rel_error);
  }
  std::printf("%s on %s: %zu outputs, worst max|d|/max|golden| = %.2e\n", p.file.c_str(), p.case_name.c_str(),
              results.size(), worst);
}

INSTANTIATE_TEST_SUITE_P(AllCases, SingleFileGolden, ::testing::ValuesIn(golden_cases()),
                         [](const ::testing::TestParamInfo<GoldenCase>& info) {
                           std::string n = info.param.file + "_" + info.param.case_name;
                           for (auto& ch : n)
                             if (!std::isalnum(static_cast<unsigned char>(ch))) ch = '_';
                           return n;
                         });

// ---- the weights, bit for bit; what the extras add is ignored and said ------------------------

TEST(SingleFile, WeightsAreBitIdenticalToTheDiffusersFolders) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  for (const std::string f : {"tiny-sd2", "tiny-sd2-extras", "tiny-sd15", "tiny-sd15-extras"}) {
    const auto dir = golden() / "models" / base_model(f);
    const auto ckpt = SingleFileCheckpoint::open(single(f), with_config(base_model(f)));
    expect_same_weights(ckpt->unet().module(), UNet2DConditionModel::from_pretrained(dir / "unet").module(), f + " unet");
    expect_same_weights(ckpt->vae().module(), AutoencoderKL::from_pretrained(dir / "vae").module(), f + " vae");
    expect_same_weights(ckpt->text_encoder().module(), CLIPTextModel::from_pretrained(dir / "text_encoder").module(),
                        f + " text_encoder");
  }
}

TEST(SingleFile, ExtrasAreIgnoredAndSaid) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  // tiny-sd2-extras: 12 DDPM buffers, the 4th text block (12 tensors), text_projection, logit_scale.
  const auto e2_file = SingleFileCheckpoint::open(single("tiny-sd2-extras"), with_config("tiny-sd2"));
  const auto& e2 = e2_file->info();
  EXPECT_EQ(e2.ignored_tensors, 26);
  EXPECT_EQ(e2.text_blocks_in_file, 4);
  EXPECT_EQ(e2.text_encoder.num_hidden_layers, 3);
  const std::string said = fmt::format("{}", fmt::join(e2.ignored, " | "));
  EXPECT_NE(said.find("12 DDPM schedule buffers"), std::string::npos) << said;
  EXPECT_NE(said.find("cond_stage_model.model.transformer.resblocks.3.* (12 tensors) beyond the 3"), std::string::npos)
      << said;
  EXPECT_NE(said.find("cond_stage_model.model.text_projection"), std::string::npos) << said;
  EXPECT_NE(said.find("cond_stage_model.model.logit_scale"), std::string::npos) << said;
  const auto p2_file = SingleFileCheckpoint::open(single("tiny-sd2"), with_config("tiny-sd2"));
  const auto& p2 = p2_file->info();
  EXPECT_EQ(p2.ignored_tensors, 0);
  EXPECT_EQ(p2.text_blocks_in_file, 3);
  // tiny-sd15-extras: the DDPM buffers and position_ids.
  const auto e15_file = SingleFileCheckpoint::open(single("tiny-sd15-extras"), with_config("tiny-sd15"));
  const auto& e15 = e15_file->info();
  EXPECT_EQ(e15.ignored_tensors, 13);
  EXPECT_EQ(e15.text_layout, ldm::TextLayout::clip);
  EXPECT_EQ(SingleFileCheckpoint::open(single("tiny-sd15"), with_config("tiny-sd15"))->info().ignored_tensors, 1);
  // Tokenizer from --model-config's tokenizer/.
  EXPECT_EQ(p2.tokenizer_dir, golden() / "models/tiny-sd2/tokenizer");
}

TEST(SingleFile, RunningTheExtraTextBlockWouldBeCaught) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  // A config that runs all 4 blocks of tiny-sd2-extras loads (the block is there) but misses the
  // golden: the layer count comes from the config, not from the file, and the golden's hidden
  // states (embeddings + 3 layers) then disagree with the model's in number.
  const auto dir = test::temp_dir("sf-4blocks");
  fs::create_directories(dir / "text_encoder");
  auto j = nlohmann::json::parse(std::ifstream(golden() / "models/tiny-sd2/text_encoder/config.json"));
  j["num_hidden_layers"] = 4;
  std::ofstream(dir / "text_encoder/config.json") << j.dump();
  for (const char* sub : {"unet", "vae", "scheduler", "tokenizer"})
    fs::copy(golden() / "models/tiny-sd2" / sub, dir / sub, fs::copy_options::recursive);
  ModelOptions o;
  o.model_config = dir;
  const auto source = ModelSource::open(single("tiny-sd2-extras").string(), o);
  try {
    check_case(source, golden() / "cases/text_encoder_tiny-sd2.safetensors");
    ADD_FAILURE() << "a 4-block text encoder passed the 3-block golden";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("hidden_states has 4 entries, the model gives 5"), std::string::npos) << e.what();
  }
}

TEST(SingleFile, Float16CopyLoadsIntoFloat32AndAgreesWithinFloat16Tolerance) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  auto tensors = read_all(single("tiny-sd2"));
  for (auto& [k, t] : tensors)
    if (t.is_floating_point()) t = t.to(torch::kFloat16);
  const auto path = test::temp_dir("sf-f16") / "tiny-sd2-fp16.safetensors";
  write_safetensors(path, tensors);
  const auto source = ModelSource::open(path.string(), with_config("tiny-sd2"));
  EXPECT_EQ(source.single_file()->info().dtypes, std::vector<std::string>{"F16"});
  // The weights are the folder's rounded to float16, held in float32.
  const auto dir = golden() / "models/tiny-sd2";
  expect_same_weights(source.unet().module(), UNet2DConditionModel::from_pretrained(dir / "unet").module(), "unet",
                      torch::kFloat16);
  EXPECT_EQ(source.unet().dtype(), torch::kFloat32);
  for (const std::string c : {"text_encoder_tiny-sd2", "unet_tiny-sd2", "vae_tiny-sd2"}) {
    double worst = 0;
    for (const auto& r : check_case(source, golden() / "cases" / (c + ".safetensors"))) {
      EXPECT_LE(r.rel_error, 1e-2) << c << " " << r.name;
      worst = std::max(worst, r.rel_error);
    }
    EXPECT_GT(worst, 1e-5) << c << ": float16 weights must differ from the float32 goldens somewhere";
    std::printf("float16 copy on %s: worst max|d|/max|golden| = %.2e\n", c.c_str(), worst);
  }
}

// ---- the key table in both directions, on every key ---------------------------------------------

TEST(SingleFileMapping, ExportOfTheFoldersIsTheGoldenFileAndLoadsBackIdentically) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  for (const auto& [model, layout] : {std::make_pair(std::string("tiny-sd2"), ldm::TextLayout::open_clip),
                                      std::make_pair(std::string("tiny-sd15"), ldm::TextLayout::clip)}) {
    const auto dir = golden() / "models" / model;
    const auto unet = UNet2DConditionModel::from_pretrained(dir / "unet");
    const auto vae = AutoencoderKL::from_pretrained(dir / "vae");
    const auto text = CLIPTextModel::from_pretrained(dir / "text_encoder");
    // diffusers → LDM: the same keys, dtypes, shapes and bytes as diffusers' own export script.
    const auto exported = to_single_file_state_dict(unet, vae, text, layout);
    SafeTensorsFile ref(single(model));
    std::set<std::string> keys;
    for (const auto& [k, t] : exported) {
      keys.insert(k);
      ASSERT_TRUE(ref.contains(k)) << model << ": exported key '" << k << "' is not in the golden file";
      const auto g = ref.tensor(k);
      EXPECT_EQ(t.scalar_type(), g.scalar_type()) << k;
      EXPECT_EQ(t.sizes(), g.sizes()) << k;
      EXPECT_TRUE(torch::equal(t, g)) << k;
    }
    EXPECT_EQ(keys.size(), exported.size()) << "no key exported twice";
    EXPECT_EQ(keys.size(), ref.keys().size()) << model << ": every key of the golden file is exported";
    // LDM → diffusers: loading the export gives the folder's tensors.
    const auto back = SingleFileCheckpoint::from_tensors(exported, "export-of-" + model, with_config(model));
    expect_same_weights(back->unet().module(), unet.module(), model + " unet");
    expect_same_weights(back->vae().module(), vae.module(), model + " vae");
    expect_same_weights(back->text_encoder().module(), text.module(), model + " text_encoder");
    std::printf("%s: %zu keys exported, equal to the golden file, loaded back identically\n", model.c_str(),
                keys.size());
  }
}

TEST(SingleFileMapping, RandomWeightsRoundTripAtSdSizes) {
  // The table on a 3-level UNet without attention in its last level and a 3-level VAE (other
  // layouts than the tiny models'): export then load back gives identical tensors.
  UNet2DConditionConfig u;
  u.block_out_channels = {16, 32, 32};
  u.down_block_types = {"CrossAttnDownBlock2D", "CrossAttnDownBlock2D", "DownBlock2D"};
  u.up_block_types = {"UpBlock2D", "CrossAttnUpBlock2D", "CrossAttnUpBlock2D"};
  u.transformer_layers_per_block = {2, 1, 1};
  u.attention_head_dim = {2, 2, 2};
  u.layers_per_block = 1;
  u.norm_num_groups = 8;
  u.cross_attention_dim = 24;
  u.use_linear_projection = true;
  AutoencoderKLConfig v;
  v.block_out_channels = {8, 16, 16};
  v.down_block_types.assign(3, "DownEncoderBlock2D");
  v.up_block_types.assign(3, "UpDecoderBlock2D");
  v.layers_per_block = 1;
  v.norm_num_groups = 4;
  CLIPTextConfig t;
  t.vocab_size = 100;
  t.hidden_size = 24;
  t.intermediate_size = 48;
  t.num_hidden_layers = 2;
  t.num_attention_heads = 2;
  t.hidden_act = "gelu";
  const auto unet = UNet2DConditionModel::from_config(u, 1);
  const auto vae = AutoencoderKL::from_config(v, 2);
  const auto text = CLIPTextModel::from_config(t, 3);
  const auto dir = test::temp_dir("sf-random");
  auto write_config = [&](const std::string& sub, const nlohmann::json& j) {
    fs::create_directories(dir / sub);
    std::ofstream(dir / sub / "config.json") << j.dump();
  };
  write_config("unet", {{"block_out_channels", u.block_out_channels}, {"down_block_types", u.down_block_types},
                        {"up_block_types", u.up_block_types}, {"transformer_layers_per_block", u.transformer_layers_per_block},
                        {"attention_head_dim", u.attention_head_dim}, {"layers_per_block", 1}, {"norm_num_groups", 8},
                        {"cross_attention_dim", 24}, {"use_linear_projection", true}});
  write_config("vae", {{"block_out_channels", v.block_out_channels}, {"down_block_types", v.down_block_types},
                       {"up_block_types", v.up_block_types}, {"layers_per_block", 1}, {"norm_num_groups", 4}});
  write_config("text_encoder", {{"vocab_size", 100}, {"hidden_size", 24}, {"intermediate_size", 48},
                                {"num_hidden_layers", 2}, {"num_attention_heads", 2}, {"hidden_act", "gelu"}});
  ModelOptions o;
  o.model_config = dir;
  for (const auto layout : {ldm::TextLayout::open_clip, ldm::TextLayout::clip}) {
    const auto exported = to_single_file_state_dict(unet, vae, text, layout);
    const auto back = SingleFileCheckpoint::from_tensors(exported, "random", o);
    expect_same_weights(back->unet().module(), unet.module(), "unet");
    expect_same_weights(back->vae().module(), vae.module(), "vae");
    expect_same_weights(back->text_encoder().module(), text.module(), "text_encoder");
  }
}

// ---- .ckpt through LibTorch's unpickler ---------------------------------------------------------

TEST(SingleFileCkpt, ZipPickleLoadsLikeTheSafetensors) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  c10::impl::GenericDict sd(c10::StringType::get(), c10::TensorType::get());
  for (const auto& [k, t] : read_all(single("tiny-sd2-extras"))) sd.insert(k, t);
  c10::impl::GenericDict root(c10::StringType::get(), c10::AnyType::get());
  root.insert("state_dict", sd);
  root.insert("global_step", int64_t{1234});
  const auto bytes = torch::pickle_save(root);
  const auto path = test::temp_dir("sf-ckpt") / "tiny-sd2.ckpt";
  std::ofstream(path, std::ios::binary).write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
  const auto ckpt = SingleFileCheckpoint::open(path, with_config("tiny-sd2"));
  EXPECT_EQ(ckpt->info().format, "ckpt");
  EXPECT_EQ(ckpt->info().ignored_tensors, 26);
  const auto dir = golden() / "models/tiny-sd2";
  expect_same_weights(ckpt->unet().module(), UNet2DConditionModel::from_pretrained(dir / "unet").module(), "unet");
  expect_same_weights(ckpt->text_encoder().module(), CLIPTextModel::from_pretrained(dir / "text_encoder").module(),
                      "text_encoder");
}

// ---- errors: one line, what was found and what is supported -------------------------------------

void expect_one_line_error(const std::function<void()>& f, const std::vector<std::string>& parts) {
  const auto msg = error_of(f);
  EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  for (const auto& p : parts) EXPECT_NE(msg.find(p), std::string::npos) << "'" << p << "' not in: " << msg;
}

std::shared_ptr<const SingleFileCheckpoint> from(std::vector<std::pair<std::string, at::Tensor>> t,
                                                 const ModelOptions& o = {}) {
  return SingleFileCheckpoint::from_tensors(std::move(t), "x.safetensors", o);
}

TEST(SingleFileErrors, OtherFamiliesAndPartialFiles) {
  const auto w = torch::zeros({4, 4});
  expect_one_line_error([&] { from({{"conditioner.embedders.0.transformer.text_model.final_layer_norm.weight", w},
                                    {"model.diffusion_model.input_blocks.0.0.weight", w}}); },
                        {"x.safetensors: an SDXL checkpoint", "not supported", "Stable Diffusion 1.x / 2.x"});
  expect_one_line_error([&] { from({{"lora_unet_down_blocks_0_attentions_0_proj_in.lora_down.weight", w},
                                    {"lora_unet_down_blocks_0_attentions_0_proj_in.alpha", w}}); },
                        {"a LoRA adapter", "not a whole model", "model.diffusion_model.*"});
  expect_one_line_error([&] { from({{"encoder.conv_in.weight", w}, {"decoder.conv_out.weight", w}}); },
                        {"a VAE-only file (2 VAE tensors", "cond_stage_model.model.* (SD 2.x)"});
  expect_one_line_error([&] { from({{"first_stage_model.encoder.conv_in.weight", w}}); }, {"a VAE-only file (1 VAE"});
  expect_one_line_error([&] { from({{"down_blocks.0.resnets.0.conv1.weight", w}}); },
                        {"the weights of one diffusers component", "point --model at the diffusers folder"});
  expect_one_line_error([&] { from({{"model.diffusion_model.out.2.weight", w}, {"first_stage_model.quant_conv.weight", w}}); },
                        {"an incomplete checkpoint", "no text encoder (cond_stage_model.*)"});
  expect_one_line_error([&] { from({}); }, {"holds no tensors"});
}

TEST(SingleFileErrors, MixedPrefixes) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  auto t = read_all(single("tiny-sd2"));
  auto with_clip = t;
  with_clip.emplace_back("cond_stage_model.transformer.text_model.final_layer_norm.weight", torch::ones({32}));
  expect_one_line_error([&] { from(with_clip, with_config("tiny-sd2")); },
                        {"mixed prefixes: 1 cond_stage_model.transformer.* (SD 1.x) and 40 cond_stage_model.model.*"});
  auto with_diffusers = t;
  with_diffusers.emplace_back("unet.conv_in.weight", torch::ones({32}));
  expect_one_line_error([&] { from(with_diffusers, with_config("tiny-sd2")); },
                        {"mixed prefixes: 1 tensors outside the single-file layout, such as 'unet.conv_in.weight'"});
  // A key the table does not place is unexpected at load time, by its LDM name.
  auto stray = t;
  stray.emplace_back("model.diffusion_model.input_blocks.1.9.weight", torch::ones({32}));
  const auto ckpt = from(stray, with_config("tiny-sd2"));
  expect_one_line_error([&] { ckpt->unet(); },
                        {"1 unexpected key(s): model.diffusion_model.input_blocks.1.9.weight"});
  // A missing tensor is named by its LDM key and its diffusers key.
  auto missing = t;
  missing.erase(std::remove_if(missing.begin(), missing.end(),
                               [](const auto& p) { return p.first == "first_stage_model.decoder.mid.attn_1.q.weight"; }),
                missing.end());
  expect_one_line_error([&] { from(missing, with_config("tiny-sd2"))->vae(); },
                        {"missing key(s): first_stage_model.decoder.mid.attn_1.q.weight (vae "
                         "decoder.mid_block.attentions.0.to_q.weight)"});
}

TEST(SingleFileErrors, TruncatedUnreadableAndNonStandard) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto dir = test::temp_dir("sf-bad");
  const auto truncated = dir / "truncated.safetensors";
  fs::copy_file(single("tiny-sd2"), truncated);
  fs::permissions(truncated, fs::perms::owner_write, fs::perm_options::add);
  fs::resize_file(truncated, fs::file_size(truncated) / 2);
  expect_one_line_error([&] { SingleFileCheckpoint::open(truncated); }, {truncated.string(), "truncated"});
  const auto zip = dir / "broken.ckpt";
  std::ofstream(zip, std::ios::binary) << "PK\x03\x04 this is not a readable zip archive";
  expect_one_line_error([&] { SingleFileCheckpoint::open(zip); },
                        {zip.string() + ": LibTorch's restricted unpickler cannot read this .ckpt", "safetensors"});
  const auto legacy = dir / "legacy.ckpt";
  std::ofstream(legacy, std::ios::binary) << "\x80\x02\x8a\x0alegacy pickle";
  expect_one_line_error([&] { SingleFileCheckpoint::open(legacy); }, {"legacy (non-zip) torch.save", "safetensors"});
  // Without --model-config the tiny sizes match no preset: the message says what to pass.
  expect_one_line_error([&] { SingleFileCheckpoint::open(single("tiny-sd2")); },
                        {"an SD 2.x-layout checkpoint of non-standard size (UNet widths [16, 32, 32, 32], text width 32",
                         "pass --model-config DIR"});
  expect_one_line_error([&] { SingleFileCheckpoint::open(single("tiny-sd15")); }, {"an SD 1.x-layout checkpoint"});
}

TEST(SingleFileErrors, NoTokenizerSaysWhereItLooked) {
  DRAGD3D_REQUIRE_DATA(golden() / "single-file", "golden single files");
  const auto dir = test::temp_dir("sf-notok");
  for (const char* sub : {"unet", "vae", "text_encoder", "scheduler"}) {
    fs::create_directories(dir / "cfg" / sub);
    const char* file = std::string(sub) == "scheduler" ? "scheduler_config.json" : "config.json";
    fs::copy_file(golden() / "models/tiny-sd2" / sub / file, dir / "cfg" / sub / file);
  }
  fs::copy_file(single("tiny-sd2"), dir / "m.safetensors");
  ModelOptions o;
  o.model_config = dir / "cfg";
  const auto ckpt = SingleFileCheckpoint::open(dir / "m.safetensors", o);
  expect_one_line_error([&] { ckpt->tokenizer(); },
                        {"a single-file checkpoint holds no tokenizer", (dir / "cfg" / "tokenizer").string(),
                         (dir / "tokenizer").string(), "pass --tokenizer DIR"});
  // A bare BPE folder beside the file is found, and gets SD 2.x's pad token "!".
  fs::create_directories(dir / "tokenizer");
  for (const char* f : {"vocab.json", "merges.txt"})
    fs::copy_file(golden() / "models/tiny-sd2/tokenizer" / f, dir / "tokenizer" / f);
  const auto found = SingleFileCheckpoint::open(dir / "m.safetensors", o);
  EXPECT_EQ(found->info().tokenizer_dir, dir / "tokenizer");
  EXPECT_EQ(found->tokenizer().pad_token(), "!");
  o.tokenizer = dir / "nowhere";
  expect_one_line_error([&] { SingleFileCheckpoint::open(dir / "m.safetensors", o); },
                        {"--tokenizer " + (dir / "nowhere").string() + ": no vocab.json + merges.txt"});
}

}  // namespace
}  // namespace dragd3d
