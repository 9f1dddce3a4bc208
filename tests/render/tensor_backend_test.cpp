// The tensor backend of the render operators (render/render_backend.h) against the CPU kernels,
// which stay the reference: forward and the gradients to positions and texels agree to ≤ 1e-6
// relative in float32 and ≤ 1e-10 in float64 (max |tensor − cpu| / max |cpu|), op by op and
// through render_full, on meshes made here: a multi-material textured sphere (two texture layers
// of different sizes, untextured faces, texture factors, vertex colours, UVs beyond [0, 1]) and a
// silhouette-heavy mesh (a noisy open sphere with a hole and a non-manifold fin, a triangle soup,
// degenerate and back-facing faces, a camera inside the mesh). Then finite-difference checks of
// the tensor backend alone in float64 (tests/support/gradcheck.h), and its selection rules.
#include <gtest/gtest.h>
#include <torch/cuda.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <functional>
#include <random>
#include <string>

#include "dragd3d/core/error.h"
#include "dragd3d/render/antialias.h"
#include "dragd3d/render/interpolate.h"
#include "dragd3d/render/normals.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/render_backend.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/render/shade.h"
#include "dragd3d/render/texture.h"
#include "render/render_fixtures.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

double tolerance(at::ScalarType dtype) { return dtype == at::kFloat ? 1e-6 : 1e-10; }

// max |a − ref| / max |ref| (both defined, same shape).
double rel(const torch::Tensor& a, const torch::Tensor& ref) {
  EXPECT_TRUE(a.defined() && ref.defined());
  if (!a.defined() || !ref.defined()) return 1e30;
  EXPECT_EQ(a.sizes(), ref.sizes());
  const double scale = ref.abs().max().item<double>();
  return (a.to(torch::kFloat64) - ref.to(torch::kFloat64)).abs().max().item<double>() / std::max(scale, 1e-300);
}

torch::Tensor weights_like(const torch::Tensor& t, uint64_t seed) {
  torch::Generator gen = at::detail::createCPUGenerator(seed);
  return torch::rand(t.sizes(), gen, torch::kFloat64).to(t.scalar_type());
}

torch::Tensor rand_t(std::vector<int64_t> shape, uint64_t seed, at::ScalarType dtype) {
  torch::Generator gen = at::detail::createCPUGenerator(seed);
  return torch::rand(shape, gen, torch::kFloat64).to(dtype);
}

// A noisy UV sphere with two texture layers (7×5 and 4×9 texels), every third face untextured,
// per-face texture factors and albedo, vertex colours and UVs from the positions reaching beyond
// [0, 1] (so Repeat wraps).
RenderMesh textured_sphere(at::ScalarType dtype) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(0.8, 14, 20, V, F);
  std::mt19937 rng(5);
  std::normal_distribution<double> n(0.0, 0.015);
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    for (int k = 0; k < 3; ++k) V(i, k) += n(rng);
  RenderMesh m = make_render_mesh(V, F, dtype);
  const int64_t nv = V.rows(), nf = F.rows();
  m.UV = (m.V.slice(1, 0, 2) * 1.4 + 0.5).contiguous();
  m.FUV = m.F.clone();
  const TextureArray a = pack_textures({rand_t({7, 5, 3}, 1, dtype) * 0.8 + 0.1, rand_t({4, 9, 3}, 2, dtype) * 0.8 + 0.1});
  m.texture = a.texels;
  m.texture_layout = a.layout;
  m.face_textured = torch::arange(nf, torch::kLong).remainder(3) - 1;  // −1, 0, 1, −1, ...
  m.texture_factor = rand_t({nf, 3}, 3, dtype) * 0.5 + 0.5;
  m.face_albedo = rand_t({nf, 3}, 4, dtype);
  m.vertex_colors = rand_t({nv, 3}, 5, dtype) * 0.5 + 0.5;
  return m;
}

