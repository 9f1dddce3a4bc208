// `dragd3d model-check` dispatch and the shared comparison.
#include "dragd3d/diffusion/model_check.h"

#include <algorithm>
#include <limits>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/model_source.h"

namespace dragd3d {

double relative_error(const at::Tensor& actual, const at::Tensor& golden) {
  DRAGD3D_CHECK(actual.sizes() == golden.sizes(), "relative_error: shape [{}] differs from the golden [{}]",
                fmt::join(actual.sizes(), ", "), fmt::join(golden.sizes(), ", "));
  if (!golden.is_floating_point()) return static_cast<double>(actual.ne(golden.to(actual.device())).sum().item<int64_t>());
  const auto a = actual.detach().to(torch::kCPU, torch::kFloat64);
  const auto g = golden.detach().to(torch::kCPU, torch::kFloat64);
  if (a.numel() == 0) return 0;
  if (!torch::isfinite(a).all().item<bool>()) return std::numeric_limits<double>::infinity();
  const double diff = (a - g).abs().max().item<double>();
  const double scale = g.abs().max().item<double>();
  return scale > 0 ? diff / scale : diff;
}

double max_abs(const at::Tensor& x) {
  if (x.numel() == 0) return 0;
  return x.detach().to(torch::kCPU, torch::kFloat64).abs().max().item<double>();
}

CheckResult compare_output(const std::string& name, const at::Tensor& actual, const at::Tensor& golden,
                           double base_tolerance, double terms) {
  CheckResult r{name, relative_error(actual, golden), base_tolerance, 1};
  if (golden.is_floating_point() && terms > 0) {
    const double out = max_abs(golden);
    r.scale = out > 0 ? std::max(1.0, terms / out) : 1.0;
    r.tolerance = base_tolerance * r.scale;
  }
  return r;
}

double guidance_sum_terms(const at::Tensor& unet_out, const at::Tensor& weights, double guidance_scale) {
  const int64_t KB = weights.size(0), B = unet_out.size(0) - KB;
  DRAGD3D_CHECK(B > 0 && KB % B == 0, "guidance_sum_terms: {} outputs for {} weights", unet_out.size(0), KB);
  const at::Tensor w = weights.detach().to(torch::kCPU, torch::kFloat64).abs().reshape({KB / B, B});
  const double sum_w = std::max(1.0, w.sum(0).max().item<double>());
  return std::abs(guidance_scale) * sum_w * max_abs(unet_out);
}

std::vector<CheckResult> check_case(const std::filesystem::path& model_dir, const std::filesystem::path& case_file) {
  return check_case(ModelSource::open(model_dir.string()), case_file);
}

std::vector<CheckResult> check_case(const ModelSource& model_dir, const std::filesystem::path& case_file) {
  const std::string name = case_file.filename().string();
  auto starts = [&](const char* prefix) { return name.rfind(prefix, 0) == 0; };
  if (starts("tokenizer_")) return check_tokenizer_case(model_dir, case_file);
  const std::vector<std::pair<const char*, std::vector<CheckResult> (*)(const ModelSource&,
                                                                        const SafeTensorsFile&)>>
      kinds = {{"text_encoder_", check_text_encoder_case}, {"scheduler_", check_scheduler_case},
               {"unet_", check_unet_case},                 {"vae_", check_vae_case},
               {"pipeline_", check_pipeline_case},         {"sds_step_", check_sds_step_case}};
  for (const auto& [prefix, fn] : kinds) {
    if (!starts(prefix)) continue;
    SafeTensorsFile c(case_file);
    return fn(model_dir, c);
  }
  throw InvalidInput(fmt::format(
      "{}: unknown case kind (expected a name starting with tokenizer_, text_encoder_, unet_, vae_, scheduler_, "
      "pipeline_ or sds_step_)",
      case_file.string()));
}

}  // namespace dragd3d
