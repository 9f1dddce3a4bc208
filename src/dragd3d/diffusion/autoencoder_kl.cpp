// Ref: diffusers v0.24 src/diffusers/models/autoencoder_kl.py and src/diffusers/models/vae.py
#include "dragd3d/diffusion/autoencoder_kl.h"

#include <torch/torch.h>

#include <cstring>

#include "dragd3d/core/check.h"
#include "dragd3d/diffusion/conv2d.h"
#include "dragd3d/diffusion/modeling_utils.h"
#include "dragd3d/diffusion/unet_2d_blocks.h"

namespace dragd3d {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

AutoencoderKLConfig parse_vae_config(const diffusers::ConfigFile& f) {
  AutoencoderKLConfig c;
  f.require("_class_name", {"AutoencoderKL"}, "expected an AutoencoderKL config");
  f.require("act_fn", {"silu"}, "this port implements the SD VAE only");
  c.in_channels = f.get_int("in_channels", c.in_channels);
  c.out_channels = f.get_int("out_channels", c.out_channels);
  c.down_block_types = f.get_string_list("down_block_types", c.down_block_types);
  c.up_block_types = f.get_string_list("up_block_types", c.up_block_types);
  c.block_out_channels = f.get_int_list("block_out_channels", c.block_out_channels);
  c.layers_per_block = f.get_int("layers_per_block", c.layers_per_block);
  c.latent_channels = f.get_int("latent_channels", c.latent_channels);
  c.norm_num_groups = f.get_int("norm_num_groups", c.norm_num_groups);
  c.sample_size = f.get_int("sample_size", c.sample_size);
  c.scaling_factor = f.get_double("scaling_factor", c.scaling_factor);
  c.force_upcast = f.get_bool("force_upcast", c.force_upcast);
  const size_t n = c.block_out_channels.size();
  if (c.down_block_types.size() != n)
    f.fail("down_block_types", fmt::format("has {} entries but block_out_channels has {}", c.down_block_types.size(), n));
  if (c.up_block_types.size() != n)
    f.fail("up_block_types", fmt::format("has {} entries but block_out_channels has {}", c.up_block_types.size(), n));
  for (size_t i = 0; i < n; ++i) {
    if (c.down_block_types[i] != "DownEncoderBlock2D")
      f.fail(fmt::format("down_block_types[{}]", i),
             fmt::format("unknown block type '{}' (expected DownEncoderBlock2D)", c.down_block_types[i]));
    if (c.up_block_types[i] != "UpDecoderBlock2D")
      f.fail(fmt::format("up_block_types[{}]", i),
             fmt::format("unknown block type '{}' (expected UpDecoderBlock2D)", c.up_block_types[i]));
    if (c.block_out_channels[i] % c.norm_num_groups != 0)
      f.fail("norm_num_groups", fmt::format("{} groups do not divide {} channels", c.norm_num_groups, c.block_out_channels[i]));
  }
  return c;
}

/// The deprecated VAE attention names of old checkpoints (query/key/value/proj_attn) → current ones.
std::string rename_deprecated_attention(const std::string& key) {
  static const std::pair<const char*, const char*> kMap[] = {
      {".query.", ".to_q."}, {".key.", ".to_k."}, {".value.", ".to_v."}, {".proj_attn.", ".to_out.0."}};
  if (key.find(".attentions.") == std::string::npos) return key;
  for (const auto& [from, to] : kMap) {
    const auto pos = key.find(from);
    if (pos != std::string::npos) return key.substr(0, pos) + to + key.substr(pos + std::strlen(from));
  }
  return key;
}

}  // namespace

AutoencoderKLConfig AutoencoderKLConfig::from_json_file(const fs::path& path) {
  return parse_vae_config(diffusers::ConfigFile(path));
}

AutoencoderKLConfig AutoencoderKLConfig::from_json_string(const std::string& text, const std::string& origin) {
  json j;
  try {
    j = json::parse(text);
  } catch (const std::exception& e) {
    throw ModelLoadError(fmt::format("{}: invalid JSON: {}", origin, e.what()));
  }
  return parse_vae_config(diffusers::ConfigFile(std::move(j), origin));
}

