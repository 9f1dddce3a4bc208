#include "geometry_fixtures.h"


#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"

namespace dragd3d::test {

std::vector<PropertyMesh> property_meshes() {
  std::vector<PropertyMesh> out;
  const auto cgal = cgal_mesh_dir();
  const auto shared = shared_dir();
  for (double scale : {1.0, 1e8, 1e-8}) {
    for (const auto& name : cgal_property_meshes())
      out.push_back({name, cgal.empty() ? "" : (cgal / name).string(), scale});
    out.push_back({"chair/mesh.obj", shared.empty() ? "" : (shared / "cases/chair/mesh.obj").string(), scale});
  }
  return out;
}

bool load_property_mesh(const PropertyMesh& p, Eigen::MatrixXd& V, Eigen::MatrixXi& F) {
  if (p.path.empty() || !std::filesystem::exists(p.path)) return false;
  const Mesh mesh = read_mesh(p.path);
  V = mesh.V * p.scale;
  F = mesh.F;
  return true;
}

}  // namespace dragd3d::test
