// Ref: diffusers v0.24 src/diffusers/models/modeling_utils.py (from_pretrained's weight lookup)
//      and src/diffusers/configuration_utils.py (config.json with the class defaults)
// Shared by the UNet and VAE ports: finding and strictly loading a component's weights, the
// random initialisation used for benchmarks, and typed access to config.json fields.
// Internal to the diffusion module (includes torch and nlohmann_json).
#pragma once

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <torch/nn/module.h>

#include "dragd3d/diffusion/state_dict.h"

namespace dragd3d::diffusers {

/// Loads `<component_dir>/diffusion_pytorch_model.safetensors` into `module` strictly.
/// \throw ModelLoadError naming the folder when no safetensors checkpoint is there, or (from
/// load_state_dict_strict) listing every missing/unexpected/mis-shaped key.
void load_component_weights(torch::nn::Module& module, const std::filesystem::path& component_dir,
                            const StateDictOptions& options = {});

/// The golden data's random scheme, which keeps activations O(1) at any width:
/// ≥2-D weights ~ N(0, 1/fan_in); norm weights 1 + N(0, 0.2²); biases and other 1-D ~ N(0, 0.1²).
void randomize_parameters(torch::nn::Module& module, uint64_t seed);

/// Converts every 4-D parameter to channels-last (or back to contiguous NCHW).
void set_conv_weights_channels_last(torch::nn::Module& module, bool channels_last);

/// config.json of a component, with errors that name the file and the field.
class ConfigFile {
 public:
  /// \throw ModelLoadError when missing or not a JSON object.
  explicit ConfigFile(const std::filesystem::path& path);
  ConfigFile(nlohmann::json json, std::string origin);

  const std::string& origin() const { return origin_; }
  bool has(const std::string& key) const;  ///< present and not null
  int64_t get_int(const std::string& key, int64_t fallback) const;
  double get_double(const std::string& key, double fallback) const;
  bool get_bool(const std::string& key, bool fallback) const;
  std::string get_string(const std::string& key, const std::string& fallback) const;
  std::vector<int64_t> get_int_list(const std::string& key, const std::vector<int64_t>& fallback) const;
  std::vector<std::string> get_string_list(const std::string& key, const std::vector<std::string>& fallback) const;
  /// An int, or a list of ints of length `n`, as a list of length n.
  std::vector<int64_t> get_int_or_list(const std::string& key, int64_t fallback, size_t n) const;
  /// Throws unless `key` is absent, null, or equal to one of `allowed` (the only values this port
  /// implements): "<file>: field 'key' = value is not supported (...)".
  void require(const std::string& key, const std::vector<nlohmann::json>& allowed, const char* why) const;
  /// ModelLoadError "<file>: field '<key>': <what>".
  [[noreturn]] void fail(const std::string& key, const std::string& what) const;

 private:
  nlohmann::json json_;
  std::string origin_;
};

}  // namespace dragd3d::diffusers
