// Ref: transformers/models/clip/modeling_clip.py (CLIPTextModel, CLIPTextTransformer,
// CLIPTextEmbeddings, CLIPEncoderLayer, CLIPAttention, CLIPMLP), transformers 4.33.
#include "dragd3d/diffusion/clip_text_model.h"

#include <cmath>
#include <limits>
#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/linear.h"
#include "dragd3d/diffusion/modeling_utils.h"
#include "dragd3d/diffusion/state_dict.h"

namespace dragd3d {
namespace {

namespace nn = torch::nn;

struct CLIPTextEmbeddingsImpl : nn::Module {
  explicit CLIPTextEmbeddingsImpl(const CLIPTextConfig& c) {
    token_embedding = register_module("token_embedding", nn::Embedding(c.vocab_size, c.hidden_size));
    position_embedding = register_module("position_embedding", nn::Embedding(c.max_position_embeddings, c.hidden_size));
  }
  /// ids [B, S] → [B, S, D]
  torch::Tensor forward(const torch::Tensor& ids) {
    const int64_t S = ids.size(1);
    auto pos = torch::arange(S, torch::TensorOptions().dtype(torch::kInt64).device(ids.device())).unsqueeze(0);
    return token_embedding(ids) + position_embedding(pos);
  }
  nn::Embedding token_embedding{nullptr}, position_embedding{nullptr};
};
TORCH_MODULE(CLIPTextEmbeddings);

struct CLIPAttentionImpl : nn::Module {
  explicit CLIPAttentionImpl(const CLIPTextConfig& c) : heads(c.num_attention_heads) {
    const int64_t D = c.hidden_size;
    DRAGD3D_CHECK_AS(ModelLoadError, D % heads == 0, "CLIPTextModel: hidden_size {} is not divisible by num_attention_heads {}",
                     D, heads);
    head_dim = D / heads;
    scale = 1.0 / std::sqrt(static_cast<double>(head_dim));
    k_proj = register_module("k_proj", nn::Linear(D, D));
    v_proj = register_module("v_proj", nn::Linear(D, D));
    q_proj = register_module("q_proj", nn::Linear(D, D));
    out_proj = register_module("out_proj", nn::Linear(D, D));
  }
  /// x [B, S, D], additive mask [S, S] → [B, S, D]
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask) {
    const int64_t B = x.size(0), S = x.size(1), D = x.size(2);
    auto shape = [&](const torch::Tensor& t) { return t.view({B, S, heads, head_dim}).transpose(1, 2).reshape({B * heads, S, head_dim}); };
    auto q = shape(diffusers::linear(q_proj, x) * scale);
    auto k = shape(diffusers::linear(k_proj, x));
    auto v = shape(diffusers::linear(v_proj, x));
    auto w = torch::bmm(q, k.transpose(1, 2));  // [B·H, S, S]
    w = (w.view({B, heads, S, S}) + mask).view({B * heads, S, S});
    w = torch::softmax(w, -1);
    auto o = torch::bmm(w, v).view({B, heads, S, head_dim}).transpose(1, 2).reshape({B, S, D});
    return diffusers::linear(out_proj, o);
  }
  int64_t heads, head_dim = 0;
  double scale = 1;
  nn::Linear k_proj{nullptr}, v_proj{nullptr}, q_proj{nullptr}, out_proj{nullptr};
};
TORCH_MODULE(CLIPAttention);

struct CLIPMLPImpl : nn::Module {
  explicit CLIPMLPImpl(const CLIPTextConfig& c) : quick_gelu(c.hidden_act == "quick_gelu") {
    fc1 = register_module("fc1", nn::Linear(c.hidden_size, c.intermediate_size));
    fc2 = register_module("fc2", nn::Linear(c.intermediate_size, c.hidden_size));
  }
  torch::Tensor forward(const torch::Tensor& x) {
    auto h = diffusers::linear(fc1, x);
    h = quick_gelu ? h * torch::sigmoid(1.702 * h) : torch::gelu(h);  // gelu: exact erf form
    return diffusers::linear(fc2, h);
  }
  bool quick_gelu;
  nn::Linear fc1{nullptr}, fc2{nullptr};
};
TORCH_MODULE(CLIPMLP);

struct CLIPEncoderLayerImpl : nn::Module {
  explicit CLIPEncoderLayerImpl(const CLIPTextConfig& c) {
    auto ln = [&] { return nn::LayerNorm(nn::LayerNormOptions({c.hidden_size}).eps(c.layer_norm_eps)); };
    self_attn = register_module("self_attn", CLIPAttention(c));
    layer_norm1 = register_module("layer_norm1", ln());
    mlp = register_module("mlp", CLIPMLP(c));
    layer_norm2 = register_module("layer_norm2", ln());
  }
  torch::Tensor forward(const torch::Tensor& x, const torch::Tensor& mask) {
    auto h = x + self_attn(layer_norm1(x), mask);
    return h + mlp(layer_norm2(h));
  }
  CLIPAttention self_attn{nullptr};
  nn::LayerNorm layer_norm1{nullptr}, layer_norm2{nullptr};
  CLIPMLP mlp{nullptr};
};
TORCH_MODULE(CLIPEncoderLayer);

struct CLIPEncoderImpl : nn::Module {
  explicit CLIPEncoderImpl(const CLIPTextConfig& c) {
    layers = register_module("layers", nn::ModuleList());
    for (int64_t i = 0; i < c.num_hidden_layers; ++i) layers->push_back(CLIPEncoderLayer(c));
  }
  nn::ModuleList layers{nullptr};
};
TORCH_MODULE(CLIPEncoder);

struct CLIPTextTransformerImpl : nn::Module {
  explicit CLIPTextTransformerImpl(const CLIPTextConfig& c) {
    embeddings = register_module("embeddings", CLIPTextEmbeddings(c));
    encoder = register_module("encoder", CLIPEncoder(c));
    final_layer_norm =
        register_module("final_layer_norm", nn::LayerNorm(nn::LayerNormOptions({c.hidden_size}).eps(c.layer_norm_eps)));
  }
  CLIPTextEmbeddings embeddings{nullptr};
  CLIPEncoder encoder{nullptr};
  nn::LayerNorm final_layer_norm{nullptr};
};
TORCH_MODULE(CLIPTextTransformer);

struct CLIPTextModelModule : nn::Module {
  explicit CLIPTextModelModule(const CLIPTextConfig& c) { text_model = register_module("text_model", CLIPTextTransformer(c)); }
  CLIPTextTransformer text_model{nullptr};
};

}  // namespace

