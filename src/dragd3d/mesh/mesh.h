// The Mesh type: a triangle mesh with everything a user's file carries (per-corner UVs and
// normals, materials and textures, groups, vertex colours), kept in the file's vertex order so
// an edited mesh is written back index-for-index.
#pragma once

#include <Eigen/Core>
#include <filesystem>
#include <string>
#include <vector>

namespace dragd3d {

/// The file formats dragd3d reads and writes.
enum class MeshFormat { Unknown, Obj, Ply, Off, Gltf, Glb };

/// A material as an MTL file (or glTF) describes it. Unknown MTL statements are kept verbatim in
/// `extra_lines` so that writing back loses nothing.
struct Material {
  std::string name;
  Eigen::Vector3d Ka{0.0, 0.0, 0.0};
  Eigen::Vector3d Kd{0.8, 0.8, 0.8};  ///< diffuse colour, linear [0, 1]
  Eigen::Vector3d Ks{0.0, 0.0, 0.0};
  double Ns = 0.0;
  double d = 1.0;  ///< dissolve (opacity)
  int illum = -1;  ///< -1: not given
  std::string map_Kd;                   ///< diffuse texture as written in the file (relative)
  std::filesystem::path map_Kd_path;    ///< the same, resolved against the material file's folder
  /// Whether Kd multiplies map_Kd when rendering: glTF's baseColorFactor × baseColorTexture
  /// (true); an OBJ's map_Kd replaces Kd, as the released code's loader does (false).
  bool kd_scales_map = false;
  std::vector<std::string> extra_lines; ///< other MTL statements, written back as they were
};

/// A triangle mesh. Shapes: V #V×3, F #F×3 (vertex indices, counter-clockwise = outward),
/// UV #UV×2 with FUV #F×3, N #N×3 with FN #F×3, C #V×3 (vertex colours in [0, 1]).
/// Optional attributes are empty matrices when the file has none.
struct Mesh {
  Eigen::MatrixXd V;   ///< #V×3 positions in the file's vertex order
  Eigen::MatrixXi F;   ///< #F×3 triangles (polygons are fan-triangulated, see face_polygon)
  Eigen::MatrixXd UV;  ///< #UV×2 texture coordinates (v up, as OBJ stores them)
  Eigen::MatrixXi FUV; ///< #F×3 corner indices into UV, or empty
  Eigen::MatrixXd N;   ///< #N×3 normals
  Eigen::MatrixXi FN;  ///< #F×3 corner indices into N, or empty
  Eigen::MatrixXd C;   ///< #V×3 vertex colours, or empty

  std::vector<Material> materials;
  Eigen::VectorXi face_material;  ///< #F index into materials, -1 = none (empty: no materials)
  std::vector<std::string> groups;
  Eigen::VectorXi face_group;     ///< #F index into groups, -1 = none (empty: no groups)
  Eigen::VectorXi face_polygon;   ///< #F index of the file's polygon each triangle came from
  std::vector<int> polygon_sizes; ///< corner count of each polygon of the file

  std::filesystem::path source_path;  ///< the file it was read from (empty if built in memory)
  MeshFormat source_format = MeshFormat::Unknown;
  std::string mtllib;  ///< the OBJ's material library name as written

  int num_vertices() const { return static_cast<int>(V.rows()); }
  int num_faces() const { return static_cast<int>(F.rows()); }
  bool has_uvs() const { return FUV.rows() == F.rows() && F.rows() > 0 && UV.rows() > 0; }
  bool has_normals() const { return FN.rows() == F.rows() && F.rows() > 0 && N.rows() > 0; }
};

/// Axis-aligned bounding box of V: returns (min, max). \throw InvalidInput on an empty mesh.
std::pair<Eigen::Vector3d, Eigen::Vector3d> bounding_box(const Eigen::MatrixXd& V);

/// Length of the bounding-box diagonal of V.
double bounding_box_diagonal(const Eigen::MatrixXd& V);

}  // namespace dragd3d
