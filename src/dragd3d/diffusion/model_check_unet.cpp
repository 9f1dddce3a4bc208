// model-check for unet_* cases: the batched call with per-sample timesteps and its block
// intermediates, single calls with a Python-int timestep, and sample 0 at 0-d timesteps.
#include <torch/torch.h>

#include <regex>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/unet_2d_condition.h"

namespace dragd3d {

std::vector<CheckResult> check_unet_case(const ModelSource& model, const SafeTensorsFile& c) {
  const auto unet = model.unet();
  torch::NoGradGuard no_grad;
  const auto sample = c.tensor("sample");                       // [B, 4, H, W]
  const auto ehs = c.tensor("encoder_hidden_states");           // [B, 77, D]
  const auto timesteps = c.tensor("timesteps");                 // [B] int64
  std::vector<CheckResult> results;
  auto compare = [&](const std::string& key, const at::Tensor& actual) {
    results.push_back({key, relative_error(actual, c.tensor(key))});
  };

  // 1. one batched call, a different timestep per sample, with every block's output
  TensorMap inter;
  const auto batched = unet.forward(sample, timesteps, ehs, &inter);
  if (c.contains("batched.out")) compare("batched.out", batched);
  const std::string prefix = "batched.intermediate.";
  for (const auto& key : c.keys()) {
    if (key.rfind(prefix, 0) != 0) continue;
    const auto it = inter.find(key.substr(prefix.size()));
    DRAGD3D_CHECK(it != inter.end(), "{}: no UNet module output corresponds to '{}'", c.path().string(), key);
    compare(key, it->second);
  }

  // 2. single_<i>.out: sample i alone with the Python-int timestep timesteps[i];
  //    sample0_t<T>.out: sample 0 with a 0-d tensor timestep T.
  static const std::regex single_re(R"(single_(\d+)\.out)"), t_re(R"(sample0_t(\d+)\.out)");
  for (const auto& key : c.keys()) {
    std::smatch m;
    if (std::regex_match(key, m, single_re)) {
      const int64_t i = std::stoll(m[1]);
      DRAGD3D_CHECK(i < sample.size(0), "{}: '{}' names a sample outside the batch", c.path().string(), key);
      compare(key, unet.forward(sample.narrow(0, i, 1), timesteps[i].item<int64_t>(), ehs.narrow(0, i, 1)));
    } else if (std::regex_match(key, m, t_re)) {
      const auto t = torch::tensor(static_cast<int64_t>(std::stoll(m[1])), torch::kInt64);  // 0-d
      compare(key, unet.forward(sample.narrow(0, 0, 1), t, ehs.narrow(0, 0, 1)));
    }
  }
  DRAGD3D_CHECK(!results.empty(), "{}: no UNet outputs found in the case file", c.path().string());
  return results;
}

}  // namespace dragd3d
