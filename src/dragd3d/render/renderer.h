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
#include "dragd3d/render/render_backend.h"
#include "dragd3d/render/texture.h"

namespace dragd3d {

struct Mesh;

/// What the renderer needs of a mesh, as tensors (on one device, e.g. the prior's GPU; float32 or
/// float64 = V's dtype; texture_layout may stay on the CPU).
///
/// The albedo of a face (linear RGB) is
///   textured face:   texture_k(uv) · texture_factor[f]    (k = the face's layer)
///   untextured face: face_albedo[f]
/// times the interpolated vertex colour where vertex_colors is defined (glTF's base colour =
/// baseColorFactor · baseColorTexture · COLOR_0; an OBJ's map_Kd replaces its Kd, as the released
/// code's loader does).
struct RenderMesh {
  at::Tensor V;              ///< [n, 3] positions in the camera's (normalised) frame; may require grad
  at::Tensor F;              ///< [m, 3] int64 vertex indices
  at::Tensor UV;             ///< [t, 2] texture coordinates (v up), or undefined
  at::Tensor FUV;            ///< [m, 3] int64 indices into UV, or undefined
  /// Linear RGB albedo textures: [Ht, Wt, 3] one texture, or, with texture_layout, [T, 3] the
  /// texels of a texture array (see TextureArray, pack_textures()); or undefined.
  at::Tensor texture;
  at::Tensor texture_layout; ///< [K, 3] int64 layout of a texture array, or undefined (one texture)
  /// [m] int64: the texture layer face f samples, −1 = untextured (bool: true = layer 0);
  /// undefined: every face samples layer 0 when there is a texture.
  at::Tensor face_textured;
  at::Tensor texture_factor; ///< [m, 3] factor of the texture on textured faces, or undefined (1)
  at::Tensor face_albedo;    ///< [m, 3] linear albedo of untextured faces (material Kd, else 0.5 grey)
  at::Tensor vertex_colors;  ///< [n, 3] linear vertex colours multiplying the albedo, or undefined
  at::Tensor neighbors;      ///< [m, 3] from edge_neighbors(F), for antialiasing
  at::Tensor edges;          ///< [e, 4] from edge_records(F, neighbors), for antialiasing

  /// The same mesh with other positions (e.g. the deformed vertex tensor of an edit, [n, 3]).
  RenderMesh with_positions(const at::Tensor& positions) const;
};

/// Builds a RenderMesh from a Mesh: positions normalised by `normalisation`; every material's
/// diffuse texture (map_Kd / baseColorTexture, sRGB PNG/JPEG decoded to linear, each file read
/// once) in one texture array, sampled by the faces of that material (× Kd where the material says
/// Kd scales its map: glTF's baseColorFactor); faces of materials without a texture use their Kd,
/// faces without a material 0.5 grey, or 1 where the mesh has vertex colours; vertex colours
/// (sRGB in OBJ/PLY/OFF, linear in glTF) multiply the albedo. A texture that is missing, or a mesh
/// without UVs, leaves the material on its Kd with a warning naming the file.
/// \throw IoError when a texture file exists but cannot be read.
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
  /// The implementation of the operators after the rasteriser (render_backend.h): Auto = the CPU
  /// kernels for CPU tensors, the tensor backend on any other device.
  RenderBackend backend = RenderBackend::Auto;
  /// Auto: the CUDA kernel for CUDA tensors where built (DRAGD3D_CUDA), else the host's; Cpu: on
  /// the host, only the [B, H, W, 4] buffer (and its gradient) crossing to the device.
  Rasterizer rasterizer = Rasterizer::Auto;
};

/// Everything one render produces, for overlays and tests.
struct RenderResult {
  at::Tensor image;  ///< [B, H, W, 3] sRGB (or linear) of V's dtype
  at::Tensor rast;   ///< [B, H, W, 4] (u, v, z/w, face + 1)
  at::Tensor clip;   ///< [B, n, 4] clip-space positions
};

/// Renders `mesh` from every camera (all cameras must share width and height).
/// Differentiable w.r.t. mesh.V (through barycentrics, normals, lighting and silhouettes) and
/// mesh.texture (every layer of a texture array). Runs on mesh.V's device (the cameras' matrices
/// and lights go there). \throw InvalidInput on an empty camera list, differing image sizes, bad
/// mesh tensors, or options.rasterizer Cuda where the tensors or the build have no CUDA.
RenderResult render_full(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options = {});

/// render_full(...).image: [B, H, W, 3].
at::Tensor render(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options = {});

/// View-projection matrices of the cameras as a [B, 4, 4] tensor of `dtype`.
at::Tensor camera_matrices(const std::vector<Camera>& cameras, at::ScalarType dtype);

}  // namespace dragd3d
