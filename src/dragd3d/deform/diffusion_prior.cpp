#include "dragd3d/deform/diffusion_prior.h"

#include <ATen/CPUGeneratorImpl.h>
#include <torch/csrc/autograd/custom_function.h>
#include <torch/cuda.h>
#include <torch/custom_class.h>
#include <torch/torch.h>

#include <chrono>
#include <filesystem>
#include <functional>

#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/diffusion/model_source.h"
#include "dragd3d/diffusion/attention_backend.h"
#include "dragd3d/diffusion/noise_schedule.h"
#include "dragd3d/diffusion/pipeline.h"
#include "dragd3d/mesh/mesh.h"

namespace dragd3d {

namespace {

using Clock = std::chrono::steady_clock;

c10::ScalarType parse_dtype(const std::string& name) {
  if (name == "float32") return torch::kFloat32;
  if (name == "float16") return torch::kFloat16;
  if (name == "bfloat16") return torch::kBFloat16;
  if (name == "float64") return torch::kFloat64;
  throw InvalidInput(fmt::format("dtype = \"{}\": expected float32, float16 or bfloat16", name));
}

// The mesh's tensors on `device` (texture_layout, read on the host, stays there).
RenderMesh to_device(RenderMesh m, const torch::Device& device) {
  for (at::Tensor* t : {&m.V, &m.F, &m.UV, &m.FUV, &m.texture, &m.face_textured, &m.texture_factor, &m.face_albedo,
                        &m.vertex_colors, &m.neighbors, &m.edges})
    if (t->defined()) *t = t->to(device);
  return m;
}

// DiffusionPriorSettings::fixed_views: `views` cameras evenly spaced in azimuth from the front.
std::vector<Camera> fixed_views(const DiffusionPriorSettings& s) {
  const RandomViewOptions& o = s.cameras;
  std::vector<Camera> cams = turntable_views(s.views, s.resolution, 0.0, 0.5 * (o.distance_min + o.distance_max));
  for (Camera& c : cams) {
    c.azimuth_deg += s.front_azimuth_deg;
    c.fov_deg = o.fov_deg;
  }
  return cams;
}

// The encoder's latents z = scaling·(mean + std·eps) of images [B, 3, H, W] in [−1, 1].
using EncodeFn = std::function<at::Tensor(const at::Tensor& x, const at::Tensor& eps)>;

struct EncodeHolder : torch::CustomClassHolder {
  EncodeFn encode;
};
const auto kEncodeHolderRegistration = torch::class_<EncodeHolder>("dragd3d", "VaeEncodeHolder");

// Gradient checkpointing of the VAE encoder: forward without a graph, backward recomputes the
// encoder one view at a time with autograd, so only one view's activations are ever held.
class CheckpointedEncode : public torch::autograd::Function<CheckpointedEncode> {
 public:
  static at::Tensor forward(torch::autograd::AutogradContext* ctx, const at::Tensor& x, const at::Tensor& eps,
                            const EncodeFn& encode) {
    std::vector<at::Tensor> z;
    {
      torch::NoGradGuard no_grad;
      for (int64_t b = 0; b < x.size(0); ++b) z.push_back(encode(x.slice(0, b, b + 1), eps.slice(0, b, b + 1)));
    }
    ctx->save_for_backward({x, eps});
    auto holder = c10::make_intrusive<EncodeHolder>();
    holder->encode = encode;
    ctx->saved_data["encode"] = c10::IValue(holder);
    return torch::cat(z);
  }