AutoencoderKLConfig AutoencoderKLConfig::sd_vae() {
  AutoencoderKLConfig c;
  c.down_block_types.assign(4, "DownEncoderBlock2D");
  c.up_block_types.assign(4, "UpDecoderBlock2D");
  c.block_out_channels = {128, 256, 512, 512};
  c.layers_per_block = 2;
  c.norm_num_groups = 32;
  c.sample_size = 512;
  return c;
}

DiagonalGaussianDistribution::DiagonalGaussianDistribution(const at::Tensor& moments) {
  auto parts = moments.chunk(2, 1);                              // 2 × [B, latent, h, w]
  mean = parts[0];
  logvar = torch::clamp(parts[1], -30.0, 20.0);
  std = torch::exp(0.5 * logvar);
  var = torch::exp(logvar);
}

at::Tensor DiagonalGaussianDistribution::sample(const at::Tensor& eps) const {
  DRAGD3D_CHECK(eps.sizes() == mean.sizes(), "DiagonalGaussianDistribution::sample: eps must be [{}], got [{}]",
                fmt::join(mean.sizes(), ", "), fmt::join(eps.sizes(), ", "));
  return mean + std * eps;
}

at::Tensor DiagonalGaussianDistribution::sample(std::optional<at::Generator> generator) const {
  auto eps = generator ? at::randn(mean.sizes(), c10::optional<at::Generator>(*generator), mean.options())
                       : at::randn(mean.sizes(), mean.options());
  return mean + std * eps;
}

namespace diffusers {

/// vae.py Encoder (double_z): conv_in, DownEncoderBlock2D × n, UNetMidBlock2D, GroupNorm, SiLU, conv_out.
class EncoderImpl : public torch::nn::Module {
 public:
  explicit EncoderImpl(const AutoencoderKLConfig& c) {
    const auto& boc = c.block_out_channels;
    const size_t n = boc.size();
    constexpr double kEps = 1e-6;  // every VAE GroupNorm
    conv_in = register_module("conv_in", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.in_channels, boc[0], 3).padding(1)));
    down_blocks = register_module("down_blocks", torch::nn::ModuleList());
    int64_t out = boc[0];
    for (size_t i = 0; i < n; ++i) {
      const int64_t in = out;
      out = boc[i];
      down_blocks->push_back(DownEncoderBlock2D(c.layers_per_block, in, out, c.norm_num_groups, kEps,
                                                /*add_downsample=*/i + 1 != n, /*downsample_padding=*/0));
    }
    mid_block = register_module("mid_block", UNetMidBlock2D(boc[n - 1], c.norm_num_groups, kEps, boc[n - 1]));
    conv_norm_out = register_module(
        "conv_norm_out", torch::nn::GroupNorm(torch::nn::GroupNormOptions(c.norm_num_groups, boc[n - 1]).eps(kEps)));
    conv_out = register_module(
        "conv_out", torch::nn::Conv2d(torch::nn::Conv2dOptions(boc[n - 1], 2 * c.latent_channels, 3).padding(1)));
  }

  at::Tensor forward(const at::Tensor& x, TensorMap* inter) {
    // 1. in                                                     // [B, C0, H, W]
    auto h = conv2d(conv_in, x);
    if (inter) (*inter)["encoder.conv_in"] = h;
    // 2. down                                                   // [B, C_last, H/f, W/f]
    for (size_t i = 0; i < down_blocks->size(); ++i) {
      h = down_blocks[i]->as<DownEncoderBlock2DImpl>()->forward(h);
      if (inter) (*inter)["encoder.down_blocks." + std::to_string(i)] = h;
    }
    // 3. mid
    h = mid_block(h);
    if (inter) (*inter)["encoder.mid_block"] = h;
    // 4. post-process                                           // [B, 2·latent, H/f, W/f]
    return conv2d(conv_out, torch::silu(conv_norm_out(h)));
  }

  torch::nn::Conv2d conv_in{nullptr}, conv_out{nullptr};
  torch::nn::ModuleList down_blocks{nullptr};
  UNetMidBlock2D mid_block{nullptr};
  torch::nn::GroupNorm conv_norm_out{nullptr};
};
TORCH_MODULE(Encoder);

