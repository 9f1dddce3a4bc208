// Ref: diffusers v0.24 src/diffusers/models/unet_2d_condition.py
#include "dragd3d/diffusion/unet_2d_condition.h"

#include <torch/torch.h>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/embeddings.h"
#include "dragd3d/diffusion/modeling_utils.h"
#include "dragd3d/diffusion/unet_2d_blocks.h"

namespace dragd3d {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

UNet2DConditionConfig parse_unet_config(const diffusers::ConfigFile& f) {
  UNet2DConditionConfig c;
  // Fields outside SD 1.x/2.x must keep their defaults.
  const char* sd = "this port implements the SD 1.x/2.x UNet only";
  f.require("_class_name", {"UNet2DConditionModel"}, "expected a UNet2DConditionModel config");
  f.require("act_fn", {"silu"}, sd);
  f.require("time_embedding_type", {"positional"}, sd);
  f.require("resnet_time_scale_shift", {"default"}, sd);
  f.require("attention_type", {"default"}, sd);
  f.require("class_embed_type", {}, sd);
  f.require("addition_embed_type", {}, sd);
  f.require("num_class_embeds", {}, sd);
  f.require("encoder_hid_dim", {}, sd);
  f.require("encoder_hid_dim_type", {}, sd);
  f.require("time_embedding_dim", {}, sd);
  f.require("time_embedding_act_fn", {}, sd);
  f.require("timestep_post_act", {}, sd);
  f.require("time_cond_proj_dim", {}, sd);
  f.require("projection_class_embeddings_input_dim", {}, sd);
  f.require("cross_attention_norm", {}, sd);
  f.require("only_cross_attention", {false}, sd);
  f.require("dual_cross_attention", {false}, sd);
  f.require("mid_block_only_cross_attention", {false}, sd);
  f.require("resnet_skip_time_act", {false}, sd);
  f.require("resnet_out_scale_factor", {1.0, 1}, sd);
  f.require("class_embeddings_concat", {false}, sd);
  f.require("conv_in_kernel", {3}, sd);
  f.require("conv_out_kernel", {3}, sd);
  f.require("reverse_transformer_layers_per_block", {}, sd);
  // diffusers v0.24 itself refuses num_attention_heads (attention_head_dim carries the head counts).
  f.require("num_attention_heads", {}, "diffusers v0.24 does not accept it; heads come from attention_head_dim");

  c.sample_size = f.get_int("sample_size", 0);
  c.in_channels = f.get_int("in_channels", c.in_channels);
  c.out_channels = f.get_int("out_channels", c.out_channels);
  c.center_input_sample = f.get_bool("center_input_sample", c.center_input_sample);
  c.flip_sin_to_cos = f.get_bool("flip_sin_to_cos", c.flip_sin_to_cos);
  c.freq_shift = f.get_double("freq_shift", c.freq_shift);
  c.down_block_types = f.get_string_list("down_block_types", c.down_block_types);
  c.mid_block_type = f.get_string("mid_block_type", c.mid_block_type);
  c.up_block_types = f.get_string_list("up_block_types", c.up_block_types);
  c.block_out_channels = f.get_int_list("block_out_channels", c.block_out_channels);
  if (f.has("layers_per_block")) {
    auto lpb = f.get_int_or_list("layers_per_block", 2, c.down_block_types.size());
    for (auto v : lpb)
      if (v != lpb[0]) f.fail("layers_per_block", "per-block layer counts are not supported");
    c.layers_per_block = lpb[0];
  }
  c.downsample_padding = f.get_int("downsample_padding", c.downsample_padding);
  c.mid_block_scale_factor = f.get_double("mid_block_scale_factor", c.mid_block_scale_factor);
  c.norm_num_groups = f.get_int("norm_num_groups", c.norm_num_groups);
  c.norm_eps = f.get_double("norm_eps", c.norm_eps);
  c.cross_attention_dim = f.get_int("cross_attention_dim", c.cross_attention_dim);
  const size_t n = c.down_block_types.size();
  c.transformer_layers_per_block = f.get_int_or_list("transformer_layers_per_block", 1, n);
  c.attention_head_dim = f.get_int_or_list("attention_head_dim", 8, n);
  c.use_linear_projection = f.get_bool("use_linear_projection", c.use_linear_projection);
  c.upcast_attention = f.get_bool("upcast_attention", c.upcast_attention);

  // Consistency, as upstream checks it.
  if (c.block_out_channels.size() != n)
    f.fail("block_out_channels", fmt::format("has {} entries but down_block_types has {}", c.block_out_channels.size(), n));
  if (c.up_block_types.size() != n)
    f.fail("up_block_types", fmt::format("has {} entries but down_block_types has {}", c.up_block_types.size(), n));
  for (size_t i = 0; i < n; ++i) {
    const auto& t = c.down_block_types[i];
    if (t != "CrossAttnDownBlock2D" && t != "DownBlock2D")
      f.fail(fmt::format("down_block_types[{}]", i),
             fmt::format("unknown block type '{}' (expected CrossAttnDownBlock2D or DownBlock2D)", t));
    const auto& u = c.up_block_types[i];
    if (u != "CrossAttnUpBlock2D" && u != "UpBlock2D")
      f.fail(fmt::format("up_block_types[{}]", i),
             fmt::format("unknown block type '{}' (expected CrossAttnUpBlock2D or UpBlock2D)", u));
    if (c.attention_head_dim[i] <= 0 || c.block_out_channels[i] % c.attention_head_dim[i] != 0)
      f.fail("attention_head_dim", fmt::format("{} heads do not divide {} channels of block {}",
                                               c.attention_head_dim[i], c.block_out_channels[i], i));
    if (c.block_out_channels[i] % c.norm_num_groups != 0)
      f.fail("norm_num_groups", fmt::format("{} groups do not divide {} channels", c.norm_num_groups, c.block_out_channels[i]));
  }
  if (c.mid_block_type != "UNetMidBlock2DCrossAttn")
    f.fail("mid_block_type", fmt::format("unknown block type '{}' (expected UNetMidBlock2DCrossAttn)", c.mid_block_type));
  return c;
}

}  // namespace