  static torch::autograd::variable_list backward(torch::autograd::AutogradContext* ctx,
                                                 torch::autograd::variable_list grad_out) {
    const auto saved = ctx->get_saved_variables();
    const auto holder = ctx->saved_data["encode"].toCustomClass<EncodeHolder>();
    std::vector<at::Tensor> gx;
    for (int64_t b = 0; b < saved[0].size(0); ++b) {
      torch::AutoGradMode enable(true);
      const at::Tensor xb = saved[0].slice(0, b, b + 1).detach().requires_grad_(true);
      const at::Tensor zb = holder->encode(xb, saved[1].slice(0, b, b + 1));
      gx.push_back(torch::autograd::grad({zb}, {xb}, {grad_out[0].slice(0, b, b + 1)})[0]);
    }
    return {torch::cat(gx), at::Tensor(), at::Tensor()};
  }
};

void synchronize(const torch::Device& device) {
  if (device.is_cuda()) torch::cuda::synchronize(device.index());
}

}  // namespace

struct DiffusionPrior::Impl {
  torch::Device device{torch::kCPU};
  torch::Device render_device{torch::kCPU};
  c10::ScalarType dtype = torch::kFloat32;
  c10::ScalarType render_dtype = torch::kFloat32;
  UNet2DConditionModel unet;
  AutoencoderKL vae;
  std::unique_ptr<NoiseSchedule> schedule;
  ViewPromptEmbeddings embeddings;
  RenderMesh reference;  // the undeformed mesh, normalised, on render_device
  at::Tensor roi_index_host, roi_index;  // PriorInput::roi_to_full as last seen, and on render_device
  RandomViewSampler sampler;
  at::Generator generator;
  EncodeFn encode;

