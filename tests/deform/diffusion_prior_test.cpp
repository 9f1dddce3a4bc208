// The diffusion prior in the edit (deform/diffusion_prior.h) with the tiny-sd2 golden model: the
// gradient the injection produces on the rotations and stretches against finite differences of
// ⟨g, z(params)⟩ with g fixed (float64, a small sphere), the prior's gradient on the chair case
// (finite, non-zero), a zero prior weight giving the geometry-only result bit for bit, and the
// errors for a model path that does not exist and a dtype the CPU cannot run; and the constructor
// that takes networks built by the caller giving the same prior as the one that loads a folder.
#include "dragd3d/deform/diffusion_prior.h"

#include <gtest/gtest.h>

#include <torch/torch.h>

#include <cmath>
#include <cstdio>
#include <cstring>

#include "deform_test_util.h"
#include "dragd3d/core/error.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/diffusion/pipeline.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/render/image_io.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"
#include "support/three_level_vae_model.h"

namespace dragd3d {
namespace {

std::filesystem::path tiny_sd2() {
  const auto g = test::golden_sd_dir();
  return g.empty() ? g : g / "models" / "tiny-sd2";
}

Mesh sphere(int levels) {
  Mesh m;
  test::sphere_mesh(levels, m.V, m.F);
  return m;
}

// The upper half of a sphere as the region, one handle at the top pulled sideways.
EditSettings cap_edit(const Mesh& m) {
  EditSettings s;
  s.normalisation = bounding_box_normalisation(m.V);
  int top = -1;
  double best = -1e9;
  for (int f = 0; f < m.F.rows(); ++f) {
    const Eigen::Vector3d c = (m.V.row(m.F(f, 0)) + m.V.row(m.F(f, 1)) + m.V.row(m.F(f, 2))).transpose() / 3.0;
    if (c.y() > 0) s.region_faces.push_back(f);
    if (c.y() > best) best = c.y(), top = f;
  }
  SurfaceHandle h;
  h.face = top;
  h.barycentric = Eigen::Vector3d(0.2, 0.3, 0.5);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int c = 0; c < 3; ++c) p += h.barycentric[c] * m.V.row(m.F(top, c)).transpose();
  h.target = p + Eigen::Vector3d(0.15, 0.1, 0);
  s.handles.push_back(h);
  return s;
}

DiffusionPriorSettings tiny_prior(int resolution, int views) {
  DiffusionPriorSettings s;
  s.model_dir = tiny_sd2();
  s.prompt = "a cat";
  s.resolution = resolution;
  s.views = views;
  return s;
}

TEST(DiffusionPrior, InjectedGradientMatchesFiniteDifferencesOfGDotZ) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const Mesh mesh = sphere(2);
  const EditSettings es = cap_edit(mesh);
  Edit edit(mesh.V, mesh.F, es);
  DiffusionPriorSettings ps = tiny_prior(32, 2);
  ps.dtype = "float64";  // the whole chain in float64 so central differences resolve it
  DiffusionPrior prior(mesh, es.normalisation, ps);

  std::vector<Camera> cameras = {canonical_view("front", 32), canonical_view("side", 32)};
  cameras[1].elevation_deg = 40;
  torch::manual_seed(3);
  const at::Tensor eps = torch::randn(prior.latent_shape(2), torch::kFloat64);
  const at::Tensor g = torch::randn(prior.latent_shape(2), torch::kFloat64);
  const at::Tensor rest = torch::from_blob(const_cast<double*>(apply_normalisation(mesh.V, es.normalisation).eval().data()),
                                           {3, mesh.V.rows()}, torch::kFloat64)
                              .t()
                              .contiguous();
  std::vector<int64_t> to_full(edit.roi().vertex_to_full.begin(), edit.roi().vertex_to_full.end());
  const at::Tensor index = torch::tensor(to_full, torch::kInt64);
  auto z_of = [&](const DeformParameters& p) {
    return prior.latents(rest.index_copy(0, index, edit.losses(p, false).V), cameras, eps);
  };

