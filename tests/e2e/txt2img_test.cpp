// `dragd3d txt2img` with the tiny-sd2 golden model reproduces the golden pipeline image from its
// latents_init (8-bit PNG, so within one grey level), and its loading errors exit 1 with one line.
#include <gtest/gtest.h>

#include <torch/torch.h>

#include "dragd3d/diffusion/safetensors.h"
#include "dragd3d/render/image_io.h"
#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;


TEST(Txt2ImgCli, ReproducesGoldenPipelineImage) {
  auto s = test::shared_dir();
  DRAGD3D_REQUIRE_DATA(s, "../shared (golden/sd)");
  const auto g = s / "golden/sd";
  const auto out = test::temp_dir("txt2img") / "cat.png";
  const auto case_file = g / "cases/pipeline_tiny-sd2.safetensors";
  auto r = test::run_command(test::quote(test::dragd3d_binary()) + " txt2img --model " + test::quote(g / "models/tiny-sd2") +
                             " --prompt 'a cat, front view' --steps 3 --guidance 7.5 --size 128 --latents " +
                             test::quote(case_file) + " --out " + test::quote(out));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("step 1/3  t=667"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("step 3/3  t=1"), std::string::npos) << r.out;
  ASSERT_TRUE(fs::exists(out));
  const auto png = image_to_tensor(read_png(out));  // [H, W, 3] in [0, 1]
  const auto golden = SafeTensorsFile(case_file).tensor("image")[0].permute({1, 2, 0});
  ASSERT_EQ(png.sizes(), golden.sizes());
  const double max_levels = ((png - golden).abs().max().item<double>()) * 255.0;
  EXPECT_LE(max_levels, 0.5 + 0.01) << "PNG differs from round(255·golden) by more than rounding";
  // No temporary files left next to the output.
  int files = 0;
  for ([[maybe_unused]] const auto& e : fs::directory_iterator(out.parent_path())) ++files;
  EXPECT_EQ(files, 1);
}

TEST(Txt2ImgCli, HubIdNotInCache) {
  const auto cache = test::temp_dir("txt2img-cache");
  const auto out = cache / "x.png";
  auto r = test::run_command("HF_HUB_CACHE=" + test::quote(cache) + " " + test::quote(test::dragd3d_binary()) +
                             " txt2img --model nobody/not-a-model --prompt x --out " + test::quote(out));
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
  EXPECT_NE(r.out.find("dragd3d: error: model 'nobody/not-a-model'"), std::string::npos) << r.out;
  EXPECT_NE(r.out.find((cache / "models--nobody--not-a-model").string()), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(out));
}

TEST(Txt2ImgCli, MissingComponentFolder) {
  const auto dir = test::temp_dir("txt2img-empty");
  auto r = test::run_command(test::quote(test::dragd3d_binary()) + " txt2img --model " + test::quote(dir) + " --prompt x --out " +
                             test::quote(dir / "x.png"));
  EXPECT_EQ(r.exit_code, 1) << r.out;
  EXPECT_NE(r.out.find("text_encoder: missing the text_encoder/ folder of a diffusers Stable Diffusion model"), std::string::npos) << r.out;
  EXPECT_FALSE(fs::exists(dir / "x.png"));
}

}  // namespace
}  // namespace dragd3d
