#include "dragd3d/mesh/gltf_io.h"

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/text_util.h"

#ifdef DRAGD3D_HAVE_TINYGLTF
#include <tiny_gltf.h>

#include <cstring>
#include <map>
#endif

namespace dragd3d {

namespace fs = std::filesystem;

#ifndef DRAGD3D_HAVE_TINYGLTF

bool gltf_supported() { return false; }
Mesh read_gltf(const fs::path& path, const ReferenceCheck&) {
  throw IoError(fmt::format("{}: this dragd3d was built without tinygltf (install libtinygltf-dev)", path.string()));
}
void write_gltf(const Mesh&, const fs::path& path) {
  throw IoError(fmt::format("{}: this dragd3d was built without tinygltf (install libtinygltf-dev)", path.string()));
}

#else

bool gltf_supported() { return true; }

namespace {

// tinygltf's file access with `check` asked first about every file but the glTF itself, before
// it looks for it (tinygltf also looks in the current folder).
struct CheckedFs {
  const ReferenceCheck* check;
  std::string main;
  fs::path folder;

  void ask(const std::string& file) const {
    if (*check && file != main) {
      const fs::path p(file);
      const fs::path rel = p.lexically_relative(folder);
      (*check)(fs::absolute(p).lexically_normal(), rel.empty() || *rel.begin() == ".." ? file : rel.generic_string());
    }
  }
  static bool exists(const std::string& file, void* self) {
    static_cast<CheckedFs*>(self)->ask(file);
    return tinygltf::FileExists(file, nullptr);
  }
  static bool read(std::vector<unsigned char>* out, std::string* err, const std::string& file, void* self) {
    static_cast<CheckedFs*>(self)->ask(file);
    return tinygltf::ReadWholeFile(out, err, file, nullptr);
  }
};

bool keep_image_uri(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                    const unsigned char*, int, void*) {
  return true;  // textures are referenced, never decoded here
}

bool keep_image_uri_on_write(const std::string*, const std::string*, const tinygltf::Image* image, bool,
                             std::string* out_uri, void*) {
  *out_uri = image->uri;  // the texture file was placed next to the output already
  return true;
}

/// Reads accessor `index` as doubles, `comps` per element, with every offset bounds-checked.
std::vector<double> read_accessor(const fs::path& path, const tinygltf::Model& model, int index,
                                  int comps, const char* what) {
  const std::string p = path.string();
  DRAGD3D_CHECK_AS(IoError, index >= 0 && index < static_cast<int>(model.accessors.size()),
                   "{}: {} accessor {} does not exist", p, what, index);
  const auto& acc = model.accessors[static_cast<size_t>(index)];
  DRAGD3D_CHECK_AS(IoError, tinygltf::GetNumComponentsInType(static_cast<uint32_t>(acc.type)) == comps,
                   "{}: {} accessor {} has {} components, expected {}", p, what, index,
                   tinygltf::GetNumComponentsInType(static_cast<uint32_t>(acc.type)), comps);
  DRAGD3D_CHECK_AS(IoError, acc.bufferView >= 0 && acc.bufferView < static_cast<int>(model.bufferViews.size()),
                   "{}: {} accessor {} has no buffer view (sparse accessors are not supported)", p, what, index);
  const auto& view = model.bufferViews[static_cast<size_t>(acc.bufferView)];
  DRAGD3D_CHECK_AS(IoError, view.buffer >= 0 && view.buffer < static_cast<int>(model.buffers.size()),
                   "{}: buffer view {} refers to a missing buffer", p, acc.bufferView);
  const auto& buf = model.buffers[static_cast<size_t>(view.buffer)].data;
  const int csize = tinygltf::GetComponentSizeInBytes(static_cast<uint32_t>(acc.componentType));
  DRAGD3D_CHECK_AS(IoError, csize > 0, "{}: {} accessor {}: unknown component type", p, what, index);
  const size_t elem = static_cast<size_t>(csize) * static_cast<size_t>(comps);
  const size_t stride = view.byteStride ? view.byteStride : elem;
  const size_t start = view.byteOffset + acc.byteOffset;
  DRAGD3D_CHECK_AS(IoError,
                   acc.count == 0 || (start <= buf.size() && view.byteOffset + view.byteLength <= buf.size() &&
                                      acc.count - 1 <= (buf.size() - start) / stride &&
                                      start + (acc.count - 1) * stride + elem <= buf.size()),
                   "{}: {} accessor {} reads past the end of its buffer", p, what, index);
  std::vector<double> out(acc.count * static_cast<size_t>(comps));
  for (size_t i = 0; i < acc.count; ++i)
    for (int c = 0; c < comps; ++c) {
      const unsigned char* q = buf.data() + start + i * stride + static_cast<size_t>(c * csize);
      double v = 0.0;
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: { float f; std::memcpy(&f, q, 4); v = f; break; }
        case TINYGLTF_COMPONENT_TYPE_DOUBLE: { double d; std::memcpy(&d, q, 8); v = d; break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE: v = q[0]; if (acc.normalized) v /= 255.0; break;
        case TINYGLTF_COMPONENT_TYPE_BYTE: { int8_t b; std::memcpy(&b, q, 1); v = acc.normalized ? std::max(b / 127.0, -1.0) : b; break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: { uint16_t s; std::memcpy(&s, q, 2); v = acc.normalized ? s / 65535.0 : s; break; }
        case TINYGLTF_COMPONENT_TYPE_SHORT: { int16_t s; std::memcpy(&s, q, 2); v = acc.normalized ? std::max(s / 32767.0, -1.0) : s; break; }
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: { uint32_t u; std::memcpy(&u, q, 4); v = u; break; }
        case TINYGLTF_COMPONENT_TYPE_INT: { int32_t u; std::memcpy(&u, q, 4); v = u; break; }
        default: throw IoError(fmt::format("{}: {} accessor {}: unsupported component type", p, what, index));
      }
      out[i * static_cast<size_t>(comps) + static_cast<size_t>(c)] = v;
    }
  return out;
}

}  // namespace

Mesh read_gltf(const fs::path& path, const ReferenceCheck& check) {
  const std::string p = path.string();
  {
    std::error_code ec;
    DRAGD3D_CHECK_AS(IoError, fs::is_regular_file(path, ec), "{}: no such file", p);
    DRAGD3D_CHECK_AS(IoError, fs::file_size(path, ec) > 0, "{}: empty file", p);
  }
  tinygltf::Model model;
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader(keep_image_uri, nullptr);
  CheckedFs checked{&check, p, path.parent_path()};
  loader.SetFsCallbacks(tinygltf::FsCallbacks{&CheckedFs::exists, &tinygltf::ExpandFilePath, &CheckedFs::read,
                                              &tinygltf::WriteWholeFile, &checked});
  std::string err, warn;
  const bool glb = mesh_format_from_path(path) == MeshFormat::Glb;
  const bool ok = glb ? loader.LoadBinaryFromFile(&model, &err, &warn, p)
                      : loader.LoadASCIIFromFile(&model, &err, &warn, p);
  if (!ok) {
    std::string e = err.substr(0, err.find('\n'));
    throw IoError(fmt::format("{}: {}", p, e.empty() ? std::string("not a valid glTF file") : e));
  }

  Mesh mesh;
  for (const auto& m : model.materials) {
    Material mat;
    mat.name = m.name.empty() ? fmt::format("material_{}", mesh.materials.size()) : m.name;
    const auto& f = m.pbrMetallicRoughness.baseColorFactor;
    if (f.size() >= 3) mat.Kd = Eigen::Vector3d(f[0], f[1], f[2]);
    if (f.size() >= 4) mat.d = f[3];
    mat.kd_scales_map = true;  // base colour = baseColorFactor · baseColorTexture
    const int tex = m.pbrMetallicRoughness.baseColorTexture.index;
    if (tex >= 0 && tex < static_cast<int>(model.textures.size())) {
      const int src = model.textures[static_cast<size_t>(tex)].source;
      if (src >= 0 && src < static_cast<int>(model.images.size())) {
        const std::string& uri = model.images[static_cast<size_t>(src)].uri;
        if (!uri.empty() && uri.rfind("data:", 0) != 0) {
          mat.map_Kd = uri;
          mat.map_Kd_path = (path.parent_path() / uri).lexically_normal();
        }
      }
    }
    mesh.materials.push_back(std::move(mat));
  }

  std::vector<double> V, N, UV, C;
  std::vector<int> F, fmat, fgroup;
  bool all_n = true, all_uv = true, all_c = true;
  for (size_t mi = 0; mi < model.meshes.size(); ++mi) {
    const auto& gm = model.meshes[mi];
    mesh.groups.push_back(gm.name.empty() ? fmt::format("mesh_{}", mi) : gm.name);
    for (const auto& prim : gm.primitives) {
      if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1) continue;  // points/lines
      const auto pos = prim.attributes.find("POSITION");
      DRAGD3D_CHECK_AS(IoError, pos != prim.attributes.end(), "{}: mesh {} has a primitive without POSITION", p, mi);
      const std::vector<double> pv = read_accessor(path, model, pos->second, 3, "POSITION");
      const size_t nv = pv.size() / 3;
      const size_t base = V.size() / 3;
      DRAGD3D_CHECK_AS(IoError, base + nv < static_cast<size_t>(std::numeric_limits<int>::max()), "{}: too many vertices", p);
      V.insert(V.end(), pv.begin(), pv.end());
      auto optional = [&](const char* name, int comps, std::vector<double>& dst, bool& all) {
        const auto it = prim.attributes.find(name);
        if (it == prim.attributes.end()) {
          all = false;
          dst.resize((base + nv) * static_cast<size_t>(comps), 0.0);
          return;
        }
        std::vector<double> a = read_accessor(path, model, it->second, comps, name);
        DRAGD3D_CHECK_AS(IoError, a.size() == nv * static_cast<size_t>(comps), "{}: {} has {} entries, POSITION {}", p,
                         name, a.size() / static_cast<size_t>(comps), nv);
        dst.resize(base * static_cast<size_t>(comps), 0.0);
        dst.insert(dst.end(), a.begin(), a.end());
      };
      optional("NORMAL", 3, N, all_n);
      optional("TEXCOORD_0", 2, UV, all_uv);
      {
        const auto it = prim.attributes.find("COLOR_0");
        if (it != prim.attributes.end() &&
            model.accessors.size() > static_cast<size_t>(it->second) && it->second >= 0 &&
            model.accessors[static_cast<size_t>(it->second)].type == TINYGLTF_TYPE_VEC4) {
          const std::vector<double> a = read_accessor(path, model, it->second, 4, "COLOR_0");
          C.resize(base * 3, 0.0);
          for (size_t i = 0; i + 3 < a.size(); i += 4) C.insert(C.end(), {a[i], a[i + 1], a[i + 2]});
        } else {
          optional("COLOR_0", 3, C, all_c);
        }
      }
      std::vector<double> idx;
      if (prim.indices >= 0) {
        idx = read_accessor(path, model, prim.indices, 1, "indices");
      } else {
        idx.resize(nv);
        for (size_t i = 0; i < nv; ++i) idx[i] = static_cast<double>(i);
      }
      DRAGD3D_CHECK_AS(IoError, idx.size() % 3 == 0, "{}: mesh {}: {} indices is not a multiple of 3", p, mi, idx.size());
      for (size_t i = 0; i < idx.size(); ++i) {
        DRAGD3D_CHECK_AS(IoError, idx[i] >= 0 && idx[i] < static_cast<double>(nv),
                         "{}: mesh {}: index {} refers to vertex {} (the primitive has {})", p, mi, i, idx[i], nv);
        F.push_back(static_cast<int>(base + static_cast<size_t>(idx[i])));
      }
      const int mat = prim.material >= 0 && prim.material < static_cast<int>(mesh.materials.size()) ? prim.material : -1;
      for (size_t t = 0; t < idx.size() / 3; ++t) {
        fmat.push_back(mat);
        fgroup.push_back(static_cast<int>(mi));
      }
    }
  }
  const int nv = static_cast<int>(V.size() / 3), nt = static_cast<int>(F.size() / 3);
  DRAGD3D_CHECK_AS(IoError, nv > 0, "{}: no triangle meshes in the file", p);
  using RowM3 = Eigen::Matrix<double, Eigen::Dynamic, 3, Eigen::RowMajor>;
  mesh.V = Eigen::Map<const RowM3>(V.data(), nv, 3);
  mesh.F = Eigen::Map<const Eigen::Matrix<int, Eigen::Dynamic, 3, Eigen::RowMajor>>(F.data(), nt, 3);
  if (all_n && N.size() == V.size()) {
    mesh.N = Eigen::Map<const RowM3>(N.data(), nv, 3);
    mesh.FN = mesh.F;
  }
  if (all_uv && UV.size() == 2 * V.size() / 3) {
    mesh.UV = Eigen::Map<const Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor>>(UV.data(), nv, 2);
    mesh.UV.col(1) = (1.0 - mesh.UV.col(1).array()).matrix();  // glTF v points down
    mesh.FUV = mesh.F;
  }
  if (all_c && C.size() == V.size()) mesh.C = Eigen::Map<const RowM3>(C.data(), nv, 3);
  if (!mesh.materials.empty()) mesh.face_material = Eigen::Map<const Eigen::VectorXi>(fmat.data(), nt);
  mesh.face_group = Eigen::Map<const Eigen::VectorXi>(fgroup.data(), nt);
  mesh.polygon_sizes.assign(static_cast<size_t>(nt), 3);
  mesh.face_polygon = Eigen::VectorXi::LinSpaced(nt, 0, nt - 1);
  mesh.source_path = path;
  mesh.source_format = mesh_format_from_path(path);
  return mesh;
}

namespace {

template <class T>
int add_view(tinygltf::Model& model, const std::vector<T>& data, int target) {
  auto& buf = model.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = buf.size();
  view.byteLength = data.size() * sizeof(T);
  view.target = target;
  const auto* b = reinterpret_cast<const unsigned char*>(data.data());
  buf.insert(buf.end(), b, b + view.byteLength);
  model.bufferViews.push_back(view);
  return static_cast<int>(model.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& model, int view, int ctype, int type, size_t count,
                 std::vector<double> lo = {}, std::vector<double> hi = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = ctype;
  a.type = type;
  a.count = count;
  a.minValues = std::move(lo);
  a.maxValues = std::move(hi);
  model.accessors.push_back(a);
  return static_cast<int>(model.accessors.size()) - 1;
}

}  // namespace

void write_gltf(const Mesh& mesh, const fs::path& path) {
  check_mesh_arrays(mesh, "write_gltf");
  check_not_source(mesh, path);
  const int nf = mesh.num_faces();
  const bool uv = mesh.has_uvs() && (mesh.FUV.array() >= 0).all();
  const bool nrm = mesh.has_normals() && (mesh.FN.array() >= 0).all();
  const bool col = mesh.C.rows() == mesh.V.rows() && mesh.C.rows() > 0;
  const bool mats = !mesh.materials.empty() && mesh.face_material.size() == nf;

  // glTF vertices: one per distinct (position, uv, normal) corner; identity when already so.
  std::map<std::array<int, 3>, int> index;
  std::vector<std::array<int, 3>> verts;
  const bool identity = (!uv || mesh.FUV == mesh.F) && (!nrm || mesh.FN == mesh.F);
  Eigen::MatrixXi G(nf, 3);
  if (identity) {
    for (int v = 0; v < mesh.num_vertices(); ++v) verts.push_back({v, uv ? v : -1, nrm ? v : -1});
    G = mesh.F;
  } else {
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) {
        const std::array<int, 3> key{mesh.F(f, k), uv ? mesh.FUV(f, k) : -1, nrm ? mesh.FN(f, k) : -1};
        auto [it, inserted] = index.emplace(key, static_cast<int>(verts.size()));
        if (inserted) verts.push_back(key);
        G(f, k) = it->second;
      }
  }
  std::vector<float> pos, nv, tv, cv;
  std::vector<double> lo(3, std::numeric_limits<double>::infinity()), hi(3, -std::numeric_limits<double>::infinity());
  for (const auto& k : verts) {
    for (int c = 0; c < 3; ++c) {
      const float x = static_cast<float>(mesh.V(k[0], c));
      pos.push_back(x);
      lo[static_cast<size_t>(c)] = std::min(lo[static_cast<size_t>(c)], static_cast<double>(x));
      hi[static_cast<size_t>(c)] = std::max(hi[static_cast<size_t>(c)], static_cast<double>(x));
    }
    if (nrm)
      for (int c = 0; c < 3; ++c) nv.push_back(static_cast<float>(mesh.N(k[2], c)));
    if (uv) {
      tv.push_back(static_cast<float>(mesh.UV(k[1], 0)));
      tv.push_back(static_cast<float>(1.0 - mesh.UV(k[1], 1)));
    }
    if (col)
      for (int c = 0; c < 3; ++c) cv.push_back(static_cast<float>(mesh.C(k[0], c)));
  }

