// The high-level differentiable renderer (DESIGN §1.4, §1.6, §2): a mesh (positions as a tensor,
// so the deformed vertices of an edit render with gradient) seen by a batch of cameras gives
// sRGB images [B, H, W, 3]. Pipeline: clip transform → rasterize → interpolate (positions,
// normals, colours, UVs) → texture → shade → antialias → sRGB. Reference renders: call it under
// a no-grad guard (or with tensors that do not require grad).
#pragma once

#include <ATen/core/Tensor.h>

#include <Eigen/Core>
#include <array>
#include <vector>

#include "dragd3d/render/camera.h"
#include "dragd3d/render/texture.h"

namespace dragd3d {

struct Mesh;

/// What the renderer needs of a mesh, as tensors (CPU; float32 or float64 = V's dtype).
struct RenderMesh {
  at::Tensor V;              ///< [n, 3] positions in the camera's (normalised) frame; may require grad
  at::Tensor F;              ///< [m, 3] int64 vertex indices
  at::Tensor UV;             ///< [t, 2] texture coordinates (v up), or undefined
  at::Tensor FUV;            ///< [m, 3] int64 indices into UV, or undefined
  at::Tensor texture;        ///< [Ht, Wt, 3] linear RGB albedo texture, or undefined
  at::Tensor face_textured;  ///< [m] bool: the face samples `texture` (undefined: all faces do when textured)
  at::Tensor face_albedo;    ///< [m, 3] linear albedo of untextured faces (material Kd, else 0.5 grey)
  at::Tensor vertex_colors;  ///< [n, 3] linear vertex colours, used for untextured faces when defined
  at::Tensor neighbors;      ///< [m, 3] from edge_neighbors(F), for antialiasing
  at::Tensor edges;          ///< [e, 4] from edge_records(F, neighbors), for antialiasing

  /// The same mesh with other positions (e.g. the deformed vertex tensor of an edit, [n, 3]).
  RenderMesh with_positions(const at::Tensor& positions) const;
};

/// Builds a RenderMesh from a Mesh: positions normalised by `normalisation`, the first material
/// with a readable diffuse texture (map_Kd, sRGB PNG/JPEG decoded to linear) textures the faces
/// that use it; other faces use their material's Kd (linear), vertex colours when the mesh has
/// them and no material, else 0.5 grey. Textures of further materials are not sampled (their Kd
/// is used; a warning is logged). \throw IoError when a texture file exists but cannot be read.
RenderMesh make_render_mesh(const Mesh& mesh, const Normalisation& normalisation, at::ScalarType dtype = at::kFloat);

/// An untextured grey mesh from V (already in the camera frame) and F.
RenderMesh make_render_mesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, at::ScalarType dtype = at::kFloat);

struct RenderOptions {
  double ambient = 0.0;       ///< see shade.h: the released code has none
  double light_power = 5.0;   ///< DESIGN §1.6
  bool two_sided_lighting = false;
  std::array<double, 3> background{0, 0, 0};  ///< sRGB in [0, 1]: black for training, white for previews
  bool antialias = true;
  bool srgb = true;           ///< encode the output to sRGB (else linear, unclamped)
  bool smooth_normals = true; ///< area-weighted vertex normals (else per-face normals)
  TextureWrap wrap = TextureWrap::Repeat;
};

/// Everything one render produces, for overlays and tests.
struct RenderResult {
  at::Tensor image;  ///< [B, H, W, 3] sRGB (or linear) of V's dtype
  at::Tensor rast;   ///< [B, H, W, 4] (u, v, z/w, face + 1)
  at::Tensor clip;   ///< [B, n, 4] clip-space positions
};

/// Renders `mesh` from every camera (all cameras must share width and height).
/// Differentiable w.r.t. mesh.V (through barycentrics, normals, lighting and silhouettes) and
/// mesh.texture. \throw InvalidInput on an empty camera list, differing image sizes or bad mesh
/// tensors.
RenderResult render_full(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options = {});

/// render_full(...).image: [B, H, W, 3].
at::Tensor render(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options = {});

/// View-projection matrices of the cameras as a [B, 4, 4] tensor of `dtype`.
at::Tensor camera_matrices(const std::vector<Camera>& cameras, at::ScalarType dtype);

}  // namespace dragd3d