  const DeformParameters p0 = test::perturbed(edit.parameters(), 0.05, 11);
  const at::Tensor x0 = test::flatten(p0).clone().requires_grad_(true);
  inject_gradient(z_of(test::unflatten(x0, p0)), g).backward();
  const at::Tensor analytic = x0.grad().clone();
  ASSERT_TRUE(torch::isfinite(analytic).all().item<bool>());
  ASSERT_GT(analytic.abs().max().item<double>(), 0);

  torch::NoGradGuard no_grad;
  auto f = [&](const at::Tensor& x) { return (z_of(test::unflatten(x, p0)) * g).sum().item<double>(); };
  const double h = 1e-6;
  const int64_t n = x0.numel();
  double worst = 0, scale = analytic.abs().max().item<double>();
  int checked = 0;
  for (int64_t i = 0; i < n; i += std::max<int64_t>(1, n / 24)) {
    at::Tensor xp = x0.detach().clone(), xm = x0.detach().clone();
    xp[i] += h;
    xm[i] -= h;
    const double numeric = (f(xp) - f(xm)) / (2 * h);
    worst = std::max(worst, std::abs(numeric - analytic[i].item<double>()));
    ++checked;
  }
  std::printf("%d entries of %lld: max |analytic - numeric| / max|analytic| = %.2e\n", checked,
              static_cast<long long>(n), worst / scale);
  EXPECT_LE(worst / scale, 1e-5);
}

// VAE checkpointing recomputes the encoder one view at a time in backward: the same latents and
// gradient up to rounding. float32: oneDNN's batch-of-1 and batch-of-3 convolutions round
// differently (measured 1.3e-6 / 2.6e-6), so 1e-5; float64 shows the rest is exact (≤ 1e-10).
TEST(DiffusionPrior, VaeCheckpointingGivesTheSameLatentsAndGradient) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const Mesh mesh = sphere(2);
  const Normalisation n = bounding_box_normalisation(mesh.V);
  const std::vector<Camera> cameras = {canonical_view("front", 32), canonical_view("back", 32), canonical_view("top", 32)};
  for (const char* dtype : {"float32", "float64"}) {
    const double tol = std::strcmp(dtype, "float32") == 0 ? 1e-5 : 1e-10;
    at::Tensor grads[2], zs[2];
    for (int ck = 0; ck < 2; ++ck) {
      DiffusionPriorSettings ps = tiny_prior(32, 3);
      ps.dtype = dtype;
      ps.vae_checkpointing = ck == 1;
      DiffusionPrior prior(mesh, n, ps);
      const at::Tensor eps = torch::ones(prior.latent_shape(3));
      const at::Tensor g = torch::linspace(-1, 1, eps.numel()).reshape(eps.sizes());
      const at::Tensor V = torch::from_blob(const_cast<double*>(apply_normalisation(mesh.V, n).eval().data()),
                                            {3, mesh.V.rows()}, torch::kFloat64)
                               .t()
                               .contiguous()
                               .requires_grad_(true);
      zs[ck] = prior.latents(V, cameras, eps).to(torch::kFloat64);
      inject_gradient(zs[ck], g.to(torch::kFloat64)).backward();
      grads[ck] = V.grad();
    }
    const double dz = (zs[1] - zs[0]).abs().max().item<double>() / zs[0].abs().max().item<double>();
    const double dg = (grads[1] - grads[0]).abs().max().item<double>() / grads[0].abs().max().item<double>();
    std::printf("%s: latents %.2e, gradient %.2e (max |ckpt - plain| / max |plain|)\n", dtype, dz, dg);
    ASSERT_GT(grads[0].abs().max().item<double>(), 0) << dtype;
    EXPECT_LE(dz, tol) << dtype;
    EXPECT_LE(dg, tol) << dtype;
  }
}

