// Strict loading of a torch::nn::Module from safetensors checkpoints: module parameter and buffer
// names are the checkpoint keys, so loading is a checked 1:1 lookup. Every missing, unexpected
// and shape-mismatched key is reported in ONE ModelLoadError.
#pragma once

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "dragd3d/diffusion/safetensors.h"

namespace torch::nn {
class Module;
}

namespace dragd3d {

struct StateDictOptions {
  /// Checkpoint key → module key renames applied before matching (e.g. the deprecated VAE
  /// attention names query/key/value/proj_attn, with shape fix-ups done by `convert`).
  std::function<std::string(const std::string&)> rename;
  /// Called on each tensor after renaming (e.g. reshape a [C, C] linear weight to a [C, C, 1, 1]
  /// conv weight); identity when empty.
  std::function<at::Tensor(const std::string& module_key, const at::Tensor&)> convert;
  /// Checkpoint keys that may be present but are not module state (e.g. position_ids).
  std::vector<std::string> ignore_unexpected;
};

/// Copies every parameter and buffer of `module` from `file`, converting to the module's dtype.
/// \throw ModelLoadError listing ALL missing, unexpected and shape-mismatched keys, naming the file.
void load_state_dict_strict(torch::nn::Module& module, const SafeTensorsFile& file,
                            const StateDictOptions& options = {});

}  // namespace dragd3d
