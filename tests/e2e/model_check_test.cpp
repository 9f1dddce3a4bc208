// `dragd3d model-check` on the golden cases (exit 0, one line per output) and loading errors on
// model folders the test breaks (one-line message naming the file and key, exit 1).
#include <gtest/gtest.h>

#include <fstream>

#include "dragd3d/diffusion/safetensors.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

fs::path golden() { return test::golden_sd_dir(); }


test::CommandResult model_check(const fs::path& model, const fs::path& case_file, const std::string& env = "") {
  return test::run_command(env + test::quote(test::dragd3d_binary()) + " model-check --model " + test::quote(model) + " --case " + test::quote(case_file));
}

/// A writable copy of a golden model folder.
fs::path copy_model(const std::string& model, const std::string& name) {
  auto dir = test::temp_dir(name) / model;
  fs::copy(golden() / "models" / model, dir, fs::copy_options::recursive);
  for (const auto& e : fs::recursive_directory_iterator(dir)) fs::permissions(e.path(), fs::perms::owner_write, fs::perm_options::add);
  fs::permissions(dir, fs::perms::owner_write, fs::perm_options::add);
  return dir;
}

int count_lines(const std::string& s) { return static_cast<int>(std::count(s.begin(), s.end(), '\n')); }

TEST(ModelCheckCli, TextEncoderSchedulerAndTokenizerCasesPass) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  auto r = model_check(golden() / "models/tiny-sd2", golden() / "cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("last_hidden_state"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("hidden_states[3]"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("FAIL"), std::string::npos) << r.out;
  r = model_check(golden() / "models/tiny-sd2", golden() / "cases/scheduler_sd21base.safetensors");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("ddim_step2.v.prev_sample"), std::string::npos) << r.out;
  r = model_check(golden() / "tokenizer-clip-real", golden() / "cases/tokenizer_real.json");
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("sd2.noftfy.ids_pipeline"), std::string::npos) << r.out;
}

TEST(ModelCheckCli, WrongModelForCaseExitsAboveTolerance) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  // tiny-sd15's text encoder on tiny-sd2's case: loads, but every output is off.
  auto r = model_check(golden() / "models/tiny-sd15", golden() / "cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_EQ(r.exit_code, 3) << r.out;
  EXPECT_NE(r.out.find("FAIL"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("above tolerance"), std::string::npos) << r.out;
}

TEST(ModelCheckCli, TruncatedWeightsNameFileAndTensor) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  auto model = copy_model("tiny-sd2", "mc-trunc");
  const auto w = model / "text_encoder/model.safetensors";
  fs::resize_file(w, fs::file_size(w) / 2);
  auto r = model_check(model, golden() / "cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_EQ(count_lines(r.out), 1) << r.out;
  EXPECT_NE(r.out.find("dragd3d: error: " + w.string()), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("'text_model."), std::string::npos) << r.out;
}

TEST(ModelCheckCli, ShapeMismatchAndMissingKeyInOneLine) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  auto model = copy_model("tiny-sd2", "mc-keys");
  const auto w = model / "text_encoder/model.safetensors";
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  {
    SafeTensorsFile f(w);
    for (const auto& k : f.keys()) {
      if (k == "text_model.final_layer_norm.bias") continue;  // missing
      auto t = f.tensor(k);
      if (k == "text_model.encoder.layers.0.mlp.fc2.weight") t = t.narrow(1, 0, 10).contiguous();  // wrong shape
      tensors.emplace_back(k, t);
    }
  }
  fs::remove(w);
  write_safetensors(w, tensors);
  auto r = model_check(model, golden() / "cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_EQ(count_lines(r.out), 1) << r.out;
  EXPECT_NE(r.out.find("missing key(s): text_model.final_layer_norm.bias"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("text_model.encoder.layers.0.mlp.fc2.weight (checkpoint [32, 10], module [32, 64])"),
            std::string::npos)
      << r.out;
}

TEST(ModelCheckCli, MissingConfigJson) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  auto model = copy_model("tiny-sd2", "mc-noconfig");
  fs::remove(model / "text_encoder/config.json");
  auto r = model_check(model, golden() / "cases/text_encoder_tiny-sd2.safetensors");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find((model / "text_encoder/config.json").string()), std::string::npos) << r.out;
}

// Issue 38 row 12: the scaled tolerances still catch a real error: one UNet weight moved by a tenth
// of its tensor's largest weight fails the sds_step and unet cases (exit 3) that the untouched model
// passes.
TEST(ModelCheckCli, OnePerturbedUNetWeightFailsTheGoldenCases) {
  DRAGD3D_REQUIRE_DATA(golden(), "golden/sd");
  for (const char* c : {"cases/sds_step_tiny-sd2.safetensors", "cases/unet_tiny-sd2.safetensors"}) {
    const auto r = model_check(golden() / "models/tiny-sd2", golden() / c);
    EXPECT_EQ(r.exit_code, 0) << c << ": " << r.out;
  }
  auto model = copy_model("tiny-sd2", "mc-perturbed");
  const auto w = model / "unet/diffusion_pytorch_model.safetensors";
  const std::string key = "conv_in.weight";
  std::vector<std::pair<std::string, at::Tensor>> tensors;
  {
    SafeTensorsFile f(w);
    for (const auto& k : f.keys()) {
      at::Tensor t = f.tensor(k).clone();
      if (k == key) t.view({-1}).narrow(0, 0, 1).add_(0.1 * t.abs().max().item<double>());  // one weight
      tensors.emplace_back(k, t);
    }
  }
  fs::remove(w);
  write_safetensors(w, tensors);
  for (const char* c : {"cases/sds_step_tiny-sd2.safetensors", "cases/unet_tiny-sd2.safetensors"}) {
    const auto r = model_check(model, golden() / c);
    EXPECT_EQ(r.exit_code, 3) << c << ": " << r.out;
    EXPECT_NE(r.out.find("FAIL"), std::string::npos) << r.out;
  }
}

TEST(ModelCheckCli, UnknownCaseKind) {
  auto dir = test::temp_dir("mc-kind");
  std::ofstream(dir / "mystery_case.safetensors") << "";
  auto r = model_check(dir, dir / "mystery_case.safetensors");
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("unknown case kind"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace dragd3d
