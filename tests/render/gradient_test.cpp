// Gradients of image losses against central finite differences (float64, tests/support/
// gradcheck.h): perspective-correct barycentrics w.r.t. clip coordinates, vertex positions with
// interior-only motion (barycentrics, UVs, texture slope, normals, lighting), vertex positions
// with silhouette motion (the antialiasing path), the texture, and a texture array (several
// materials' textures).
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <functional>
#include <string>

#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/render/shade.h"
#include "render/render_fixtures.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

// Σ w ⊙ image with fixed random weights: every pixel and channel matters.
torch::Tensor weighted_sum(const torch::Tensor& image, int64_t seed) {
  torch::Generator gen = at::detail::createCPUGenerator(static_cast<uint64_t>(seed));
  const torch::Tensor w = torch::rand(image.sizes(), gen, torch::kFloat64);
  return (image * w).sum();
}

/// A 3×3-vertex grid over [−0.6, 0.6]² at z = 0 (8 triangles), UVs from positions.
void grid(Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize(9, 3);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) V.row(i * 3 + j) << -0.6 + 0.6 * j, -0.6 + 0.6 * i, 0.0;
  F.resize(8, 3);
  int f = 0;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 2; ++j) {
      const int a = i * 3 + j;
      F.row(f++) << a, a + 1, a + 4;
      F.row(f++) << a, a + 4, a + 3;
    }
}

Camera oblique(int res) {
  Camera c;
  c.elevation_deg = 12;
  c.azimuth_deg = 21;
  c.distance = 2.6;
  c.width = c.height = res;
  return c;
}

TEST(RenderGradient, BarycentricsWrtClipCoordinates) {
  // One triangle with distinct w per vertex (perspective); loss on u, v of every covered pixel.
  const torch::Tensor clip0 =
      torch::tensor({-0.7, -0.6, 0.1, 1.0, 0.8, -0.4, 0.3, 1.6, -0.1, 0.9, 0.2, 1.3}, torch::kFloat64).reshape({1, 3, 4});
  const torch::Tensor tri = torch::tensor({0, 1, 2}, torch::kLong).reshape({1, 3});
  auto f = [&](const torch::Tensor& clip) {
    const torch::Tensor rast = rasterize(clip, tri, 20, 20);
    return weighted_sum(rast.slice(3, 0, 2), 5);
  };
  test::GradcheckOptions o;
  o.eps = 1e-7;
  o.rtol = 1e-5;
  const auto r = test::gradcheck(f, clip0, o);
  EXPECT_LT(r.rel_error, 1e-5) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-3);
}

TEST(RenderGradient, VertexPositionsInteriorMotion) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  grid(V, F);
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  at::manual_seed(4);
  mesh.texture = torch::rand({6, 6, 3}, torch::kFloat64) * 0.5 + 0.2;
  mesh.UV = mesh.V.slice(1, 0, 2).detach() / 1.2 + 0.5;
  mesh.FUV = mesh.F.clone();
  RenderOptions opt;
  opt.ambient = 0.1;
  opt.light_power = 2.0;  // keeps the image below the sRGB clamp
  opt.background = {0.2, 0.2, 0.2};
  const torch::Tensor base = mesh.V.detach().clone();
  const torch::Tensor onehot = torch::zeros({9, 1}, torch::kFloat64).index_fill_(0, torch::tensor({4}), 1.0);
  auto f = [&](const torch::Tensor& x) {  // x [3]: displacement of the centre vertex only
    const torch::Tensor Vx = base + onehot * x.unsqueeze(0);
    return weighted_sum(render(mesh.with_positions(Vx), {oblique(24)}, opt), 7);
  };
  test::GradcheckOptions o;
  o.eps = 1e-6;
  const auto r = test::gradcheck(f, torch::tensor({0.03, -0.02, 0.05}, torch::kFloat64), o);
  EXPECT_LT(r.rel_error, 1e-4) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-2);
}

