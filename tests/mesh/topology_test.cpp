// Topology and validation on meshes with analytic answers, and on the CGAL property meshes.
#include "dragd3d/mesh/topology.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/validate.h"
#include "mesh/mesh_test_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

using test::cube_mesh;
using test::disc_mesh;

TEST(Topology, CubeIsOneClosedManifoldComponent) {
  const Mesh m = cube_mesh();
  int n = 0;
  connected_components(m.F, &n);
  EXPECT_EQ(n, 1);
  EXPECT_TRUE(boundary_loops(m.F).empty());
  EXPECT_TRUE(non_manifold_edges(m.F).empty());
  EXPECT_TRUE(non_manifold_vertices(m.F, 8).empty());
  EXPECT_EQ(edge_topology(m.F).E.rows(), 18);  // V - E + F = 2
  const Eigen::MatrixXi TT = face_adjacency(m.F);
  for (int f = 0; f < 12; ++f)
    for (int k = 0; k < 3; ++k) {
      const int g = TT(f, k);
      ASSERT_GE(g, 0);
      // g shares the edge (F(f,k), F(f,k+1)) and lists f back.
      EXPECT_TRUE((TT.row(g).array() == f).any());
    }
  const MeshReport r = validate_mesh(m);
  EXPECT_TRUE(r.clean()) << r.summary();
  EXPECT_EQ(r.num_boundary_loops, 0);
  EXPECT_NO_THROW(check_mesh_usable(m, "cube"));
}

TEST(Topology, DiscHasOneOrderedBoundaryLoop) {
  const Mesh m = disc_mesh(7);
  const auto loops = boundary_loops(m.F);
  ASSERT_EQ(loops.size(), 1u);
  ASSERT_EQ(loops[0].size(), 7u);
  // Follows the faces' (ccw) orientation: 1, 2, ..., 7 up to a rotation.
  const auto& L = loops[0];
  for (size_t i = 0; i < L.size(); ++i) EXPECT_EQ(L[(i + 1) % L.size()], 1 + L[i] % 7);
  EXPECT_TRUE(non_manifold_vertices(m.F, 8).empty());
  const MeshReport r = validate_mesh(m);
  EXPECT_TRUE(r.clean()) << r.summary();
  EXPECT_EQ(r.num_boundary_loops, 1);
  EXPECT_EQ(r.num_boundary_edges, 7);
}

TEST(Topology, ThreeSeparateTrianglesAreThreeComponents) {
  Mesh m;
  m.V.resize(9, 3);
  for (int i = 0; i < 3; ++i) m.V.middleRows(3 * i, 3) << 2.0 * i, 0, 0, 2.0 * i + 1, 0, 0, 2.0 * i, 1, 0;
  m.F.resize(3, 3);
  m.F << 0, 1, 2, 3, 4, 5, 6, 7, 8;
  int n = 0;
  const Eigen::VectorXi c = connected_components(m.F, &n);
  EXPECT_EQ(n, 3);
  EXPECT_EQ(c, Eigen::Vector3i(0, 1, 2));
  EXPECT_EQ(boundary_loops(m.F).size(), 3u);
  const MeshReport r = validate_mesh(m);
  ASSERT_NE(r.find("multiple_components"), nullptr);
  EXPECT_EQ(r.find("multiple_components")->count, 3);
  EXPECT_NO_THROW(check_mesh_usable(m, "three"));
  EXPECT_THROW(check_mesh_usable(m, "three", {.allow_multiple_components = false}), TopologyError);
}

