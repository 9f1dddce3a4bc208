// Meshes and cameras for the render tests: quads, a cube, a UV sphere, simple cameras.
#pragma once

#include <ATen/ATen.h>

#include <Eigen/Core>
#include <cmath>
#include <vector>

#include "dragd3d/render/camera.h"
#include "dragd3d/render/renderer.h"

namespace dragd3d::test {

/// Axis-aligned quad in the plane z = z0 spanning [x0, x1] × [y0, y1], two triangles, CCW seen
/// from +z; UVs (0,0) at (x0, y0) and (1,1) at (x1, y1).
inline void quad(double x0, double x1, double y0, double y1, double z0, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize(4, 3);
  V << x0, y0, z0, x1, y0, z0, x1, y1, z0, x0, y1, z0;
  F.resize(2, 3);
  F << 0, 1, 2, 0, 2, 3;
}

/// Unit cube [−s, s]³, 12 outward triangles.
inline void cube(double s, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize(8, 3);
  for (int i = 0; i < 8; ++i) V.row(i) << ((i & 1) ? s : -s), ((i & 2) ? s : -s), ((i & 4) ? s : -s);
  F.resize(12, 3);
  F << 0, 2, 1, 1, 2, 3,   // z = −s
      4, 5, 6, 5, 7, 6,    // z = +s
      0, 1, 4, 1, 5, 4,    // y = −s
      2, 6, 3, 3, 6, 7,    // y = +s
      0, 4, 2, 2, 4, 6,    // x = −s
      1, 3, 5, 3, 7, 5;    // x = +s
}

/// Closed UV sphere of radius r with `stacks` rings and `slices` segments
/// (2·slices·(stacks − 1) faces), shared vertices, poles as single vertices.
inline void uv_sphere(double r, int stacks, int slices, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  const int nv = 2 + (stacks - 1) * slices;
  V.resize(nv, 3);
  V.row(0) << 0, r, 0;
  V.row(nv - 1) << 0, -r, 0;
  for (int i = 1; i < stacks; ++i)
    for (int j = 0; j < slices; ++j) {
      const double th = M_PI * i / stacks, ph = 2 * M_PI * j / slices;
      V.row(1 + (i - 1) * slices + j) << r * std::sin(th) * std::cos(ph), r * std::cos(th), r * std::sin(th) * std::sin(ph);
    }
  std::vector<Eigen::Vector3i> f;
  auto id = [&](int i, int j) { return 1 + (i - 1) * slices + (j % slices); };
  for (int j = 0; j < slices; ++j) f.emplace_back(0, id(1, j + 1), id(1, j));
  for (int i = 1; i < stacks - 1; ++i)
    for (int j = 0; j < slices; ++j) {
      f.emplace_back(id(i, j), id(i, j + 1), id(i + 1, j));
      f.emplace_back(id(i, j + 1), id(i + 1, j + 1), id(i + 1, j));
    }
  for (int j = 0; j < slices; ++j) f.emplace_back(nv - 1, id(stacks - 1, j), id(stacks - 1, j + 1));
  F.resize(static_cast<Eigen::Index>(f.size()), 3);
  for (size_t i = 0; i < f.size(); ++i) F.row(static_cast<Eigen::Index>(i)) = f[i].transpose();
}

inline at::Tensor eigen_to_tensor(const Eigen::MatrixXd& M, at::ScalarType dtype = at::kDouble) {
  at::Tensor t = at::empty({M.rows(), M.cols()}, at::kDouble);
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j) t.data_ptr<double>()[i * M.cols() + j] = M(i, j);
  return t.to(dtype);
}

/// A camera on the +z axis looking at the origin (azimuth 0, elevation 0).
inline Camera front_camera(int res, double distance = 3) {
  Camera c;
  c.elevation_deg = 0;
  c.azimuth_deg = 0;
  c.distance = distance;
  c.width = c.height = res;
  return c;
}

/// The world ray through the centre of pixel (x, y).
inline void pixel_ray(const Camera& cam, int x, int y, Eigen::Vector3d& origin, Eigen::Vector3d& dir) {
  origin = cam.eye();
  const Eigen::Vector3d far = unproject_ndc(cam, (x + 0.5) / cam.width * 2 - 1, (y + 0.5) / cam.height * 2 - 1, 1.0);
  dir = (far - origin).normalized();
}

}  // namespace dragd3d::test