TEST(RenderGradient, VertexPositionsSilhouetteMotion) {
  // A lit grey triangle on a grey background: moving a corner in the image plane moves the
  // silhouette, whose gradient only the antialiasing carries.
  Eigen::MatrixXd V(3, 3);
  V << -0.6, -0.5, 0.0, 0.55, -0.45, 0.1, 0.05, 0.6, -0.1;
  Eigen::MatrixXi F(1, 3);
  F << 0, 1, 2;
  const RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  RenderOptions opt;
  opt.ambient = 0.1;
  opt.light_power = 2.0;
  opt.background = {0.1, 0.1, 0.1};
  const torch::Tensor base = mesh.V.detach().clone();
  for (int vertex = 0; vertex < 3; ++vertex) {
    const torch::Tensor onehot =
        torch::zeros({3, 1}, torch::kFloat64).index_fill_(0, torch::tensor({static_cast<int64_t>(vertex)}), 1.0);
    auto f = [&](const torch::Tensor& x) {
      const torch::Tensor Vx = base + onehot * x.unsqueeze(0);
      return weighted_sum(render(mesh.with_positions(Vx), {oblique(24)}, opt), 11);
    };
    test::GradcheckOptions o;
    o.eps = 1e-6;
    const auto r = test::gradcheck(f, torch::tensor({0.01, 0.02, -0.01}, torch::kFloat64), o);
    EXPECT_LT(r.rel_error, 1e-4) << "vertex " << vertex << ": " << r.report;
    EXPECT_GT(r.max_abs_numeric, 1e-2);
    // Without antialiasing the silhouette term is missing: the analytic gradient is then wrong.
    RenderOptions no_aa = opt;
    no_aa.antialias = false;
    auto g = [&](const torch::Tensor& x) {
      const torch::Tensor Vx = base + onehot * x.unsqueeze(0);
      return weighted_sum(render(mesh.with_positions(Vx), {oblique(24)}, no_aa), 11);
    };
    const torch::Tensor x = torch::tensor({0.01, 0.02, -0.01}, torch::kFloat64).requires_grad_(true);
    const torch::Tensor ga = torch::autograd::grad({g(x)}, {x})[0];
    const torch::Tensor gb = torch::autograd::grad({f(x)}, {x})[0];
    EXPECT_GT((ga - gb).abs().max().item<double>(), 0.1 * gb.abs().max().item<double>());
  }
}

TEST(RenderGradient, Texture) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  grid(V, F);
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  mesh.UV = mesh.V.slice(1, 0, 2).detach() / 1.2 + 0.5;
  mesh.FUV = mesh.F.clone();
  RenderOptions opt;
  opt.ambient = 0.1;
  opt.light_power = 2.0;
  at::manual_seed(9);
  const torch::Tensor tex0 = torch::rand({5, 4, 3}, torch::kFloat64) * 0.5 + 0.2;
  auto f = [&](const torch::Tensor& tex) {
    RenderMesh m = mesh;
    m.texture = tex;
    return weighted_sum(render(m, {oblique(20)}, opt), 13);
  };
  test::GradcheckOptions o;
  o.eps = 1e-6;
  const auto r = test::gradcheck(f, tex0, o);
  EXPECT_LT(r.rel_error, 1e-5) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-2);
}

// The multi-material path: a texture array of two layers of different sizes (faces 0–3 sample
// layer 0, faces 4–5 layer 1, faces 6–7 none: their Kd), each textured face scaled by its
// factor (glTF's baseColorFactor). Gradients w.r.t. every texel of the array, and w.r.t. a vertex
// position (through the UVs: each layer's own texel slope).
RenderMesh texture_array_grid(const torch::Tensor& texels, const torch::Tensor& layout) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  grid(V, F);
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  mesh.UV = mesh.V.slice(1, 0, 2).detach() / 1.2 + 0.5;
  mesh.FUV = mesh.F.clone();
  mesh.texture = texels;
  mesh.texture_layout = layout;
  mesh.face_textured = torch::tensor({0, 0, 0, 0, 1, 1, -1, -1}, torch::kLong);
  mesh.texture_factor = torch::ones({8, 3}, torch::kFloat64);
  mesh.texture_factor[4] = torch::tensor({0.9, 0.6, 0.8}, torch::kFloat64);
  mesh.face_albedo[6] = torch::tensor({0.7, 0.3, 0.2}, torch::kFloat64);
  return mesh;
}

