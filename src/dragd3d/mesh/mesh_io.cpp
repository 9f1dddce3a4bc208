#include "dragd3d/mesh/mesh_io.h"

#include <algorithm>
#include <cctype>

#include "dragd3d/core/check.h"
#include "dragd3d/mesh/gltf_io.h"
#include "dragd3d/mesh/obj_io.h"
#include "dragd3d/mesh/off_io.h"
#include "dragd3d/mesh/ply_io.h"

namespace dragd3d {

namespace fs = std::filesystem;

MeshFormat mesh_format_from_path(const fs::path& path) {
  std::string ext = path.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (ext == ".obj") return MeshFormat::Obj;
  if (ext == ".ply") return MeshFormat::Ply;
  if (ext == ".off") return MeshFormat::Off;
  if (ext == ".gltf") return MeshFormat::Gltf;
  if (ext == ".glb") return MeshFormat::Glb;
  return MeshFormat::Unknown;
}

const char* mesh_format_name(MeshFormat format) {
  switch (format) {
    case MeshFormat::Obj: return "obj";
    case MeshFormat::Ply: return "ply";
    case MeshFormat::Off: return "off";
    case MeshFormat::Gltf: return "gltf";
    case MeshFormat::Glb: return "glb";
    case MeshFormat::Unknown: break;
  }
  return "unknown";
}

Mesh read_mesh(const fs::path& path) { return read_mesh(path, ReferenceCheck{}); }

Mesh read_mesh(const fs::path& path, const ReferenceCheck& check) {
  switch (mesh_format_from_path(path)) {
    case MeshFormat::Obj: return read_obj(path, check);
    case MeshFormat::Ply: return read_ply(path);
    case MeshFormat::Off: return read_off(path);
    case MeshFormat::Gltf:
    case MeshFormat::Glb: return read_gltf(path, check);
    case MeshFormat::Unknown: break;
  }
  throw IoError(fmt::format("{}: unknown mesh format '{}' (expected .obj, .ply, .off, .gltf or .glb)",
                            path.string(), path.extension().string()));
}

void write_mesh(const Mesh& mesh, const fs::path& path) {
  switch (mesh_format_from_path(path)) {
    case MeshFormat::Obj: return write_obj(mesh, path);
    case MeshFormat::Ply: return write_ply(mesh, path);
    case MeshFormat::Off: return write_off(mesh, path);
    case MeshFormat::Gltf:
    case MeshFormat::Glb: return write_gltf(mesh, path);
    case MeshFormat::Unknown: break;
  }
  throw IoError(fmt::format("{}: unknown mesh format '{}' (expected .obj, .ply, .off, .gltf or .glb)",
                            path.string(), path.extension().string()));
}

namespace {
bool same_file(const fs::path& a, const fs::path& b) {
  std::error_code ec;
  if (fs::exists(a, ec) && fs::exists(b, ec)) return fs::equivalent(a, b, ec);
  return fs::weakly_canonical(a, ec) == fs::weakly_canonical(b, ec);
}
}  // namespace

void check_not_source(const Mesh& mesh, const fs::path& path) {
  if (mesh.source_path.empty()) return;
  DRAGD3D_CHECK_AS(IoError, !same_file(path, mesh.source_path),
                   "{}: refusing to overwrite the input mesh; choose another output path",
                   path.string());
  if (!mesh.mtllib.empty()) {
    const fs::path mtl = (mesh.source_path.parent_path() / mesh.mtllib).lexically_normal();
    DRAGD3D_CHECK_AS(IoError, !same_file(path, mtl),
                     "{}: refusing to overwrite the input's material library; choose another "
                     "output path",
                     path.string());
  }
}

void check_mesh_writable(const Mesh& mesh, const fs::path& path) {
  if (mesh.source_path.empty()) return;
  const fs::path dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  std::vector<fs::path> outputs{path};
  if (mesh_format_from_path(path) == MeshFormat::Obj && !mesh.materials.empty())
    outputs.push_back(dir / (path.stem().string() + ".mtl"));
  for (const fs::path& out : outputs) {
    const bool mesh_file = same_file(out, mesh.source_path);
    const bool mtl_file =
        !mesh.mtllib.empty() && same_file(out, (mesh.source_path.parent_path() / mesh.mtllib).lexically_normal());
    DRAGD3D_CHECK_AS(IoError, !mesh_file && !mtl_file,
                     "output = {}: writing {} there would overwrite the input {}; choose another output folder",
                     dir.string(), out.filename().string(), mesh_file ? "mesh" : "material library");
  }
}

void check_mesh_arrays(const Mesh& m, const char* context) {
  const Eigen::Index nf = m.F.rows(), nv = m.V.rows();
  DRAGD3D_CHECK(m.V.cols() == 3 || nv == 0, "{}: V must be #V×3, got {}×{}", context, nv, m.V.cols());
  DRAGD3D_CHECK(m.F.cols() == 3 || nf == 0, "{}: F must be #F×3, got {}×{}", context, nf, m.F.cols());
  for (Eigen::Index f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      DRAGD3D_CHECK(m.F(f, k) >= 0 && m.F(f, k) < nv,
                    "{}: F({}, {}) = {} is out of range (mesh has {} vertices)", context, f, k,
                    m.F(f, k), nv);
  auto check_corners = [&](const Eigen::MatrixXi& A, Eigen::Index n, const char* name) {
    if (A.size() == 0) return;
    DRAGD3D_CHECK(A.rows() == nf && A.cols() == 3, "{}: {} must be #F×3 ({}×3), got {}×{}",
                  context, name, nf, A.rows(), A.cols());
    for (Eigen::Index f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k)
        DRAGD3D_CHECK(A(f, k) >= -1 && A(f, k) < n, "{}: {}({}, {}) = {} is out of range (0..{})",
                      context, name, f, k, A(f, k), n - 1);
  };
  check_corners(m.FUV, m.UV.rows(), "FUV");
  check_corners(m.FN, m.N.rows(), "FN");
  DRAGD3D_CHECK(m.UV.size() == 0 || m.UV.cols() == 2, "{}: UV must be #UV×2", context);
  DRAGD3D_CHECK(m.N.size() == 0 || m.N.cols() == 3, "{}: N must be #N×3", context);
  DRAGD3D_CHECK(m.C.size() == 0 || (m.C.rows() == nv && m.C.cols() == 3),
                "{}: C must be #V×3 ({}×3), got {}×{}", context, nv, m.C.rows(), m.C.cols());
  auto check_per_face = [&](const Eigen::VectorXi& a, size_t n, const char* name) {
    if (a.size() == 0) return;
    DRAGD3D_CHECK(a.size() == nf, "{}: {} must have #F = {} entries, got {}", context, name, nf,
                  a.size());
    for (Eigen::Index f = 0; f < nf; ++f)
      DRAGD3D_CHECK(a[f] >= -1 && a[f] < static_cast<long>(n),
                    "{}: {}[{}] = {} is out of range (0..{})", context, name, f, a[f],
                    static_cast<long>(n) - 1);
  };
  check_per_face(m.face_material, m.materials.size(), "face_material");
  check_per_face(m.face_group, m.groups.size(), "face_group");
  if (m.face_polygon.size() > 0)
    check_per_face(m.face_polygon, m.polygon_sizes.size(), "face_polygon");
}

}  // namespace dragd3d