struct CLIPTextModel::Impl {
  CLIPTextConfig config;
  std::shared_ptr<CLIPTextModelModule> module;
};

CLIPTextModel::CLIPTextModel(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

CLIPTextConfig CLIPTextConfig::from_json_file(const std::filesystem::path& path) {
  diffusers::ConfigFile f(path);
  CLIPTextConfig c;
  c.vocab_size = f.get_int("vocab_size", c.vocab_size);
  c.hidden_size = f.get_int("hidden_size", c.hidden_size);
  c.intermediate_size = f.get_int("intermediate_size", c.intermediate_size);
  c.num_hidden_layers = f.get_int("num_hidden_layers", c.num_hidden_layers);
  c.num_attention_heads = f.get_int("num_attention_heads", c.num_attention_heads);
  c.max_position_embeddings = f.get_int("max_position_embeddings", c.max_position_embeddings);
  c.hidden_act = f.get_string("hidden_act", c.hidden_act);
  c.layer_norm_eps = f.get_double("layer_norm_eps", c.layer_norm_eps);
  c.eos_token_id = f.get_int("eos_token_id", c.eos_token_id);
  if (c.hidden_act != "gelu" && c.hidden_act != "quick_gelu")
    f.fail("hidden_act", fmt::format("'{}' is not supported (gelu or quick_gelu)", c.hidden_act));
  for (const auto& [k, v] : {std::pair{"hidden_size", c.hidden_size}, {"num_hidden_layers", c.num_hidden_layers},
                             {"num_attention_heads", c.num_attention_heads}, {"vocab_size", c.vocab_size},
                             {"max_position_embeddings", c.max_position_embeddings}, {"intermediate_size", c.intermediate_size}})
    if (v <= 0) f.fail(k, fmt::format("must be positive, got {}", v));
  if (c.hidden_size % c.num_attention_heads != 0)
    f.fail("num_attention_heads", fmt::format("{} does not divide hidden_size {}", c.num_attention_heads, c.hidden_size));
  return c;
}

CLIPTextConfig CLIPTextConfig::sd21_base() {
  CLIPTextConfig c;
  c.vocab_size = 49408;
  c.hidden_size = 1024;
  c.intermediate_size = 4096;
  c.num_hidden_layers = 23;
  c.num_attention_heads = 16;
  c.max_position_embeddings = 77;
  c.hidden_act = "gelu";
  return c;
}

CLIPTextModel CLIPTextModel::from_config(const CLIPTextConfig& config, uint64_t seed) {
  auto impl = std::make_shared<Impl>();
  impl->config = config;
  impl->module = std::make_shared<CLIPTextModelModule>(config);
  diffusers::randomize_parameters(*impl->module, seed);
  impl->module->eval();
  return CLIPTextModel(impl);
}

CLIPTextModel CLIPTextModel::from_pretrained(const std::filesystem::path& dir) {
  const auto config_path = dir / "config.json";
  if (!std::filesystem::exists(config_path))
    throw ModelLoadError(fmt::format("{}: missing config.json of the text encoder", config_path.string()));
  auto impl = std::make_shared<Impl>();
  impl->config = CLIPTextConfig::from_json_file(config_path);
  impl->module = std::make_shared<CLIPTextModelModule>(impl->config);
  const auto weights = dir / "model.safetensors";
  if (!std::filesystem::exists(weights))
    throw ModelLoadError(fmt::format("{}: missing text encoder weights (only safetensors checkpoints are read)",
                                     weights.string()));
  StateDictOptions opts;
  opts.ignore_unexpected = {"text_model.embeddings.position_ids"};  // old checkpoints carry it (int64)
  load_state_dict_strict(*impl->module, SafeTensorsFile(weights), opts);
  impl->module->eval();
  return CLIPTextModel(impl);
}

CLIPTextModel CLIPTextModel::from_weights(const CLIPTextConfig& config, const TensorSource& weights) {
  auto impl = std::make_shared<Impl>();
  impl->config = config;
  impl->module = std::make_shared<CLIPTextModelModule>(impl->config);
  load_state_dict_strict(*impl->module, weights);
  impl->module->eval();
  return CLIPTextModel(impl);
}

CLIPTextOutput CLIPTextModel::forward(const at::Tensor& input_ids, bool output_hidden_states) const {
  const auto& c = impl_->config;
  DRAGD3D_CHECK(input_ids.dim() == 2, "CLIPTextModel: input_ids must have shape [B, S], got {} dims", input_ids.dim());
  DRAGD3D_CHECK(input_ids.size(1) <= c.max_position_embeddings,
                "CLIPTextModel: input_ids has {} tokens, more than max_position_embeddings {}", input_ids.size(1),
                c.max_position_embeddings);
  auto& tm = *impl_->module->text_model;
  const auto ids = input_ids.to(device(), torch::kInt64);
  const int64_t S = ids.size(1);
  CLIPTextOutput out;
  // 1. embeddings  [B, S, D]
  auto h = tm.embeddings->forward(ids);
  if (output_hidden_states) out.hidden_states.push_back(h);
  // 2. causal mask: finfo.min strictly above the diagonal, added to the scores
  auto mask = torch::full({S, S}, std::numeric_limits<float>::lowest(), h.options()).triu(1);
  // 3. encoder layers
  for (const auto& layer : *tm.encoder->layers) {
    h = layer->as<CLIPEncoderLayerImpl>()->forward(h, mask);
    if (output_hidden_states) out.hidden_states.push_back(h);
  }
  // 4. final_layer_norm and pooling
  out.last_hidden_state = tm.final_layer_norm(h);
  const auto batch = torch::arange(ids.size(0), ids.options());
  // eos_token_id == 2 is the legacy config value: the EOS is then the highest id (argmax).
  const auto eos_pos = c.eos_token_id == 2 ? ids.argmax(-1) : ids.eq(c.eos_token_id).to(torch::kInt32).argmax(-1);
  out.pooler_output = out.last_hidden_state.index({batch, eos_pos});
  return out;
}

void CLIPTextModel::to(c10::Device device, c10::ScalarType dtype) { impl_->module->to(device, dtype); }
c10::Device CLIPTextModel::device() const { return impl_->module->parameters().front().device(); }
c10::ScalarType CLIPTextModel::dtype() const { return impl_->module->parameters().front().scalar_type(); }
void CLIPTextModel::set_requires_grad(bool requires_grad) {
  for (auto& p : impl_->module->parameters()) p.set_requires_grad(requires_grad);
}
int64_t CLIPTextModel::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->module->parameters()) n += p.numel();
  return n;
}
double CLIPTextModel::forward_flops(int64_t batch, int64_t seq) const {
  const auto& c = impl_->config;
  const double B = static_cast<double>(batch), S = static_cast<double>(seq), D = static_cast<double>(c.hidden_size),
               F = static_cast<double>(c.intermediate_size);
  // per layer: q, k, v, out projections 4·S·D², scores and weighted sum 2·S²·D, MLP 2·S·D·F (MACs)
  const double macs = static_cast<double>(c.num_hidden_layers) * B * (4 * S * D * D + 2 * S * S * D + 2 * S * D * F);
  return 2 * macs;
}
const CLIPTextConfig& CLIPTextModel::config() const { return impl_->config; }
torch::nn::Module& CLIPTextModel::module() const { return *impl_->module; }

}  // namespace dragd3d
