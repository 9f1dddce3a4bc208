// ROI sub-mesh extraction: index maps both ways, the boundary shared with the rest of the mesh,
// boundary faces, and keeping only the components that hold the handles.
#include "dragd3d/geometry/submesh.h"

#include <gtest/gtest.h>

#include <set>

#include "dragd3d/core/error.h"
#include "geometry_fixtures.h"

namespace dragd3d {
namespace {

TEST(SubMesh, IndexMapsAndBoundaryOnAGrid) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(6, 6, V, F);
  // ROI: the cells with x < 0.5 (3 columns of cells), i.e. faces whose centroid x < 0.5.
  std::vector<int> faces;
  for (int f = 0; f < F.rows(); ++f)
    if ((V(F(f, 0), 0) + V(F(f, 1), 0) + V(F(f, 2), 0)) / 3 < 0.5) faces.push_back(f);
  const SubMesh s = extract_submesh(V, F, faces);
  EXPECT_EQ(s.F.rows(), 36);
  EXPECT_EQ(s.V.rows(), 4 * 7);
  for (int i = 0; i < s.V.rows(); ++i) {
    EXPECT_EQ(s.vertex_from_full[s.vertex_to_full[i]], i);
    EXPECT_EQ(s.V.row(i), V.row(s.vertex_to_full[i]));
  }
  for (int i = 0; i < s.F.rows(); ++i)
    for (int c = 0; c < 3; ++c) EXPECT_EQ(s.vertex_to_full[s.F(i, c)], F(s.face_to_full[i], c));
  int outside = 0;
  for (int v = 0; v < V.rows(); ++v) outside += s.vertex_from_full[v] < 0;
  EXPECT_EQ(outside, V.rows() - s.V.rows());
  // The seam is the column x = 0.5: 7 vertices.
  ASSERT_EQ(s.boundary_vertices.size(), 7u);
  for (int b : s.boundary_vertices) EXPECT_DOUBLE_EQ(s.V(b, 0), 0.5);
  for (int f : s.boundary_faces) {
    bool touches = false;
    for (int c = 0; c < 3; ++c) touches |= s.V(s.F(f, c), 0) == 0.5;
    EXPECT_TRUE(touches);
  }
  // Every face in the x ∈ [1/3, 1/2] column of cells touches the seam: 2·6 = 12... plus the
  // faces of the column before whose corner lies on it: none (cells are 1/6 wide).
  EXPECT_EQ(s.boundary_faces.size(), 12u);
  EXPECT_EQ(s.dropped_components, 0);
}

TEST(SubMesh, KeepsOnlyTheComponentWithTheHandles) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(6, 1, V, F);
  // Faces of cells 0 and 4, 5: two components within the ROI.
  const std::vector<int> faces = {0, 1, 8, 9, 10, 11};
  const SubMesh s = extract_submesh(V, F, faces, {9});
  EXPECT_EQ(s.F.rows(), 4);
  EXPECT_EQ(s.dropped_components, 1);
  std::set<int> kept(s.face_to_full.data(), s.face_to_full.data() + s.face_to_full.size());
  EXPECT_EQ(kept, (std::set<int>{8, 9, 10, 11}));
}

TEST(SubMesh, Errors) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(2, 2, V, F);
  EXPECT_THROW(extract_submesh(V, F, {}), InvalidInput);
  try {
    extract_submesh(V, F, {0, 99});
    FAIL();
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("region face [1] = 99 is out of range (mesh has 8 faces)"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(extract_submesh(V, F, {0, 1}, {5}), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
