// Tests of strict state-dict loading on checkpoints the tests write.
#include "dragd3d/diffusion/state_dict.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

struct Tiny : torch::nn::Module {
  Tiny() {
    fc = register_module("fc", torch::nn::Linear(3, 2));
    norm = register_module("norm", torch::nn::LayerNorm(torch::nn::LayerNormOptions({2})));
  }
  torch::nn::Linear fc{nullptr};
  torch::nn::LayerNorm norm{nullptr};
};

std::string load_error(torch::nn::Module& m, const std::filesystem::path& p, const StateDictOptions& o = {}) {
  try {
    load_state_dict_strict(m, SafeTensorsFile(p), o);
  } catch (const ModelLoadError& e) {
    return e.what();
  }
  return "";
}

TEST(StateDict, LoadsAndConvertsDtype) {
  auto dir = test::temp_dir("sd-load");
  auto w = torch::randn({2, 3});
  write_safetensors(dir / "m.safetensors", {{"fc.weight", w.to(torch::kBFloat16)},
                                            {"fc.bias", torch::randn({2})},
                                            {"norm.weight", torch::randn({2})},
                                            {"norm.bias", torch::randn({2})},
                                            {"position_ids", torch::arange(77).reshape({1, 77})}});
  Tiny m;
  StateDictOptions o;
  o.ignore_unexpected = {"position_ids"};
  load_state_dict_strict(m, SafeTensorsFile(dir / "m.safetensors"), o);
  EXPECT_TRUE(torch::allclose(m.fc->weight, w.to(torch::kBFloat16).to(torch::kFloat32)));
  EXPECT_EQ(m.fc->weight.scalar_type(), torch::kFloat32);
  // Without the ignore list, position_ids is an unexpected key.
  Tiny m2;
  EXPECT_NE(load_error(m2, dir / "m.safetensors").find("unexpected key(s): position_ids"), std::string::npos);
}

TEST(StateDict, ReportsAllProblemsInOneLine) {
  auto dir = test::temp_dir("sd-bad");
  write_safetensors(dir / "bad.safetensors", {{"fc.weight", torch::randn({2, 4})},          // wrong shape
                                              {"fc.extra", torch::randn({1})},              // extra
                                              {"norm.weight", torch::arange(2)},            // wrong dtype
                                              {"norm.bias", torch::randn({2})}});           // fc.bias missing
  Tiny m;
  auto before = m.fc->weight.clone();
  auto msg = load_error(m, dir / "bad.safetensors");
  EXPECT_NE(msg.find("bad.safetensors"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1 missing key(s): fc.bias"), std::string::npos) << msg;
  EXPECT_NE(msg.find("1 unexpected key(s): fc.extra"), std::string::npos) << msg;
  EXPECT_NE(msg.find("fc.weight (checkpoint [2, 4], module [2, 3])"), std::string::npos) << msg;
  EXPECT_NE(msg.find("norm.weight (dtype I64"), std::string::npos) << msg;
  EXPECT_EQ(msg.find('\n'), std::string::npos);
  EXPECT_TRUE(torch::equal(before, m.fc->weight));  // nothing copied on failure
}

TEST(StateDict, RenameAndConvert) {
  auto dir = test::temp_dir("sd-rename");
  auto w = torch::randn({2, 3});
  write_safetensors(dir / "r.safetensors", {{"old.weight", w.reshape({6})},
                                            {"fc.bias", torch::randn({2})},
                                            {"norm.weight", torch::randn({2})},
                                            {"norm.bias", torch::randn({2})}});
  Tiny m;
  StateDictOptions o;
  o.rename = [](const std::string& k) { return k == "old.weight" ? std::string("fc.weight") : k; };
  o.convert = [](const std::string& k, const at::Tensor& t) { return k == "fc.weight" ? t.reshape({2, 3}) : t; };
  load_state_dict_strict(m, SafeTensorsFile(dir / "r.safetensors"), o);
  EXPECT_TRUE(torch::equal(m.fc->weight, w));
}

}  // namespace
}  // namespace dragd3d
