// The CUDA rasteriser against the CPU one, forward (face ids, barycentrics, depth) and gradient
// w.r.t. clip coordinates. Skipped without a CUDA device or without a DRAGD3D_CUDA build;
// scripts/gpu-check.sh builds and runs it on a GPU machine.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "dragd3d/core/error.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/renderer.h"
#include "render/render_fixtures.h"

namespace dragd3d {
namespace {

TEST(RasterizeCuda, MatchesCpuForwardAndGradient) {
  if (!torch::cuda::is_available()) GTEST_SKIP() << "skipped: no CUDA device";
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(0.8, 60, 80, V, F);
  std::vector<Camera> cams = RandomViewSampler(5).sample(3);
  for (auto& c : cams) c.width = c.height = 256;
  for (auto dtype : {torch::kFloat64, torch::kFloat32}) {
    const torch::Tensor Vt = test::eigen_to_tensor(V, dtype);
    const torch::Tensor Ft = test::eigen_to_tensor(F.cast<double>()).to(torch::kLong);
    const torch::Tensor clip_cpu = transform_to_clip(Vt, camera_matrices(cams, dtype)).detach().requires_grad_(true);
    const torch::Tensor clip_gpu = clip_cpu.detach().to(torch::kCUDA).requires_grad_(true);
    torch::Tensor rast_gpu;
    try {
      rast_gpu = rasterize(clip_gpu, Ft.to(torch::kCUDA), 256, 256);
    } catch (const InvalidInput& e) {
      GTEST_SKIP() << "skipped: " << e.what();
    }
    const torch::Tensor rast_cpu = rasterize(clip_cpu, Ft, 256, 256);
    const torch::Tensor rg = rast_gpu.to(torch::kCPU);
    const torch::Tensor same_face = rg.select(3, 3) == rast_cpu.select(3, 3);
    // Float depth keys on the GPU may order near-equal fragments differently: allow 0.1%.
    EXPECT_GT(same_face.to(torch::kFloat64).mean().item<double>(), 0.999) << "dtype " << dtype;
    const torch::Tensor m = same_face.unsqueeze(3).expand_as(rg);
    const double tol = dtype == torch::kFloat64 ? 1e-9 : 1e-4;
    EXPECT_LT((rg - rast_cpu.detach()).masked_select(m).abs().max().item<double>(), tol);
    const torch::Tensor w = torch::rand(rast_cpu.sizes(), torch::TensorOptions().dtype(dtype)) *
                            same_face.unsqueeze(3).to(dtype);
    (rast_cpu * w).sum().backward();
    (rast_gpu * w.to(torch::kCUDA)).sum().backward();
    const torch::Tensor gc = clip_cpu.grad(), gg = clip_gpu.grad().to(torch::kCPU);
    EXPECT_LT((gc - gg).abs().max().item<double>(), (dtype == torch::kFloat64 ? 1e-8 : 1e-3) * gc.abs().max().item<double>())
        << "dtype " << dtype;
  }
}

}  // namespace
}  // namespace dragd3d