/// vae.py Decoder: conv_in, UNetMidBlock2D, UpDecoderBlock2D × n (reversed widths), GroupNorm, SiLU, conv_out.
class DecoderImpl : public torch::nn::Module {
 public:
  explicit DecoderImpl(const AutoencoderKLConfig& c) {
    const auto& boc = c.block_out_channels;
    const size_t n = boc.size();
    constexpr double kEps = 1e-6;
    conv_in = register_module(
        "conv_in", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.latent_channels, boc[n - 1], 3).padding(1)));
    mid_block = register_module("mid_block", UNetMidBlock2D(boc[n - 1], c.norm_num_groups, kEps, boc[n - 1]));
    up_blocks = register_module("up_blocks", torch::nn::ModuleList());
    std::vector<int64_t> rboc(boc.rbegin(), boc.rend());
    int64_t out = rboc[0];
    for (size_t i = 0; i < n; ++i) {
      const int64_t prev = out;
      out = rboc[i];
      up_blocks->push_back(UpDecoderBlock2D(c.layers_per_block + 1, prev, out, c.norm_num_groups, kEps,
                                            /*add_upsample=*/i + 1 != n));
    }
    conv_norm_out = register_module(
        "conv_norm_out", torch::nn::GroupNorm(torch::nn::GroupNormOptions(c.norm_num_groups, boc[0]).eps(kEps)));
    conv_out = register_module("conv_out", torch::nn::Conv2d(torch::nn::Conv2dOptions(boc[0], c.out_channels, 3).padding(1)));
  }

  at::Tensor forward(const at::Tensor& z, TensorMap* inter) {
    // 1. in                                                     // [B, C_last, h, w]
    auto h = conv2d(conv_in, z);
    if (inter) (*inter)["decoder.conv_in"] = h;
    // 2. mid
    h = mid_block(h);
    if (inter) (*inter)["decoder.mid_block"] = h;
    // 3. up                                                     // [B, C0, H, W]
    for (size_t i = 0; i < up_blocks->size(); ++i) {
      h = up_blocks[i]->as<UpDecoderBlock2DImpl>()->forward(h);
      if (inter) (*inter)["decoder.up_blocks." + std::to_string(i)] = h;
    }
    // 4. post-process                                           // [B, out, H, W]
    return conv2d(conv_out, torch::silu(conv_norm_out(h)));
  }

  torch::nn::Conv2d conv_in{nullptr}, conv_out{nullptr};
  UNetMidBlock2D mid_block{nullptr};
  torch::nn::ModuleList up_blocks{nullptr};
  torch::nn::GroupNorm conv_norm_out{nullptr};
};
TORCH_MODULE(Decoder);

/// autoencoder_kl.py AutoencoderKL module tree: encoder, decoder, quant_conv, post_quant_conv.
class AutoencoderKLImpl : public torch::nn::Module {
 public:
  explicit AutoencoderKLImpl(const AutoencoderKLConfig& c) : config(c) {
    encoder = register_module("encoder", Encoder(c));
    decoder = register_module("decoder", Decoder(c));
    quant_conv = register_module(
        "quant_conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(2 * c.latent_channels, 2 * c.latent_channels, 1)));
    post_quant_conv = register_module(
        "post_quant_conv", torch::nn::Conv2d(torch::nn::Conv2dOptions(c.latent_channels, c.latent_channels, 1)));
  }

  AutoencoderKLConfig config;
  Encoder encoder{nullptr};
  Decoder decoder{nullptr};
  torch::nn::Conv2d quant_conv{nullptr}, post_quant_conv{nullptr};
};

}  // namespace diffusers

struct AutoencoderKL::Impl {
  std::shared_ptr<diffusers::AutoencoderKLImpl> module;
};

