#include "dragd3d/serve/mesh_payload.h"

#include <cstdint>
#include <cstring>

#include "dragd3d/job/report.h"

namespace dragd3d::serve {

using nlohmann::json;

namespace {

template <typename T>
std::string bytes_of(const std::vector<T>& v) {
  static_assert(__BYTE_ORDER__ == __ORDER_LITTLE_ENDIAN__, "the payload is little-endian");
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

template <typename T>
std::string base64_rows(const Eigen::MatrixXd& m) {
  std::vector<T> v(static_cast<size_t>(m.size()));
  size_t k = 0;
  for (Eigen::Index i = 0; i < m.rows(); ++i)
    for (Eigen::Index j = 0; j < m.cols(); ++j) v[k++] = static_cast<T>(m(i, j));
  return base64_encode(bytes_of(v));
}

// Per-corner values: for face f and corner c, row I(f, c) of A.
std::string base64_corners(const Eigen::MatrixXd& A, const Eigen::MatrixXi& I) {
  std::vector<float> v;
  v.reserve(static_cast<size_t>(I.rows() * 3 * A.cols()));
  for (Eigen::Index f = 0; f < I.rows(); ++f)
    for (int c = 0; c < 3; ++c) {
      const int r = I(f, c);
      for (Eigen::Index j = 0; j < A.cols(); ++j)
        v.push_back(r >= 0 && r < A.rows() ? static_cast<float>(A(r, j)) : 0.0f);
    }
  return base64_encode(bytes_of(v));
}

}  // namespace

std::string base64_f32(const Eigen::MatrixXd& m) { return base64_rows<float>(m); }
std::string base64_f64(const Eigen::MatrixXd& m) { return base64_rows<double>(m); }

std::string base64_u32(const std::vector<int>& values) {
  std::vector<uint32_t> v(values.begin(), values.end());
  return base64_encode(bytes_of(v));
}

json mesh_payload(const Mesh& mesh, const std::string& relative_path,
                  const std::function<std::string(const std::filesystem::path&)>& texture_url) {
  json j;
  j["path"] = relative_path;
  j["vertex_count"] = mesh.num_vertices();
  j["face_count"] = mesh.num_faces();
  j["positions"] = base64_f32(mesh.V);
  std::vector<int> faces(static_cast<size_t>(mesh.F.size()));
  for (Eigen::Index f = 0, k = 0; f < mesh.F.rows(); ++f)
    for (int c = 0; c < 3; ++c) faces[static_cast<size_t>(k++)] = mesh.F(f, c);
  j["faces"] = base64_u32(faces);
  j["uvs"] = mesh.has_uvs() ? json(base64_corners(mesh.UV, mesh.FUV)) : json(nullptr);
  j["normals"] = mesh.has_normals() ? json(base64_corners(mesh.N, mesh.FN)) : json(nullptr);
  j["colors"] = mesh.C.rows() == mesh.V.rows() && mesh.C.rows() > 0 ? json(base64_f32(mesh.C)) : json(nullptr);
  if (mesh.face_material.size() == mesh.num_faces() && !mesh.materials.empty()) {
    std::vector<int> fm(mesh.face_material.data(), mesh.face_material.data() + mesh.face_material.size());
    std::vector<int32_t> v(fm.begin(), fm.end());
    j["face_material"] = base64_encode(bytes_of(v));
  } else {
    j["face_material"] = nullptr;
  }
  json materials = json::array();
  for (const Material& m : mesh.materials) {
    const std::string url = m.map_Kd_path.empty() ? std::string() : texture_url(m.map_Kd_path);
    materials.push_back({{"name", m.name},
                         {"color", {m.Kd[0], m.Kd[1], m.Kd[2]}},
                         {"texture", url.empty() ? json(nullptr) : json(url)}});
  }
  j["materials"] = materials;
  const auto [lo, hi] = bounding_box(mesh.V);
  j["bbox_min"] = {lo[0], lo[1], lo[2]};
  j["bbox_max"] = {hi[0], hi[1], hi[2]};
  j["diagonal"] = (hi - lo).norm();
  return j;
}

}  // namespace dragd3d::serve
