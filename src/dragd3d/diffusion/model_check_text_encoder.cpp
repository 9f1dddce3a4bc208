// model-check for text_encoder_*.safetensors: CLIPTextModel on the stored input_ids.
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/clip_text_model.h"
#include "dragd3d/diffusion/model_check.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

std::vector<CheckResult> check_text_encoder_case(const ModelSource& source, const SafeTensorsFile& c) {
  torch::NoGradGuard no_grad;
  auto model = source.text_encoder();
  std::vector<CheckResult> results;
  auto add = [&](const std::string& name, const at::Tensor& actual) {
    results.push_back({name, relative_error(actual, c.tensor(name)), 1e-5});
  };
  const auto out = model.forward(c.tensor("input_ids"), /*output_hidden_states=*/true);
  add("last_hidden_state", out.last_hidden_state);
  add("pooler_output", out.pooler_output);
  const auto golden_hidden = c.tensor("hidden_states");
  DRAGD3D_CHECK(golden_hidden.size(0) == static_cast<int64_t>(out.hidden_states.size()),
                "{}: hidden_states has {} entries, the model gives {}", c.path().string(), golden_hidden.size(0),
                out.hidden_states.size());
  for (size_t i = 0; i < out.hidden_states.size(); ++i)
    results.push_back({fmt::format("hidden_states[{}]", i),
                       relative_error(out.hidden_states[i], golden_hidden[static_cast<int64_t>(i)]), 1e-5});
  if (c.contains("random_input_ids")) {
    const auto r = model.forward(c.tensor("random_input_ids"));
    add("random_last_hidden_state", r.last_hidden_state);
    add("random_pooler_output", r.pooler_output);
  }
  return results;
}

}  // namespace dragd3d