// The prior renders on its network's device: given PriorInput::roi_to_full it scatters the ROI's
// vertices into the reference mesh it holds there. That gives the loss and gradient of the
// full-mesh closure bit for bit; and the tensor render backend (what a GPU runs) agrees with the
// CPU kernels to 1e-5.
TEST(DiffusionPrior, RoiScatterAndTensorRenderBackendGiveTheSameLossAndGradient) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const Mesh mesh = sphere(2);
  const Normalisation n = bounding_box_normalisation(mesh.V);
  const at::Tensor rest = torch::from_blob(const_cast<double*>(apply_normalisation(mesh.V, n).eval().data()),
                                           {3, mesh.V.rows()}, torch::kFloat64)
                              .t()
                              .contiguous();
  // The ROI: every other vertex, moved a little (so the deformed and the reference renders differ).
  const at::Tensor index = torch::arange(0, mesh.V.rows(), 2, torch::kLong);
  const at::Tensor roi0 = rest.index_select(0, index) * 1.1 + 0.02;
  double loss[3];
  at::Tensor grad[3];
  for (int run = 0; run < 3; ++run) {
    DiffusionPriorSettings ps = tiny_prior(32, 2);
    ps.render.backend = run == 2 ? RenderBackend::Tensor : RenderBackend::Cpu;
    DiffusionPrior prior(mesh, n, ps);
    const at::Tensor roi = roi0.clone().requires_grad_(true);
    PriorInput in;
    in.roi_vertices = roi;
    in.full_vertices = [&](const at::Tensor& r) { return rest.index_copy(0, index, r); };
    if (run > 0) in.roi_to_full = index;
    const at::Tensor l = prior(in);
    l.backward();
    loss[run] = l.item<double>();
    grad[run] = roi.grad();
    ASSERT_TRUE(grad[run].defined());
    ASSERT_GT(prior.last().grad_norm, 0);
  }
  EXPECT_EQ(loss[1], loss[0]);
  EXPECT_TRUE(torch::equal(grad[1], grad[0]));
  ASSERT_GT(grad[0].abs().max().item<double>(), 0);
  EXPECT_LE(std::abs(loss[2] - loss[0]), 1e-5 * std::abs(loss[0]));
  // DDS scores the difference of two nearly equal UNet predictions (deformed vs reference), which
  // magnifies the renders' float32 rounding (~1e-7) in g and so in the gradient.
  EXPECT_LE((grad[2] - grad[0]).abs().max().item<double>(), 1e-4 * grad[0].abs().max().item<double>());

  // Without the UNet (a fixed g injected into the latents), the chain render → VAE agrees to 1e-5.
  const std::vector<Camera> cameras = {canonical_view("front", 32), canonical_view("top", 32)};
  at::Tensor zs[2], gs[2];
  for (int i = 0; i < 2; ++i) {
    DiffusionPriorSettings ps = tiny_prior(32, 2);
    ps.render.backend = i == 1 ? RenderBackend::Tensor : RenderBackend::Cpu;
    DiffusionPrior prior(mesh, n, ps);
    const at::Tensor eps = torch::ones(prior.latent_shape(2));
    const at::Tensor g = torch::linspace(-1, 1, eps.numel()).reshape(eps.sizes());
    const at::Tensor V = rest.index_copy(0, index, roi0).requires_grad_(true);
    zs[i] = prior.latents(V, cameras, eps);
    inject_gradient(zs[i], g).backward();
    gs[i] = V.grad();
  }
  std::printf("latents %.2e, gradient %.2e (relative, max)\n",
              (zs[1] - zs[0]).abs().max().item<double>() / zs[0].abs().max().item<double>(),
              (gs[1] - gs[0]).abs().max().item<double>() / gs[0].abs().max().item<double>());
  EXPECT_LE((zs[1] - zs[0]).abs().max().item<double>(), 1e-5 * zs[0].abs().max().item<double>());
  EXPECT_LE((gs[1] - gs[0]).abs().max().item<double>(), 1e-5 * gs[0].abs().max().item<double>());
}

