// antialias() examines only the pixel pairs a silhouette edge of the view can cross; these tests
// check that this culling changes nothing: the output and both gradients equal, bit for bit,
// those of detail::antialias_every_pair, which walks every pair of different faces. The meshes
// have what the culling must get right: boundary edges, a non-manifold fin, folds from noise,
// a triangle soup (every edge a boundary), vertices behind the camera and off screen.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <Eigen/Core>
#include <random>

#include "dragd3d/core/error.h"
#include "dragd3d/render/antialias.h"
#include "dragd3d/render/camera.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/renderer.h"
#include "render/render_fixtures.h"

namespace dragd3d {
namespace {

struct Case {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
};

// A UV sphere with vertex noise (folds, self-occlusion), a hole (boundary edges) and a fin: two
// extra faces on one of its edges, which makes that edge non-manifold.
Case noisy_open_sphere() {
  Case c;
  test::uv_sphere(0.8, 24, 32, c.V, c.F);
  std::mt19937 rng(7);
  std::normal_distribution<double> n(0.0, 0.02);
  for (Eigen::Index i = 0; i < c.V.rows(); ++i)
    for (int k = 0; k < 3; ++k) c.V(i, k) += n(rng);
  Eigen::MatrixXi F(c.F.rows() - 40 + 2, 3);
  Eigen::Index m = 0;
  for (Eigen::Index f = 0; f < c.F.rows(); ++f)
    if (f < 300 || f >= 340) F.row(m++) = c.F.row(f);  // the hole
  const int a = c.F(600, 0), b = c.F(600, 1);
  Eigen::MatrixXd V(c.V.rows() + 2, 3);
  V << c.V, 1.3 * c.V.row(a) + Eigen::RowVector3d(0.2, 0.1, 0.0), 1.3 * c.V.row(b) - Eigen::RowVector3d(0.1, 0.2, 0.0);
  F.row(m++) << a, b, static_cast<int>(c.V.rows());
  F.row(m++) << b, a, static_cast<int>(c.V.rows() + 1);
  c.V = V;
  c.F = F;
  return c;
}

// 400 independent triangles of random size and orientation in the unit cube.
Case triangle_soup() {
  Case c;
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> u(-0.9, 0.9), d(-0.15, 0.15);
  c.V.resize(1200, 3);
  c.F.resize(400, 3);
  for (int f = 0; f < 400; ++f) {
    const Eigen::RowVector3d centre(u(rng), u(rng), u(rng));
    for (int k = 0; k < 3; ++k) c.V.row(3 * f + k) = centre + Eigen::RowVector3d(d(rng), d(rng), d(rng));
    c.F.row(f) << 3 * f, 3 * f + 1, 3 * f + 2;
  }
  return c;
}

std::vector<Camera> cameras(int res) {
  std::vector<Camera> cams = RandomViewSampler(5).sample(3);
  Camera close;  // inside the mesh's bounding sphere: vertices behind the camera and off screen
  close.distance = 0.6;
  close.elevation_deg = 20;
  close.azimuth_deg = 40;
  cams.push_back(close);
  for (Camera& c : cams) c.width = c.height = res;
  return cams;
}

void expect_culling_changes_nothing(const Case& c, at::ScalarType dtype) {
  const auto cams = cameras(96);
  const torch::Tensor V = test::eigen_to_tensor(c.V, dtype);
  const torch::Tensor F = test::eigen_to_tensor(c.F.cast<double>()).to(torch::kLong);
  const torch::Tensor nb = edge_neighbors(F);
  const torch::Tensor clip0 = transform_to_clip(V, camera_matrices(cams, dtype)).detach();
  const torch::Tensor rast = rasterize(clip0, F, 96, 96).detach();
  torch::Generator gen = at::detail::createCPUGenerator(11);
  const torch::Tensor color0 = torch::rand({4, 96, 96, 3}, gen, dtype);
  const torch::Tensor weights = torch::rand({4, 96, 96, 3}, gen, dtype);

  auto run = [&](bool every_pair, torch::Tensor& out, torch::Tensor& g_color, torch::Tensor& g_clip) {
    const torch::Tensor color = color0.clone().requires_grad_(true), clip = clip0.clone().requires_grad_(true);
    out = every_pair ? detail::antialias_every_pair(color, rast, clip, F, nb)
                     : antialias(color, rast, clip, F, nb, edge_records(F, nb));
    (out * weights).sum().backward();
    g_color = color.grad();
    g_clip = clip.grad();
  };
  torch::Tensor out, g_color, g_clip, ref, ref_color, ref_clip;
  run(false, out, g_color, g_clip);
  run(true, ref, ref_color, ref_clip);
  // The case must exercise the antialiasing: many blended pixels and silhouette gradients.
  const int64_t blended = (ref != color0).any(3).sum().item<int64_t>();
  EXPECT_GT(blended, 300);
  EXPECT_GT(ref_clip.abs().gt(0).sum().item<int64_t>(), 100);
  // A vertex behind the camera in the close view.
  EXPECT_TRUE(clip0[3].select(1, 3).le(0).any().item<bool>());
  EXPECT_TRUE(torch::equal(out, ref));
  EXPECT_TRUE(torch::equal(g_color, ref_color));
  EXPECT_TRUE(torch::equal(g_clip, ref_clip));
}

TEST(Antialias, CullingChangesNothingOnANoisyOpenSphereWithAFin) {
  expect_culling_changes_nothing(noisy_open_sphere(), torch::kFloat64);
}

TEST(Antialias, CullingChangesNothingOnATriangleSoup) { expect_culling_changes_nothing(triangle_soup(), torch::kFloat64); }

TEST(Antialias, CullingChangesNothingInFloat32) { expect_culling_changes_nothing(noisy_open_sphere(), torch::kFloat32); }

TEST(Antialias, RejectsAnEdgeTableOfAnotherMesh) {
  const Case c = triangle_soup();
  const torch::Tensor V = test::eigen_to_tensor(c.V, torch::kFloat32);
  const torch::Tensor F = test::eigen_to_tensor(c.F.cast<double>()).to(torch::kLong);
  const auto cams = cameras(32);
  const torch::Tensor clip = transform_to_clip(V, camera_matrices(cams, torch::kFloat32));
  const torch::Tensor rast = rasterize(clip, F, 32, 32);
  const torch::Tensor color = torch::zeros({4, 32, 32, 3});
  const torch::Tensor nb = edge_neighbors(F);
  torch::Tensor edges = edge_records(F, nb).clone();
  edges[0][1] = V.size(0);  // one past the last vertex
  EXPECT_THROW(antialias(color, rast, clip, F, nb, edges), InvalidInput);
  EXPECT_THROW(antialias(color, rast, clip, F, nb, torch::zeros({3, 3}, torch::kLong)), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
