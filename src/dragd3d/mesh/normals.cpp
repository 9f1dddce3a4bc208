#include "dragd3d/mesh/normals.h"

#include <Eigen/Geometry>
#include <cmath>
#include <map>
#include <utility>
#include <vector>

#include "dragd3d/core/check.h"

namespace dragd3d {

void recompute_normals(Mesh& mesh) {
  if (!mesh.has_normals()) return;
  const Eigen::Index nf = mesh.F.rows();
  bool flat = true;
  for (Eigen::Index f = 0; f < nf && flat; ++f)
    flat = mesh.FN(f, 0) == mesh.FN(f, 1) && mesh.FN(f, 1) == mesh.FN(f, 2);
  if (nf == 1) flat = false;  // one triangle: its face normal and its vertex normals agree

  // One new normal per (normal index, owner): the owner is the file's face (flat: the polygon
  // the triangle came from, so a quad keeps one normal and is written back as one quad) or the
  // vertex (smooth).
  const bool polygons = mesh.face_polygon.size() == nf;
  struct Group {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    std::vector<std::pair<Eigen::Index, int>> corners;
  };
  std::map<std::pair<int, Eigen::Index>, Group> groups;
  for (Eigen::Index f = 0; f < nf; ++f) {
    const Eigen::Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    const Eigen::Vector3d n = (b - a).cross(c - a);  // |n| = 2·area: the area weight
    for (int k = 0; k < 3; ++k) {
      const int j = mesh.FN(f, k);
      if (j < 0) continue;
      const Eigen::Index owner = flat ? (polygons ? static_cast<Eigen::Index>(mesh.face_polygon[f]) : f)
                                      : static_cast<Eigen::Index>(mesh.F(f, k));
      Group& g = groups[{j, owner}];
      // A face counts once per group, even where two of its corners share the vertex's normal.
      if (g.corners.empty() || g.corners.back().first != f) g.sum += n;
      g.corners.emplace_back(f, k);
    }
  }
  std::vector<char> taken(static_cast<size_t>(mesh.N.rows()), 0);
  std::vector<Eigen::Vector3d> appended;
  for (auto& [key, g] : groups) {
    const int j = key.first;
    const double len = g.sum.norm();
    const Eigen::Vector3d n = len > 0 && std::isfinite(len) ? Eigen::Vector3d(g.sum / len)
                                                            : Eigen::Vector3d(mesh.N.row(j).transpose());
    if (!taken[static_cast<size_t>(j)]) {
      taken[static_cast<size_t>(j)] = 1;
      mesh.N.row(j) = n.transpose();
      continue;
    }
    const int row = static_cast<int>(mesh.N.rows() + static_cast<Eigen::Index>(appended.size()));
    appended.push_back(n);
    for (const auto& [f, k] : g.corners) mesh.FN(f, k) = row;
  }
  if (appended.empty()) return;
  const Eigen::Index old = mesh.N.rows();
  mesh.N.conservativeResize(old + static_cast<Eigen::Index>(appended.size()), 3);
  for (size_t i = 0; i < appended.size(); ++i) mesh.N.row(old + static_cast<Eigen::Index>(i)) = appended[i].transpose();
}

Mesh with_positions(const Mesh& mesh, const Eigen::MatrixXd& V) {
  DRAGD3D_CHECK(V.rows() == mesh.V.rows() && V.cols() == 3, "with_positions: V must be {}×3, got {}×{}",
                mesh.V.rows(), V.rows(), V.cols());
  Mesh out = mesh;
  out.V = V;
  recompute_normals(out);
  return out;
}

}  // namespace dragd3d
