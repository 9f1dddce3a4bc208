#include "dragd3d/mesh/topology.h"

#include <Eigen/Geometry>
#include <algorithm>
#include <numeric>
#include <tuple>

namespace dragd3d {

namespace {

struct UnionFind {
  std::vector<int> parent;
  explicit UnionFind(size_t n) : parent(n) { std::iota(parent.begin(), parent.end(), 0); }
  int find(int x) {
    while (parent[static_cast<size_t>(x)] != x) {
      parent[static_cast<size_t>(x)] = parent[static_cast<size_t>(parent[static_cast<size_t>(x)])];
      x = parent[static_cast<size_t>(x)];
    }
    return x;
  }
  void unite(int a, int b) {
    a = find(a);
    b = find(b);
    if (a != b) parent[static_cast<size_t>(std::max(a, b))] = std::min(a, b);
  }
};

bool degenerate(const Eigen::MatrixXi& F, Eigen::Index f) {
  return F(f, 0) == F(f, 1) || F(f, 1) == F(f, 2) || F(f, 2) == F(f, 0);
}

}  // namespace

EdgeTopology edge_topology(const Eigen::MatrixXi& F) {
  struct HalfEdge {
    int a, b, f, k;
  };
  std::vector<HalfEdge> he;
  he.reserve(static_cast<size_t>(F.rows()) * 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int u = F(f, k), v = F(f, (k + 1) % 3);
      if (u == v) continue;
      he.push_back({std::min(u, v), std::max(u, v), static_cast<int>(f), k});
    }
  std::sort(he.begin(), he.end(), [](const HalfEdge& x, const HalfEdge& y) {
    return std::tie(x.a, x.b, x.f, x.k) < std::tie(y.a, y.b, y.f, y.k);
  });
  EdgeTopology t;
  t.FE = Eigen::MatrixXi::Constant(F.rows(), 3, -1);
  std::vector<std::array<int, 2>> edges;
  for (size_t i = 0; i < he.size();) {
    size_t j = i;
    const int e = static_cast<int>(edges.size());
    edges.push_back({he[i].a, he[i].b});
    t.edge_faces.emplace_back();
    for (; j < he.size() && he[j].a == he[i].a && he[j].b == he[i].b; ++j) {
      t.FE(he[j].f, he[j].k) = e;
      auto& ef = t.edge_faces.back();
      if (ef.empty() || ef.back() != he[j].f) ef.push_back(he[j].f);
    }
    i = j;
  }
  t.E.resize(static_cast<Eigen::Index>(edges.size()), 2);
  for (size_t e = 0; e < edges.size(); ++e) t.E.row(static_cast<Eigen::Index>(e)) << edges[e][0], edges[e][1];
  return t;
}

Eigen::MatrixXi face_adjacency(const Eigen::MatrixXi& F) {
  const EdgeTopology t = edge_topology(F);
  Eigen::MatrixXi TT = Eigen::MatrixXi::Constant(F.rows(), 3, -1);
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int e = t.FE(f, k);
      if (e < 0) continue;
      const auto& ef = t.edge_faces[static_cast<size_t>(e)];
      if (ef.size() == 2) TT(f, k) = ef[0] == f ? ef[1] : ef[0];
    }
  return TT;
}

std::vector<std::vector<int>> face_neighbours(const Eigen::MatrixXi& F) {
  const EdgeTopology t = edge_topology(F);
  std::vector<std::vector<int>> nb(static_cast<size_t>(F.rows()));
  for (const auto& ef : t.edge_faces)
    for (int f : ef)
      for (int g : ef)
        if (f != g) nb[static_cast<size_t>(f)].push_back(g);
  for (auto& n : nb) {
    std::sort(n.begin(), n.end());
    n.erase(std::unique(n.begin(), n.end()), n.end());
  }
  return nb;
}