AutoencoderKL::AutoencoderKL(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

AutoencoderKL AutoencoderKL::from_pretrained(const fs::path& vae_dir) {
  auto config = AutoencoderKLConfig::from_json_file(vae_dir / "config.json");
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::AutoencoderKLImpl>(config);
  StateDictOptions options;
  options.rename = rename_deprecated_attention;
  // Old LDM-style attention weights are 1×1 convs [C, C, 1, 1]; the Linear layers take [C, C].
  options.convert = [](const std::string& key, const at::Tensor& t) {
    if (t.dim() == 4 && key.find(".attentions.") != std::string::npos && t.size(2) == 1 && t.size(3) == 1)
      return t.flatten(1);
    return t;
  };
  diffusers::load_component_weights(*impl->module, vae_dir, options);
  impl->module->eval();
  return AutoencoderKL(impl);
}

AutoencoderKL AutoencoderKL::from_weights(const AutoencoderKLConfig& config, const TensorSource& weights) {
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::AutoencoderKLImpl>(config);
  load_state_dict_strict(*impl->module, weights);
  impl->module->eval();
  return AutoencoderKL(impl);
}

AutoencoderKL AutoencoderKL::from_config(const AutoencoderKLConfig& config, uint64_t seed) {
  auto impl = std::make_shared<Impl>();
  impl->module = std::make_shared<diffusers::AutoencoderKLImpl>(config);
  diffusers::randomize_parameters(*impl->module, seed);
  impl->module->eval();
  return AutoencoderKL(impl);
}

DiagonalGaussianDistribution AutoencoderKL::encode(const at::Tensor& x, TensorMap* intermediates) const {
  auto& m = *impl_->module;
  DRAGD3D_CHECK(x.dim() == 4 && x.size(1) == m.config.in_channels, "AutoencoderKL::encode: x must be [B, {}, H, W], got [{}]",
                m.config.in_channels, fmt::join(x.sizes(), ", "));
  // 1. encoder, 2. quant_conv, 3. posterior
  auto h = m.encoder->forward(x, intermediates);                 // [B, 2·latent, h, w]
  if (intermediates) (*intermediates)["encoder_out"] = h;
  auto moments = m.quant_conv(h);
  if (intermediates) (*intermediates)["moments"] = moments;
  return DiagonalGaussianDistribution(moments);
}

at::Tensor AutoencoderKL::encoder_forward(const at::Tensor& x) const { return impl_->module->encoder->forward(x, nullptr); }

at::Tensor AutoencoderKL::decode(const at::Tensor& z, TensorMap* intermediates) const {
  auto& m = *impl_->module;
  DRAGD3D_CHECK(z.dim() == 4 && z.size(1) == m.config.latent_channels,
                "AutoencoderKL::decode: z must be [B, {}, h, w], got [{}]", m.config.latent_channels,
                fmt::join(z.sizes(), ", "));
  // 1. post_quant_conv, 2. decoder
  auto h = m.post_quant_conv(z);
  if (intermediates) (*intermediates)["post_quant_conv"] = h;
  return m.decoder->forward(h, intermediates);                   // [B, out, H, W]
}

void AutoencoderKL::to(c10::Device device, c10::ScalarType dtype) { impl_->module->to(device, dtype); }
c10::Device AutoencoderKL::device() const { return impl_->module->quant_conv->weight.device(); }
c10::ScalarType AutoencoderKL::dtype() const { return impl_->module->quant_conv->weight.scalar_type(); }

void AutoencoderKL::set_attention_backend(std::optional<AttentionBackend> backend) {
  diffusers::set_attention_backend_recursive(*impl_->module, backend);
}

void AutoencoderKL::set_channels_last(bool channels_last) {
  diffusers::set_conv_weights_channels_last(*impl_->module, channels_last);
}

void AutoencoderKL::set_requires_grad(bool requires_grad) {
  for (auto& p : impl_->module->parameters()) p.requires_grad_(requires_grad);
}

int64_t AutoencoderKL::num_parameters() const {
  int64_t n = 0;
  for (const auto& p : impl_->module->parameters()) n += p.numel();
  return n;
}

const AutoencoderKLConfig& AutoencoderKL::config() const { return impl_->module->config; }
torch::nn::Module& AutoencoderKL::module() const { return *impl_->module; }

}  // namespace dragd3d