// Many silhouette pixels: a noisy open sphere (a hole, a non-manifold fin, some faces flipped so
// they face away), 150 soup triangles, and degenerate faces (a repeated corner, three collinear
// corners).
RenderMesh silhouette_mesh(at::ScalarType dtype) {
  Eigen::MatrixXd S;
  Eigen::MatrixXi SF;
  test::uv_sphere(0.7, 18, 24, S, SF);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.02);
  for (Eigen::Index i = 0; i < S.rows(); ++i)
    for (int k = 0; k < 3; ++k) S(i, k) += n(rng);
  std::uniform_real_distribution<double> u(-0.9, 0.9), d(-0.15, 0.15);
  const int soup = 150;
  Eigen::MatrixXd V(S.rows() + 2 + 3 * soup + 3, 3);
  std::vector<Eigen::Vector3i> faces;
  for (Eigen::Index f = 0; f < SF.rows(); ++f) {
    if (f >= 200 && f < 230) continue;  // the hole
    Eigen::Vector3i t = SF.row(f).transpose();
    if (f % 7 == 0) std::swap(t[1], t[2]);  // back-facing
    faces.push_back(t);
  }
  V.topRows(S.rows()) = S;
  const int a = SF(400, 0), b = SF(400, 1), e0 = static_cast<int>(S.rows());
  V.row(e0) = 1.3 * S.row(a) + Eigen::RowVector3d(0.2, 0.1, 0.0);
  V.row(e0 + 1) = 1.3 * S.row(b) - Eigen::RowVector3d(0.1, 0.2, 0.0);
  faces.emplace_back(a, b, e0);
  faces.emplace_back(b, a, e0 + 1);  // a third face on edge a–b: non-manifold
  const int s0 = e0 + 2;
  for (int f = 0; f < soup; ++f) {
    const Eigen::RowVector3d c(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) V.row(s0 + 3 * f + k) = c + Eigen::RowVector3d(d(rng), d(rng), d(rng));
    faces.emplace_back(s0 + 3 * f, s0 + 3 * f + 1, s0 + 3 * f + 2);
  }
  const int c0 = s0 + 3 * soup;
  V.row(c0) << -0.3, 0.95, 0.1;
  V.row(c0 + 1) << 0.0, 0.95, 0.1;
  V.row(c0 + 2) << 0.3, 0.95, 0.1;
  faces.emplace_back(c0, c0 + 1, c0 + 2);  // collinear
  faces.emplace_back(c0, c0, c0 + 2);      // a repeated corner
  faces.emplace_back(a, a, b);             // degenerate, sharing vertices with the sphere
  Eigen::MatrixXi F(static_cast<Eigen::Index>(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i) F.row(static_cast<Eigen::Index>(i)) = faces[i].transpose();
  RenderMesh m = make_render_mesh(V, F, dtype);
  m.face_albedo = rand_t({F.rows(), 3}, 9, dtype);
  return m;
}

std::vector<Camera> views(int res) {
  std::vector<Camera> cams = RandomViewSampler(5).sample(3);
  Camera inside;  // within the mesh's bounding sphere: vertices behind the camera and off screen
  inside.distance = 0.6;
  inside.elevation_deg = 20;
  inside.azimuth_deg = 40;
  cams.push_back(inside);
  for (Camera& c : cams) c.width = c.height = res;
  return cams;
}

struct Rendered {
  torch::Tensor image, grad_V, grad_texels;
};

Rendered render_with(const RenderMesh& mesh, const std::vector<Camera>& cams, RenderOptions opt, RenderBackend be) {
  opt.backend = be;
  RenderMesh m = mesh.with_positions(mesh.V.detach().clone().requires_grad_(true));
  if (m.texture.defined()) m.texture = m.texture.detach().clone().requires_grad_(true);
  Rendered r;
  r.image = render(m, cams, opt);
  (r.image * weights_like(r.image, 31)).sum().backward();
  r.grad_V = m.V.grad();
  if (m.texture.defined()) r.grad_texels = m.texture.grad();
  return r;
}

void expect_render_matches(const RenderMesh& mesh, const RenderOptions& opt, const std::string& what) {
  const auto dtype = mesh.V.scalar_type();
  const auto cams = views(64);
  const Rendered cpu = render_with(mesh, cams, opt, RenderBackend::Cpu);
  const Rendered ten = render_with(mesh, cams, opt, RenderBackend::Tensor);
  const double tol = tolerance(dtype);
  EXPECT_LE(rel(ten.image, cpu.image), tol) << what << ": image";
  EXPECT_LE(rel(ten.grad_V, cpu.grad_V), tol) << what << ": gradient to V";
  EXPECT_GT(cpu.grad_V.abs().max().item<double>(), 1e-3) << what;
  if (cpu.grad_texels.defined()) {
    EXPECT_LE(rel(ten.grad_texels, cpu.grad_texels), tol) << what << ": gradient to the texels";
    EXPECT_GT(cpu.grad_texels.abs().max().item<double>(), 1e-3) << what;
  }
}

