// CGAL's self-intersection test as dragd3d calls it: shared edges and vertices are not
// intersections, a crossing pair is reported once as (i, j) with i < j, zero-area faces are
// counted apart, and a mesh CGAL's halfedge structure cannot hold is a TopologyError.
#include "dragd3d/metrics/self_intersections.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

TEST(SelfIntersections, ClosedSphereHasNone) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  int degenerate = -1;
  EXPECT_TRUE(self_intersecting_face_pairs(V, F, &degenerate).empty());
  EXPECT_EQ(degenerate, 0);
}

TEST(SelfIntersections, CrossingPairReportedOnceInOrder) {
  Eigen::MatrixXd V(9, 3);
  // Face 0: a far-away triangle; face 1 in z = 0; face 2 vertical through face 1.
  V << 5, 5, 5, 6, 5, 5, 5, 6, 5,  //
      0, 0, 0, 1, 0, 0, 0, 1, 0,   //
      0.25, -0.5, -0.5, 0.25, 1.0, -0.5, 0.25, 0.25, 0.5;
  Eigen::MatrixXi F(3, 3);
  F << 0, 1, 2, 6, 7, 8, 3, 4, 5;  // the crossing faces are 1 and 2, listed "backwards"
  const auto pairs = self_intersecting_face_pairs(V, F);
  ASSERT_EQ(pairs.size(), 1u);
  EXPECT_EQ(pairs[0], (std::array<int, 2>{1, 2}));
}

TEST(SelfIntersections, ZeroAreaFaceIsCountedNotPaired) {
  Eigen::MatrixXd V(6, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0,  //
      3, 0, 0, 4, 0, 0, 5, 0, 0;   // collinear
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 3, 4, 5;
  int degenerate = -1;
  EXPECT_TRUE(self_intersecting_face_pairs(V, F, &degenerate).empty());
  EXPECT_EQ(degenerate, 1);
}

TEST(SelfIntersections, NonManifoldEdgeIsTopologyError) {
  Eigen::MatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 0, -1, 0, 0, 0, 1;
  Eigen::MatrixXi F(3, 3);
  F << 0, 1, 2, 1, 0, 3, 0, 1, 4;  // three faces on edge (0, 1)
  EXPECT_THROW(self_intersecting_face_pairs(V, F), TopologyError);
  Eigen::MatrixXi bad(1, 3);
  bad << 0, 1, 7;
  EXPECT_THROW(self_intersecting_face_pairs(V, bad), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