TEST(Topology, ThreeTrianglesOnOneEdgeMakeANonManifoldEdge) {
  Mesh m;
  m.V.resize(5, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1;
  m.F.resize(3, 3);
  m.F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  const auto e = non_manifold_edges(m.F);
  ASSERT_EQ(e.size(), 1u);
  EXPECT_EQ(e[0][0], 0);
  EXPECT_EQ(e[0][1], 1);
  const Eigen::MatrixXi TT = face_adjacency(m.F);
  EXPECT_EQ(TT(0, 0), -1);  // no single face across a 3-face edge
  const auto nb = face_neighbours(m.F);
  EXPECT_EQ(nb[0], (std::vector<int>{1, 2}));
  const MeshReport r = validate_mesh(m);
  ASSERT_NE(r.find("non_manifold_edges"), nullptr);
  EXPECT_EQ(r.find("non_manifold_edges")->first, (std::vector<int>{0, 1}));
  EXPECT_THROW(check_mesh_usable(m, "fan"), TopologyError);
}

TEST(Topology, TwoConesSharingATipMakeANonManifoldVertex) {
  Mesh m;
  m.V = Eigen::RowVector3d(0, 0, 0);
  test::append_cone(m, 6, +1.0, 0);
  test::append_cone(m, 6, -1.0, 0);
  EXPECT_TRUE(non_manifold_edges(m.F).empty());
  EXPECT_EQ(non_manifold_vertices(m.F, static_cast<int>(m.V.rows())), std::vector<int>{0});
  int n = 0;
  connected_components(m.F, &n);
  EXPECT_EQ(n, 2);  // edge-connected: the tip alone does not join them
  EXPECT_TRUE(boundary_loops(m.F).empty());
  EXPECT_THROW(check_mesh_usable(m, "cones"), TopologyError);
}

TEST(Topology, DuplicatesDegeneraciesAndNonFinite) {
  Mesh m = cube_mesh();
  m.V.conservativeResize(10, 3);
  m.V.row(8) = m.V.row(3);                        // duplicate position, unreferenced
  m.V.row(9) << std::nan(""), 0, 0;               // non-finite, unreferenced
  m.F.conservativeResize(14, 3);
  m.F.row(12) << 2, 0, 1;                         // same vertex set as face 0, other orientation
  m.F.row(13) << 0, 1, 1;                         // repeated corner: zero area
  EXPECT_EQ(duplicate_faces(m.F), (std::vector<std::array<int, 2>>{{0, 12}}));
  EXPECT_EQ(zero_area_faces(m.V, m.F), std::vector<int>{13});
  EXPECT_EQ(duplicate_vertices(m.V), (std::vector<std::vector<int>>{{3, 8}}));
  EXPECT_EQ(non_finite_vertices(m.V), std::vector<int>{9});
  EXPECT_EQ(unreferenced_vertices(m.F, 10), (std::vector<int>{8, 9}));
  const MeshReport r = validate_mesh(m);
  for (const char* id : {"duplicate_faces", "zero_area_faces", "duplicate_vertices", "non_finite_coordinates",
                         "unreferenced_vertices"})
    EXPECT_NE(r.find(id), nullptr) << id << " missing from: " << r.summary();
  EXPECT_THROW(check_mesh_usable(m, "broken"), InvalidInput);  // NaN comes first
}

TEST(Topology, ZeroAreaIsScaleInvariant) {
  for (double s : {1e-8, 1.0, 1e8}) {
    Mesh m;
    m.V.resize(4, 3);
    m.V << 0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1e-3, 0;
    m.V *= s;
    m.F.resize(2, 3);
    m.F << 0, 1, 2, 0, 1, 3;  // collinear, and a thin but proper triangle
    EXPECT_EQ(zero_area_faces(m.V, m.F), std::vector<int>{0}) << "scale " << s;
  }
}

TEST(Topology, CgalPropertyMeshesAreSingleComponentManifolds) {
  const auto dir = test::cgal_mesh_dir();
  DRAGD3D_REQUIRE_DATA(dir, "CGAL demo meshes");
  for (const std::string& name : test::cgal_property_meshes()) {
    SCOPED_TRACE(name);
    const Mesh m = read_mesh(dir / name);
    const MeshReport r = validate_mesh(m);
    EXPECT_GE(r.num_faces, 500);
    EXPECT_EQ(r.num_components, 1);
    EXPECT_EQ(r.find("non_manifold_edges"), nullptr);
    EXPECT_EQ(r.find("non_manifold_vertices"), nullptr);
    EXPECT_EQ(r.find("zero_area_faces"), nullptr);
    EXPECT_EQ(r.find("duplicate_faces"), nullptr);
    EXPECT_EQ(r.find("non_finite_coordinates"), nullptr);
    EXPECT_NO_THROW(check_mesh_usable(m, name, {.allow_multiple_components = false}));
    std::cout << name << ": " << r.num_vertices << " vertices, " << r.num_faces << " faces, "
              << r.num_boundary_loops << " boundary loops; " << r.summary() << "\n";
  }
}

}  // namespace
}  // namespace dragd3d
