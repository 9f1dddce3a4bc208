#include "dragd3d/render/renderer.h"

#include <ATen/ATen.h>

#include <algorithm>
#include <filesystem>

#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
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
  cast(m.texture_factor);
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

namespace {

// A texture file as linear RGB [Ht, Wt, 3] of `dtype` (grey repeated, alpha dropped; decoded in
// float32 as image_to_tensor gives it).
at::Tensor read_texture(const std::filesystem::path& path, at::ScalarType dtype) {
  const at::Tensor t = image_to_tensor(read_png(path));
  const at::Tensor rgb = t.size(2) >= 3 ? t.slice(2, 0, 3) : t.slice(2, 0, 1).expand({-1, -1, 3});
  return srgb_to_linear(rgb).to(dtype).contiguous();
}

}  // namespace

RenderMesh make_render_mesh(const Mesh& mesh, const Normalisation& normalisation, at::ScalarType dtype) {
  RenderMesh m = make_render_mesh(apply_normalisation(mesh.V, normalisation), mesh.F, dtype);
  const int nf = mesh.num_faces();
  const bool gltf = mesh.source_format == MeshFormat::Gltf || mesh.source_format == MeshFormat::Glb;
  const bool has_colors = mesh.C.rows() == mesh.num_vertices() && mesh.C.cols() == 3 && mesh.C.rows() > 0;
  const bool has_materials = mesh.face_material.size() == nf && !mesh.materials.empty();
  const auto material_of = [&](int f) {
    const int mi = has_materials ? mesh.face_material(f) : -1;
    return mi >= 0 && mi < static_cast<int>(mesh.materials.size()) ? mi : -1;
  };

  // Each used material's texture layer (−1: none), each file read once.
  std::vector<int> layer_of(mesh.materials.size(), -1);
  std::vector<at::Tensor> textures;
  if (has_materials) {
    std::vector<bool> used(mesh.materials.size(), false);
    for (int f = 0; f < nf; ++f)
      if (material_of(f) >= 0) used[static_cast<size_t>(material_of(f))] = true;
    std::vector<std::filesystem::path> loaded;
    for (size_t i = 0; i < mesh.materials.size(); ++i) {
      const Material& mat = mesh.materials[i];
      if (!used[i] || mat.map_Kd.empty()) continue;
      if (!mesh.has_uvs()) {
        log::warn("render: material '{}' has the texture {} but the mesh has no texture coordinates; its faces use Kd",
                  mat.name, mat.map_Kd_path.string());
        continue;
      }
      std::error_code ec;
      if (!std::filesystem::is_regular_file(mat.map_Kd_path, ec)) {
        log::warn("render: texture {} of material '{}' not found; its faces use Kd", mat.map_Kd_path.string(), mat.name);
        continue;
      }
      const auto it = std::find(loaded.begin(), loaded.end(), mat.map_Kd_path);
      if (it != loaded.end()) {
        layer_of[i] = static_cast<int>(it - loaded.begin());
      } else {
        textures.push_back(read_texture(mat.map_Kd_path, dtype));
        loaded.push_back(mat.map_Kd_path);
        layer_of[i] = static_cast<int>(textures.size()) - 1;
      }
    }
  }

  // Per face: untextured albedo, texture layer, texture factor.
  at::Tensor albedo = at::full({nf, 3}, has_colors ? 1.0 : 0.5, at::kDouble);
  at::Tensor factor = at::ones({nf, 3}, at::kDouble);
  at::Tensor layer = at::full({nf}, -1, at::kLong);
  double *pa = albedo.data_ptr<double>(), *pf = factor.data_ptr<double>();
  int64_t* pl = layer.data_ptr<int64_t>();
  bool any_factor = false;
  for (int f = 0; f < nf; ++f) {
    const int mi = material_of(f);
    if (mi < 0) continue;
    const Material& mat = mesh.materials[static_cast<size_t>(mi)];
    pl[f] = layer_of[static_cast<size_t>(mi)];
    for (int c = 0; c < 3; ++c) pa[3 * f + c] = mat.Kd(c);
    if (pl[f] >= 0 && mat.kd_scales_map) {
      for (int c = 0; c < 3; ++c) pf[3 * f + c] = mat.Kd(c);
      any_factor = any_factor || !mat.Kd.isOnes();
    }
  }
  m.face_albedo = albedo.to(dtype);
  if (has_colors) {
    const at::Tensor c = to_tensor(mesh.C, at::kDouble);
    m.vertex_colors = (gltf ? c.clamp(0, 1) : srgb_to_linear(c)).to(dtype);
  }
  if (!textures.empty()) {
    // Faces without texture coordinates (an OBJ may give vt on some faces only) use Kd.
    Eigen::MatrixXi FUV = mesh.FUV;
    for (int f = 0; f < nf; ++f)
      if (FUV.row(f).minCoeff() < 0 || FUV.row(f).maxCoeff() >= mesh.UV.rows()) {
        FUV.row(f).setZero();
        pl[f] = -1;
      }
    if (textures.size() == 1) {
      m.texture = textures[0];
    } else {
      TextureArray a = pack_textures(textures);
      textures.clear();
      m.texture = a.texels;
      m.texture_layout = a.layout;
    }
    m.UV = to_tensor(mesh.UV, dtype);
    m.FUV = to_tensor(FUV);
    m.face_textured = layer;
    if (any_factor) m.texture_factor = factor.to(dtype);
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

  const auto dev = V.device();
  const RenderBackend be = options.backend;

  RenderResult r;
  r.clip = transform_to_clip(V, camera_matrices(cameras, dtype).to(dev));
  const bool on_host = dev.is_cpu() || options.rasterizer == Rasterizer::Cpu ||
                       (options.rasterizer == Rasterizer::Auto && !(dev.is_cuda() && rasterize_has_cuda()));
  if (options.rasterizer == Rasterizer::Cuda)
    DRAGD3D_CHECK(dev.is_cuda() && rasterize_has_cuda(),
                  "render: rasterizer cuda needs CUDA tensors and a build with DRAGD3D_CUDA (got {}{}); use rasterizer "
                  "cpu or auto",
                  dev.str(), rasterize_has_cuda() ? "" : ", built without it");
  // The host rasteriser next to a device: clip comes to the host, the buffer goes back; both
  // copies are differentiable, so the barycentrics' gradient returns the same way.
  r.rast = on_host && !dev.is_cpu() ? rasterize(r.clip.to(at::kCPU), F.to(at::kCPU), H, W).to(dev)
                                    : rasterize(r.clip, F.to(dev), H, W);
  throw_if_interrupted();

  SurfaceAttributes surface;
  surface.positions = V;
  if (options.smooth_normals) {
    surface.normals = vertex_normals(V, F, be);
  } else {
    const at::Tensor v0 = V.index_select(0, F.select(1, 0)), v1 = V.index_select(0, F.select(1, 1)),
                     v2 = V.index_select(0, F.select(1, 2));
    surface.normals = at::cross(v1 - v0, v2 - v0, 1);  // [m, 3], length = 2·area
    surface.normals_per_face = true;
  }

  // The albedo: per face (material Kd or grey) or per vertex (colours) as they are; textures,
  // a mix of textured and untextured faces, or face albedo times vertex colours as an image.
  const bool use_vertex_colors = mesh.vertex_colors.defined();
  if (!mesh.texture.defined()) {
    const at::Tensor fa = mesh.face_albedo.to(dtype);
    if (!use_vertex_colors) {
      surface.albedo = fa;
      surface.albedo_source = AlbedoSource::Face;
    } else if (fa.eq(1).all().item<bool>()) {
      surface.albedo = mesh.vertex_colors.to(dtype);
      surface.albedo_source = AlbedoSource::Vertex;
    } else {
      const at::Tensor face_id = (r.rast.select(3, 3).detach().to(at::kLong) - 1).clamp_min(0).reshape({-1});
      surface.albedo = fa.index_select(0, face_id).reshape({B, H, W, 3}) *
                       interpolate(mesh.vertex_colors.to(dtype), r.rast, F, be);
      surface.albedo_source = AlbedoSource::Pixel;
    }
  } else {
    DRAGD3D_CHECK(mesh.UV.defined() && mesh.FUV.defined(), "render: mesh has a texture but no UV/FUV");
    const int64_t m = F.size(0);
    TextureArray textures;
    if (mesh.texture_layout.defined()) {
      textures.texels = mesh.texture.to(dtype);
      textures.layout = mesh.texture_layout.to(at::kCPU).to(at::kLong);
    } else {
      detail::check_shape("render", "mesh.texture", mesh.texture, {-1, -1, 3}, "[Ht, Wt, 3] (or [T, 3] with texture_layout)");
      textures = pack_textures({mesh.texture.to(dtype)});
    }
    // The texture layer of each face: −1 untextured.
    at::Tensor face_layer;
    if (!mesh.face_textured.defined()) {
      face_layer = at::zeros({m}, at::kLong);
    } else {
      detail::check_shape("render", "mesh.face_textured", mesh.face_textured, {m}, "[m]");
      face_layer = mesh.face_textured.scalar_type() == at::kBool ? mesh.face_textured.to(at::kLong) - 1  // true: 0
                                                                  : mesh.face_textured.to(at::kLong);
    }
    face_layer = face_layer.to(dev);
    const at::Tensor covered = r.rast.select(3, 3).detach() != 0;
    const at::Tensor face_id = (r.rast.select(3, 3).detach().to(at::kLong) - 1).clamp_min(0);
    const at::Tensor pixel_layer = at::where(covered, face_layer.index_select(0, face_id.reshape({-1})).reshape(face_id.sizes()),
                                             at::full({}, -1, face_id.options()));
    const at::Tensor uv = interpolate(mesh.UV.to(dtype), r.rast, mesh.FUV.to(at::kLong), be);
    at::Tensor albedo = texture_sample(textures, pixel_layer, uv, options.wrap, be);
    const at::Tensor flat_id = face_id.reshape({-1});
    if (mesh.texture_factor.defined()) {
      detail::check_shape("render", "mesh.texture_factor", mesh.texture_factor, {m, 3}, "[m, 3]");
      albedo = albedo * mesh.texture_factor.to(dtype).index_select(0, flat_id).reshape({B, H, W, 3});
    }
    if (face_layer.lt(0).any().item<bool>()) {
      const at::Tensor other = mesh.face_albedo.to(dtype).index_select(0, flat_id).reshape({B, H, W, 3});
      albedo = at::where((pixel_layer >= 0).unsqueeze(3), albedo, other);
    }
    if (use_vertex_colors) albedo = albedo * interpolate(mesh.vertex_colors.to(dtype), r.rast, F, be);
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
  throw_if_interrupted();  // Ctrl-C between render passes (core/interrupt.h)
  at::Tensor color = shade(surface, F, r.rast, light, sp, be);
  if (options.antialias) {
    throw_if_interrupted();
    const at::Tensor nb = mesh.neighbors.defined() ? mesh.neighbors : edge_neighbors(F);
    color = antialias(color, r.rast, r.clip, F, nb, mesh.neighbors.defined() ? mesh.edges : at::Tensor(), be);
  }
  r.image = options.srgb ? linear_to_srgb(color, be) : color;
  return r;
}

at::Tensor render(const RenderMesh& mesh, const std::vector<Camera>& cameras, const RenderOptions& options) {
  return render_full(mesh, cameras, options).image;
}

}  // namespace dragd3d
