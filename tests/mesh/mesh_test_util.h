// Small meshes with known topology, built in code, for the mesh tests.
#pragma once

#include <Eigen/Core>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>

#include "dragd3d/mesh/mesh.h"

namespace dragd3d::test {

/// The unit cube as 8 vertices and 12 outward triangles.
inline Mesh cube_mesh() {
  Mesh m;
  m.V.resize(8, 3);
  m.V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 1, 1, 1, 1, 0, 1, 1;
  m.F.resize(12, 3);
  m.F << 0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 2, 3, 7, 2, 7, 6, 1, 2, 6, 1, 6, 5,
      3, 0, 4, 3, 4, 7;
  return m;
}

/// A disc: centre vertex 0 and `n` rim vertices, `n` triangles.
inline Mesh disc_mesh(int n) {
  Mesh m;
  m.V.resize(n + 1, 3);
  m.V.row(0).setZero();
  m.F.resize(n, 3);
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    m.V.row(i + 1) << std::cos(a), std::sin(a), 0.0;
    m.F.row(i) << 0, 1 + i, 1 + (i + 1) % n;
  }
  return m;
}

/// A closed cone: apex `apex_index` over a ring of `n` vertices with a cap centre, offset by
/// (0, 0, dz) and pointing up (sign +1) or down (-1). Appends to `m`.
inline void append_cone(Mesh& m, int n, double sign, int apex_index) {
  const int base = static_cast<int>(m.V.rows());
  Eigen::MatrixXd V(m.V.rows() + n + 1, 3);
  V.topRows(m.V.rows()) = m.V;
  for (int i = 0; i < n; ++i) {
    const double a = 2.0 * M_PI * i / n;
    V.row(base + i) << std::cos(a), std::sin(a), sign;
  }
  V.row(base + n) << 0, 0, sign;  // cap centre
  Eigen::MatrixXi F(m.F.rows() + 2 * n, 3);
  F.topRows(m.F.rows()) = m.F;
  for (int i = 0; i < n; ++i) {
    const int a = base + i, b = base + (i + 1) % n;
    const Eigen::Index r = m.F.rows() + 2 * i;
    if (sign > 0) {
      F.row(r) << apex_index, b, a;
      F.row(r + 1) << base + n, a, b;
    } else {
      F.row(r) << apex_index, a, b;
      F.row(r + 1) << base + n, b, a;
    }
  }
  m.V = V;
  m.F = F;
}

inline void write_text(const std::filesystem::path& p, const std::string& s) {
  std::ofstream(p, std::ios::binary) << s;
}

inline std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

}  // namespace dragd3d::test