UNet2DConditionConfig UNet2DConditionConfig::from_json_file(const fs::path& path) {
  return parse_unet_config(diffusers::ConfigFile(path));
}

UNet2DConditionConfig UNet2DConditionConfig::from_json_string(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw ModelLoadError(fmt::format("{}: invalid JSON: {}", origin, e.what()));
  }
  return parse_unet_config(diffusers::ConfigFile(std::move(j), origin));
}

UNet2DConditionConfig UNet2DConditionConfig::sd21_base() {
  UNet2DConditionConfig c;
  c.sample_size = 64;
  c.block_out_channels = {320, 640, 1280, 1280};
  c.attention_head_dim = {5, 10, 20, 20};
  c.cross_attention_dim = 1024;
  c.layers_per_block = 2;
  c.use_linear_projection = true;
  return c;
}

namespace diffusers {

/// The module tree of UNet2DConditionModel; names are the checkpoint keys.
class UNet2DConditionModelImpl : public torch::nn::Module {
 public:
  explicit UNet2DConditionModelImpl(const UNet2DConditionConfig& c) : config(c) {
    const auto& boc = c.block_out_channels;
    const int64_t n = static_cast<int64_t>(boc.size());
    const int64_t time_embed_dim = boc[0] * 4;
    // time
    time_proj = register_module("time_proj", Timesteps(boc[0], c.flip_sin_to_cos, c.freq_shift));
    time_embedding = register_module("time_embedding", TimestepEmbedding(boc[0], time_embed_dim));
    // input
    conv_in = register_module("conv_in", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.in_channels, boc[0], 3).padding(1)));

    UNetBlockOptions base;
    base.num_layers = c.layers_per_block;
    base.temb_channels = time_embed_dim;
    base.resnet_groups = c.norm_num_groups;
    base.resnet_eps = c.norm_eps;
    base.downsample_padding = c.downsample_padding;
    base.cross_attention_dim = c.cross_attention_dim;
    base.use_linear_projection = c.use_linear_projection;
    base.upcast_attention = c.upcast_attention;

