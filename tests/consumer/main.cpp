// The consumer project's program: writes a grid OBJ, loads it through dragd3d's reader, drags one
// corner upwards for 50 geometry-only iterations through dragd3d::Edit and checks that the handle
// moved most of the way to its target. Exit 0 when it did.
//   consumer WORKDIR
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "dragd3d/deform/edit.h"
#include "dragd3d/mesh/mesh_io.h"

int main(int argc, char** argv) {
  if (argc != 2) {
    std::fprintf(stderr, "usage: consumer WORKDIR\n");
    return 2;
  }
  const std::filesystem::path obj = std::filesystem::path(argv[1]) / "grid.obj";
  const int n = 8;  // (n+1)² vertices, 2n² triangles on the unit square
  {
    std::ofstream out(obj);
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) out << "v " << double(i) / n << ' ' << double(j) / n << " 0\n";
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        const int a = j * (n + 1) + i + 1, b = a + 1, c = a + n + 1, d = c + 1;
        out << "f " << a << ' ' << b << ' ' << d << "\nf " << a << ' ' << d << ' ' << c << '\n';
      }
  }
  const dragd3d::Mesh mesh = dragd3d::read_mesh(obj);

  // The last cell's first triangle has the corner (1, 1) as its third corner; drag it up by 0.3.
  dragd3d::EditSettings settings;
  dragd3d::SurfaceHandle handle;
  handle.face = mesh.num_faces() - 2;
  handle.barycentric = {0, 0, 1};
  const Eigen::Vector3d start = mesh.V.row(mesh.F(handle.face, 2)).transpose();
  handle.target = start + Eigen::Vector3d(0, 0, 0.3);
  settings.handles = {handle};
  dragd3d::Edit edit(mesh.V, mesh.F, settings);
  double first = 0, last = 0;
  for (int it = 0; it < 50; ++it) {
    const dragd3d::LossTerms terms = edit.step();
    (it == 0 ? first : last) = terms.max_handle_error;
  }
  const Eigen::MatrixXd V = edit.vertices();
  const Eigen::Vector3d moved = edit.handle_positions().row(0).transpose();
  std::printf("handle error %.4f -> %.4f; handle z %.4f (target %.4f)\n", first, last, moved.z(),
              handle.target.z());
  if (!(last < 0.5 * first) || !(moved.z() > 0.1)) {
    std::fprintf(stderr, "consumer: the handle did not move towards its target\n");
    return 1;
  }
  return 0;
}
