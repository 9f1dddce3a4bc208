#include "support/mesh_gen.h"

#include <map>
#include <utility>

namespace dragd3d::test {

void grid_mesh(int nx, int ny, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) V.row(j * (nx + 1) + i) << double(i) / nx, double(j) / ny, 0;
  F.resize(2 * nx * ny, 3);
  int f = 0;
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      const int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 1, d = c + 1;
      F.row(f++) << a, b, d;
      F.row(f++) << a, d, c;
    }
}

void subdivide_midpoint(Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  std::map<std::pair<int, int>, int> mid;
  std::vector<Eigen::RowVector3d> P(V.rows());
  for (Eigen::Index v = 0; v < V.rows(); ++v) P[v] = V.row(v);
  auto midpoint = [&](int a, int b) {
    const auto key = std::minmax(a, b);
    const auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    P.push_back(0.5 * (P[a] + P[b]));
    return mid[key] = static_cast<int>(P.size()) - 1;
  };
  Eigen::MatrixXi G(4 * F.rows(), 3);
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    const int ab = midpoint(a, b), bc = midpoint(b, c), ca = midpoint(c, a);
    G.row(4 * f) << a, ab, ca;
    G.row(4 * f + 1) << ab, b, bc;
    G.row(4 * f + 2) << ca, bc, c;
    G.row(4 * f + 3) << ab, bc, ca;
  }
  V.resize(static_cast<Eigen::Index>(P.size()), 3);
  for (size_t i = 0; i < P.size(); ++i) V.row(static_cast<Eigen::Index>(i)) = P[i];
  F = std::move(G);
}

void sphere_mesh(int levels, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  V.resize(6, 3);
  V << 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1, 0, 0, -1;
  F.resize(8, 3);
  F << 0, 2, 4, 2, 1, 4, 1, 3, 4, 3, 0, 4, 2, 0, 5, 1, 2, 5, 3, 1, 5, 0, 3, 5;
  for (int l = 0; l < levels; ++l) subdivide_midpoint(V, F);
  V.rowwise().normalize();
}

}  // namespace dragd3d::test
