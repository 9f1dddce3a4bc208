// Meshes the geometry tests run their properties on: the six CGAL demo meshes, the chair case,
// each also scaled by 1e8 and 1e-8.
#pragma once

#include <gtest/gtest.h>

#include <Eigen/Core>
#include <string>
#include <vector>

#include "support/mesh_gen.h"

namespace dragd3d::test {

struct PropertyMesh {
  std::string name;  // file name (for messages)
  std::string path;  // empty = not available (test skips)
  double scale = 1;  // applied to V after loading
};

/// The 6 CGAL meshes and the chair × scales {1, 1e8, 1e-8}.
std::vector<PropertyMesh> property_meshes();

/// Loads the mesh (V scaled) or skips the calling test when its file is absent.
bool load_property_mesh(const PropertyMesh& p, Eigen::MatrixXd& V, Eigen::MatrixXi& F);

}  // namespace dragd3d::test
