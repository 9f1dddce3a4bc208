// Ref: diffusers v0.24 src/diffusers/models/unet_2d_blocks.py
#include "dragd3d/diffusion/unet_2d_blocks.h"

#include <torch/torch.h>

namespace dragd3d::diffusers {

namespace {

ResnetBlock2DImpl& resnet_at(torch::nn::ModuleList& list, size_t i) { return *list[i]->as<ResnetBlock2DImpl>(); }
Transformer2DModelImpl& attn_at(torch::nn::ModuleList& list, size_t i) {
  return *list[i]->as<Transformer2DModelImpl>();
}

Transformer2DModel make_transformer(const UNetBlockOptions& o, int64_t channels) {
  return Transformer2DModel(o.num_attention_heads, channels / o.num_attention_heads, channels,
                            o.transformer_layers, o.cross_attention_dim, o.resnet_groups,
                            o.use_linear_projection, o.upcast_attention);
}

ResnetBlock2D make_resnet(const UNetBlockOptions& o, int64_t in, int64_t out) {
  return ResnetBlock2D(in, out, o.temb_channels, o.resnet_groups, o.resnet_eps, o.output_scale_factor);
}

/// Resnet input widths of an up block: resnet j gets the previous hidden state concatenated
/// with one skip tensor.
int64_t up_resnet_in(const UNetBlockOptions& o, int64_t j) {
  const int64_t res_skip = j == o.num_layers - 1 ? o.in_channels : o.out_channels;
  const int64_t resnet_in = j == 0 ? o.prev_output_channels : o.out_channels;
  return resnet_in + res_skip;
}

at::Tensor pop_and_cat(const at::Tensor& h, std::vector<at::Tensor>& skips) {
  auto res = skips.back();
  skips.pop_back();
  return torch::cat({h, res}, 1);                               // [B, C + Cskip, H, W]
}

}  // namespace

CrossAttnDownBlock2DImpl::CrossAttnDownBlock2DImpl(const UNetBlockOptions& o) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  attentions = register_module("attentions", torch::nn::ModuleList());
  for (int64_t i = 0; i < o.num_layers; ++i) {
    resnets->push_back(make_resnet(o, i == 0 ? o.in_channels : o.out_channels, o.out_channels));
    attentions->push_back(make_transformer(o, o.out_channels));
  }
  if (o.add_sample)
    downsamplers = register_module("downsamplers", torch::nn::ModuleList(Downsample2D(o.out_channels, o.downsample_padding)));
}

std::pair<at::Tensor, std::vector<at::Tensor>> CrossAttnDownBlock2DImpl::forward(const at::Tensor& x,
                                                                                 const at::Tensor& temb,
                                                                                 const at::Tensor& context) {
  std::vector<at::Tensor> out;
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) {
    h = resnet_at(resnets, i).forward(h, temb);
    h = attn_at(attentions, i).forward(h, context);
    out.push_back(h);
  }
  if (downsamplers) {
    h = downsamplers[0]->as<Downsample2DImpl>()->forward(h);   // [B, C, H/2, W/2]
    out.push_back(h);
  }
  return {h, out};
}

DownBlock2DImpl::DownBlock2DImpl(const UNetBlockOptions& o) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  for (int64_t i = 0; i < o.num_layers; ++i)
    resnets->push_back(make_resnet(o, i == 0 ? o.in_channels : o.out_channels, o.out_channels));
  if (o.add_sample)
    downsamplers = register_module("downsamplers", torch::nn::ModuleList(Downsample2D(o.out_channels, o.downsample_padding)));
}

std::pair<at::Tensor, std::vector<at::Tensor>> DownBlock2DImpl::forward(const at::Tensor& x, const at::Tensor& temb,
                                                                        const at::Tensor& /*context*/) {
  std::vector<at::Tensor> out;
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) {
    h = resnet_at(resnets, i).forward(h, temb);
    out.push_back(h);
  }
  if (downsamplers) {
    h = downsamplers[0]->as<Downsample2DImpl>()->forward(h);
    out.push_back(h);
  }
  return {h, out};
}

CrossAttnUpBlock2DImpl::CrossAttnUpBlock2DImpl(const UNetBlockOptions& o) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  attentions = register_module("attentions", torch::nn::ModuleList());
  for (int64_t j = 0; j < o.num_layers; ++j) {
    resnets->push_back(make_resnet(o, up_resnet_in(o, j), o.out_channels));
    attentions->push_back(make_transformer(o, o.out_channels));
  }
  if (o.add_sample) upsamplers = register_module("upsamplers", torch::nn::ModuleList(Upsample2D(o.out_channels)));
}

at::Tensor CrossAttnUpBlock2DImpl::forward(const at::Tensor& x, std::vector<at::Tensor>& skips,
                                           const at::Tensor& temb, const at::Tensor& context,
                                           std::optional<std::vector<int64_t>> upsample_size) {
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) {
    h = pop_and_cat(h, skips);
    h = resnet_at(resnets, i).forward(h, temb);
    h = attn_at(attentions, i).forward(h, context);
  }
  if (upsamplers) h = upsamplers[0]->as<Upsample2DImpl>()->forward(h, upsample_size);  // [B, C, 2H, 2W]
  return h;
}

