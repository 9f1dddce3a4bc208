#include "dragd3d/render/renderer.h"

#include <ATen/ATen.h>

#include <filesystem>

#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/mesh/mesh.h"
#include "dragd3d/render/antialias.h"
#include "dragd3d/render/image_io.h"
#include "dragd3d/render/interpolate.h"
#include "dragd3d/render/normals.h"
#include "dragd3d/render/op_checks.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/shade.h"

namespace dragd3d {

namespace {

at::Tensor to_tensor(const Eigen::MatrixXd& M, at::ScalarType dtype) {
  at::Tensor t = at::empty({M.rows(), M.cols()}, at::kDouble);
  double* p = t.data_ptr<double>();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j) p[i * M.cols() + j] = M(i, j);
  return t.to(dtype);
}

at::Tensor to_tensor(const Eigen::MatrixXi& M) {
  at::Tensor t = at::empty({M.rows(), M.cols()}, at::kLong);
  int64_t* p = t.data_ptr<int64_t>();
  for (Eigen::Index i = 0; i < M.rows(); ++i)
    for (Eigen::Index j = 0; j < M.cols(); ++j) p[i * M.cols() + j] = M(i, j);
  return t;
}

}  // namespace

RenderMesh RenderMesh::with_positions(const at::Tensor& positions) const {
  detail::check_shape("RenderMesh::with_positions", "positions", positions, {V.size(0), 3}, "[n, 3]");
  RenderMesh m = *this;
  m.V = positions;
  auto cast = [&](at::Tensor& t) {
    if (t.defined()) t = t.to(positions.scalar_type());
  };
  cast(m.UV);
  cast(m.texture);
  cast(m.face_albedo);
  cast(m.vertex_colors);
  return m;
}

RenderMesh make_render_mesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, at::ScalarType dtype) {
  DRAGD3D_CHECK(V.cols() == 3 && F.cols() == 3 && V.rows() > 0, "make_render_mesh: V must be #V×3 (non-empty), F #F×3");
  DRAGD3D_CHECK(F.size() == 0 || (F.minCoeff() >= 0 && F.maxCoeff() < V.rows()),
                "make_render_mesh: F indexes a vertex outside 0..{}", V.rows() - 1);
  RenderMesh m;
  m.V = to_tensor(V, dtype);
  m.F = to_tensor(F);
  m.face_albedo = at::full({F.rows(), 3}, 0.5, at::TensorOptions().dtype(dtype));
  m.neighbors = edge_neighbors(m.F);
  m.edges = edge_records(m.F, m.neighbors);
  return m;
}

RenderMesh make_render_mesh(const Mesh& mesh, const Normalisation& normalisation, at::ScalarType dtype) {
  RenderMesh m = make_render_mesh(apply_normalisation(mesh.V, normalisation), mesh.F, dtype);
  const int nf = mesh.num_faces();
  const bool has_materials = mesh.face_material.size() == nf && !mesh.materials.empty();
  if (has_materials) {
    at::Tensor fa = m.face_albedo.to(at::kDouble).clone();
    double* p = fa.data_ptr<double>();
    for (int f = 0; f < nf; ++f) {
      const int mi = mesh.face_material(f);
      if (mi < 0 || mi >= static_cast<int>(mesh.materials.size())) continue;
      for (int c = 0; c < 3; ++c) p[3 * f + c] = mesh.materials[static_cast<size_t>(mi)].Kd(c);
    }
    m.face_albedo = fa.to(dtype);
  } else if (mesh.C.rows() == mesh.num_vertices() && mesh.C.cols() == 3) {
    m.vertex_colors = srgb_to_linear(to_tensor(mesh.C, at::kDouble)).to(dtype);
  }
  if (has_materials && mesh.has_uvs()) {
    int textured = -1;
    for (size_t i = 0; i < mesh.materials.size(); ++i) {
      const auto& path = mesh.materials[i].map_Kd_path;
      if (path.empty() || !std::filesystem::exists(path)) continue;
      if (textured < 0) {
        textured = static_cast<int>(i);
      } else {
        log::warn("render: material '{}' has a texture too; only '{}' is sampled, '{}' uses its Kd",
                  mesh.materials[i].name, mesh.materials[static_cast<size_t>(textured)].name, mesh.materials[i].name);
      }
    }
    if (textured >= 0) {
      const Image img = read_png(mesh.materials[static_cast<size_t>(textured)].map_Kd_path);
      m.texture = srgb_to_linear(image_to_tensor(img).slice(2, 0, 3)).to(dtype).contiguous();
      m.UV = to_tensor(mesh.UV, dtype);
      m.FUV = to_tensor(mesh.FUV);
      at::Tensor ft = at::zeros({nf}, at::kBool);
      bool* p = ft.data_ptr<bool>();
      for (int f = 0; f < nf; ++f) p[f] = mesh.face_material(f) == textured;
      m.face_textured = ft;
    }
  }
  return m;
}