TEST(RenderGradient, TextureArrayTexelsAndPositions) {
  at::manual_seed(11);
  const TextureArray a = pack_textures({torch::rand({4, 3, 3}, torch::kFloat64) * 0.5 + 0.2,
                                        torch::rand({3, 5, 3}, torch::kFloat64) * 0.5 + 0.2});
  ASSERT_EQ(a.texels.size(0), 4 * 3 + 3 * 5);
  RenderOptions opt;
  opt.ambient = 0.1;
  opt.light_power = 2.0;
  opt.background = {0.2, 0.2, 0.2};
  const RenderMesh mesh = texture_array_grid(a.texels, a.layout);
  auto f = [&](const torch::Tensor& texels) {
    RenderMesh m = mesh;
    m.texture = texels;
    return weighted_sum(render(m, {oblique(20)}, opt), 17);
  };
  test::GradcheckOptions o;
  o.eps = 1e-6;
  const auto r = test::gradcheck(f, a.texels, o);
  EXPECT_LT(r.rel_error, 1e-5) << r.report;
  EXPECT_GT(r.max_abs_numeric, 1e-2);
  // Both layers receive gradient (layer 1 starts at texel 12).
  const torch::Tensor texels = a.texels.clone().requires_grad_(true);
  const torch::Tensor g = torch::autograd::grad({f(texels)}, {texels})[0];
  EXPECT_GT(g.slice(0, 0, 12).abs().max().item<double>(), 1e-3);
  EXPECT_GT(g.slice(0, 12).abs().max().item<double>(), 1e-3);

  const torch::Tensor base = mesh.V.detach().clone();
  const torch::Tensor onehot = torch::zeros({9, 1}, torch::kFloat64).index_fill_(0, torch::tensor({4}), 1.0);
  auto h = [&](const torch::Tensor& x) {
    const torch::Tensor Vx = base + onehot * x.unsqueeze(0);
    return weighted_sum(render(mesh.with_positions(Vx), {oblique(24)}, opt), 19);
  };
  const auto rp = test::gradcheck(h, torch::tensor({0.03, -0.02, 0.05}, torch::kFloat64), o);
  EXPECT_LT(rp.rel_error, 1e-4) << rp.report;
  EXPECT_GT(rp.max_abs_numeric, 1e-2);
}

