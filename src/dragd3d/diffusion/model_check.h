// `dragd3d model-check`: runs components on the inputs a golden case file holds (the naming
// scheme of ../shared/golden/sd/cases) and compares every output it knows, as
// max|Δ| / max|golden|, held to a tolerance scaled by the magnitudes that produced the output
// (docs/diffusion.md "model-check tolerances"). The tests use this same code path.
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
  double tolerance = 1e-5; ///< what rel_error is held to: the base tolerance × `scale`
  /// max(1, largest term / max|golden|): how much larger the terms that produced the output were
  /// than the output itself (a sum that cancels, like the guidance sum, has rounding errors of
  /// its terms' size). 1 for a network's own output.
  double scale = 1;
  bool passed() const { return rel_error <= tolerance; }
};

/// max|x| over a whole tensor (float64), 0 for an empty one.
double max_abs(const at::Tensor& x);

/// Compares `actual` with `golden` (relative_error) and holds it to
/// `base_tolerance`·max(1, `terms` / max|golden|), where `terms` is the magnitude (max |·|) of the
/// largest term that the output is a sum of, measured on the golden inputs: rounding in float32
/// leaves errors of the terms' size, not the result's (a guidance sum ε_u + s·Σ w·δ with s = 100
/// cancels to a result far smaller than its terms). `terms` = 0: a network's own output.
CheckResult compare_output(const std::string& name, const at::Tensor& actual, const at::Tensor& golden,
                           double base_tolerance = 1e-5, double terms = 0);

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

/// The largest term of the guidance sum ε̂ = ε_u + s·(δ_0 + Σ_k w_k·perp(δ_k, δ_0)), δ_k = ε_k − ε_u,
/// written out in the UNet outputs: s·max_b(Σ_k |w_kb|)·max|ε| (`unet_out` the golden
/// [(1 + K)·B, ...] outputs, `weights` [K·B] in perp_neg_batch's layout). Each δ is a difference
/// of two outputs, so its rounding is of the outputs' size however much they cancel.
double guidance_sum_terms(const at::Tensor& unet_out, const at::Tensor& weights, double guidance_scale);

/// max|a − b| / max|b| over whole tensors (converted to float64). Shapes must match.
double relative_error(const at::Tensor& actual, const at::Tensor& golden);

}  // namespace dragd3d
