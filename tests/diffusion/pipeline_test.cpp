// The 3-step DDIM StableDiffusionPipeline run of the golden case (tiny-sd2, guidance 7.5).
#include "dragd3d/diffusion/pipeline.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"
#include "support/three_level_vae_model.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

TEST(StableDiffusionPipeline, GoldenThreeStepDdimImage) {
  auto s = test::shared_dir();
  DRAGD3D_REQUIRE_DATA(s, "../shared (golden/sd)");
  const auto g = s / "golden" / "sd";
  const auto results = check_case(g / "models/tiny-sd2", g / "cases/pipeline_tiny-sd2.safetensors");
  bool saw_image = false;
  for (const auto& r : results) {
    EXPECT_TRUE(r.passed()) << r.name << ": " << r.rel_error << " > " << r.tolerance;
    saw_image |= r.name == "image";
  }
  EXPECT_TRUE(saw_image);
  EXPECT_EQ(results.size(), 9u);
}

TEST(StableDiffusionPipeline, SeededRunIsDeterministicAndFinite) {
  auto s = test::shared_dir();
  DRAGD3D_REQUIRE_DATA(s, "../shared (golden/sd)");
  auto pipe = StableDiffusionPipeline::from_pretrained(s / "golden/sd/models/tiny-sd2");
  Txt2ImgOptions o;
  o.prompt = "an armchair";
  o.num_inference_steps = 2;
  o.height = o.width = 64;
  o.seed = 7;
  int calls = 0;
  o.on_step = [&](int64_t, int64_t n, int64_t) {
    ++calls;
    EXPECT_EQ(n, 2);
  };
  auto a = pipe.txt2img(o), b = pipe.txt2img(o);
  EXPECT_EQ(calls, 4);
  EXPECT_EQ(a.image.sizes(), (std::vector<int64_t>{1, 3, 64, 64}));
  EXPECT_TRUE(a.image.equal(b.image));
  EXPECT_GE(a.image.min().item<float>(), 0.0f);
  EXPECT_LE(a.image.max().item<float>(), 1.0f);
  o.height = 60;
  EXPECT_THROW(pipe.txt2img(o), InvalidInput);
}

// A three-level VAE (built here): latents are H/4 × W/4 and sizes need multiples of 4, not 8.
TEST(StableDiffusionPipeline, ThreeLevelVaeUsesItsScaleFactor) {
  const fs::path model = test::make_three_level_vae_model("pipeline-vae3");
  DRAGD3D_REQUIRE_DATA(model, "golden tiny-sd2 model (the base of the three-level VAE model)");
  auto pipe = StableDiffusionPipeline::from_pretrained(model);
  EXPECT_EQ(pipe.vae_scale_factor(), 4);
  EXPECT_EQ(pipe.vae().config().scale_factor(), 4);
  EXPECT_EQ(AutoencoderKLConfig::sd_vae().scale_factor(), 8);
  Txt2ImgOptions o;
  o.prompt = "an armchair";
  o.num_inference_steps = 1;
  o.height = o.width = 32;
  const auto r = pipe.txt2img(o);
  EXPECT_EQ(r.image.sizes(), (std::vector<int64_t>{1, 3, 32, 32}));
  ASSERT_EQ(r.latents_after_step.size(), 1u);
  EXPECT_EQ(r.latents_after_step[0].sizes(), (std::vector<int64_t>{1, 4, 8, 8}));
  o.height = o.width = 30;
  try {
    pipe.txt2img(o);
    FAIL() << "30 px accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("multiples of 4"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dragd3d
