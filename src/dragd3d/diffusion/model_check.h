// `dragd3d model-check`: runs components on the inputs a golden case file holds (the naming
// scheme of ../shared/golden/sd/cases) and compares every output it knows, as
// max|Δ| / max|golden|. The tests use this same code path.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "dragd3d/diffusion/safetensors.h"

namespace dragd3d {
class ModelSource;
}

namespace dragd3d {

struct CheckResult {
  std::string name;        ///< the golden tensor's key (e.g. "batched.out")
  double rel_error = 0;    ///< max|Δ| / max|golden| (exact mismatch count for integer tensors)
  double tolerance = 1e-5;
  bool passed() const { return rel_error <= tolerance; }
};

/// Dispatches on the case file's name (text_encoder_*, unet_*, vae_*, scheduler_*, tokenizer_*,
/// pipeline_*, sds_step_*). `model_dir` is the diffusers folder the case was made with (or a
/// single-file checkpoint read with its presets).
/// \throw InvalidInput for a case kind it does not know.
std::vector<CheckResult> check_case(const std::filesystem::path& model_dir,
                                    const std::filesystem::path& case_file);
/// The same on a model from anywhere (a single file with --model-config, ...).
std::vector<CheckResult> check_case(const ModelSource& model, const std::filesystem::path& case_file);

// One per case kind (model_check_<kind>.cpp), each owned by the component's author.
std::vector<CheckResult> check_tokenizer_case(const ModelSource& model, const std::filesystem::path& case_file);
/// The tokenizer case on a diffusers folder or a bare tokenizer folder.
std::vector<CheckResult> check_tokenizer_case(const std::filesystem::path& model_dir, const std::filesystem::path& case_file);
std::vector<CheckResult> check_text_encoder_case(const ModelSource& model, const SafeTensorsFile& c);
std::vector<CheckResult> check_scheduler_case(const ModelSource& model, const SafeTensorsFile& c);
std::vector<CheckResult> check_unet_case(const ModelSource& model, const SafeTensorsFile& c);
std::vector<CheckResult> check_vae_case(const ModelSource& model, const SafeTensorsFile& c);
std::vector<CheckResult> check_pipeline_case(const ModelSource& model, const SafeTensorsFile& c);
std::vector<CheckResult> check_sds_step_case(const ModelSource& model, const SafeTensorsFile& c);

/// max|a − b| / max|b| over whole tensors (converted to float64). Shapes must match.
double relative_error(const at::Tensor& actual, const at::Tensor& golden);

}  // namespace dragd3d