TEST(DiffusionPrior, NetworksBuiltByTheCallerGiveTheSameLossAndGradient) {
  // The constructor the benchmarks use (random SD 2.1-base weights) must be the same prior as the
  // one that loads a folder: here both get tiny-sd2, and every output is bit-equal.
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const Mesh mesh = sphere(2);
  const Normalisation n = bounding_box_normalisation(mesh.V);
  const DiffusionPriorSettings ps = tiny_prior(32, 2);
  const auto pipe = StableDiffusionPipeline::from_pretrained(tiny_sd2());
  DiffusionPriorModels models{pipe.unet(), pipe.vae(),
                              SchedulerConfig::from_json_file(tiny_sd2() / "scheduler" / "scheduler_config.json"),
                              encode_view_prompts(pipe.tokenizer(), pipe.text_encoder(), ps.prompt, ps.negative_prompt)};
  DiffusionPrior loaded(mesh, n, ps);
  DiffusionPrior built(mesh, n, ps, std::move(models));
  const at::Tensor rest = torch::from_blob(const_cast<double*>(apply_normalisation(mesh.V, n).eval().data()),
                                           {3, mesh.V.rows()}, torch::kFloat64)
                              .t()
                              .contiguous();
  at::Tensor loss[2], grad[2];
  DiffusionPrior* priors[2] = {&loaded, &built};
  for (int i = 0; i < 2; ++i) {
    const at::Tensor V = rest.clone().requires_grad_(true);
    PriorInput in;
    in.roi_vertices = V;
    in.full_vertices = [](const at::Tensor& v) { return v; };
    loss[i] = (*priors[i])(in);
    loss[i].backward();
    grad[i] = V.grad();
  }
  EXPECT_EQ(built.last().timesteps, loaded.last().timesteps);
  EXPECT_EQ(built.last().unet_batch, loaded.last().unet_batch);
  EXPECT_GT(loaded.last().grad_norm, 0);
  EXPECT_EQ(built.last().grad_norm, loaded.last().grad_norm);
  EXPECT_TRUE(torch::equal(loss[1], loss[0]));
  ASSERT_GT(grad[0].abs().max().item<double>(), 0);
  EXPECT_TRUE(torch::equal(grad[1], grad[0]));
}

TEST(DiffusionPrior, ChairGradientReachesRotationsAndStretches) {
  const auto chair = test::shared_dir().empty() ? std::filesystem::path() : test::shared_dir() / "cases" / "chair";
  DRAGD3D_REQUIRE_DATA(chair / "edit.json", "chair case");
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const EditSpec spec = parse_edit_spec(chair / "edit.json");
  const Mesh mesh = read_mesh(spec.mesh);
  const ResolvedEdit res = resolve_edit_spec(spec, mesh);
  DiffusionPriorSettings ps = tiny_prior(64, 4);
  ps.prompt = spec.prompt;
  DiffusionPrior prior(mesh, res.settings.normalisation, ps);
  EditSettings es = res.settings;
  es.prior = prior.term();
  Edit edit(mesh.V, mesh.F, es);
  for (int i = 0; i < 3; ++i) {
    const LossTerms t = edit.step();
    ASSERT_TRUE(std::isfinite(t.total));
    EXPECT_GT(t.stages.render, 0);
    EXPECT_GT(t.stages.vae_encode, 0);
    EXPECT_GT(t.stages.unet, 0);
    EXPECT_GT(t.stages.backward, 0);
  }
  EXPECT_EQ(prior.last().cameras.size(), 4u);
  EXPECT_GT(prior.last().unet_batch, 8);  // at least uncond + positive for 4 views × 2 sides
  // The prior's gradient alone, at the current (non-identity) parameters.
  DeformParameters q = edit.parameters();
  q.rotation = q.rotation.detach().clone().requires_grad_(true);
  q.stretch = q.stretch.detach().clone().requires_grad_(true);
  const Edit::LossTensors l = edit.losses(q, true);
  ASSERT_TRUE(l.prior.defined());
  l.prior.backward();
  for (const auto& [name, t] : {std::pair<const char*, at::Tensor>{"rotation", q.rotation}, {"stretch", q.stretch}}) {
    ASSERT_TRUE(t.grad().defined()) << name;
    EXPECT_TRUE(torch::isfinite(t.grad()).all().item<bool>()) << name;
    const double norm = t.grad().norm().item<double>();
    std::printf("prior gradient on the %s parameters: norm %.3e over %lld faces\n", name, norm,
                static_cast<long long>(t.size(0)));
    EXPECT_GT(norm, 0) << name;
  }
}