class TensorBackendDtype : public ::testing::TestWithParam<at::ScalarType> {};

TEST_P(TensorBackendDtype, RenderFullMatchesTheCpuKernelsOnAMultiMaterialTexturedMesh) {
  const RenderMesh mesh = textured_sphere(GetParam());
  RenderOptions opt;
  opt.ambient = 0.1;
  opt.background = {0.2, 0.3, 0.4};
  expect_render_matches(mesh, opt, "repeat, smooth normals");
  opt.wrap = TextureWrap::Clamp;
  opt.smooth_normals = false;
  opt.two_sided_lighting = true;
  expect_render_matches(mesh, opt, "clamp, face normals, two-sided");
  opt.srgb = false;
  expect_render_matches(mesh, opt, "linear output");
}

TEST_P(TensorBackendDtype, RenderFullMatchesTheCpuKernelsOnSilhouettesAndDegenerateFaces) {
  const RenderMesh mesh = silhouette_mesh(GetParam());
  RenderOptions opt;
  opt.background = {1, 1, 1};
  expect_render_matches(mesh, opt, "one-sided");
  opt.two_sided_lighting = true;
  expect_render_matches(mesh, opt, "two-sided");
  RenderMesh grey = mesh;  // vertex colours over face albedo: the per-pixel albedo path
  grey.vertex_colors = rand_t({mesh.V.size(0), 3}, 12, GetParam());
  expect_render_matches(grey, opt, "vertex colours");
}

TEST_P(TensorBackendDtype, AntialiasMatchesTheCpuKernelOnManyEdgePixels) {
  const auto dtype = GetParam();
  const RenderMesh mesh = silhouette_mesh(dtype);
  const auto cams = views(96);
  const torch::Tensor clip0 = transform_to_clip(mesh.V, camera_matrices(cams, dtype)).detach();
  const torch::Tensor rast = rasterize(clip0, mesh.F, 96, 96).detach();
  const torch::Tensor color0 = rand_t({4, 96, 96, 3}, 11, dtype);
  torch::Tensor out[2], g_color[2], g_clip[2];
  for (int i = 0; i < 2; ++i) {
    const torch::Tensor color = color0.clone().requires_grad_(true), clip = clip0.clone().requires_grad_(true);
    out[i] = antialias(color, rast, clip, mesh.F, mesh.neighbors, mesh.edges,
                       i == 0 ? RenderBackend::Cpu : RenderBackend::Tensor);
    (out[i] * weights_like(out[i], 13)).sum().backward();
    g_color[i] = color.grad();
    g_clip[i] = clip.grad();
  }
  // The case exercises the antialiasing: many blended pixels, silhouette gradients, and a
  // vertex behind the camera.
  EXPECT_GT((out[0] != color0).any(3).sum().item<int64_t>(), 1000);
  EXPECT_GT(g_clip[0].abs().gt(0).sum().item<int64_t>(), 300);
  EXPECT_TRUE(clip0[3].select(1, 3).le(0).any().item<bool>());
  const double tol = tolerance(dtype);
  EXPECT_LE(rel(out[1], out[0]), tol);
  EXPECT_LE(rel(g_color[1], g_color[0]), tol);
  EXPECT_LE(rel(g_clip[1], g_clip[0]), tol);
  // The same pixels are blended: no event found by one backend only.
  EXPECT_TRUE(torch::equal(out[1] != color0, out[0] != color0));
}

