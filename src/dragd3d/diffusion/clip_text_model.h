// Ref: transformers/models/clip/modeling_clip.py (CLIPTextModel, 4.33) and configuration_clip.py
// The CLIP text encoder of Stable Diffusion: token + learned position embedding, pre-LN causal
// transformer layers, final_layer_norm. Module names are the checkpoint keys
// (text_model.embeddings.token_embedding.weight, text_model.encoder.layers.i.self_attn.q_proj, ...).
// A light header: the torch::nn module tree lives in the .cpp.
#pragma once

#include <ATen/core/Tensor.h>
#include <c10/core/Device.h>
#include <c10/core/ScalarType.h>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

namespace torch::nn {
class Module;
}

namespace dragd3d {

class TensorSource;

/// CLIPTextConfig fields the encoder uses (transformers' defaults).
struct CLIPTextConfig {
  int64_t vocab_size = 49408;
  int64_t hidden_size = 512;
  int64_t intermediate_size = 2048;
  int64_t num_hidden_layers = 12;
  int64_t num_attention_heads = 8;
  int64_t max_position_embeddings = 77;
  std::string hidden_act = "quick_gelu";  ///< "quick_gelu" (x·σ(1.702x)) or "gelu" (exact erf)
  double layer_norm_eps = 1e-5;
  int64_t eos_token_id = 2;  ///< 2 (the legacy value real configs keep): pooled at argmax(ids)

  /// Parses a text_encoder/config.json. \throw ModelLoadError naming the file and field.
  static CLIPTextConfig from_json_file(const std::filesystem::path& path);
  /// The SD 2.1-base text encoder (OpenCLIP ViT-H/14 minus its last layer): 23 layers × 1024,
  /// 16 heads, ffn 4096, gelu, vocab 49408.
  static CLIPTextConfig sd21_base();
};

/// CLIPTextModel outputs.
struct CLIPTextOutput {
  at::Tensor last_hidden_state;           ///< [B, S, D] after final_layer_norm
  at::Tensor pooler_output;               ///< [B, D] at the EOS position (see CLIPTextConfig::eos_token_id)
  std::vector<at::Tensor> hidden_states;  ///< L+1 × [B, S, D]: embeddings, then each layer (before final LN)
};

/// A handle on a CLIPTextModel (copies share the weights).
class CLIPTextModel {
 public:
  /// Loads `<dir>/config.json` and `model.safetensors` strictly (float32, CPU); an int64
  /// `text_model.embeddings.position_ids` in the checkpoint is accepted and ignored.
  /// \throw ModelLoadError naming the file and key.
  static CLIPTextModel from_pretrained(const std::filesystem::path& dir);
  /// Builds the model from `config` and loads it strictly from `weights` (Hugging Face key names).
  /// \throw ModelLoadError listing every bad key.
  static CLIPTextModel from_weights(const CLIPTextConfig& config, const TensorSource& weights);
  /// Random weights (N(0, 1/fan_in) weights, norm weights 1 + N(0, 0.2²), biases N(0, 0.1²);
  /// embeddings N(0, 1)), float32, CPU. For benchmarks and tests.
  static CLIPTextModel from_config(const CLIPTextConfig& config, uint64_t seed = 0);

  /// input_ids [B, S] int64 (S ≤ max_position_embeddings) → outputs. No padding mask, as the SD
  /// pipelines call it; the causal mask is additive finfo.min above the diagonal.
  /// `output_hidden_states` fills CLIPTextOutput::hidden_states.
  CLIPTextOutput forward(const at::Tensor& input_ids, bool output_hidden_states = false) const;

  void to(c10::Device device, c10::ScalarType dtype);
  c10::Device device() const;
  c10::ScalarType dtype() const;
  void set_requires_grad(bool requires_grad);
  int64_t num_parameters() const;
  /// Multiply-add FLOPs (×2) of one forward at batch `batch`, sequence `seq`.
  double forward_flops(int64_t batch, int64_t seq) const;
  const CLIPTextConfig& config() const;
  torch::nn::Module& module() const;

  struct Impl;

 private:
  explicit CLIPTextModel(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;
};

}  // namespace dragd3d
