// Ref: diffusers v0.24 src/diffusers/models/modeling_utils.py, src/diffusers/configuration_utils.py
#include "dragd3d/diffusion/modeling_utils.h"

#include <torch/torch.h>
#include <ATen/CPUGeneratorImpl.h>

#include <cmath>
#include <fstream>
#include <sstream>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/safetensors.h"

namespace dragd3d::diffusers {

namespace fs = std::filesystem;

void load_component_weights(torch::nn::Module& module, const fs::path& component_dir,
                            const StateDictOptions& options) {
  const auto path = component_dir / "diffusion_pytorch_model.safetensors";
  if (!fs::exists(path)) {
    std::string hint;
    if (fs::exists(component_dir / "diffusion_pytorch_model.bin"))
      hint = " (only diffusion_pytorch_model.bin is there; convert it to safetensors)";
    throw ModelLoadError(fmt::format("{}: no such checkpoint{}", path.string(), hint));
  }
  SafeTensorsFile file(path);
  load_state_dict_strict(module, file, options);
}

void randomize_parameters(torch::nn::Module& module, uint64_t seed) {
  torch::NoGradGuard no_grad;
  auto gen = at::detail::createCPUGenerator(seed);
  for (auto& item : module.named_parameters(/*recurse=*/true)) {
    const auto& name = item.key();
    auto p = item.value();
    // Drawn on the CPU in float32 so that a seed gives the same model on every device and dtype.
    auto cpu = torch::empty(p.sizes(), torch::kFloat32);
    if (p.dim() >= 2) {
      const double fan_in = static_cast<double>(p.numel() / p.size(0));
      cpu.normal_(0.0, 1.0 / std::sqrt(fan_in), gen);
    } else if (name.size() > 7 && name.compare(name.size() - 7, 7, ".weight") == 0) {
      cpu.normal_(1.0, 0.2, gen);  // GroupNorm / LayerNorm scales
    } else {
      cpu.normal_(0.0, 0.1, gen);
    }
    p.copy_(cpu);
  }
}

void set_conv_weights_channels_last(torch::nn::Module& module, bool channels_last) {
  torch::NoGradGuard no_grad;
  const auto format = channels_last ? at::MemoryFormat::ChannelsLast : at::MemoryFormat::Contiguous;
  for (auto& p : module.parameters())
    if (p.dim() == 4) p.set_data(p.data().contiguous(format));
}

ConfigFile::ConfigFile(const fs::path& path) : origin_(path.string()) {
  std::ifstream in(path);
  if (!in) throw ModelLoadError(fmt::format("{}: cannot open the component's config.json", origin_));
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    json_ = nlohmann::json::parse(ss.str());
  } catch (const std::exception& e) {
    throw ModelLoadError(fmt::format("{}: invalid JSON: {}", origin_, e.what()));
  }
  if (!json_.is_object()) throw ModelLoadError(fmt::format("{}: expected a JSON object", origin_));
}

ConfigFile::ConfigFile(nlohmann::json json, std::string origin) : json_(std::move(json)), origin_(std::move(origin)) {
  if (!json_.is_object()) throw ModelLoadError(fmt::format("{}: expected a JSON object", origin_));
}

bool ConfigFile::has(const std::string& key) const { return json_.contains(key) && !json_.at(key).is_null(); }

void ConfigFile::fail(const std::string& key, const std::string& what) const {
  throw ModelLoadError(fmt::format("{}: field '{}': {}", origin_, key, what));
}

int64_t ConfigFile::get_int(const std::string& key, int64_t fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_number_integer()) fail(key, "expected an integer, got " + v.dump());
  return v.get<int64_t>();
}

double ConfigFile::get_double(const std::string& key, double fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_number()) fail(key, "expected a number, got " + v.dump());
  return v.get<double>();
}

bool ConfigFile::get_bool(const std::string& key, bool fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_boolean()) fail(key, "expected true or false, got " + v.dump());
  return v.get<bool>();
}

std::string ConfigFile::get_string(const std::string& key, const std::string& fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_string()) fail(key, "expected a string, got " + v.dump());
  return v.get<std::string>();
}

std::vector<int64_t> ConfigFile::get_int_list(const std::string& key, const std::vector<int64_t>& fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_array()) fail(key, "expected a list of integers, got " + v.dump());
  std::vector<int64_t> out;
  for (const auto& e : v) {
    if (!e.is_number_integer()) fail(key, "expected a list of integers, got " + v.dump());
    out.push_back(e.get<int64_t>());
  }
  return out;
}

std::vector<std::string> ConfigFile::get_string_list(const std::string& key,
                                                     const std::vector<std::string>& fallback) const {
  if (!has(key)) return fallback;
  const auto& v = json_.at(key);
  if (!v.is_array()) fail(key, "expected a list of strings, got " + v.dump());
  std::vector<std::string> out;
  for (const auto& e : v) {
    if (!e.is_string()) fail(key, "expected a list of strings, got " + v.dump());
    out.push_back(e.get<std::string>());
  }
  return out;
}

std::vector<int64_t> ConfigFile::get_int_or_list(const std::string& key, int64_t fallback, size_t n) const {
  if (!has(key)) return std::vector<int64_t>(n, fallback);
  const auto& v = json_.at(key);
  if (v.is_number_integer()) return std::vector<int64_t>(n, v.get<int64_t>());
  auto list = get_int_list(key, {});
  if (list.size() != n) fail(key, fmt::format("expected an integer or a list of {} integers, got {}", n, v.dump()));
  return list;
}

void ConfigFile::require(const std::string& key, const std::vector<nlohmann::json>& allowed, const char* why) const {
  if (!has(key)) return;
  const auto& v = json_.at(key);
  for (const auto& a : allowed)
    if (v == a) return;
  fail(key, fmt::format("value {} is not supported ({})", v.dump(), why));
}

}  // namespace dragd3d::diffusers
