#include "dragd3d/diffusion/prior_cost.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>
#include <vector>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

// Rates on this machine class (2 × 2.1 GHz AVX2 cores), per thread; a thread count scales them.
// Fitted to: SD 2.1-base UNet forward at 64×64, 4.35 s for 804.3 GFLOP, VAE encoder forward at 512²,
// 4.26 s for 1116.7 GFLOP, and forward + backward 12.42 s, on 2 threads (BENCHMARKS.md
// "diffusion_bench", run G); tiny-sd2's UNet batch of 32 at 32×32 and 64×64 latents, 0.9 and 12 s,
// and its VAE encoder, on 1 thread (the chair at --res 256 and 512, stages of log.jsonl, a shared
// machine). The products run at kFlopsPerSecond; the attention scores (one float written, read by
// softmax, written, read by p·v) cost kSecondsPerScore each whatever the head width, which is what
// makes a tiny UNet (head width 8) 10× slower per FLOP than SD's; the VAE's activations cost
// kSecondsPerActivationByte each (norms, SiLU, the copies), what dominates at 8-16 channels.
constexpr double kUnetFlopsPerSecond = 101e9, kVaeFlopsPerSecond = 150e9;
constexpr double kSecondsPerScore = 1.54e-9, kSecondsPerActivationByte = 0.3e-9;
constexpr double kVaeBackwardOverForward = 1.9;  // run G: (12.42 − 4.26) / 4.26
// Peak RSS of `dragd3d edit` on the chair with tiny-sd2, 4 views, measured here (/usr/bin/time):
// 315 MB at --res 64, 743 MB at 256, 2.50 GB at 512, against 31 MB, 282 MB and 1.44 GB of VAE
// activations + UNet working set counted: what the process holds besides (LibTorch, the mesh, the
// renders) and a factor for the backward's activation gradients and the allocator's kept heap.
// With SD 2.1-base the factor was 1.1 at most (run G: the encoder's forward + backward at 512²
// raised the peak by 3.6 GiB against 3.3 GiB counted, in a process whose heap already held freed
// buffers), so only the counted bytes (factor 1) decide a refusal.
constexpr double kBaseBytes = 300e6, kActivationOverhead = 1.55;

double d(int64_t x) { return static_cast<double>(x); }

// Multiply-adds of a ResnetBlock2D from `ci` to `co` channels on `P` pixels.
double resnet_macs(double ci, double co, double P) { return 9 * ci * co * P + 9 * co * co * P + (ci != co ? ci * co * P : 0); }

// Multiply-adds of a Transformer2DModel on `c` channels, `N` tokens, `layers` BasicTransformerBlocks,
// cross-attending to `ctx` tokens of width `D`: proj_in/out, self-attention (q, k, v, out and the
// two products), cross-attention (q, out on the image, k, v on the text), GEGLU feed-forward (c → 8c, 4c → c).
double transformer_macs(double c, double N, double D, double layers, double ctx) {
  return 2 * c * c * N + layers * (4 * c * c * N + 2 * N * N * c + 2 * c * c * N + 2 * ctx * D * c + 2 * N * ctx * c +
                                   12 * c * c * N);
}

bool cross_attn(const std::string& type) { return type.rfind("CrossAttn", 0) == 0; }

int64_t at_or_last(const std::vector<int64_t>& v, size_t i, int64_t fallback) {
  if (v.empty()) return fallback;
  return v[std::min(i, v.size() - 1)];
}

}  // namespace

