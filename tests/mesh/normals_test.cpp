// recompute_normals (mesh/normals.h) and weld_vertices (mesh/weld.h) on meshes built in the test:
// smooth, flat, hard-edged and deduplicated normals of a bent mesh against each face's own normal
// and their area-weighted means, quads kept as one normal, and welds at and beyond the tolerance.
#include "dragd3d/mesh/normals.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/weld.h"

namespace dragd3d {
namespace {

Eigen::Vector3d face_normal(const Mesh& m, Eigen::Index f) {
  const Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
  return (b - a).cross(c - a);
}

// Two triangles sharing the edge 1-2 in the plane z = 0, then folded: vertex 3 lifted.
Mesh two_triangles() {
  Mesh m;
  m.V.resize(4, 3);
  m.V << 0, 0, 0, 1, 0, 0, 0, 1, 0, 1, 1, 0;
  m.F.resize(2, 3);
  m.F << 0, 1, 2, 1, 3, 2;
  return m;
}

TEST(RecomputeNormals, SmoothNormalsAreAreaWeightedMeansOfTheBentFaces) {
  Mesh m = two_triangles();
  m.N = Eigen::MatrixXd::Zero(4, 3);
  m.N.col(2).setOnes();
  m.FN = m.F;  // per vertex
  m.V(3, 2) = 1;
  recompute_normals(m);
  ASSERT_EQ(m.N.rows(), 4);
  EXPECT_EQ(m.FN, m.F);
  const Eigen::Vector3d n0 = face_normal(m, 0), n1 = face_normal(m, 1);
  EXPECT_LT((m.N.row(0).transpose() - n0.normalized()).norm(), 1e-15);
  EXPECT_LT((m.N.row(3).transpose() - n1.normalized()).norm(), 1e-15);
  EXPECT_LT((m.N.row(1).transpose() - (n0 + n1).normalized()).norm(), 1e-15);  // shared: |n| is 2·area
}

TEST(RecomputeNormals, FlatNormalsAreEachFacesOwnAndSharedOnesAreSplit) {
  Mesh m = two_triangles();
  // One normal (0, 0, 1) shared by both faces, as exporters deduplicate flat normals.
  m.N = Eigen::RowVector3d(0, 0, 1);
  m.FN = Eigen::MatrixXi::Zero(2, 3);
  m.V(3, 2) = 1;
  recompute_normals(m);
  ASSERT_EQ(m.N.rows(), 2);  // split: the faces no longer agree
  EXPECT_EQ(m.FN.row(0), Eigen::RowVector3i(0, 0, 0));
  EXPECT_EQ(m.FN.row(1), Eigen::RowVector3i(1, 1, 1));
  EXPECT_LT((m.N.row(0).transpose() - face_normal(m, 0).normalized()).norm(), 1e-15);
  EXPECT_LT((m.N.row(1).transpose() - face_normal(m, 1).normalized()).norm(), 1e-15);
}

TEST(RecomputeNormals, AFlatQuadKeepsOneNormalAndHardEdgesStayHard) {
  Mesh quad = two_triangles();
  quad.face_polygon = Eigen::VectorXi::Zero(2);  // both triangles are the file's one quad
  quad.polygon_sizes = {4};
  quad.N = Eigen::RowVector3d(0, 0, 1);
  quad.FN = Eigen::MatrixXi::Zero(2, 3);
  quad.V(3, 2) = 0.2;
  recompute_normals(quad);
  ASSERT_EQ(quad.N.rows(), 1);  // one normal for the file's quad
  EXPECT_LT((quad.N.row(0).transpose() - (face_normal(quad, 0) + face_normal(quad, 1)).normalized()).norm(), 1e-15);

  // Smooth with a hard edge: vertex 1 has one normal per face (a crease), vertex 0/2/3 one each.
  Mesh hard = two_triangles();
  hard.V(3, 2) = 1;
  hard.N = Eigen::MatrixXd::Zero(5, 3);
  hard.FN.resize(2, 3);
  hard.FN << 0, 1, 2, 4, 3, 2;  // vertex 1: normal 1 in face 0, normal 4 in face 1
  recompute_normals(hard);
  ASSERT_EQ(hard.N.rows(), 5);
  EXPECT_LT((hard.N.row(1).transpose() - face_normal(hard, 0).normalized()).norm(), 1e-15);
  EXPECT_LT((hard.N.row(4).transpose() - face_normal(hard, 1).normalized()).norm(), 1e-15);
  EXPECT_LT((hard.N.row(2).transpose() - (face_normal(hard, 0) + face_normal(hard, 1)).normalized()).norm(), 1e-15);
}

TEST(RecomputeNormals, MeshesWithoutNormalsAndUnusedNormalsAreLeftAlone) {
  Mesh m = two_triangles();
  recompute_normals(m);
  EXPECT_EQ(m.N.rows(), 0);
  m.N = Eigen::MatrixXd::Constant(5, 3, 0.5);
  m.FN = m.F;
  m.FN(0, 0) = -1;  // a corner without a normal
  recompute_normals(m);
  EXPECT_EQ(m.N.row(4), Eigen::RowVector3d::Constant(0.5));  // used by no corner
  EXPECT_EQ(m.FN(0, 0), -1);
}

TEST(Weld, CoincidentVerticesJoinTheirLowestNumberedPartner) {
  Eigen::MatrixXd V(6, 3);
  V << 0, 0, 0, 1, 0, 0, 0, 1, 0,  // triangle A
      1, 0, 0, 0, 1, 0, 1, 1e-9, 0;  // triangle B: 3 = 1 exactly, 4 = 2, 5 near 1 (1e-9 away)
  Eigen::MatrixXi F(2, 3);
  F << 0, 1, 2, 3, 5, 4;
  EXPECT_TRUE(is_triangle_soup(F));
  const WeldResult exact = weld_vertices(V, F, 0.0);
  EXPECT_EQ(exact.merged, 2);
  EXPECT_EQ(exact.representative, (Eigen::VectorXi(6) << 0, 1, 2, 1, 2, 5).finished());
  const WeldResult near = weld_vertices(V, F, 1e-6);
  EXPECT_EQ(near.merged, 3);
  EXPECT_EQ(near.F.row(1), Eigen::RowVector3i(1, 1, 2));  // 5 joins 1: this face collapses
  EXPECT_FALSE(is_triangle_soup(exact.F));
  EXPECT_THROW(weld_vertices(V, F, -1.0), Error);
}

}  // namespace
}  // namespace dragd3d
