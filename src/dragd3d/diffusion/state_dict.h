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

/// Named tensors as a checkpoint offers them: a safetensors file, or one component's view of a
/// single-file checkpoint in another key layout (diffusion/single_file.h).
class TensorSource {
 public:
  virtual ~TensorSource() = default;
  /// What errors name: the file.
  virtual std::string origin() const = 0;
  /// The source's keys, in order. `module_keys` are the keys of the module being loaded: a source
  /// in another layout answers with the module keys it holds, plus its own keys it cannot place.
  virtual std::vector<std::string> keys(const std::vector<std::string>& module_keys) const = 0;
  /// The stored dtype as safetensors names it ("F32", "F16", "BF16", "I64", ...).
  virtual std::string dtype(const std::string& key) const = 0;
  /// The tensor of `key` (a CPU tensor of the stored dtype).
  virtual at::Tensor tensor(const std::string& key) const = 0;
  /// How errors name `key` (e.g. with the key it has in the file); the key itself by default.
  virtual std::string describe(const std::string& key) const { return key; }
};

/// A safetensors file as a TensorSource (its own keys, whatever the module's).
class SafeTensorsSource : public TensorSource {
 public:
  explicit SafeTensorsSource(const SafeTensorsFile& file) : file_(file) {}
  std::string origin() const override { return file_.path().string(); }
  std::vector<std::string> keys(const std::vector<std::string>&) const override { return file_.keys(); }
  std::string dtype(const std::string& key) const override { return file_.entry(key).dtype; }
  at::Tensor tensor(const std::string& key) const override { return file_.tensor(key); }

 private:
  const SafeTensorsFile& file_;
};

/// Copies every parameter and buffer of `module` from `file`, converting to the module's dtype.
/// \throw ModelLoadError listing ALL missing, unexpected and shape-mismatched keys, naming the file.
void load_state_dict_strict(torch::nn::Module& module, const SafeTensorsFile& file,
                            const StateDictOptions& options = {});
/// The same from any TensorSource.
void load_state_dict_strict(torch::nn::Module& module, const TensorSource& source,
                            const StateDictOptions& options = {});

}  // namespace dragd3d