UpBlock2DImpl::UpBlock2DImpl(const UNetBlockOptions& o) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  for (int64_t j = 0; j < o.num_layers; ++j) resnets->push_back(make_resnet(o, up_resnet_in(o, j), o.out_channels));
  if (o.add_sample) upsamplers = register_module("upsamplers", torch::nn::ModuleList(Upsample2D(o.out_channels)));
}

at::Tensor UpBlock2DImpl::forward(const at::Tensor& x, std::vector<at::Tensor>& skips, const at::Tensor& temb,
                                  const at::Tensor& /*context*/, std::optional<std::vector<int64_t>> upsample_size) {
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) {
    h = pop_and_cat(h, skips);
    h = resnet_at(resnets, i).forward(h, temb);
  }
  if (upsamplers) h = upsamplers[0]->as<Upsample2DImpl>()->forward(h, upsample_size);
  return h;
}

UNetMidBlock2DCrossAttnImpl::UNetMidBlock2DCrossAttnImpl(const UNetBlockOptions& o) {
  resnets = register_module("resnets", torch::nn::ModuleList(make_resnet(o, o.in_channels, o.in_channels)));
  attentions = register_module("attentions", torch::nn::ModuleList());
  for (int64_t i = 0; i < o.num_layers; ++i) {
    attentions->push_back(make_transformer(o, o.in_channels));
    resnets->push_back(make_resnet(o, o.in_channels, o.in_channels));
  }
}

at::Tensor UNetMidBlock2DCrossAttnImpl::forward(const at::Tensor& x, const at::Tensor& temb, const at::Tensor& context) {
  auto h = resnet_at(resnets, 0).forward(x, temb);
  for (size_t i = 0; i < attentions->size(); ++i) {
    h = attn_at(attentions, i).forward(h, context);
    h = resnet_at(resnets, i + 1).forward(h, temb);
  }
  return h;
}

DownEncoderBlock2DImpl::DownEncoderBlock2DImpl(int64_t num_layers, int64_t in_channels, int64_t out_channels,
                                               int64_t groups, double eps, bool add_downsample,
                                               int64_t downsample_padding) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  for (int64_t i = 0; i < num_layers; ++i)
    resnets->push_back(ResnetBlock2D(i == 0 ? in_channels : out_channels, out_channels, 0, groups, eps));
  if (add_downsample)
    downsamplers = register_module("downsamplers", torch::nn::ModuleList(Downsample2D(out_channels, downsample_padding)));
}

at::Tensor DownEncoderBlock2DImpl::forward(const at::Tensor& x) {
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) h = resnet_at(resnets, i).forward(h);
  if (downsamplers) h = downsamplers[0]->as<Downsample2DImpl>()->forward(h);  // [B, C, H/2, W/2]
  return h;
}

UpDecoderBlock2DImpl::UpDecoderBlock2DImpl(int64_t num_layers, int64_t in_channels, int64_t out_channels,
                                           int64_t groups, double eps, bool add_upsample) {
  resnets = register_module("resnets", torch::nn::ModuleList());
  for (int64_t i = 0; i < num_layers; ++i)
    resnets->push_back(ResnetBlock2D(i == 0 ? in_channels : out_channels, out_channels, 0, groups, eps));
  if (add_upsample) upsamplers = register_module("upsamplers", torch::nn::ModuleList(Upsample2D(out_channels)));
}

at::Tensor UpDecoderBlock2DImpl::forward(const at::Tensor& x) {
  auto h = x;
  for (size_t i = 0; i < resnets->size(); ++i) h = resnet_at(resnets, i).forward(h);
  if (upsamplers) h = upsamplers[0]->as<Upsample2DImpl>()->forward(h);  // [B, C, 2H, 2W]
  return h;
}

UNetMidBlock2DImpl::UNetMidBlock2DImpl(int64_t in_channels, int64_t groups, double eps, int64_t attention_head_dim) {
  AttentionOptions a;
  a.query_dim = in_channels;
  a.heads = in_channels / attention_head_dim;
  a.dim_head = attention_head_dim;
  a.bias = true;
  a.upcast_softmax = true;
  a.norm_num_groups = groups;
  a.eps = eps;
  a.residual_connection = true;
  resnets = register_module("resnets", torch::nn::ModuleList(ResnetBlock2D(in_channels, in_channels, 0, groups, eps),
                                                             ResnetBlock2D(in_channels, in_channels, 0, groups, eps)));
  attentions = register_module("attentions", torch::nn::ModuleList(Attention(a)));
}

at::Tensor UNetMidBlock2DImpl::forward(const at::Tensor& x) {
  auto h = resnet_at(resnets, 0).forward(x);
  h = attentions[0]->as<AttentionImpl>()->forward(h);            // [B, C, H, W], residual inside
  return resnet_at(resnets, 1).forward(h);
}

}  // namespace dragd3d::diffusers