TEST_P(TensorBackendDtype, InterpolateAndTextureSampleMatchTheCpuKernels) {
  const auto dtype = GetParam();
  const RenderMesh mesh = textured_sphere(dtype);
  const auto cams = views(48);
  const torch::Tensor clip = transform_to_clip(mesh.V, camera_matrices(cams, dtype)).detach();
  const torch::Tensor rast0 = rasterize(clip, mesh.F, 48, 48).detach();
  const double tol = tolerance(dtype);
  // interpolate: shared [n, C] and per-view [B, n, C] attributes, gradients to attr and (u, v)
  for (const torch::Tensor& attr0 : {rand_t({mesh.V.size(0), 5}, 1, dtype), rand_t({4, mesh.V.size(0), 2}, 2, dtype)}) {
    torch::Tensor out[2], ga[2], gr[2];
    for (int i = 0; i < 2; ++i) {
      const torch::Tensor attr = attr0.clone().requires_grad_(true), rast = rast0.clone().requires_grad_(true);
      out[i] = interpolate(attr, rast, mesh.F, i ? RenderBackend::Tensor : RenderBackend::Cpu);
      (out[i] * weights_like(out[i], 3)).sum().backward();
      ga[i] = attr.grad();
      gr[i] = rast.grad();
    }
    EXPECT_LE(rel(out[1], out[0]), tol);
    EXPECT_LE(rel(ga[1], ga[0]), tol);
    EXPECT_LE(rel(gr[1], gr[0]), tol);
  }
  // texture_sample of the array: both wraps, layer −1 pixels, and non-finite UVs
  const torch::Tensor uv_face = interpolate(mesh.UV, rast0, mesh.FUV).detach();
  torch::Tensor uv0 = uv_face.clone();
  uv0[0][3][3][0] = std::numeric_limits<double>::quiet_NaN();
  uv0[1][5][5][1] = std::numeric_limits<double>::infinity();
  uv0[2][7][7][0] = 3e9;
  const torch::Tensor face = (rast0.select(3, 3).to(torch::kLong) - 1).clamp_min(0);
  const torch::Tensor layer =
      torch::where(rast0.select(3, 3) > 0, mesh.face_textured.index_select(0, face.reshape({-1})).reshape(face.sizes()),
                   torch::full({}, -1, torch::kLong));
  ASSERT_GT((layer == 1).sum().item<int64_t>(), 100);
  for (TextureWrap wrap : {TextureWrap::Repeat, TextureWrap::Clamp}) {
    torch::Tensor out[2], gt[2], gu[2];
    for (int i = 0; i < 2; ++i) {
      TextureArray a{mesh.texture.clone().requires_grad_(true), mesh.texture_layout};
      const torch::Tensor uv = uv0.clone().requires_grad_(true);
      out[i] = texture_sample(a, layer, uv, wrap, i ? RenderBackend::Tensor : RenderBackend::Cpu);
      (out[i] * weights_like(out[i], 5)).sum().backward();
      gt[i] = a.texels.grad();
      gu[i] = uv.grad();
    }
    EXPECT_TRUE(torch::isfinite(out[1]).all().item<bool>());
    EXPECT_TRUE(torch::isfinite(gu[1]).all().item<bool>());
    EXPECT_LE(rel(out[1], out[0]), tol);
    EXPECT_LE(rel(gt[1], gt[0]), tol);
    EXPECT_LE(rel(gu[1], gu[0]), tol);
  }
  // one texture, masked by rast
  const torch::Tensor tex = rand_t({6, 11, 3}, 8, dtype);
  EXPECT_LE(rel(texture_sample(tex, uv_face, rast0, TextureWrap::Repeat, RenderBackend::Tensor),
                texture_sample(tex, uv_face, rast0, TextureWrap::Repeat, RenderBackend::Cpu)),
            tol);
}

