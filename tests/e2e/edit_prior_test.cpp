// `dragd3d edit --prior dds|sds` end to end with the tiny-sd2 golden model: the chair case at 64²
// runs, writes every output, logs the prior's stages and gradient; a zero prior weight writes the
// geometry-only mesh byte for byte; and the prior's bad inputs (a model folder that is not one, a
// dtype the CPU cannot run, running out of memory, an empty prompt) give one clear line or a warning.
#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>

#include "edit_cli_util.h"
#include "support/fixtures.h"
#include "support/three_level_vae_model.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using test::edit;
using test::quote;
using test::read_log;
using test::read_text;

fs::path chair_spec() {
  return test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases" / "chair" / "edit.json";
}
fs::path tiny_sd2() {
  return test::golden_sd_dir().empty() ? fs::path() : test::golden_sd_dir() / "models" / "tiny-sd2";
}

TEST(EditPrior, ChairDdsTwentyIterationsWritesEverythingAndLogsThePrior) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path out = test::temp_dir("edit-prior-chair") / "out";
  const auto r = edit(quote(chair_spec()) + " --prior dds --model " + quote(tiny_sd2()) +
                      " --res 64 --iterations 20 --preview-every 10 --out " + quote(out));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  for (const char* f : {"mesh.obj", "log.jsonl", "spec.resolved.json", "before.png", "after.png", "before_after.png",
                        "preview.png", "previews/iter_000010.png", "previews/iter_000020.png", "report.html"})
    EXPECT_TRUE(fs::exists(out / f)) << f;
  const auto log = read_log(out / "log.jsonl");
  ASSERT_EQ(log.size(), 21u);
  int with_gradient = 0;
  for (int i = 0; i < 20; ++i) {
    const json& l = log[i];
    ASSERT_TRUE(l.contains("stages")) << l.dump();
    for (const char* stage : {"render", "vae_encode", "unet", "backward", "poisson", "optimiser"})
      EXPECT_GT(l["stages"][stage].get<double>(), 0) << stage << " at " << i;
    EXPECT_EQ(l["timesteps"].size(), 4u);
    for (const auto& t : l["timesteps"]) EXPECT_TRUE(t.get<int>() >= 20 && t.get<int>() <= 980) << t;
    // 4 views × 2 sides × (uncond + positive) at least, all 32 at most.
    EXPECT_GE(l["unet_batch"].get<int>(), 16);
    EXPECT_LE(l["unet_batch"].get<int>(), 32);
    const double gn = l["prior_grad_norm"].get<double>();
    EXPECT_TRUE(std::isfinite(gn));
    if (gn > 0) ++with_gradient;
  }
  EXPECT_EQ(with_gradient, 20);
  EXPECT_TRUE(log.back()["final"].get<bool>());
  EXPECT_LT(log.back()["max_handle_error"].get<double>(), log.front()["max_handle_error"].get<double>());
  const json spec = json::parse(read_text(out / "spec.resolved.json"));
  EXPECT_EQ(spec["prior"], "dds");
  EXPECT_EQ(spec["resolution"], 64);
  EXPECT_EQ(spec["views"], 4);
  EXPECT_EQ(spec["model"], tiny_sd2().string());
  const std::string report = read_text(out / "report.html");
  EXPECT_NE(report.find("vae_encode"), std::string::npos);
  EXPECT_NE(report.find("unet"), std::string::npos);
  EXPECT_NE(report.find("<svg"), std::string::npos);
}

// The prior's renders through the tensor backend (the code a GPU runs) give the CPU kernels'
// losses to 1e-5 over a 20-iteration DDS edit; the resolved spec records the choice.
TEST(EditPrior, TensorRenderBackendMatchesTheCpuKernelsOverTwentyIterations) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("edit-prior-backends");
  std::vector<json> logs[2];
  for (int i = 0; i < 2; ++i) {
    const std::string backend = i == 0 ? "cpu" : "tensor";
    const auto r = edit(quote(chair_spec()) + " --prior dds --model " + quote(tiny_sd2()) +
                        // The backends under the released model: the fold guard's step refusal and
                        // barrier thresholds would turn their rounding apart into different steps.
                        " --res 64 --iterations 20 --no-fold-guard --quiet --no-renders --no-report --render-backend " +
                        backend +
                        " --out " + quote(dir / backend));
    ASSERT_EQ(r.exit_code, 0) << r.out;
    logs[i] = read_log(dir / backend / "log.jsonl");
    ASSERT_EQ(logs[i].size(), 21u);
    EXPECT_EQ(json::parse(read_text(dir / backend / "spec.resolved.json"))["render_backend"], backend);
  }
  for (size_t k = 0; k < logs[0].size(); ++k) {
    for (const char* key : {"loss", "max_handle_error"}) {
      const double a = logs[0][k][key].get<double>(), b = logs[1][k][key].get<double>();
      EXPECT_LE(std::abs(a - b), 1e-5 * std::abs(a)) << key << " at line " << k;
    }
    // The prior's term ½‖g‖² (~1e-12 here) scores the difference of two nearly equal UNet
    // predictions, deformed against reference (at iteration 0 they are the same mesh and g is
    // rounding): it agrees on the loss's scale, not to 1e-5 of itself.
    const double a = logs[0][k]["prior"].get<double>(), b = logs[1][k]["prior"].get<double>();
    EXPECT_LE(std::abs(a - b), 1e-5 * std::abs(logs[0][k]["loss"].get<double>())) << "prior at line " << k;
  }
  EXPECT_GT(std::abs(logs[0][5]["prior"].get<double>()), 0);
}