TEST(DiffusionPrior, ZeroWeightGivesTheGeometryOnlyResultBitForBit) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const Mesh mesh = sphere(2);
  const EditSettings es = cap_edit(mesh);
  Edit geometry(mesh.V, mesh.F, es);
  DiffusionPriorSettings ps = tiny_prior(32, 2);
  ps.weight = 0;
  DiffusionPrior prior(mesh, es.normalisation, ps);
  EditSettings with = es;
  with.prior = prior.term();
  Edit edit(mesh.V, mesh.F, with);
  for (int i = 0; i < 5; ++i) {
    geometry.step();
    edit.step();
  }
  const Eigen::MatrixXd a = geometry.vertices(), b = edit.vertices();
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(std::memcmp(a.data(), b.data(), sizeof(double) * a.size()), 0);
  EXPECT_GT(prior.last().unet_batch, 0);  // the prior did run
  // And a positive weight changes the result.
  ps.weight = 1e6;
  DiffusionPrior strong(mesh, es.normalisation, ps);
  with.prior = strong.term();
  Edit moved(mesh.V, mesh.F, with);
  for (int i = 0; i < 5; ++i) moved.step();
  EXPECT_GT((moved.vertices() - a).cwiseAbs().maxCoeff(), 0);
}

TEST(DiffusionPrior, ClearErrorsForAMissingModelAndACpuHalfDtype) {
  const Mesh mesh = sphere(1);
  const Normalisation n = bounding_box_normalisation(mesh.V);
  DiffusionPriorSettings ps = tiny_prior(32, 1);
  ps.model_dir = test::temp_dir("no-such-model") / "missing";
  EXPECT_THROW(DiffusionPrior(mesh, n, ps), ModelLoadError);
  ps = tiny_prior(32, 1);
  ps.dtype = "float16";
  try {
    DiffusionPrior p(mesh, n, ps);
    FAIL() << "float16 on the CPU was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("float32"), std::string::npos) << e.what();
  }
  ps.dtype = "float32";
  ps.resolution = 0;
  EXPECT_THROW(DiffusionPrior(mesh, n, ps), InvalidInput);
}

// The resolution is checked against the model's own VAE factor, before the model loads, and the
// message names the factor: 8 for tiny-sd2's four levels, 4 for three.
TEST(DiffusionPrior, ResolutionMustBeAMultipleOfTheModelsVaeFactor) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const std::filesystem::path vae3 = test::make_three_level_vae_model("prior-vae3-res");
  auto message = [](const DiffusionPriorSettings& ps) -> std::string {
    try {
      DiffusionPrior::check_settings(ps);
    } catch (const InvalidInput& e) {
      return e.what();
    }
    return "";
  };
  DiffusionPriorSettings ps = tiny_prior(36, 1);
  EXPECT_NE(message(ps).find("resolution = 36: the VAE of " + tiny_sd2().string() + " has 4 levels and needs a multiple of 8"),
            std::string::npos)
      << message(ps);
  ps.model_dir = vae3;
  EXPECT_EQ(message(ps), "");  // 36 = 9 × 4
  ps.resolution = 30;
  EXPECT_NE(message(ps).find("resolution = 30: the VAE of " + vae3.string() + " has 3 levels and needs a multiple of 4"),
            std::string::npos)
      << message(ps);
}

// A three-level VAE (diffusers' vae_scale_factor 4): the prior's posterior noise, its latents and
// its DDS noise are R/4 × R/4, and edit iterations run (before: "eps must be [2, 4, 16, 16], got
// [2, 4, 8, 8]" at the first step).
TEST(DiffusionPrior, ThreeLevelVaeGivesQuarterSizeLatentsAndRuns) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  const std::filesystem::path model = test::make_three_level_vae_model("prior-vae3");
  const Mesh mesh = sphere(2);
  EditSettings es = cap_edit(mesh);
  DiffusionPriorSettings ps = tiny_prior(64, 2);
  ps.model_dir = model;
  DiffusionPrior prior(mesh, es.normalisation, ps);
  EXPECT_EQ(prior.latent_shape(2), (std::vector<int64_t>{2, 4, 16, 16}));
  const std::vector<Camera> cameras = {canonical_view("front", 64), canonical_view("side", 64)};
  {
    torch::NoGradGuard no_grad;
    const at::Tensor rest = torch::from_blob(const_cast<double*>(apply_normalisation(mesh.V, es.normalisation).eval().data()),
                                             {3, mesh.V.rows()}, torch::kFloat64)
                                .t()
                                .contiguous();
    const at::Tensor z = prior.latents(rest, cameras, torch::zeros(prior.latent_shape(2)));
    EXPECT_EQ(z.sizes(), at::IntArrayRef({2, 4, 16, 16}));
  }
  es.prior = prior.term();
  Edit edit(mesh.V, mesh.F, es);
  for (int i = 0; i < 2; ++i) {
    const LossTerms t = edit.step();
    ASSERT_TRUE(std::isfinite(t.total));
    EXPECT_GT(t.stages.unet, 0);
  }
  EXPECT_GT(prior.last().grad_norm, 0);
}

