#include "dragd3d/geometry/submesh.h"

#include <algorithm>
#include <map>
#include <numeric>
#include <utility>

#include "dragd3d/core/check.h"

namespace dragd3d {

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(int n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  }
  void unite(int a, int b) { parent[find(a)] = find(b); }
};

}  // namespace

SubMesh extract_submesh(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, const std::vector<int>& faces,
                        const std::vector<int>& keep_component_of) {
  const int nF = static_cast<int>(F.rows()), nV = static_cast<int>(V.rows());
  DRAGD3D_CHECK(!faces.empty(), "region of influence is empty: expected at least one face");
  std::vector<char> in_roi(nF, 0);
  for (size_t i = 0; i < faces.size(); ++i) {
    DRAGD3D_CHECK(faces[i] >= 0 && faces[i] < nF, "region face [{}] = {} is out of range (mesh has {} faces)", i,
                  faces[i], nF);
    in_roi[faces[i]] = 1;
  }
  std::vector<int> roi;
  for (int f = 0; f < nF; ++f)
    if (in_roi[f]) roi.push_back(f);

  SubMesh s;
  if (!keep_component_of.empty()) {
    // Edge-connected components of the ROI: faces sharing an (unordered) edge are joined.
    UnionFind uf(static_cast<int>(roi.size()));
    std::map<std::pair<int, int>, int> edge_owner;
    for (size_t i = 0; i < roi.size(); ++i)
      for (int c = 0; c < 3; ++c) {
        int a = F(roi[i], c), b = F(roi[i], (c + 1) % 3);
        if (a > b) std::swap(a, b);
        auto [it, inserted] = edge_owner.emplace(std::make_pair(a, b), static_cast<int>(i));
        if (!inserted) uf.unite(static_cast<int>(i), it->second);
      }
    std::vector<int> local(nF, -1);
    for (size_t i = 0; i < roi.size(); ++i) local[roi[i]] = static_cast<int>(i);
    std::vector<char> keep_root(roi.size(), 0);
    for (int f : keep_component_of) {
      DRAGD3D_CHECK(f >= 0 && f < nF && in_roi[f],
                    "handle face {} is not in the region of influence: the region must contain every handle", f);
      keep_root[uf.find(local[f])] = 1;
    }
    std::vector<char> root_seen(roi.size(), 0);
    std::vector<int> kept;
    for (size_t i = 0; i < roi.size(); ++i) {
      const int r = uf.find(static_cast<int>(i));
      if (!root_seen[r]) {
        root_seen[r] = 1;
        if (!keep_root[r]) ++s.dropped_components;
      }
      if (keep_root[r]) kept.push_back(roi[i]);
      else in_roi[roi[i]] = 0;
    }
    roi = std::move(kept);
  }

  s.vertex_from_full = Eigen::VectorXi::Constant(nV, -1);
  s.face_from_full = Eigen::VectorXi::Constant(nF, -1);
  std::vector<char> used(nV, 0);
  for (int f : roi)
    for (int c = 0; c < 3; ++c) {
      DRAGD3D_CHECK(F(f, c) >= 0 && F(f, c) < nV, "face {} corner {} = {} is out of range (mesh has {} vertices)",
                    f, c, F(f, c), nV);
      used[F(f, c)] = 1;
    }
  std::vector<int> verts;
  for (int v = 0; v < nV; ++v)
    if (used[v]) {
      s.vertex_from_full[v] = static_cast<int>(verts.size());
      verts.push_back(v);
    }
  s.V.resize(static_cast<Eigen::Index>(verts.size()), 3);
  s.vertex_to_full.resize(static_cast<Eigen::Index>(verts.size()));
  for (size_t i = 0; i < verts.size(); ++i) {
    s.V.row(static_cast<Eigen::Index>(i)) = V.row(verts[i]);
    s.vertex_to_full[static_cast<Eigen::Index>(i)] = verts[i];
  }
  s.F.resize(static_cast<Eigen::Index>(roi.size()), 3);
  s.face_to_full.resize(static_cast<Eigen::Index>(roi.size()));
  for (size_t i = 0; i < roi.size(); ++i) {
    s.face_from_full[roi[i]] = static_cast<int>(i);
    s.face_to_full[static_cast<Eigen::Index>(i)] = roi[i];
    for (int c = 0; c < 3; ++c) s.F(static_cast<Eigen::Index>(i), c) = s.vertex_from_full[F(roi[i], c)];
  }

  std::vector<char> on_boundary(verts.size(), 0);
  for (int f = 0; f < nF; ++f) {
    if (in_roi[f]) continue;
    for (int c = 0; c < 3; ++c) {
      const int v = F(f, c);
      if (v >= 0 && v < nV && s.vertex_from_full[v] >= 0) on_boundary[s.vertex_from_full[v]] = 1;
    }
  }
  for (size_t i = 0; i < verts.size(); ++i)
    if (on_boundary[i]) s.boundary_vertices.push_back(static_cast<int>(i));
  for (Eigen::Index f = 0; f < s.F.rows(); ++f)
    if (on_boundary[s.F(f, 0)] || on_boundary[s.F(f, 1)] || on_boundary[s.F(f, 2)])
      s.boundary_faces.push_back(static_cast<int>(f));
  return s;
}

}  // namespace dragd3d