TEST(EditPrior, ZeroPriorWeightWritesTheGeometryOnlyMeshByteForByte) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("edit-prior-zero");
  const std::string common = quote(chair_spec()) + " --iterations 15 --quiet --no-renders --no-report ";
  ASSERT_EQ(edit(common + "--prior none --out " + quote(dir / "none")).exit_code, 0);
  const auto r = edit(common + "--prior dds --prior-weight 0 --res 32 --views 2 --model " + quote(tiny_sd2()) +
                      " --out " + quote(dir / "zero"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  EXPECT_EQ(read_text(dir / "zero" / "mesh.obj"), read_text(dir / "none" / "mesh.obj"));
  EXPECT_GT(read_log(dir / "zero" / "log.jsonl")[3]["unet_batch"].get<int>(), 0);  // the prior did run
  // A positive weight does change the result (the same 15 iterations).
  ASSERT_EQ(edit(common + "--prior sds --prior-weight 1 --grad-scale 1 --res 32 --views 2 --model " +
                 quote(tiny_sd2()) + " --out " + quote(dir / "one"))
                .exit_code,
            0);
  EXPECT_NE(read_text(dir / "one" / "mesh.obj"), read_text(dir / "none" / "mesh.obj"));
}

// The issue-19 command: a diffusers model whose VAE has three levels (latents H/4, built here) at
// --res 64 (before: "DiagonalGaussianDistribution::sample: eps must be [4, 4, 16, 16], got
// [4, 4, 8, 8]"); 36 px, a multiple of 4 but not of 8, is accepted for it.
TEST(EditPrior, ThreeLevelVaeModelRuns) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  const fs::path model = test::make_three_level_vae_model("edit-prior-vae3");
  DRAGD3D_REQUIRE_DATA(model, "golden tiny-sd2 model (the base of the three-level VAE model)");
  const fs::path dir = model.parent_path();
  for (const char* res : {"64", "36"}) {
    const auto r = edit(quote(chair_spec()) + " --prior dds --model " + quote(model) + " --res " + res +
                        " --iterations 2 --no-renders --no-report --quiet --out " + quote(dir / (std::string("out") + res)));
    ASSERT_EQ(r.exit_code, 0) << r.out;
    const auto log = read_log(dir / (std::string("out") + res) / "log.jsonl");
    ASSERT_EQ(log.size(), 3u);
    EXPECT_GT(log[0]["prior_grad_norm"].get<double>(), 0);
  }
}

// Issue 38 row 2: before the first iteration on the CPU one line estimates the time per iteration
// and the peak memory; a --res / --views whose memory cannot fit is refused before anything is
// loaded or written, naming both.
TEST(EditPrior, TheCpuCostIsEstimatedFirstAndARunThatCannotFitIsRefused) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("edit-prior-estimate");
  const auto r = edit(quote(chair_spec()) + " --prior dds --model " + quote(tiny_sd2()) +
                      " --res 64 --iterations 1 --no-renders --no-report --out " + quote(dir / "ok"));
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const size_t line = r.out.find("prior on the CPU: about ");
  ASSERT_NE(line, std::string::npos) << r.out;
  EXPECT_LT(line, r.out.find("iteration 1/1")) << "the estimate comes before the first iteration: " << r.out;
  EXPECT_NE(r.out.find("per iteration", line), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("peak memory", line), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("at --res 64 with --views 4", line), std::string::npos) << r.out;
  // 64 views at 4096²: a terabyte of VAE activations, more than any machine has.
  const auto big = edit(quote(chair_spec()) + " --prior dds --model " + quote(tiny_sd2()) +
                        " --res 4096 --views 64 --iterations 1 --out " + quote(dir / "big"));
  EXPECT_EQ(big.exit_code, 1) << big.out;
  EXPECT_NE(big.out.find("dragd3d: error: "), std::string::npos) << big.out;
  EXPECT_NE(big.out.find("--res 4096 with --views 64"), std::string::npos) << big.out;
  EXPECT_NE(big.out.find("lower --res or --views"), std::string::npos) << big.out;
  EXPECT_FALSE(fs::exists(dir / "big")) << "nothing is written";
}

