// Perp-Neg view-dependent prompting (DESIGN §1.5; Armandpour et al. 2023, as the released DragD3D
// code configures it): the prompt embeddings of one edit, computed once, and for each camera the
// K = 3 conditionings of the UNet batch with their weights, from the camera's azimuth. The
// aggregation of the guided predictions (perpendicular components of the negatives) is here too,
// so the golden case can check it on stored UNet outputs.
#pragma once

#include <ATen/core/Tensor.h>

#include <array>
#include <string>
#include <vector>

namespace dragd3d {

class CLIPTokenizer;
class CLIPTextModel;

/// Conditionings per camera: slot 0 is the (interpolated) positive prompt, slots 1 and 2 the
/// negatives.
inline constexpr int kPerpNegSlots = 3;

struct PerpNegOptions {
  double front_decay = 2;       ///< decay of the front negative's weight in front views
  double side_decay = 10;       ///< decay of the side negative's weight
  double negative_weight = -2;  ///< w_neg
  double skip_weight = 1e-4;    ///< negatives with |w| ≤ this are left out of the UNet batch
};

/// The text encoder's last_hidden_state for each prompt, each [S, D] on the encoder's device.
struct ViewPromptEmbeddings {
  at::Tensor uncond;  ///< the negative prompt ("" by default): classifier-free guidance's unconditional
  at::Tensor prompt;  ///< "<prompt>"
  at::Tensor front, side, back;  ///< "<prompt>, front view" / ", side view" / ", back view"
};

/// Tokenizes (77 ids, truncated, padded) and encodes the five prompts in one batch, without autograd.
ViewPromptEmbeddings encode_view_prompts(const CLIPTokenizer& tokenizer, const CLIPTextModel& text_encoder,
                                         const std::string& prompt, const std::string& negative_prompt);

/// One camera's Perp-Neg weights (DESIGN §1.5). The positive embedding of slot 0 is
/// mix[0]·front + mix[1]·side + mix[2]·back; slot k ≥ 1 uses view `negative_view[k − 1]`
/// (0 front, 1 side, 2 back) with weight `weights[k]` (weights[0] = 1, the main prompt).
struct PerpNegWeights {
  double azimuth_deg = 0;  ///< wrapped to [−180, 180), relative to the object's front
  double r = 1;            ///< the interpolation parameter of the formula
  std::array<double, 3> mix{1, 0, 0};
  std::array<int, 2> negative_view{0, 1};
  std::array<double, kPerpNegSlots> weights{1, 0, 0};
};

/// `azimuth_deg` is the camera's azimuth minus the spec's front_azimuth_deg (any real value; it is
/// wrapped). For |a| < 90: r = 1 − |a|/90, positive = r·front + (1 − r)·side, negatives (front,
/// side) with weights (r > 0.8 ? 0 : exp(−front_decay·r)·w_neg, r < 0.2 ? 0 : exp(−side_decay·(1 − r))·w_neg).
/// Otherwise r = 1 − (|a| − 90)/90, positive = r·side + (1 − r)·back, negatives (side, front)
/// with weights (r > 0.8 ? 0 : exp(−side_decay·r)·w_neg/2, w_neg).
PerpNegWeights perp_neg_weights(double azimuth_deg, const PerpNegOptions& options = {});

/// The UNet conditioning of a batch of B cameras in the interleaved layout of the golden case:
/// text_embeddings [(1 + K)·B, S, D] = [uncond]×B, then slot k of camera b at row B + k·B + b;
/// weights [K·B] float32 with slot k of camera b at k·B + b.
struct PerpNegBatch {
  at::Tensor text_embeddings;
  at::Tensor weights;
};
PerpNegBatch perp_neg_batch(const ViewPromptEmbeddings& embeddings, const std::vector<PerpNegWeights>& cameras);

/// perp(x, y) = x − (⟨x, y⟩ / max(‖y‖², 1e-6))·y per sample over all of C×H×W. x, y [B, ...].
at::Tensor perpendicular_component(const at::Tensor& x, const at::Tensor& y);

/// The Perp-Neg aggregation: delta [K·B, ...] (δ_k = ε̂_k − ε̂_uncond, interleaved as the
/// weights), weights [K·B], K = `slots` (1: plain classifier-free guidance). Returns
/// δ_0 + Σ_{k≥1, |w|>skip} w_k·perp(δ_k, δ_0) [B, ...]. Rows of skipped negatives are never read.
at::Tensor perp_neg_aggregate(const at::Tensor& delta, const at::Tensor& weights, int64_t slots = kPerpNegSlots,
                              double skip_weight = 1e-4);

}  // namespace dragd3d