  tinygltf::Model model;
  model.asset.version = "2.0";
  model.asset.generator = "dragd3d";
  model.buffers.resize(1);
  const size_t n = verts.size();
  const int a_pos = add_accessor(model, add_view(model, pos, TINYGLTF_TARGET_ARRAY_BUFFER),
                                 TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n, lo, hi);
  const int a_n = nrm ? add_accessor(model, add_view(model, nv, TINYGLTF_TARGET_ARRAY_BUFFER),
                                     TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n)
                      : -1;
  const int a_t = uv ? add_accessor(model, add_view(model, tv, TINYGLTF_TARGET_ARRAY_BUFFER),
                                    TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC2, n)
                     : -1;
  const int a_c = col ? add_accessor(model, add_view(model, cv, TINYGLTF_TARGET_ARRAY_BUFFER),
                                     TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, n)
                      : -1;
  const fs::path out_dir = path.parent_path().empty() ? fs::path(".") : path.parent_path();
  if (mats) {
    for (const Material& m : mesh_detail::place_textures(mesh.materials, out_dir)) {
      tinygltf::Material gm;
      gm.name = m.name;
      gm.pbrMetallicRoughness.baseColorFactor = {m.Kd[0], m.Kd[1], m.Kd[2], m.d};
      if (!m.map_Kd.empty()) {
        tinygltf::Image img;
        img.uri = m.map_Kd;
        model.images.push_back(img);
        tinygltf::Texture tex;
        tex.source = static_cast<int>(model.images.size()) - 1;
        model.textures.push_back(tex);
        gm.pbrMetallicRoughness.baseColorTexture.index = static_cast<int>(model.textures.size()) - 1;
      }
      model.materials.push_back(gm);
    }
  }
  tinygltf::Mesh gm;
  gm.name = mesh.groups.size() == 1 ? mesh.groups[0] : "mesh";
  // One primitive per run of faces with the same material (file order kept).
  for (int f0 = 0; f0 < nf;) {
    int f1 = f0 + 1;
    const int mat = mats ? mesh.face_material[f0] : -1;
    while (f1 < nf && (mats ? mesh.face_material[f1] : -1) == mat) ++f1;
    std::vector<uint32_t> idx;
    for (int f = f0; f < f1; ++f)
      for (int k = 0; k < 3; ++k) idx.push_back(static_cast<uint32_t>(G(f, k)));
    tinygltf::Primitive prim;
    prim.mode = TINYGLTF_MODE_TRIANGLES;
    prim.material = mat;
    prim.attributes["POSITION"] = a_pos;
    if (a_n >= 0) prim.attributes["NORMAL"] = a_n;
    if (a_t >= 0) prim.attributes["TEXCOORD_0"] = a_t;
    if (a_c >= 0) prim.attributes["COLOR_0"] = a_c;
    prim.indices = add_accessor(model, add_view(model, idx, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER),
                                TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR, idx.size());
    gm.primitives.push_back(prim);
    f0 = f1;
  }
  model.meshes.push_back(gm);
  tinygltf::Node node;
  node.mesh = 0;
  model.nodes.push_back(node);
  tinygltf::Scene scene;
  scene.nodes = {0};
  model.scenes.push_back(scene);
  model.defaultScene = 0;

  tinygltf::TinyGLTF writer;
  writer.SetImageWriter(keep_image_uri_on_write, nullptr);
  const bool glb = mesh_format_from_path(path) == MeshFormat::Glb;
  const fs::path tmp = temporary_path_for(path);
  const bool ok = writer.WriteGltfSceneToFile(&model, tmp.string(), /*embedImages=*/false,
                                              /*embedBuffers=*/true, /*prettyPrint=*/!glb, glb);
  if (!ok) {
    std::error_code ec;
    fs::remove(tmp, ec);
    throw IoError(fmt::format("{}: cannot write glTF", path.string()));
  }
  commit_temporary(tmp, path);
}

#endif

}  // namespace dragd3d
