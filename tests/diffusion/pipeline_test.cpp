// The 3-step DDIM StableDiffusionPipeline run of the golden case (tiny-sd2, guidance 7.5).
#include "dragd3d/diffusion/pipeline.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include "dragd3d/diffusion/model_check.h"
#include "support/fixtures.h"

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

}  // namespace
}  // namespace dragd3d