Eigen::VectorXi connected_components(const Eigen::MatrixXi& F, int* count) {
  const EdgeTopology t = edge_topology(F);
  UnionFind uf(static_cast<size_t>(F.rows()));
  for (const auto& ef : t.edge_faces)
    for (size_t i = 1; i < ef.size(); ++i) uf.unite(ef[0], ef[i]);
  Eigen::VectorXi label(F.rows());
  std::vector<int> root_label(static_cast<size_t>(F.rows()), -1);
  int n = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    int& l = root_label[static_cast<size_t>(uf.find(static_cast<int>(f)))];
    if (l < 0) l = n++;
    label[f] = l;
  }
  if (count) *count = n;
  return label;
}

std::vector<std::vector<int>> boundary_loops(const Eigen::MatrixXi& F) {
  const EdgeTopology t = edge_topology(F);
  // Boundary half-edges, oriented as in their face, grouped by source vertex.
  std::vector<std::array<int, 2>> he;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int e = t.FE(f, k);
      if (e >= 0 && t.edge_faces[static_cast<size_t>(e)].size() == 1)
        he.push_back({F(f, k), F(f, (k + 1) % 3)});
    }
  std::sort(he.begin(), he.end());
  std::vector<char> used(he.size(), 0);
  auto first_from = [&](int v) {
    auto it = std::lower_bound(he.begin(), he.end(), std::array<int, 2>{v, -1});
    for (; it != he.end() && (*it)[0] == v; ++it)
      if (!used[static_cast<size_t>(it - he.begin())]) return static_cast<long>(it - he.begin());
    return -1L;
  };
  std::vector<std::vector<int>> loops;
  for (size_t s = 0; s < he.size(); ++s) {
    if (used[s]) continue;
    std::vector<int> loop;
    const int start = he[s][0];
    long cur = static_cast<long>(s);
    while (cur >= 0) {
      used[static_cast<size_t>(cur)] = 1;
      loop.push_back(he[static_cast<size_t>(cur)][0]);
      const int next_v = he[static_cast<size_t>(cur)][1];
      if (next_v == start) break;
      cur = first_from(next_v);
    }
    loops.push_back(std::move(loop));
  }
  return loops;
}

std::vector<std::array<int, 2>> non_manifold_edges(const Eigen::MatrixXi& F) {
  const EdgeTopology t = edge_topology(F);
  std::vector<std::array<int, 2>> out;
  for (size_t e = 0; e < t.edge_faces.size(); ++e)
    if (t.edge_faces[e].size() > 2) out.push_back({t.E(static_cast<Eigen::Index>(e), 0), t.E(static_cast<Eigen::Index>(e), 1)});
  return out;
}

std::vector<int> non_manifold_vertices(const Eigen::MatrixXi& F, int num_vertices) {
  const EdgeTopology t = edge_topology(F);
  const Eigen::Index nf = F.rows();
  // Corners (f, k) around a vertex are joined through the manifold edges they share; a
  // manifold vertex ends up with one group (its fan).
  UnionFind uf(static_cast<size_t>(nf) * 3);
  auto corner_of = [&](int f, int v) {
    for (int k = 0; k < 3; ++k)
      if (F(f, k) == v) return 3 * f + k;
    return -1;
  };
  for (size_t e = 0; e < t.edge_faces.size(); ++e) {
    const auto& ef = t.edge_faces[e];
    if (ef.size() != 2 || degenerate(F, ef[0]) || degenerate(F, ef[1])) continue;
    for (int c = 0; c < 2; ++c) {
      const int v = t.E(static_cast<Eigen::Index>(e), c);
      uf.unite(corner_of(ef[0], v), corner_of(ef[1], v));
    }
  }
  std::vector<int> first_root(static_cast<size_t>(std::max(num_vertices, 0)), -1);
  std::vector<char> bad(first_root.size(), 0);
  for (Eigen::Index f = 0; f < nf; ++f) {
    if (degenerate(F, f)) continue;
    for (int k = 0; k < 3; ++k) {
      const int v = F(f, k);
      if (v < 0 || v >= num_vertices) continue;
      const int r = uf.find(static_cast<int>(3 * f + k));
      int& fr = first_root[static_cast<size_t>(v)];
      if (fr < 0) fr = r;
      else if (fr != r) bad[static_cast<size_t>(v)] = 1;
    }
  }
  std::vector<int> out;
  for (size_t v = 0; v < bad.size(); ++v)
    if (bad[v]) out.push_back(static_cast<int>(v));
  return out;
}