TEST_P(TensorBackendDtype, NormalsShadeAndSrgbMatchTheCpuKernels) {
  const auto dtype = GetParam();
  const double tol = tolerance(dtype);
  // vertex normals with degenerate faces and a vertex of no face
  RenderMesh mesh = silhouette_mesh(dtype);
  const torch::Tensor Vx = torch::cat({mesh.V, torch::ones({1, 3}, mesh.V.options())});
  {
    torch::Tensor out[2], g[2];
    for (int i = 0; i < 2; ++i) {
      const torch::Tensor V = Vx.clone().requires_grad_(true);
      out[i] = vertex_normals(V, mesh.F, i ? RenderBackend::Tensor : RenderBackend::Cpu);
      (out[i] * weights_like(out[i], 7)).sum().backward();
      g[i] = V.grad();
    }
    EXPECT_TRUE(out[1][Vx.size(0) - 1].eq(0).all().item<bool>());
    EXPECT_LE(rel(out[1], out[0]), tol);
    EXPECT_LE(rel(g[1], g[0]), tol);
  }
  // shade, every layout of its attributes, one- and two-sided
  const auto cams = views(40);
  const torch::Tensor clip = transform_to_clip(mesh.V, camera_matrices(cams, dtype)).detach();
  const torch::Tensor rast0 = rasterize(clip, mesh.F, 40, 40).detach();
  const int64_t n = mesh.V.size(0), m = mesh.F.size(0);
  const torch::Tensor light = torch::tensor({0.4, 0.9, 2.4, -1.1, 0.8, 2.2, 0.3, -2.0, 1.0, 0.1, 0.1, 0.1}).reshape({4, 3});
  const torch::Tensor normals[2] = {vertex_normals(mesh.V, mesh.F).detach(), rand_t({m, 3}, 3, dtype) - 0.5};
  const torch::Tensor albedo[3] = {rand_t({4, 40, 40, 3}, 4, dtype), rand_t({n, 3}, 5, dtype), rand_t({m, 3}, 6, dtype)};
  const AlbedoSource sources[3] = {AlbedoSource::Pixel, AlbedoSource::Vertex, AlbedoSource::Face};
  for (int two = 0; two < 2; ++two)
    for (int per_face = 0; per_face < 2; ++per_face)
      for (int a = 0; a < 3; ++a) {
        ShadeParams sp;
        sp.ambient = 0.05;
        sp.two_sided = two != 0;
        sp.background = {0.1, 0.2, 0.3};
        torch::Tensor out[2], gp[2], gn[2], ga[2], gr[2];
        for (int i = 0; i < 2; ++i) {
          SurfaceAttributes s;
          s.positions = mesh.V.detach().clone().requires_grad_(true);
          s.normals = normals[per_face].clone().requires_grad_(true);
          s.normals_per_face = per_face != 0;
          s.albedo = albedo[a].clone().requires_grad_(true);
          s.albedo_source = sources[a];
          const torch::Tensor rast = rast0.clone().requires_grad_(true);
          out[i] = shade(s, mesh.F, rast, light, sp, i ? RenderBackend::Tensor : RenderBackend::Cpu);
          (out[i] * weights_like(out[i], 9)).sum().backward();
          gp[i] = s.positions.grad();
          gn[i] = s.normals.grad();
          ga[i] = s.albedo.grad();
          gr[i] = rast.grad();
        }
        const std::string what = "two-sided " + std::to_string(two) + ", face normals " + std::to_string(per_face) +
                                 ", albedo source " + std::to_string(a);
        EXPECT_LE(rel(out[1], out[0]), tol) << what;
        EXPECT_LE(rel(gp[1], gp[0]), tol) << what;
        EXPECT_LE(rel(gn[1], gn[0]), tol) << what;
        EXPECT_LE(rel(ga[1], ga[0]), tol) << what;
        EXPECT_LE(rel(gr[1], gr[0]), tol) << what;
      }
  // sRGB, with the clamped ends and the knee exactly
  const torch::Tensor x0 =
      torch::cat({torch::linspace(-0.2, 1.2, 1001, torch::kFloat64),
                  torch::tensor({0.0, 1.0, 0.0031308, 1e-6, 0.5})})
          .to(dtype);
  torch::Tensor y[2], g[2];
  for (int i = 0; i < 2; ++i) {
    const torch::Tensor x = x0.clone().requires_grad_(true);
    y[i] = linear_to_srgb(x, i ? RenderBackend::Tensor : RenderBackend::Cpu);
    y[i].backward(weights_like(y[i], 2));
    g[i] = x.grad();
  }
  EXPECT_LE(rel(y[1], y[0]), tol);
  EXPECT_LE(rel(g[1], g[0]), tol);
  EXPECT_EQ(g[1][1001].item<double>(), 0.0);  // at 0 and 1: clamped, no gradient
  EXPECT_EQ(g[1][1002].item<double>(), 0.0);
}

INSTANTIATE_TEST_SUITE_P(Dtypes, TensorBackendDtype, ::testing::Values(at::kFloat, at::kDouble),
                         [](const auto& info) { return info.param == at::kFloat ? "Float32" : "Float64"; });

// Finite differences of the tensor backend alone (float64).
RenderOptions tensor_options() {
  RenderOptions opt;
  opt.backend = RenderBackend::Tensor;
  opt.ambient = 0.1;
  opt.background = {0.2, 0.2, 0.2};
  return opt;
}

