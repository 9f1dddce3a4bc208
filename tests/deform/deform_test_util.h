// Shared helpers for the deform tests: a small planar edit and parameter perturbation.
#pragma once

#include <torch/torch.h>

#include <Eigen/Core>
#include <filesystem>

#include "dragd3d/deform/edit.h"
#include "dragd3d/deform/parameters.h"
#include "support/mesh_gen.h"

namespace dragd3d::test {

/// An n×n grid of the unit square, ROI = faces whose centroid lies within `radius` of the centre,
/// one handle on the centre face pulled up by 0.2.
inline EditSettings grid_edit_settings(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double radius = 0.3) {
  EditSettings s;
  s.normalisation = bounding_box_normalisation(V);
  int centre = -1;
  double best = 1e9;
  for (int f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))).transpose() / 3.0;
    const double d = (c - Eigen::Vector3d(0.5, 0.5, 0)).norm();
    if (d < radius) s.region_faces.push_back(f);
    if (d < best) best = d, centre = f;
  }
  SurfaceHandle h;
  h.face = centre;
  h.barycentric = Eigen::Vector3d(0.2, 0.3, 0.5);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int c = 0; c < 3; ++c) p += h.barycentric[c] * V.row(F(centre, c)).transpose();
  h.target = p + Eigen::Vector3d(0.05, 0, 0.2);
  s.handles.push_back(h);
  return s;
}

/// Copies of `p` moved away from the identity by seeded noise of size `scale` (so that no norm
/// in the regulariser sits at its kink and the FD checks see generic points).
inline DeformParameters perturbed(const DeformParameters& p, double scale, uint64_t seed) {
  torch::manual_seed(seed);
  DeformParameters q = p;
  auto jitter = [&](const at::Tensor& t) {
    return t.defined() ? (t.detach() + scale * torch::randn_like(t)).contiguous() : t;
  };
  q.rotation = jitter(p.rotation);
  q.stretch = jitter(p.stretch);
  q.free = jitter(p.free);
  q.translation = jitter(p.translation);
  q.displacement = jitter(p.displacement);
  return q;
}

/// Flattens the defined parameter tensors of `p` into one vector.
inline at::Tensor flatten(const DeformParameters& p) {
  std::vector<at::Tensor> parts;
  for (const auto& t : {p.rotation, p.stretch, p.free, p.translation, p.displacement})
    if (t.defined()) parts.push_back(t.detach().reshape({-1}));
  return torch::cat(parts);
}

/// The inverse of flatten: views of `x` shaped like `like`.
inline DeformParameters unflatten(const at::Tensor& x, const DeformParameters& like) {
  DeformParameters q;
  q.kind = like.kind;
  int64_t offset = 0;
  auto take = [&](const at::Tensor& t) -> at::Tensor {
    if (!t.defined()) return t;
    at::Tensor v = x.narrow(0, offset, t.numel()).view(t.sizes());
    offset += t.numel();
    return v;
  };
  q.rotation = take(like.rotation);
  q.stretch = take(like.stretch);
  q.free = take(like.free);
  q.translation = take(like.translation);
  q.displacement = take(like.displacement);
  return q;
}

}  // namespace dragd3d::test