    // down
    down_blocks = register_module("down_blocks", torch::nn::ModuleList());
    int64_t output_channel = boc[0];
    for (int64_t i = 0; i < n; ++i) {
      auto o = base;
      o.in_channels = output_channel;
      output_channel = boc[i];
      o.out_channels = output_channel;
      o.add_sample = i != n - 1;
      o.num_attention_heads = c.attention_head_dim[i];
      o.transformer_layers = c.transformer_layers_per_block[i];
      std::shared_ptr<UNetDownBlock> block;
      if (c.down_block_types[i] == "CrossAttnDownBlock2D")
        block = std::make_shared<CrossAttnDownBlock2DImpl>(o);
      else
        block = std::make_shared<DownBlock2DImpl>(o);
      down_blocks->push_back(block);
      down_.push_back(block);
    }
    // mid
    {
      auto o = base;
      o.in_channels = boc[n - 1];
      o.num_layers = 1;
      o.num_attention_heads = c.attention_head_dim[n - 1];
      o.transformer_layers = c.transformer_layers_per_block[n - 1];
      o.output_scale_factor = c.mid_block_scale_factor;
      mid_block = register_module("mid_block", UNetMidBlock2DCrossAttn(o));
    }
    // up: reversed channels, head counts and transformer depths
    up_blocks = register_module("up_blocks", torch::nn::ModuleList());
    std::vector<int64_t> rboc(boc.rbegin(), boc.rend());
    std::vector<int64_t> rheads(c.attention_head_dim.rbegin(), c.attention_head_dim.rend());
    std::vector<int64_t> rlayers(c.transformer_layers_per_block.rbegin(), c.transformer_layers_per_block.rend());
    output_channel = rboc[0];
    for (int64_t i = 0; i < n; ++i) {
      auto o = base;
      o.num_layers = c.layers_per_block + 1;
      o.prev_output_channels = output_channel;
      output_channel = rboc[i];
      o.out_channels = output_channel;
      o.in_channels = rboc[std::min(i + 1, n - 1)];
      o.add_sample = i != n - 1;
      o.num_attention_heads = rheads[i];
      o.transformer_layers = rlayers[i];
      std::shared_ptr<UNetUpBlock> block;
      if (c.up_block_types[i] == "CrossAttnUpBlock2D")
        block = std::make_shared<CrossAttnUpBlock2DImpl>(o);
      else
        block = std::make_shared<UpBlock2DImpl>(o);
      up_blocks->push_back(block);
      up_.push_back(block);
    }
    // output
    conv_norm_out = register_module(
        "conv_norm_out", torch::nn::GroupNorm(torch::nn::GroupNormOptions(c.norm_num_groups, boc[0]).eps(c.norm_eps)));
    conv_out = register_module("conv_out", torch::nn::Conv2d(torch::nn::Conv2dOptions(boc[0], c.out_channels, 3).padding(1)));
  }

  at::Tensor forward(const at::Tensor& sample_in, const at::Tensor& timesteps_in, const at::Tensor& ehs,
                     TensorMap* inter) {
    DRAGD3D_CHECK(sample_in.dim() == 4 && sample_in.size(1) == config.in_channels,
                  "UNet2DConditionModel: sample must be [B, {}, H, W], got {}", config.in_channels,
                  fmt::format("{}", fmt::join(sample_in.sizes(), ", ")));
    const int64_t B = sample_in.size(0);
    DRAGD3D_CHECK(ehs.dim() == 3 && ehs.size(0) == B && ehs.size(2) == config.cross_attention_dim,
                  "UNet2DConditionModel: encoder_hidden_states must be [{}, S, {}], got [{}]", B,
                  config.cross_attention_dim, fmt::join(ehs.sizes(), ", "));
    auto record = [&](const char* name, const at::Tensor& t) {
      if (inter) (*inter)[name] = t;
    };
    // 0. center input if necessary
    auto sample = config.center_input_sample ? 2 * sample_in - 1.0 : sample_in;

    // 1. time: a 0-d timestep is broadcast; per-sample timesteps stay as given
    auto timesteps = timesteps_in.to(sample.device());
    if (timesteps.dim() == 0) timesteps = timesteps.reshape({1});
    DRAGD3D_CHECK(timesteps.dim() == 1 && (timesteps.size(0) == B || timesteps.size(0) == 1),
                  "UNet2DConditionModel: timesteps must be a scalar or [{}], got {} values", B, timesteps.numel());
    timesteps = timesteps.expand({B});
    auto t_emb = time_proj(timesteps).to(sample.scalar_type());  // [B, C0]
    record("time_proj", t_emb);
    auto emb = time_embedding(t_emb);                            // [B, 4·C0]
    record("time_embedding", emb);

    // 2. pre-process
    sample = conv_in(sample);                                    // [B, C0, H, W]
    record("conv_in", sample);

    // 3. down
    std::vector<at::Tensor> skips{sample};
    for (size_t i = 0; i < down_.size(); ++i) {
      auto [h, res] = down_[i]->forward(sample, emb, ehs);       // [B, C_i, H/2^i', W/2^i']
      sample = h;
      skips.insert(skips.end(), res.begin(), res.end());
      if (inter) (*inter)["down_blocks." + std::to_string(i)] = sample;
    }

    // 4. mid
    sample = mid_block(sample, emb, ehs);
    record("mid_block", sample);

    // 5. up: each block consumes its resnets' count of skips from the back; the upsampler
    //    targets the spatial size of the next skip (odd latent sizes work as upstream).
    for (size_t i = 0; i < up_.size(); ++i) {
      const bool is_final = i + 1 == up_.size();
      const size_t take = static_cast<size_t>(config.layers_per_block + 1);
      std::optional<std::vector<int64_t>> upsample_size;
      if (!is_final && skips.size() > take) {
        const auto& next = skips[skips.size() - take - 1];
        upsample_size = std::vector<int64_t>{next.size(2), next.size(3)};
      }
      sample = up_[i]->forward(sample, skips, emb, ehs, upsample_size);
      if (inter) (*inter)["up_blocks." + std::to_string(i)] = sample;
    }

    // 6. post-process
    sample = conv_norm_out(sample);
    record("conv_norm_out", sample);
    sample = conv_out(torch::silu(sample));                      // [B, out, H, W]
    return sample;
  }

  UNet2DConditionConfig config;
  Timesteps time_proj{nullptr};
  TimestepEmbedding time_embedding{nullptr};
  torch::nn::Conv2d conv_in{nullptr}, conv_out{nullptr};
  torch::nn::ModuleList down_blocks{nullptr}, up_blocks{nullptr};
  UNetMidBlock2DCrossAttn mid_block{nullptr};
  torch::nn::GroupNorm conv_norm_out{nullptr};

 private:
  std::vector<std::shared_ptr<UNetDownBlock>> down_;
  std::vector<std::shared_ptr<UNetUpBlock>> up_;
};

}  // namespace diffusers

