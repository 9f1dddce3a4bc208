#include "dragd3d/mesh/weld.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <map>
#include <vector>

#include "dragd3d/core/check.h"
#include "dragd3d/mesh/topology.h"

namespace dragd3d {

WeldResult weld_vertices(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double tolerance) {
  DRAGD3D_CHECK(tolerance >= 0 && std::isfinite(tolerance), "weld: tolerance = {} must be finite and >= 0", tolerance);
  DRAGD3D_CHECK(V.allFinite(), "weld: the vertices must be finite");
  const Eigen::Index n = V.rows();
  WeldResult r;
  r.representative.resize(n);
  using Cell = std::array<long long, 3>;
  std::map<Cell, std::vector<int>> cells;  // kept vertices by cell
  // Cells of side `tolerance` (exact positions when 0): a vertex's partners lie in its own or an
  // adjacent cell. Coordinates are scaled once so that the cell index cannot overflow.
  const double side = tolerance > 0 ? tolerance : 1.0;
  auto cell_of = [&](Eigen::Index i) {
    Cell c{};
    for (int k = 0; k < 3; ++k) {
      const double x = tolerance > 0 ? std::floor(V(i, k) / side) : 0.0;
      c[static_cast<size_t>(k)] = static_cast<long long>(std::clamp(x, -4e18, 4e18));
    }
    return c;
  };
  const int reach = tolerance > 0 ? 1 : 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    const Cell c = cell_of(i);
    int best = -1;
    for (int dx = -reach; dx <= reach; ++dx)
      for (int dy = -reach; dy <= reach; ++dy)
        for (int dz = -reach; dz <= reach; ++dz) {
          const auto it = cells.find({c[0] + dx, c[1] + dy, c[2] + dz});
          if (it == cells.end()) continue;
          for (int j : it->second)
            if ((best < 0 || j < best) && (V.row(j) - V.row(i)).norm() <= tolerance) best = j;
        }
    if (best >= 0) {
      r.representative[i] = best;
      ++r.merged;
    } else {
      r.representative[i] = static_cast<int>(i);
      cells[c].push_back(static_cast<int>(i));
    }
  }
  r.F = F;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) r.F(f, k) = r.representative[F(f, k)];
  return r;
}

bool is_triangle_soup(const Eigen::MatrixXi& F) {
  if (F.rows() < 2) return false;
  const std::vector<std::vector<int>> nb = face_neighbours(F);
  Eigen::Index isolated = 0;
  for (const auto& x : nb) isolated += x.empty();
  return 2 * isolated > F.rows();
}

}  // namespace dragd3d