// The paper's ablations in the prior (§4): fixed views are the same evenly spaced cameras at
// elevation 0 every iteration, measured from the front; without texture the renders show the
// material's base colour instead of its texture.
TEST(DiffusionPrior, FixedViewsAndNoTextureAblations) {
  DRAGD3D_REQUIRE_DATA(tiny_sd2(), "golden tiny-sd2 model");
  Mesh mesh = sphere(2);
  // A red texture on a grey material (Kd 0.5): red where sampled, grey where not.
  const std::filesystem::path red = testing::TempDir() + "prior_ablation_red.png";
  Image img;
  img.width = img.height = 4;
  img.channels = 3;
  img.pixels.assign(4 * 4 * 3, 0);
  for (size_t i = 0; i < img.pixels.size(); i += 3) img.pixels[i] = 255;
  write_png(red, img);
  Material mat;
  mat.name = "red";
  mat.Kd = Eigen::Vector3d(0.5, 0.5, 0.5);
  mat.map_Kd = red.filename().string();
  mat.map_Kd_path = red;
  mesh.materials = {mat};
  mesh.face_material = Eigen::VectorXi::Zero(mesh.F.rows());
  mesh.UV = Eigen::MatrixXd::Constant(1, 2, 0.5);
  mesh.FUV = Eigen::MatrixXi::Zero(mesh.F.rows(), 3);
  EditSettings es = cap_edit(mesh);

  DiffusionPriorSettings ps = tiny_prior(32, 4);
  ps.fixed_views = true;
  ps.front_azimuth_deg = 30;
  DiffusionPrior fixed(mesh, es.normalisation, ps);
  ps.fixed_views = false;
  ps.texture = false;
  DiffusionPrior plain(mesh, es.normalisation, ps);
  es.prior = [&](const PriorInput& in) { return fixed(in) + plain(in); };
  Edit edit(mesh.V, mesh.F, es);
  std::vector<std::vector<Camera>> seen;
  for (int i = 0; i < 2; ++i) {
    ASSERT_TRUE(std::isfinite(edit.step().total));
    seen.push_back(fixed.last().cameras);
  }
  const double azimuths[] = {30, 120, -150, -60};
  for (const auto& cams : seen) {
    ASSERT_EQ(cams.size(), 4u);
    for (int k = 0; k < 4; ++k) {
      EXPECT_NEAR(cams[k].azimuth_deg, azimuths[k], 1e-12);
      EXPECT_EQ(cams[k].elevation_deg, 0.0);
      EXPECT_EQ(cams[k].distance, 4.0);  // the middle of DESIGN §1.6's U[3, 5]
    }
  }
  // Mean colour of the mesh's pixels (background black): red with the texture, grey without.
  auto mean_rgb = [](const at::Tensor& renders) {
    const at::Tensor px = renders.reshape({-1, 3});
    const at::Tensor on = px.sum(1) > 0.05;
    return px.index({on}).mean(0);
  };
  const at::Tensor with = mean_rgb(fixed.last().renders), without = mean_rgb(plain.last().renders);
  EXPECT_GT(with[0].item<double>(), 4 * with[1].item<double>() + 0.05);
  EXPECT_NEAR(without[0].item<double>(), without[1].item<double>(), 1e-3);
  EXPECT_NEAR(without[1].item<double>(), without[2].item<double>(), 1e-3);
}

}  // namespace
}  // namespace dragd3d