double unet_forward_flops(const UNet2DConditionConfig& c, int64_t h, int64_t w, int64_t context) {
  const auto& ch = c.block_out_channels;
  const size_t n = ch.size();
  const double D = d(c.cross_attention_dim), ctx = d(context);
  double P = d(h) * d(w);
  const double P0 = P;
  double macs = 9 * d(c.in_channels) * d(ch[0]) * P;  // conv_in
  std::vector<double> skips{d(ch[0])};
  double cur = d(ch[0]);
  for (size_t i = 0; i < n; ++i) {  // down
    const double out = d(ch[i]);
    for (int64_t l = 0; l < c.layers_per_block; ++l) {
      macs += resnet_macs(cur, out, P);
      cur = out;
      if (cross_attn(c.down_block_types[i]))
        macs += transformer_macs(out, P, D, d(at_or_last(c.transformer_layers_per_block, i, 1)), ctx);
      skips.push_back(out);
    }
    if (i + 1 != n) {
      P /= 4;
      macs += 9 * out * out * P;  // Downsample2D, stride 2
      skips.push_back(out);
    }
  }
  // mid: resnet, transformer, resnet
  macs += 2 * resnet_macs(cur, cur, P) + transformer_macs(cur, P, D, d(at_or_last(c.transformer_layers_per_block, n - 1, 1)), ctx);
  double prev = d(ch[n - 1]);
  for (size_t i = 0; i < n; ++i) {  // up, on the reversed widths
    const double out = d(ch[n - 1 - i]);
    for (int64_t j = 0; j <= c.layers_per_block; ++j) {
      const double skip = skips.back();
      skips.pop_back();
      macs += resnet_macs((j == 0 ? prev : out) + skip, out, P);
      if (cross_attn(c.up_block_types[i]))
        macs += transformer_macs(out, P, D, d(at_or_last(c.transformer_layers_per_block, n - 1 - i, 1)), ctx);
    }
    prev = out;
    if (i + 1 != n) {
      P *= 4;
      macs += 9 * out * out * P;  // Upsample2D's conv after the nearest ×2
    }
  }
  macs += 9 * d(ch[0]) * d(c.out_channels) * P0;  // conv_out
  return 2 * macs;
}

namespace {

// Self-attention scores (N² per head) of one UNet forward of one sample; cross-attention's N·77
// are few.
double unet_self_attention_scores(const UNet2DConditionConfig& c, int64_t h, int64_t w) {
  const auto& ch = c.block_out_channels;
  const size_t n = ch.size();
  auto heads = [&](size_t level) { return d(at_or_last(c.attention_head_dim, level, 8)); };
  auto layers = [&](size_t level) { return d(at_or_last(c.transformer_layers_per_block, level, 1)); };
  double P = d(h) * d(w), scores = 0;
  std::vector<double> level_pixels;
  for (size_t i = 0; i < n; ++i) {
    level_pixels.push_back(P);
    if (cross_attn(c.down_block_types[i])) scores += d(c.layers_per_block) * layers(i) * heads(i) * P * P;
    if (i + 1 != n) P /= 4;
  }
  scores += layers(n - 1) * heads(n - 1) * P * P;  // mid
  for (size_t i = 0; i < n; ++i) {
    const size_t level = n - 1 - i;
    const double Pl = level_pixels[level];
    if (cross_attn(c.up_block_types[i])) scores += d(c.layers_per_block + 1) * layers(level) * heads(level) * Pl * Pl;
  }
  return scores;
}

// Seconds of one VAE encoder forward of one image on one thread.
double vae_encoder_seconds(const AutoencoderKLConfig& c, int64_t H, int64_t W) {
  const double P_last = d(H) * d(W) / std::pow(4.0, d(c.block_out_channels.size()) - 1);
  return vae_encoder_flops(c, H, W) / kVaeFlopsPerSecond + P_last * P_last * kSecondsPerScore +
         vae_encoder_saved_bytes(c, H, W) * kSecondsPerActivationByte;
}

}  // namespace