TEST(EditPrior, BadInputsGiveOneClearLine) {
  DRAGD3D_REQUIRE_DATA(chair_spec(), "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const fs::path dir = test::temp_dir("edit-prior-bad");
  auto expect_error = [&](const std::string& args, const std::string& text) {
    const auto r = edit(quote(chair_spec()) + " --iterations 2 " + args + " --out " + quote(dir / "out"));
    EXPECT_EQ(r.exit_code, 1) << r.out;
    EXPECT_EQ(r.out.rfind("dragd3d: error: ", 0), 0u) << r.out;
    EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 1) << r.out;
    EXPECT_NE(r.out.find(text), std::string::npos) << "expected '" << text << "' in: " << r.out;
    EXPECT_FALSE(fs::exists(dir / "out")) << r.out;
  };
  expect_error("--model " + quote(dir / "missing"), "model '" + (dir / "missing").string() + "': no such folder");
  expect_error("--model nobody/nothing", "--model /path/to/diffusers-folder");
  expect_error("--model " + quote(tiny_sd2()) + " --dtype float16 --res 32", "edit.json: dtype = \"float16\": the CPU runs");
  expect_error("--model " + quote(tiny_sd2()) + " --device cuda --res 32", "edit.json: device = \"cuda\"");
  expect_error("--model " + quote(tiny_sd2()) + " --render-backend gpu", "--render-backend = \"gpu\"");
  expect_error("--model " + quote(tiny_sd2()) + " --rasterizer opengl", "--rasterizer = \"opengl\"");
  // The model's VAE factor (tiny-sd2: four levels, 8), named in the message.
  expect_error("--model " + quote(tiny_sd2()) + " --res 36",
               "edit.json: resolution = 36: the VAE of " + tiny_sd2().string() + " has 4 levels and needs a multiple of 8");
  // Out of memory (here: the CPU allocator under a 2 GB address-space limit, 4 views at 512²,
  // which the up-front estimate lets through: it does not see ulimit) names the memory options
  // and leaves nothing behind. (At 2048² the estimate refuses it before loading: issue 38 row 2.)
  const auto oom = test::run_command("ulimit -v 2000000 && " + quote(test::dragd3d_binary()) + " edit " +
                                     quote(chair_spec()) + " --iterations 2 --no-renders --res 512 --views 4 --model " +
                                     quote(tiny_sd2()) + " --out " + quote(dir / "out"));
  EXPECT_EQ(oom.exit_code, 1) << oom.out;
  EXPECT_NE(oom.out.find("dragd3d: error: iteration 0: out of memory on cpu (4 views at 512²); try "
                         "--vae-checkpointing, fewer --views, a smaller --res"),
            std::string::npos)
      << oom.out;
  EXPECT_FALSE(fs::exists(dir / "out"));
  // A folder that exists but is not a diffusers model: the loading line, then the error.
  fs::create_directories(dir / "not-a-model");
  const auto nm = edit(quote(chair_spec()) + " --iterations 2 --model " + quote(dir / "not-a-model") + " --out " +
                       quote(dir / "out"));
  EXPECT_EQ(nm.exit_code, 1);
  EXPECT_NE(nm.out.find("dragd3d: error: " + (dir / "not-a-model" / "tokenizer").string() + ": missing the tokenizer/"),
            std::string::npos)
      << nm.out;
  EXPECT_FALSE(fs::exists(dir / "out"));
  // An empty prompt: a warning, and the edit runs.
  std::ofstream(dir / "empty.json") << R"({"mesh": ")" << (chair_spec().parent_path() / "mesh.obj").string()
                                    << R"(", "prompt": "", "handles": [{"vertex": 10, "offset": [0, 0.05, 0]}]})";
  const auto r = edit(quote(dir / "empty.json") + " --iterations 2 --res 32 --views 1 --no-renders --model " +
                      quote(tiny_sd2()) + " --out " + quote(dir / "empty"));
  EXPECT_EQ(r.exit_code, 0) << r.out;
  EXPECT_NE(r.out.find("prompt is empty"), std::string::npos) << r.out;
}

}  // namespace
}  // namespace dragd3d
