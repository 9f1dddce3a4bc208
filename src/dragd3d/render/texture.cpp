#include "dragd3d/render/texture.h"

#include <ATen/ATen.h>
#include <ATen/Parallel.h>
#include <torch/csrc/autograd/custom_function.h>

#include <cmath>
#include <vector>

#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/tensor_backend.h"

namespace dragd3d {

namespace {

using torch::autograd::AutogradContext;
using torch::autograd::variable_list;

struct Taps {
  int64_t i0, i1, j0, j1;  // texel rows / columns
  double fx, fy;           // weights of j1 and i1
};

inline int64_t wrap_index(int64_t i, int64_t n, bool repeat) {
  if (repeat) {
    i %= n;
    return i < 0 ? i + n : i;
  }
  return i < 0 ? 0 : (i >= n ? n - 1 : i);
}

inline Taps taps(double u, double v, int64_t Ht, int64_t Wt, bool repeat) {
  const double x = u * Wt - 0.5, y = (1.0 - v) * Ht - 0.5;
  const double xf = std::floor(x), yf = std::floor(y);
  Taps t;
  t.fx = x - xf;
  t.fy = y - yf;
  const int64_t j = static_cast<int64_t>(xf), i = static_cast<int64_t>(yf);
  t.j0 = wrap_index(j, Wt, repeat);
  t.j1 = wrap_index(j + 1, Wt, repeat);
  t.i0 = wrap_index(i, Ht, repeat);
  t.i1 = wrap_index(i + 1, Ht, repeat);
  return t;
}

inline bool finite_uv(double u, double v) { return std::isfinite(u) && std::isfinite(v) && std::abs(u) < 1e9 && std::abs(v) < 1e9; }

// One layer of a texture array, as the kernels read it.
struct Layer {
  int64_t Ht, Wt, offset;
};

std::vector<Layer> read_layout(const at::Tensor& layout) {
  const at::Tensor l = layout.to(at::kCPU).to(at::kLong).contiguous();
  const int64_t* p = l.data_ptr<int64_t>();
  std::vector<Layer> out(static_cast<size_t>(l.size(0)));
  for (size_t k = 0; k < out.size(); ++k) out[k] = {p[3 * k], p[3 * k + 1], p[3 * k + 2]};
  return out;
}

// The four texels and weights of pixel p, or false when p samples nothing (layer −1, UV not finite).
struct Lookup {
  int64_t t00, t01, t10, t11;  // texel indices into the packed array
  double w00, w01, w10, w11, fx, fy;
  const Layer* layer;
};

template <typename scalar_t>
inline bool lookup(const std::vector<Layer>& layers, const int64_t* layer, const scalar_t* uv, int64_t p, bool repeat,
                   Lookup& k) {
  const int64_t li = layer[p];
  const double u = uv[2 * p], v = uv[2 * p + 1];
  if (li < 0 || !finite_uv(u, v)) return false;
  const Layer& L = layers[static_cast<size_t>(li)];
  const Taps t = taps(u, v, L.Ht, L.Wt, repeat);
  k.t00 = L.offset + t.i0 * L.Wt + t.j0;
  k.t01 = L.offset + t.i0 * L.Wt + t.j1;
  k.t10 = L.offset + t.i1 * L.Wt + t.j0;
  k.t11 = L.offset + t.i1 * L.Wt + t.j1;
  k.fx = t.fx;
  k.fy = t.fy;
  k.w00 = (1 - t.fx) * (1 - t.fy);
  k.w01 = t.fx * (1 - t.fy);
  k.w10 = (1 - t.fx) * t.fy;
  k.w11 = t.fx * t.fy;
  k.layer = &L;
  return true;
}

template <typename scalar_t>
void tex_forward(const at::Tensor& tex_t, const std::vector<Layer>& layers, const at::Tensor& layer_t,
                 const at::Tensor& uv_t, bool repeat, at::Tensor& out_t) {
  const int64_t C = tex_t.size(1);
  const int64_t P = uv_t.numel() / 2;
  const scalar_t* tex = tex_t.data_ptr<scalar_t>();
  const scalar_t* uv = uv_t.data_ptr<scalar_t>();
  const int64_t* layer = layer_t.data_ptr<int64_t>();
  scalar_t* out = out_t.data_ptr<scalar_t>();
  at::parallel_for(0, P, 4096, [&](int64_t begin, int64_t end) {
    for (int64_t p = begin; p < end; ++p) {
      scalar_t* o = out + p * C;
      Lookup k;
      if (!lookup(layers, layer, uv, p, repeat, k)) {
        for (int64_t c = 0; c < C; ++c) o[c] = scalar_t(0);
        continue;
      }
      const scalar_t *t00 = tex + k.t00 * C, *t01 = tex + k.t01 * C, *t10 = tex + k.t10 * C, *t11 = tex + k.t11 * C;
      for (int64_t c = 0; c < C; ++c)
        o[c] = static_cast<scalar_t>(k.w00 * t00[c] + k.w01 * t01[c] + k.w10 * t10[c] + k.w11 * t11[c]);
    }
  });
}

template <typename scalar_t>
void tex_backward(const at::Tensor& tex_t, const std::vector<Layer>& layers, const at::Tensor& layer_t,
                  const at::Tensor& uv_t, bool repeat, const at::Tensor& grad_t, at::Tensor* gtex_t,
                  at::Tensor* guv_t) {
  const int64_t C = tex_t.size(1);
  const int64_t P = uv_t.numel() / 2;
  const scalar_t* tex = tex_t.data_ptr<scalar_t>();
  const scalar_t* uv = uv_t.data_ptr<scalar_t>();
  const int64_t* layer = layer_t.data_ptr<int64_t>();
  const scalar_t* grad = grad_t.data_ptr<scalar_t>();
  scalar_t* guv = guv_t ? guv_t->data_ptr<scalar_t>() : nullptr;
  // The texture gradient is a scatter; it is only needed when fitting textures, so it runs on
  // one thread (deterministic) while the UV gradient runs in parallel.
  if (gtex_t) {
    std::vector<double> acc(static_cast<size_t>(tex_t.numel()), 0.0);
    for (int64_t p = 0; p < P; ++p) {
      Lookup k;
      if (!lookup(layers, layer, uv, p, repeat, k)) continue;
      const scalar_t* go = grad + p * C;
      for (int64_t c = 0; c < C; ++c) {
        acc[static_cast<size_t>(k.t00 * C + c)] += k.w00 * go[c];
        acc[static_cast<size_t>(k.t01 * C + c)] += k.w01 * go[c];
        acc[static_cast<size_t>(k.t10 * C + c)] += k.w10 * go[c];
        acc[static_cast<size_t>(k.t11 * C + c)] += k.w11 * go[c];
      }
    }
    scalar_t* gt = gtex_t->data_ptr<scalar_t>();
    for (size_t i = 0; i < acc.size(); ++i) gt[i] = static_cast<scalar_t>(acc[i]);
  }
  if (guv) {
    at::parallel_for(0, P, 4096, [&](int64_t begin, int64_t end) {
      for (int64_t p = begin; p < end; ++p) {
        guv[2 * p] = guv[2 * p + 1] = scalar_t(0);
        Lookup k;
        if (!lookup(layers, layer, uv, p, repeat, k)) continue;
        const scalar_t *t00 = tex + k.t00 * C, *t01 = tex + k.t01 * C, *t10 = tex + k.t10 * C, *t11 = tex + k.t11 * C;
        const scalar_t* go = grad + p * C;
        double gx = 0, gy = 0;
        for (int64_t c = 0; c < C; ++c) {
          gx += go[c] * ((1 - k.fy) * (t01[c] - t00[c]) + k.fy * (t11[c] - t10[c]));
          gy += go[c] * ((1 - k.fx) * (t10[c] - t00[c]) + k.fx * (t11[c] - t01[c]));
        }
        // x = u·Wt − 0.5, y = (1 − v)·Ht − 0.5 (the layer's own size).
        guv[2 * p] = static_cast<scalar_t>(gx * static_cast<double>(k.layer->Wt));
        guv[2 * p + 1] = static_cast<scalar_t>(-gy * static_cast<double>(k.layer->Ht));
      }
    });
  }
}

class TextureFunction : public torch::autograd::Function<TextureFunction> {
 public:
  static at::Tensor forward(AutogradContext* ctx, const at::Tensor& texels, const at::Tensor& uv,
                            const at::Tensor& layout, const at::Tensor& layer, bool repeat) {
    std::vector<int64_t> shape(uv.sizes().begin(), uv.sizes().end());
    shape.back() = texels.size(1);
    at::Tensor out = at::empty(shape, texels.options());
    const std::vector<Layer> layers = read_layout(layout);
    AT_DISPATCH_FLOATING_TYPES(texels.scalar_type(), "texture_sample",
                               [&] { tex_forward<scalar_t>(texels, layers, layer, uv, repeat, out); });
    ctx->save_for_backward({texels, uv, layout, layer});
    ctx->saved_data["repeat"] = repeat;
    return out;
  }
  static variable_list backward(AutogradContext* ctx, variable_list grad_outputs) {
    const auto s = ctx->get_saved_variables();
    const bool repeat = ctx->saved_data["repeat"].toBool();
    const at::Tensor grad = grad_outputs[0].contiguous();
    const std::vector<Layer> layers = read_layout(s[2]);
    at::Tensor gtex, guv;
    if (ctx->needs_input_grad(0)) gtex = at::empty_like(s[0]);
    if (ctx->needs_input_grad(1)) guv = at::empty_like(s[1]);
    AT_DISPATCH_FLOATING_TYPES(s[0].scalar_type(), "texture_sample_backward", [&] {
      tex_backward<scalar_t>(s[0], layers, s[3], s[1], repeat, grad, gtex.defined() ? &gtex : nullptr,
                             guv.defined() ? &guv : nullptr);
    });
    return {gtex, guv, at::Tensor(), at::Tensor(), at::Tensor()};
  }
};

}  // namespace

TextureArray pack_textures(const std::vector<at::Tensor>& textures) {
  DRAGD3D_CHECK(!textures.empty(), "pack_textures: no textures");
  TextureArray a;
  a.layout = at::empty({static_cast<int64_t>(textures.size()), 3}, at::kLong);
  int64_t* l = a.layout.data_ptr<int64_t>();
  std::vector<at::Tensor> flat;
  int64_t offset = 0;
  for (size_t k = 0; k < textures.size(); ++k) {
    const at::Tensor& t = textures[k];
    detail::check_shape("pack_textures", "texture", t, {-1, -1, -1}, "[Ht, Wt, C]");
    detail::check_floating("pack_textures", "texture", t);
    DRAGD3D_CHECK(t.size(0) > 0 && t.size(1) > 0 && t.size(2) > 0, "pack_textures: texture {} is empty ({})", k,
                  detail::shape_str(t));
    if (k > 0) {
      detail::check_same("pack_textures", "texture", t, textures[0], "texture 0");
      DRAGD3D_CHECK(t.size(2) == textures[0].size(2), "pack_textures: texture {} has {} channels, texture 0 has {}", k,
                    t.size(2), textures[0].size(2));
    }
    l[3 * k] = t.size(0);
    l[3 * k + 1] = t.size(1);
    l[3 * k + 2] = offset;
    offset += t.size(0) * t.size(1);
    flat.push_back(t.reshape({-1, t.size(2)}));
  }
  a.texels = flat.size() == 1 ? flat[0] : at::cat(flat, 0);
  return a;
}

at::Tensor texture_sample(const TextureArray& textures, const at::Tensor& layer, const at::Tensor& uv,
                          TextureWrap wrap, RenderBackend backend) {
  const at::Tensor& texels = textures.texels;
  detail::check_shape("texture_sample", "texels", texels, {-1, -1}, "[T, C]");
  detail::check_floating("texture_sample", "texels", texels);
  const bool tensor =
      detail::use_tensor_backend(backend, texels.device().is_cpu(), "texture_sample", texels.device().str());
  detail::check_shape("texture_sample", "layout", textures.layout, {-1, 3}, "[K, 3] (height, width, offset)");
  DRAGD3D_CHECK(textures.layout.scalar_type() == at::kLong, "texture_sample: layout must be int64");
  const std::vector<Layer> layers = read_layout(textures.layout);
  DRAGD3D_CHECK(!layers.empty(), "texture_sample: the texture array has no layers");
  for (size_t k = 0; k < layers.size(); ++k)
    DRAGD3D_CHECK(layers[k].Ht > 0 && layers[k].Wt > 0 && layers[k].offset >= 0 &&
                      layers[k].offset + layers[k].Ht * layers[k].Wt <= texels.size(0),
                  "texture_sample: layer {} ({}x{} at texel {}) lies outside texels ({} texels)", k, layers[k].Wt,
                  layers[k].Ht, layers[k].offset, texels.size(0));
  detail::check_shape("texture_sample", "uv", uv, {-1, -1, -1, 2}, "[B, H, W, 2]");
  detail::check_same("texture_sample", "uv", uv, texels, "texels");
  detail::check_shape("texture_sample", "layer", layer, {uv.size(0), uv.size(1), uv.size(2)}, "[B, H, W]");
  const at::Tensor l = layer.to(tensor ? texels.device() : at::Device(at::kCPU), at::kLong).contiguous();
  if (l.numel() > 0) {
    const int64_t lo = l.min().item<int64_t>(), hi = l.max().item<int64_t>();
    DRAGD3D_CHECK(lo >= -1 && hi < static_cast<int64_t>(layers.size()),
                  "texture_sample: layer index {} is outside -1..{}", lo < -1 ? lo : hi, layers.size() - 1);
  }
  if (tensor)
    return detail::texture_sample_tensor(texels.contiguous(), textures.layout.to(at::kCPU), l, uv.contiguous(),
                                         wrap == TextureWrap::Repeat);
  return TextureFunction::apply(texels.contiguous(), uv.contiguous(), textures.layout.to(at::kCPU), l,
                                wrap == TextureWrap::Repeat);
}

at::Tensor texture_sample(const at::Tensor& texture, const at::Tensor& uv, const at::Tensor& rast, TextureWrap wrap,
                          RenderBackend backend) {
  detail::check_shape("texture_sample", "texture", texture, {-1, -1, -1}, "[Ht, Wt, C]");
  detail::check_floating("texture_sample", "texture", texture);
  DRAGD3D_CHECK(texture.size(0) > 0 && texture.size(1) > 0 && texture.size(2) > 0,
                "texture_sample: texture must be non-empty, got {}", detail::shape_str(texture));
  detail::check_shape("texture_sample", "uv", uv, {-1, -1, -1, 2}, "[B, H, W, 2]");
  detail::check_same("texture_sample", "uv", uv, texture, "texture");
  at::Tensor layer;
  if (rast.defined()) {
    detail::check_shape("texture_sample", "rast", rast, {uv.size(0), uv.size(1), uv.size(2), 4}, "[B, H, W, 4]");
    detail::check_same("texture_sample", "rast", rast, texture, "texture");
    layer = (rast.detach().select(3, 3) != 0).to(at::kLong) - 1;  // 0 on the mesh, −1 on the background
  } else {
    layer = at::zeros({uv.size(0), uv.size(1), uv.size(2)}, at::TensorOptions().dtype(at::kLong).device(uv.device()));
  }
  return texture_sample(pack_textures({texture}), layer, uv, wrap, backend);
}

}  // namespace dragd3d