// shade() on its own, for every attribute layout: gradients w.r.t. positions, vertex or face
// normals, pixel, vertex or face albedo, and the barycentrics (u, v) of rast.
TEST(RenderGradient, ShadeEveryAttributeLayout) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  grid(V, F);
  V.col(2) = 0.15 * V.col(0).array() * V.col(1).array();  // curved: normals and light vary
  const RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  std::vector<Camera> cams = {oblique(16), oblique(16)};
  cams[1].azimuth_deg = -30;
  for (Camera& c : cams) c.distance = 1.6;
  const torch::Tensor clip = transform_to_clip(mesh.V, camera_matrices(cams, torch::kFloat64));
  const torch::Tensor rast0 = rasterize(clip, mesh.F, 16, 16).detach();
  const torch::Tensor light = torch::tensor({0.4, 0.9, 2.4, -1.1, 0.8, 2.2}, torch::kFloat64).reshape({2, 3});
  ShadeParams sp;
  sp.ambient = 0.1;
  sp.light_power = 2.0;
  sp.background = {0.1, 0.2, 0.3};
  at::manual_seed(21);
  const torch::Tensor vnormals = torch::randn({9, 3}, torch::kFloat64) * 0.2 + torch::tensor({0.1, 0.2, 1.0}, torch::kFloat64);
  const torch::Tensor fnormals = torch::randn({8, 3}, torch::kFloat64) * 0.2 + torch::tensor({-0.1, 0.1, 1.0}, torch::kFloat64);
  const torch::Tensor albedo[3] = {torch::rand({2, 16, 16, 3}, torch::kFloat64), torch::rand({9, 3}, torch::kFloat64),
                                   torch::rand({8, 3}, torch::kFloat64)};
  const AlbedoSource sources[3] = {AlbedoSource::Pixel, AlbedoSource::Vertex, AlbedoSource::Face};
  ASSERT_GT(rast0.select(3, 3).gt(0).sum().item<int64_t>(), 150);  // both views see the grid

  for (int per_face = 0; per_face < 2; ++per_face)
    for (int a = 0; a < 3; ++a) {
      SurfaceAttributes base;
      base.positions = mesh.V.detach();
      base.normals = per_face ? fnormals : vnormals;
      base.normals_per_face = per_face != 0;
      base.albedo = albedo[a];
      base.albedo_source = sources[a];
      const std::string layout = std::string(per_face ? "face" : "vertex") + " normals, albedo source " +
                                 std::to_string(a);
      auto check = [&](const char* what, const torch::Tensor& x0,
                       const std::function<SurfaceAttributes(const torch::Tensor&)>& with,
                       const std::function<torch::Tensor(const torch::Tensor&)>& rast_of) {
        auto f = [&](const torch::Tensor& x) { return weighted_sum(shade(with(x), mesh.F, rast_of(x), light, sp), 17); };
        const auto r = test::gradcheck(f, x0, test::GradcheckOptions{});
        EXPECT_LT(r.rel_error, 1e-5) << layout << ", " << what << ": " << r.report;
        EXPECT_GT(r.max_abs_numeric, 1e-3) << layout << ", " << what;
      };
      const auto fixed_rast = [&](const torch::Tensor&) { return rast0; };
      check("positions", base.positions, [&](const torch::Tensor& x) { SurfaceAttributes s = base; s.positions = x; return s; },
            fixed_rast);
      check("normals", base.normals, [&](const torch::Tensor& x) { SurfaceAttributes s = base; s.normals = x; return s; },
            fixed_rast);
      check("albedo", base.albedo, [&](const torch::Tensor& x) { SurfaceAttributes s = base; s.albedo = x; return s; },
            fixed_rast);
      // u, v only: the face ids and depth stay as rasterised.
      check("barycentrics", rast0.slice(3, 0, 2).contiguous(), [&](const torch::Tensor&) { return base; },
            [&](const torch::Tensor& uv) { return torch::cat({uv, rast0.slice(3, 2, 4)}, 3); });
    }
}

TEST(RenderGradient, Float32RendersMatchFloat64) {
  // The renderer's production dtype: float32 images and gradients agree with float64 ones.
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  grid(V, F);
  RenderOptions opt;
  opt.light_power = 2.0;
  torch::Tensor img[2], grad[2];
  int i = 0;
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    RenderMesh mesh = make_render_mesh(V, F, dtype);
    const torch::Tensor Vx = mesh.V.detach().clone().requires_grad_(true);
    img[i] = render(mesh.with_positions(Vx), {oblique(32)}, opt);
    (img[i].to(torch::kFloat64) * torch::linspace(0, 1, img[i].numel(), torch::kFloat64).reshape(img[i].sizes()))
        .sum()
        .backward();
    grad[i] = Vx.grad().to(torch::kFloat64);
    ASSERT_TRUE(torch::isfinite(img[i]).all().item<bool>());
    ASSERT_TRUE(torch::isfinite(grad[i]).all().item<bool>());
    ++i;
  }
  EXPECT_LT((img[0] - img[1].to(torch::kFloat64)).abs().max().item<double>(), 1e-4);
  EXPECT_LT((grad[0] - grad[1]).abs().max().item<double>(), 1e-3 * grad[0].abs().max().item<double>() + 1e-4);
}

}  // namespace
}  // namespace dragd3d