TEST(TensorBackend, GradientsToPositionsMatchFiniteDifferences) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::quad(-0.5, 0.5, -0.4, 0.45, 0.0, V, F);
  V(2, 2) = 0.2;  // not planar: the two faces shade differently
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  mesh.UV = (mesh.V.slice(1, 0, 2) + 0.5).contiguous();
  mesh.FUV = mesh.F.clone();
  mesh.texture = rand_t({5, 6, 3}, 3, at::kDouble) * 0.6 + 0.2;
  Camera cam;
  cam.elevation_deg = 12;
  cam.azimuth_deg = 21;
  cam.distance = 2.6;
  cam.width = cam.height = 24;
  const torch::Tensor base = mesh.V.detach().clone();
  test::GradcheckOptions o;
  o.eps = 1e-6;
  // Corner 2 moves: its silhouette edges sweep pixels (antialias) and the interior shading changes.
  const torch::Tensor onehot = torch::zeros({4, 1}, torch::kFloat64).index_fill_(0, torch::tensor({2}), 1.0);
  auto f = [&](const torch::Tensor& x) {
    const torch::Tensor img = render(mesh.with_positions(base + onehot * x.unsqueeze(0)), {cam}, tensor_options());
    return (img * weights_like(img, 19)).sum();
  };
  const auto r = test::gradcheck(f, torch::tensor({0.013, -0.021, 0.017}, torch::kFloat64), o);
  EXPECT_LT(r.rel_error, 1e-4) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-2);
  auto h = [&](const torch::Tensor& texels) {
    RenderMesh m = mesh;
    m.texture = texels;
    const torch::Tensor img = render(m, {cam}, tensor_options());
    return (img * weights_like(img, 23)).sum();
  };
  const auto rt = test::gradcheck(h, mesh.texture, o);
  EXPECT_LT(rt.rel_error, 1e-5) << rt.report;
  EXPECT_GT(rt.max_abs_numeric, 1e-2);
}

TEST(TensorBackend, OperatorGradientsMatchFiniteDifferences) {
  test::GradcheckOptions o;
  // vertex normals
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(0.8, 5, 6, V, F);
  const torch::Tensor Vt = test::eigen_to_tensor(V) + rand_t({V.rows(), 3}, 4, at::kDouble) * 0.1;
  const torch::Tensor Ft = test::eigen_to_tensor(F.cast<double>()).to(torch::kLong);
  const torch::Tensor wn = rand_t({V.rows(), 3}, 5, at::kDouble);
  const auto rn = test::gradcheck(
      [&](const torch::Tensor& x) { return (vertex_normals(x, Ft, RenderBackend::Tensor) * wn).sum(); }, Vt, o);
  EXPECT_LT(rn.rel_error, 1e-6) << rn.report;
  // sRGB, away from the clamps and the knee
  const torch::Tensor x = torch::linspace(0.0005, 0.99, 57, torch::kFloat64);
  const auto rs = test::gradcheck(
      [&](const torch::Tensor& t) { return (linear_to_srgb(t, RenderBackend::Tensor) * x).sum(); }, x, o);
  EXPECT_LT(rs.rel_error, 1e-6) << rs.report;
  // antialias w.r.t. clip (a small silhouette scene)
  const RenderMesh mesh = silhouette_mesh(at::kDouble);
  const auto cams = views(32);
  const torch::Tensor clip0 = transform_to_clip(mesh.V, camera_matrices(cams, at::kDouble)).detach();
  const torch::Tensor rast = rasterize(clip0, mesh.F, 32, 32).detach();
  const torch::Tensor color = rand_t({4, 32, 32, 3}, 6, at::kDouble);
  const torch::Tensor wa = rand_t({4, 32, 32, 3}, 7, at::kDouble);
  // the vertices of a silhouette edge: take the clip gradient's largest entry
  torch::Tensor c = clip0.clone().requires_grad_(true);
  (antialias(color, rast, c, mesh.F, mesh.neighbors, {}, RenderBackend::Tensor) * wa).sum().backward();
  const int64_t flat = c.grad().abs().sum(2).reshape({-1}).argmax().item<int64_t>();
  const int64_t b = flat / mesh.V.size(0), v = flat % mesh.V.size(0);
  auto fa = [&](const torch::Tensor& d) {
    torch::Tensor cl = clip0.clone();
    cl.select(0, b).select(0, v).add_(d);
    return (antialias(color, rast, cl, mesh.F, mesh.neighbors, {}, RenderBackend::Tensor) * wa).sum();
  };
  o.eps = 1e-7;
  const auto ra = test::gradcheck(fa, torch::zeros({4}, torch::kFloat64), o);
  EXPECT_LT(ra.rel_error, 1e-5) << ra.report;
  EXPECT_GT(ra.max_abs_numeric, 1e-3);
}

