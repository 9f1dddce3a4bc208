// Strict state-dict loading: a checked 1:1 lookup of module parameter/buffer names in a
// safetensors file, reporting every problem at once.
#include "dragd3d/diffusion/state_dict.h"

#include <algorithm>
#include <set>
#include <torch/torch.h>
#include <unordered_map>

#include "dragd3d/core/check.h"

namespace dragd3d {
namespace {

std::string shape_str(at::IntArrayRef s) { return fmt::format("[{}]", fmt::join(s, ", ")); }

bool is_float_dtype(const std::string& d) { return d == "F32" || d == "F16" || d == "BF16" || d == "F64"; }

}  // namespace

void load_state_dict_strict(torch::nn::Module& module, const SafeTensorsFile& file, const StateDictOptions& options) {
  load_state_dict_strict(module, SafeTensorsSource(file), options);
}

void load_state_dict_strict(torch::nn::Module& module, const TensorSource& file, const StateDictOptions& options) {
  std::unordered_map<std::string, at::Tensor> targets;
  std::vector<std::string> target_order;
  for (const auto& p : module.named_parameters(/*recurse=*/true)) {
    targets.emplace(p.key(), p.value());
    target_order.push_back(p.key());
  }
  for (const auto& b : module.named_buffers(/*recurse=*/true)) {
    targets.emplace(b.key(), b.value());
    target_order.push_back(b.key());
  }
  const std::set<std::string> ignored(options.ignore_unexpected.begin(), options.ignore_unexpected.end());

  std::vector<std::string> unexpected, mismatched, wrong_dtype, duplicate;
  std::unordered_map<std::string, std::string> source_of;  // module key -> checkpoint key
  for (const auto& ckey : file.keys(target_order)) {
    const std::string mkey = options.rename ? options.rename(ckey) : ckey;
    if (targets.count(mkey) == 0) {
      if (ignored.count(ckey) == 0 && ignored.count(mkey) == 0) unexpected.push_back(file.describe(ckey));
      continue;
    }
    if (!source_of.emplace(mkey, ckey).second)
      duplicate.push_back(fmt::format("{} (also {})", file.describe(ckey), file.describe(source_of[mkey])));
  }
  std::vector<std::string> missing;
  for (const auto& mkey : target_order)
    if (source_of.count(mkey) == 0) missing.push_back(file.describe(mkey));

  torch::NoGradGuard no_grad;
  std::vector<std::pair<at::Tensor, at::Tensor>> copies;
  for (const auto& mkey : target_order) {
    auto it = source_of.find(mkey);
    if (it == source_of.end()) continue;
    const std::string& ckey = it->second;
    at::Tensor& dst = targets.at(mkey);
    const std::string dtype = file.dtype(ckey);
    if (dst.is_floating_point() != is_float_dtype(dtype)) {
      wrong_dtype.push_back(fmt::format("{} (dtype {}, module expects {})", file.describe(ckey), dtype,
                                        c10::toString(dst.scalar_type())));
      continue;
    }
    at::Tensor src = file.tensor(ckey);
    if (options.convert) src = options.convert(mkey, src);
    if (src.sizes() != dst.sizes()) {
      mismatched.push_back(fmt::format("{} (checkpoint {}, module {})", file.describe(ckey), shape_str(src.sizes()),
                                       shape_str(dst.sizes())));
      continue;
    }
    copies.emplace_back(dst, src);
  }

  if (!missing.empty() || !unexpected.empty() || !mismatched.empty() || !wrong_dtype.empty() || !duplicate.empty()) {
    std::vector<std::string> parts;
    if (!missing.empty()) parts.push_back(fmt::format("{} missing key(s): {}", missing.size(), fmt::join(missing, ", ")));
    if (!unexpected.empty())
      parts.push_back(fmt::format("{} unexpected key(s): {}", unexpected.size(), fmt::join(unexpected, ", ")));
    if (!mismatched.empty())
      parts.push_back(fmt::format("{} shape mismatch(es): {}", mismatched.size(), fmt::join(mismatched, ", ")));
    if (!wrong_dtype.empty())
      parts.push_back(fmt::format("{} wrong dtype(s): {}", wrong_dtype.size(), fmt::join(wrong_dtype, ", ")));
    if (!duplicate.empty())
      parts.push_back(fmt::format("{} key(s) renamed onto the same module key: {}", duplicate.size(),
                                  fmt::join(duplicate, ", ")));
    throw ModelLoadError(fmt::format("{}: state dict does not match the model: {}", file.origin(),
                                     fmt::join(parts, "; ")));
  }
  for (auto& [dst, src] : copies) dst.copy_(src.to(dst.scalar_type()));
}

}  // namespace dragd3d