struct UNet2DConditionModel::Impl {
  std::shared_ptr<diffusers::UNet2DConditionModelImpl> module;
};

UNet2DConditionModel::UNet2DConditionModel(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

UNet2DConditionModel UNet2DConditionModel::from_pretrained(const fs::path& unet_dir) {
  auto config = UNet2DConditionConfig::from_json_file(unet_dir / "config.json");
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::UNet2DConditionModelImpl>(config);
  diffusers::load_component_weights(*impl->module, unet_dir);
  impl->module->eval();
  return UNet2DConditionModel(impl);
}

UNet2DConditionModel UNet2DConditionModel::from_weights(const UNet2DConditionConfig& config,
                                                       const TensorSource& weights) {
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::UNet2DConditionModelImpl>(config);
  load_state_dict_strict(*impl->module, weights);
  impl->module->eval();
  return UNet2DConditionModel(impl);
}

UNet2DConditionModel UNet2DConditionModel::from_config(const UNet2DConditionConfig& config, uint64_t seed) {
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::UNet2DConditionModelImpl>(config);
  diffusers::randomize_parameters(*impl->module, seed);
  impl->module->eval();
  return UNet2DConditionModel(impl);
}

at::Tensor UNet2DConditionModel::forward(const at::Tensor& sample, const at::Tensor& timesteps,
                                         const at::Tensor& encoder_hidden_states, TensorMap* intermediates) const {
  return impl_->module->forward(sample, timesteps, encoder_hidden_states, intermediates);
}

at::Tensor UNet2DConditionModel::forward(const at::Tensor& sample, int64_t timestep,
                                         const at::Tensor& encoder_hidden_states) const {
  // A Python int becomes an int64 tensor upstream.
  return forward(sample, torch::tensor(timestep, torch::kInt64), encoder_hidden_states);
}

void UNet2DConditionModel::to(c10::Device device, c10::ScalarType dtype) { impl_->module->to(device, dtype); }

c10::Device UNet2DConditionModel::device() const { return impl_->module->conv_in->weight.device(); }

c10::ScalarType UNet2DConditionModel::dtype() const { return impl_->module->conv_in->weight.scalar_type(); }

void UNet2DConditionModel::set_attention_backend(std::optional<AttentionBackend> backend) {
  diffusers::set_attention_backend_recursive(*impl_->module, backend);
}

void UNet2DConditionModel::set_channels_last(bool channels_last) {
  diffusers::set_conv_weights_channels_last(*impl_->module, channels_last);
}

void UNet2DConditionModel::set_requires_grad(bool requires_grad) {
  for (auto& p : impl_->module->parameters()) p.requires_grad_(requires_grad);
}

int64_t UNet2DConditionModel::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->module->parameters()) n += p.numel();
  return n;
}

const UNet2DConditionConfig& UNet2DConditionModel::config() const { return impl_->module->config; }

torch::nn::Module& UNet2DConditionModel::module() const { return *impl_->module; }

}  // namespace dragd3d