double vae_encoder_flops(const AutoencoderKLConfig& c, int64_t H, int64_t W) {
  const auto& ch = c.block_out_channels;
  double P = d(H) * d(W);
  double macs = 9 * d(c.in_channels) * d(ch[0]) * P;
  double cur = d(ch[0]);
  for (size_t i = 0; i < ch.size(); ++i) {
    for (int64_t l = 0; l < c.layers_per_block; ++l) {
      macs += resnet_macs(cur, d(ch[i]), P);
      cur = d(ch[i]);
    }
    if (i + 1 != ch.size()) {
      P /= 4;
      macs += 9 * cur * cur * P;
    }
  }
  // mid: resnet, single-head attention on P tokens (q, k, v, out and the two products), resnet
  macs += 2 * resnet_macs(cur, cur, P) + 4 * cur * cur * P + 2 * P * P * cur;
  const double moments = 2 * d(c.latent_channels);
  macs += 9 * cur * moments * P + moments * moments * P;  // conv_out, quant_conv
  return 2 * macs;
}

double vae_encoder_saved_bytes(const AutoencoderKLConfig& c, int64_t H, int64_t W) {
  const auto& ch = c.block_out_channels;
  double P = d(H) * d(W);
  double floats = d(c.in_channels) * P;  // conv_in's input
  double cur = d(ch[0]);
  // A resnet keeps GroupNorm's, SiLU's and the convolution's inputs, twice: 3·(ci + co) per pixel.
  for (size_t i = 0; i < ch.size(); ++i) {
    for (int64_t l = 0; l < c.layers_per_block; ++l) {
      floats += 3 * (cur + d(ch[i])) * P;
      cur = d(ch[i]);
    }
    if (i + 1 != ch.size()) {
      floats += 2 * cur * P;  // the padded input of the stride-2 convolution
      P /= 4;
    }
  }
  floats += 2 * 6 * cur * P + 6 * cur * P + 2 * P * P;  // mid resnets, attention (q, k, v, ... and the scores)
  floats += 3 * cur * P;                                // conv_out's norm, SiLU, conv
  return 4 * floats;
}

double unet_forward_peak_bytes(const UNet2DConditionConfig& c, int64_t h, int64_t w, int64_t batch) {
  const auto& ch = c.block_out_channels;
  double P = d(h) * d(w), skips = d(ch[0]) * P, working = 0;
  for (size_t i = 0; i < ch.size(); ++i) {
    skips += d(c.layers_per_block) * d(ch[i]) * P;
    // A level's largest transient: the GEGLU projection (8c) beside its input and output (2c).
    working = std::max(working, (cross_attn(c.down_block_types[i]) ? 10.0 : 4.0) * d(ch[i]) * P);
    if (i + 1 != ch.size()) {
      P /= 4;
      skips += d(ch[i]) * P;
    }
  }
  constexpr double kAttentionBlockBytes = 4.0 * (1 << 22);  // attention_block_scores(), float32
  return 4 * d(batch) * (skips + working) + kAttentionBlockBytes;
}

PriorCostEstimate estimate_prior_cost(const UNet2DConditionConfig& unet, const AutoencoderKLConfig& vae,
                                      const PriorCostInputs& in) {
  DRAGD3D_CHECK(in.resolution > 0 && in.views > 0, "estimate_prior_cost: resolution and views must be positive");
  PriorCostEstimate e;
  const int64_t f = vae.scale_factor(), side = in.resolution / f;
  const int64_t sides = in.dds ? 2 : 1;
  e.unet_batch_max = sides * in.views * (1 + in.perp_neg_slots);
  const double batch_mean = 0.5 * (d(sides * in.views * 2) + d(e.unet_batch_max));
  const double threads = static_cast<double>(std::max(1, in.threads));
  e.unet_seconds = batch_mean *
                   (unet_forward_flops(unet, side, side) / kUnetFlopsPerSecond +
                    unet_self_attention_scores(unet, side, side) * kSecondsPerScore) /
                   threads;
  // The edited and the reference renders forward, the edited ones backward (and forward once more
  // with checkpointing).
  const double forwards = (in.vae_checkpointing ? 3 : 2) + kVaeBackwardOverForward;
  e.vae_seconds = d(in.views) * forwards * vae_encoder_seconds(vae, in.resolution, in.resolution) / threads;
  e.seconds = e.unet_seconds + e.vae_seconds;
  e.vae_saved_bytes = d(in.vae_checkpointing ? 1 : in.views) * vae_encoder_saved_bytes(vae, in.resolution, in.resolution);
  e.unet_peak_bytes = unet_forward_peak_bytes(unet, side, side, e.unet_batch_max);
  e.weight_bytes = in.weight_bytes;
  // The UNet runs after the encoder's forward, while its saved activations are held.
  e.peak_bytes = kBaseBytes + e.weight_bytes + kActivationOverhead * (e.vae_saved_bytes + e.unet_peak_bytes);
  e.min_peak_bytes = kBaseBytes + e.weight_bytes + e.vae_saved_bytes + e.unet_peak_bytes;
  return e;
}