  Impl(UNet2DConditionModel u, AutoencoderKL v, RandomViewSampler s, uint64_t seed)
      : unet(std::move(u)), vae(std::move(v)), sampler(std::move(s)),
        generator(at::make_generator<at::CPUGeneratorImpl>(seed)) {}
};

DiffusionPrior::~DiffusionPrior() {
  impl_.reset();
  release_unused_winograd_weights();  // the models' transformed weights (diffusion/conv2d.h)
}

namespace {

// Renders of `resolution` pixels encode to latents of resolution / f with f the VAE's scale factor.
void check_resolution(int resolution, const AutoencoderKLConfig& vae, const std::string& where) {
  const int64_t f = vae.scale_factor();
  DRAGD3D_CHECK(resolution % f == 0,
                "resolution = {}: the VAE of {} has {} levels and needs a multiple of {} (2^({} - 1))", resolution,
                where, vae.block_out_channels.size(), f, vae.block_out_channels.size());
}

}  // namespace

void DiffusionPrior::check_settings(const DiffusionPriorSettings& s) {
  DRAGD3D_CHECK(s.resolution >= 1, "resolution = {} must be positive", s.resolution);
  // The VAE's scale factor from its config (cheap), before anything slow is loaded.
  if (!s.model_dir.empty()) {
    const std::filesystem::path vae_config = s.model_dir / "vae" / "config.json";
    if (std::filesystem::is_regular_file(vae_config))
      check_resolution(s.resolution, AutoencoderKLConfig::from_json_file(vae_config), s.model_dir.string());
  }
  DRAGD3D_CHECK(s.views >= 1, "views = {} must be at least 1", s.views);
  DRAGD3D_CHECK(s.weight >= 0 && std::isfinite(s.weight), "weights.prior = {} must be >= 0", s.weight);
  const c10::ScalarType dtype = parse_dtype(s.dtype);
  const bool cuda = s.device != "cpu";
  if (cuda) {
    DRAGD3D_CHECK(s.device.rfind("cuda", 0) == 0, "device = \"{}\": expected \"cpu\" or \"cuda\"", s.device);
    DRAGD3D_CHECK(torch::cuda::is_available(),
                  "device = \"{}\": this LibTorch build has no CUDA or no GPU is visible; use --device cpu", s.device);
  }
  DRAGD3D_CHECK(cuda || dtype == torch::kFloat32 || dtype == torch::kFloat64,
                "dtype = \"{}\": the CPU runs the network in float32 only; use --dtype float32, or --device cuda "
                "for float16 / bfloat16",
                s.dtype);
  if (cuda && (dtype == torch::kFloat16 || dtype == torch::kBFloat16)) {
    // A GPU without native bfloat16 (before compute capability 8.0) fails here, not mid-run.
    try {
      const auto w = torch::ones({8, 8, 3, 3}, torch::TensorOptions().device(torch::Device(s.device)).dtype(dtype));
      (void)torch::conv2d(torch::ones({1, 8, 8, 8}, w.options()), w).sum().item<double>();
    } catch (const c10::Error& e) {
      throw InvalidInput(fmt::format("dtype = \"{}\" does not run on {} ({}); use --dtype float16 or float32",
                                     s.dtype, s.device, std::string(e.what_without_backtrace()).substr(0, 200)));
    }
  }
}

DiffusionPrior::DiffusionPrior(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorSettings settings)
    : settings_(std::move(settings)) {
  const DiffusionPriorSettings& s = settings_;
  check_settings(s);
  const c10::ScalarType dtype = parse_dtype(s.dtype);
  const torch::Device device = s.device == "cpu" ? torch::Device(torch::kCPU) : torch::Device(s.device);
  if (s.prompt.empty())
    log::warn("prompt is empty: the prior only sees \", front view\" etc.; give the object's name (e.g. \"an armchair\")");

  const ModelOptions& mo = s.model_options;
  StableDiffusionPipeline pipe = mo.model_config.empty() && mo.tokenizer.empty() && mo.prediction.empty()
                                     ? StableDiffusionPipeline::from_pretrained(s.model_dir)
                                     : StableDiffusionPipeline::from_source(ModelSource::open(s.model_dir.string(), mo));
  pipe.to(device, dtype);
  // The prompts are encoded once; the text encoder is freed with `pipe` (UNet and VAE handles share
  // their weights with it).
  ViewPromptEmbeddings embeddings = encode_view_prompts(pipe.tokenizer(), pipe.text_encoder(), s.prompt, s.negative_prompt);
  init(mesh, normalisation,
       {pipe.unet(), pipe.vae(), pipe.scheduler().config(),
        std::move(embeddings)});
}

DiffusionPrior::DiffusionPrior(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorSettings settings,
                               DiffusionPriorModels models)
    : settings_(std::move(settings)) {
  check_settings(settings_);
  init(mesh, normalisation, std::move(models));
}

void DiffusionPrior::init(const Mesh& mesh, const Normalisation& normalisation, DiffusionPriorModels models) {
  const DiffusionPriorSettings& s = settings_;
  check_resolution(s.resolution, models.vae.config(), s.model_dir.empty() ? "the given model" : s.model_dir.string());
  const c10::ScalarType dtype = parse_dtype(s.dtype);
  const torch::Device device = s.device == "cpu" ? torch::Device(torch::kCPU) : torch::Device(s.device);
  models.unet.to(device, dtype);
  models.vae.to(device, dtype);
  RandomViewOptions cams = s.cameras;
  cams.resolution = s.resolution;
  impl_ = std::make_unique<Impl>(models.unet, models.vae, RandomViewSampler(s.seed, cams), s.seed ^ 0x9E3779B97F4A7C15ull);
  Impl& m = *impl_;
  m.device = device;
  m.dtype = dtype;
  // The renders are made where the networks run (the tensor backend of the render operators on a
  // GPU, render_backend.h), so no image or image gradient crosses to the host.
  m.render_device = device;
  m.unet.set_requires_grad(false);
  m.vae.set_requires_grad(false);
  m.schedule = std::make_unique<NoiseSchedule>(models.scheduler);
  ViewPromptEmbeddings& e = models.embeddings;
  for (at::Tensor* t : {&e.uncond, &e.prompt, &e.front, &e.side, &e.back}) *t = t->to(device, dtype);
  m.embeddings = std::move(e);
  m.render_dtype = dtype == torch::kFloat64 ? torch::kFloat64 : torch::kFloat32;
  RenderMesh reference = make_render_mesh(mesh, normalisation, m.render_dtype);
  if (!s.texture) {  // every face on its untextured albedo
    reference.texture = reference.texture_layout = reference.face_textured = reference.texture_factor = at::Tensor();
    reference.UV = reference.FUV = at::Tensor();
  }
  m.reference = to_device(std::move(reference), m.render_device);
  const double scaling = m.vae.scaling_factor();
  AutoencoderKL vae = m.vae;
  m.encode = [vae, scaling](const at::Tensor& x, const at::Tensor& eps) {
    return vae.encode(x).sample(eps) * scaling;
  };
}

PriorTerm DiffusionPrior::term() {
  return [this](const PriorInput& in) { return (*this)(in); };
}

std::vector<int64_t> DiffusionPrior::latent_shape(int64_t cameras) const {
  const AutoencoderKLConfig& c = impl_->vae.config();
  const int64_t side = settings_.resolution / c.scale_factor();
  return {cameras, c.latent_channels, side, side};
}

at::Tensor DiffusionPrior::latents(const at::Tensor& full_vertices, const std::vector<Camera>& cameras,
                                   const at::Tensor& eps, StageTimes* times) {
  const DiffusionPriorSettings& s = settings_;
  Impl& m = *impl_;
  auto t0 = Clock::now();
  const at::Tensor V = full_vertices.to(m.render_device, m.render_dtype);
  const at::Tensor image = render(m.reference.with_positions(V), cameras, s.render);  // [B, H, W, 3] sRGB
  synchronize(m.render_device);
  if (times) times->render += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  if (torch::GradMode::is_enabled()) last_.renders = image.detach();
  t0 = Clock::now();
  const at::Tensor x = (image.permute({0, 3, 1, 2}) * 2 - 1).to(m.device, m.dtype).contiguous();  // [B, 3, H, W]
  const at::Tensor e = eps.to(m.device, m.dtype);
  const at::Tensor z = s.vae_checkpointing && x.requires_grad() ? CheckpointedEncode::apply(x, e, m.encode)
                                                                : m.encode(x, e);
  synchronize(m.device);
  if (times) times->vae_encode += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
  return z;
}

at::Tensor DiffusionPrior::operator()(const PriorInput& in) {
  const DiffusionPriorSettings& s = settings_;
  Impl& m = *impl_;
  const int64_t B = s.views;

  // 1. the same random cameras and one seeded posterior sample for the deformed (with autograd)
  //    and the undeformed mesh (without), DESIGN §1.4 and §1.6
  const std::vector<Camera> cameras = s.fixed_views ? fixed_views(s) : m.sampler.sample(s.views);
  const at::Tensor eps = torch::randn(latent_shape(B), m.generator, torch::TensorOptions().dtype(torch::kFloat32));
  at::Tensor V;
  if (in.roi_to_full.defined()) {
    // Only the ROI's n_roi × 3 deformed vertices come to the device (and their gradient goes
    // back); the rest of the mesh is the reference's, already there.
    if (!m.roi_index_host.defined() || !m.roi_index_host.is_same(in.roi_to_full)) {
      m.roi_index_host = in.roi_to_full;
      m.roi_index = in.roi_to_full.to(m.render_device, torch::kLong);
    }
    V = m.reference.V.index_copy(0, m.roi_index, in.roi_vertices.to(m.render_device, m.render_dtype));
  } else {
    V = in.full_vertices(in.roi_vertices);
  }
  const at::Tensor z = latents(V, cameras, eps, in.times);
  at::Tensor z_ref;
  {
    torch::NoGradGuard no_grad;
    z_ref = latents(m.reference.V, cameras, eps, in.times);
  }

  // 2. timesteps, noise, Perp-Neg conditionings, one UNet batch, g
  const auto t0 = Clock::now();
  const at::Tensor t = sample_timesteps(B, m.schedule->num_train_timesteps(), s.guidance, m.generator);
  const at::Tensor noise =
      torch::randn(latent_shape(B), m.generator, torch::TensorOptions().dtype(torch::kFloat32)).to(m.device);
  std::vector<PerpNegWeights> weights;
  for (const Camera& c : cameras) weights.push_back(perp_neg_weights(c.azimuth_deg - s.front_azimuth_deg, s.perp_neg));
  const PerpNegBatch batch = perp_neg_batch(m.embeddings, weights);
  GuidanceOptions go = s.guidance;
  go.skip_weight = s.perp_neg.skip_weight;
  const GuidanceInputs gi{z.detach(), z_ref, noise, t, batch.text_embeddings, batch.weights};
  const GuidanceResult r = score_distillation(m.unet, *m.schedule, gi, go);
  const at::Tensor g = r.grad * s.weight;
  synchronize(m.device);
  if (in.times) in.times->unet += std::chrono::duration<double, std::milli>(Clock::now() - t0).count();

  last_.cameras = cameras;
  last_.timesteps.assign(t.data_ptr<int64_t>(), t.data_ptr<int64_t>() + t.numel());
  last_.unet_batch = r.unet_batch;
  last_.grad_norm = g.norm().item<double>();
  // 3. a loss whose gradient w.r.t. z is exactly weight·g
  return inject_gradient(z, g);
}

}  // namespace dragd3d
