// Meshes made in code for tests and benchmarks: grids, spheres, midpoint subdivision.
#pragma once

#include <Eigen/Core>

namespace dragd3d::test {

/// A (nx+1)×(ny+1) grid of the unit square in the z = 0 plane, 2·nx·ny triangles, ccw.
void grid_mesh(int nx, int ny, Eigen::MatrixXd& V, Eigen::MatrixXi& F);

/// A closed octahedron subdivided `levels` times (8·4^levels faces) and projected onto the unit
/// sphere, outward ccw.
void sphere_mesh(int levels, Eigen::MatrixXd& V, Eigen::MatrixXi& F);

/// One 1→4 midpoint subdivision (no smoothing; shared edges get one midpoint).
void subdivide_midpoint(Eigen::MatrixXd& V, Eigen::MatrixXi& F);

}  // namespace dragd3d::test