namespace {

std::string seconds_text(double s) {
  if (s < 0.1) return fmt::format("{:.0f} ms", s * 1e3);
  if (s < 10) return fmt::format("{:.1f} s", s);
  if (s < 600) return fmt::format("{:.0f} s", s);
  if (s < 36000) return fmt::format("{:.0f} min", s / 60);
  return fmt::format("{:.0f} h", s / 3600);
}

std::string bytes_text(double b) {
  if (b < 1e9) return fmt::format("{:.0f} MB", b / 1e6);
  if (b < 1e12) return fmt::format("{:.1f} GB", b / 1e9);
  return fmt::format("{:.1f} TB", b / 1e12);
}

}  // namespace

std::string prior_cost_line(const PriorCostEstimate& e, const PriorCostInputs& in) {
  return fmt::format(
      "prior on the CPU: about {} per iteration (UNet {}, VAE encoder {}) and {} to {} peak memory (VAE activations "
      "{}, weights {}, UNet {}) at --res {} with --views {}{} on {} thread{} (estimated from the model's size)",
      seconds_text(e.seconds), seconds_text(e.unet_seconds), seconds_text(e.vae_seconds), bytes_text(e.min_peak_bytes),
      bytes_text(e.peak_bytes),
      bytes_text(e.vae_saved_bytes), bytes_text(e.weight_bytes), bytes_text(e.unet_peak_bytes), in.resolution,
      in.views, in.vae_checkpointing ? " and --vae-checkpointing" : "", in.threads, in.threads == 1 ? "" : "s");
}

double available_memory_bytes() {
  double available = 0;
  std::ifstream meminfo("/proc/meminfo");
  for (std::string line; std::getline(meminfo, line);)
    if (line.rfind("MemAvailable:", 0) == 0) {
      std::istringstream ss(line.substr(13));
      double kb = 0;
      if (ss >> kb) available = kb * 1024;
    }
  std::ifstream cg("/sys/fs/cgroup/memory.max"), used("/sys/fs/cgroup/memory.current");
  std::string max_text;
  double current = 0;
  if (cg >> max_text && max_text != "max" && used >> current) {
    const double limit = std::stod(max_text) - current;
    if (limit > 0 && (available == 0 || limit < available)) available = limit;
  }
  return available;
}

void check_prior_memory(const PriorCostEstimate& e, const PriorCostInputs& in, double available_bytes) {
  if (available_bytes <= 0 || e.min_peak_bytes <= available_bytes) return;
  const bool ckpt_helps = !in.vae_checkpointing && in.views > 1;
  throw InvalidInput(fmt::format(
      "the prior needs at least {} (about {}) at --res {} with --views {} (VAE activations {}, weights {}, UNet {}) "
      "but {} of memory is available: lower --res or --views{}",
      bytes_text(e.min_peak_bytes), bytes_text(e.peak_bytes), in.resolution, in.views, bytes_text(e.vae_saved_bytes), bytes_text(e.weight_bytes),
      bytes_text(e.unet_peak_bytes), bytes_text(available_bytes), ckpt_helps ? ", or pass --vae-checkpointing" : ""));
}

}  // namespace dragd3d