std::vector<std::vector<int>> duplicate_vertices(const Eigen::MatrixXd& V) {
  std::vector<int> idx;
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    if (V.row(i).allFinite()) idx.push_back(static_cast<int>(i));
  auto key = [&](int i) { return std::make_tuple(V(i, 0), V(i, 1), V(i, 2)); };
  std::stable_sort(idx.begin(), idx.end(), [&](int a, int b) { return key(a) < key(b); });
  std::vector<std::vector<int>> groups;
  for (size_t i = 0; i < idx.size();) {
    size_t j = i + 1;
    while (j < idx.size() && key(idx[j]) == key(idx[i])) ++j;
    if (j - i > 1) {
      std::vector<int> g(idx.begin() + static_cast<long>(i), idx.begin() + static_cast<long>(j));
      std::sort(g.begin(), g.end());
      groups.push_back(std::move(g));
    }
    i = j;
  }
  std::sort(groups.begin(), groups.end());
  return groups;
}

std::vector<std::array<int, 2>> duplicate_faces(const Eigen::MatrixXi& F) {
  std::vector<std::array<int, 4>> keys;
  keys.reserve(static_cast<size_t>(F.rows()));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    std::array<int, 3> s{F(f, 0), F(f, 1), F(f, 2)};
    std::sort(s.begin(), s.end());
    keys.push_back({s[0], s[1], s[2], static_cast<int>(f)});
  }
  std::sort(keys.begin(), keys.end());
  std::vector<std::array<int, 2>> out;
  for (size_t i = 0; i < keys.size();) {
    size_t j = i + 1;
    while (j < keys.size() && keys[j][0] == keys[i][0] && keys[j][1] == keys[i][1] && keys[j][2] == keys[i][2]) {
      out.push_back({keys[i][3], keys[j][3]});
      ++j;
    }
    i = j;
  }
  std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) { return a[1] < b[1]; });
  return out;
}

std::vector<int> zero_area_faces(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double rel_tol) {
  std::vector<int> out;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)).transpose(), b = V.row(F(f, 1)).transpose(),
                          c = V.row(F(f, 2)).transpose();
    if (!a.allFinite() || !b.allFinite() || !c.allFinite()) continue;
    const double l2 = std::max({(b - a).squaredNorm(), (c - b).squaredNorm(), (a - c).squaredNorm()});
    const double cross = (b - a).cross(c - a).norm();
    if (l2 == 0.0 || cross <= rel_tol * l2) out.push_back(static_cast<int>(f));
  }
  return out;
}

std::vector<int> non_finite_vertices(const Eigen::MatrixXd& V) {
  std::vector<int> out;
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    if (!V.row(i).allFinite()) out.push_back(static_cast<int>(i));
  return out;
}

std::vector<int> unreferenced_vertices(const Eigen::MatrixXi& F, int num_vertices) {
  std::vector<char> used(static_cast<size_t>(std::max(num_vertices, 0)), 0);
  for (Eigen::Index i = 0; i < F.size(); ++i) {
    const int v = F.data()[i];
    if (v >= 0 && v < num_vertices) used[static_cast<size_t>(v)] = 1;
  }
  std::vector<int> out;
  for (size_t v = 0; v < used.size(); ++v)
    if (!used[v]) out.push_back(static_cast<int>(v));
  return out;
}

std::vector<int> vertex_components(const Eigen::MatrixXi& F, int n) {
  std::vector<int> parent(n);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x) x = parent[x] = parent[parent[x]];
    return x;
  };
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int c = 0; c < 3; ++c) parent[find(F(f, c))] = find(F(f, (c + 1) % 3));
  std::vector<int> id(n, -1), out(n);
  int next = 0;
  for (int v = 0; v < n; ++v) {
    const int r = find(v);
    if (id[r] < 0) id[r] = next++;
    out[v] = id[r];
  }
  return out;
}

}  // namespace dragd3d