TEST(TensorBackend, SelectionAndErrors) {
  EXPECT_EQ(parse_render_backend("tensor"), RenderBackend::Tensor);
  EXPECT_EQ(parse_render_backend("cpu"), RenderBackend::Cpu);
  EXPECT_EQ(parse_rasterizer("cpu"), Rasterizer::Cpu);
  EXPECT_EQ(to_string(RenderBackend::Tensor), "tensor");
  EXPECT_EQ(to_string(Rasterizer::Cuda), "cuda");
  try {
    parse_render_backend("gpu", "--render-backend");
    ADD_FAILURE() << "no error";
  } catch (const InvalidInput& e) {
    EXPECT_EQ(std::string(e.what()), "--render-backend = \"gpu\": expected \"auto\", \"cpu\" or \"tensor\"");
  }
  EXPECT_THROW(parse_rasterizer("opengl"), InvalidInput);
  // Auto: the CPU kernels on the CPU, the tensor backend elsewhere; cpu refuses other devices.
  EXPECT_FALSE(detail::use_tensor_backend(RenderBackend::Auto, true, "shade", "cpu"));
  EXPECT_TRUE(detail::use_tensor_backend(RenderBackend::Auto, false, "shade", "cuda:0"));
  EXPECT_TRUE(detail::use_tensor_backend(RenderBackend::Tensor, true, "shade", "cpu"));
  try {
    detail::use_tensor_backend(RenderBackend::Cpu, false, "shade", "cuda:0");
    ADD_FAILURE() << "no error";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("shade: render_backend cpu needs CPU tensors, got cuda:0"), std::string::npos)
        << e.what();
  }
  // rasterizer cuda on CPU tensors names the option.
  RenderOptions opt;
  opt.rasterizer = Rasterizer::Cuda;
  const RenderMesh mesh = textured_sphere(at::kFloat);
  try {
    render(mesh, views(16), opt);
    ADD_FAILURE() << "no error";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("rasterizer cuda needs CUDA tensors"), std::string::npos) << e.what();
  }
  // rasterizer cpu on CPU tensors is the ordinary render.
  opt.rasterizer = Rasterizer::Cpu;
  EXPECT_TRUE(torch::equal(render(mesh, views(16), opt), render(mesh, views(16), RenderOptions{})));
}

// On a machine with a GPU: the whole render on CUDA (the tensor backend, the CUDA rasteriser or
// the host one) equals the CPU kernels' render.
TEST(TensorBackend, CudaRenderMatchesTheCpuKernels) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "skipped: no CUDA device";
  const RenderMesh mesh = textured_sphere(at::kFloat);
  RenderMesh dev = mesh;
  for (at::Tensor* t : {&dev.V, &dev.F, &dev.UV, &dev.FUV, &dev.texture, &dev.face_textured, &dev.texture_factor,
                        &dev.face_albedo, &dev.vertex_colors})
    if (t->defined()) *t = t->to(torch::kCUDA);
  const auto cams = views(64);
  const Rendered cpu = render_with(mesh, cams, RenderOptions{}, RenderBackend::Cpu);
  for (Rasterizer ras : {Rasterizer::Auto, Rasterizer::Cpu}) {
    if (ras == Rasterizer::Auto && !rasterize_has_cuda()) continue;
    RenderOptions opt;
    opt.rasterizer = ras;
    const Rendered gpu = render_with(dev, cams, opt, RenderBackend::Auto);
    ASSERT_TRUE(gpu.image.is_cuda());
    EXPECT_LE(rel(gpu.image.cpu(), cpu.image), 1e-5) << to_string(ras);
    EXPECT_LE(rel(gpu.grad_V.cpu(), cpu.grad_V), 1e-4) << to_string(ras);
    EXPECT_LE(rel(gpu.grad_texels.cpu(), cpu.grad_texels), 1e-4) << to_string(ras);
  }
}

}  // namespace
}  // namespace dragd3d