at::Tensor camera_matrices(const std::vector<Camera>& cameras, at::ScalarType dtype) {
  at::Tensor mvp = at::empty({static_cast<int64_t>(cameras.size()), 4, 4}, at::kDouble);
  double* p = mvp.data_ptr<double>();
  for (size_t b = 0; b < cameras.size(); ++b) {
    const Eigen::Matrix4d M = cameras[b].view_projection();
    for (int i = 0; i < 4; ++i)
      for (int j = 0; j < 4; ++j) p[b * 16 + static_cast<size_t>(i * 4 + j)] = M(i, j);
  }
  return mvp.to(dtype);
}

RenderResult render_full(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options) {
  DRAGD3D_CHECK(!cameras.empty(), "render: no cameras");
  const int H = cameras[0].height, W = cameras[0].width;
  for (size_t i = 1; i < cameras.size(); ++i)
    DRAGD3D_CHECK(cameras[i].width == W && cameras[i].height == H,
                  "render: camera {} is {}x{} but camera 0 is {}x{} (a batch shares one size)", i, cameras[i].width,
                  cameras[i].height, W, H);
  detail::check_shape("render", "mesh.V", mesh.V, {-1, 3}, "[n, 3]");
  detail::check_floating("render", "mesh.V", mesh.V);
  detail::check_shape("render", "mesh.F", mesh.F, {-1, 3}, "[m, 3]");
  const auto dtype = mesh.V.scalar_type();
  const int64_t B = static_cast<int64_t>(cameras.size());
  const at::Tensor& V = mesh.V;
  const at::Tensor F = mesh.F.to(at::kLong);

  RenderResult r;
  r.clip = transform_to_clip(V, camera_matrices(cameras, dtype));
  r.rast = rasterize(r.clip, F, H, W);

  SurfaceAttributes surface;
  surface.positions = V;
  if (options.smooth_normals) {
    surface.normals = vertex_normals(V, F);
  } else {
    const at::Tensor v0 = V.index_select(0, F.select(1, 0)), v1 = V.index_select(0, F.select(1, 1)),
                     v2 = V.index_select(0, F.select(1, 2));
    surface.normals = at::cross(v1 - v0, v2 - v0, 1);  // [m, 3], length = 2·area
    surface.normals_per_face = true;
  }

  // The albedo: per face (material Kd or grey) or per vertex (colours) as they are; a texture,
  // or a mix of textured and untextured faces, as an image.
  const bool use_vertex_colors = mesh.vertex_colors.defined();
  const bool all_textured =
      mesh.texture.defined() && (!mesh.face_textured.defined() || mesh.face_textured.to(at::kBool).all().item<bool>());
  if (!mesh.texture.defined()) {
    surface.albedo = use_vertex_colors ? mesh.vertex_colors.to(dtype) : mesh.face_albedo.to(dtype);
    surface.albedo_source = use_vertex_colors ? AlbedoSource::Vertex : AlbedoSource::Face;
  } else {
    DRAGD3D_CHECK(mesh.UV.defined() && mesh.FUV.defined(), "render: mesh has a texture but no UV/FUV");
    const at::Tensor uv = interpolate(mesh.UV.to(dtype), r.rast, mesh.FUV.to(at::kLong));
    at::Tensor albedo = texture_sample(mesh.texture.to(dtype), uv, r.rast, options.wrap);
    if (!all_textured) {
      const at::Tensor face_id = (r.rast.select(3, 3).detach().to(at::kLong) - 1).clamp_min(0).reshape({-1});
      const at::Tensor other =
          use_vertex_colors
              ? interpolate(mesh.vertex_colors.to(dtype), r.rast, F)
              : mesh.face_albedo.to(dtype).index_select(0, face_id).reshape({B, H, W, 3});
      const at::Tensor mask = mesh.face_textured.to(at::kBool).index_select(0, face_id).reshape({B, H, W, 1});
      albedo = at::where(mask, albedo, other);
    }
    surface.albedo = albedo;
    surface.albedo_source = AlbedoSource::Pixel;
  }

  at::Tensor light = at::empty({B, 3}, at::kDouble);
  for (int64_t b = 0; b < B; ++b) {
    const Eigen::Vector3d e = cameras[static_cast<size_t>(b)].eye();
    for (int k = 0; k < 3; ++k) light.data_ptr<double>()[b * 3 + k] = e(k);
  }
  ShadeParams sp;
  sp.ambient = options.ambient;
  sp.light_power = options.light_power;
  sp.two_sided = options.two_sided_lighting;
  for (int c = 0; c < 3; ++c)
    sp.background[static_cast<size_t>(c)] = srgb_to_linear(options.background[static_cast<size_t>(c)]);
  at::Tensor color = shade(surface, F, r.rast, light, sp);
  if (options.antialias) {
    const at::Tensor nb = mesh.neighbors.defined() ? mesh.neighbors : edge_neighbors(F);
    color = antialias(color, r.rast, r.clip, F, nb, mesh.neighbors.defined() ? mesh.edges : at::Tensor());
  }
  r.image = options.srgb ? linear_to_srgb(color) : color;
  return r;
}

at::Tensor render(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options) {
  return render_full(mesh, cameras, options).image;
}

}  // namespace dragd3d
