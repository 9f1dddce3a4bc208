// The CGAL ARAP baseline: controls reach their targets, everything outside the region (and its
// fixed boundary) is bit-identical, a zero displacement leaves the mesh where it is, and the
// region really deforms smoothly toward the handle.
#include "dragd3d/baseline/arap.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

struct CapCase {
  Mesh mesh;
  std::vector<int> roi;
  int handle = -1;
};

/// A subdivided sphere with the region = faces with a corner within 0.8 of the north pole;
/// the handle is the vertex nearest the pole.
CapCase sphere_cap() {
  CapCase s;
  test::sphere_mesh(3, s.mesh.V, s.mesh.F);
  const Eigen::RowVector3d pole(0, 0, 1);
  for (int f = 0; f < s.mesh.num_faces(); ++f)
    for (int k = 0; k < 3; ++k)
      if ((s.mesh.V.row(s.mesh.F(f, k)) - pole).norm() < 0.8) {
        s.roi.push_back(f);
        break;
      }
  (s.mesh.V.rowwise() - pole).rowwise().squaredNorm().minCoeff(&s.handle);
  return s;
}

class ArapModes : public ::testing::TestWithParam<ArapMode> {};

TEST_P(ArapModes, HandleAtTargetOutsideUntouched) {
  const CapCase s = sphere_cap();
  Eigen::MatrixXd target = s.mesh.V.row(s.handle) + Eigen::RowVector3d(0.1, 0.05, 0.3);
  ArapOptions opt;
  opt.mode = GetParam();
  const Eigen::MatrixXd out = arap_deform(s.mesh, s.roi, {s.handle}, target, opt);
  EXPECT_LE((out.row(s.handle) - target).norm(), 1e-6);

  std::vector<char> in_roi(static_cast<size_t>(s.mesh.num_faces()), 0);
  for (int f : s.roi) in_roi[static_cast<size_t>(f)] = 1;
  std::vector<char> free_v(static_cast<size_t>(s.mesh.num_vertices()), 0), outside(free_v.size(), 0);
  for (int f = 0; f < s.mesh.num_faces(); ++f)
    for (int k = 0; k < 3; ++k) (in_roi[static_cast<size_t>(f)] ? free_v : outside)[static_cast<size_t>(s.mesh.F(f, k))] = 1;
  int moved = 0, untouched = 0;
  for (int v = 0; v < s.mesh.num_vertices(); ++v) {
    if (outside[static_cast<size_t>(v)]) {
      // Outside the region or on its boundary: exactly the input's bits.
      ASSERT_EQ(out(v, 0), s.mesh.V(v, 0)) << v;
      ASSERT_EQ(out(v, 1), s.mesh.V(v, 1)) << v;
      ASSERT_EQ(out(v, 2), s.mesh.V(v, 2)) << v;
      ++untouched;
    } else if ((out.row(v) - s.mesh.V.row(v)).norm() > 1e-4) {
      ++moved;
    }
  }
  EXPECT_GT(untouched, s.mesh.num_vertices() / 2);
  EXPECT_GT(moved, 10);  // the region follows the handle, not just the handle itself
  // Smooth falloff: free vertices move less than the handle, and in its direction on average.
  const Eigen::RowVector3d d = target - s.mesh.V.row(s.handle);
  double along = 0;
  for (int v = 0; v < s.mesh.num_vertices(); ++v)
    if (!outside[static_cast<size_t>(v)] && v != s.handle) {
      EXPECT_LE((out.row(v) - s.mesh.V.row(v)).norm(), d.norm() * 1.05) << v;
      along += (out.row(v) - s.mesh.V.row(v)).dot(d);
    }
  EXPECT_GT(along, 0.0);
  EXPECT_TRUE(out.allFinite());
}

TEST_P(ArapModes, ZeroDisplacementIsTheIdentity) {
  const CapCase s = sphere_cap();
  ArapOptions opt;
  opt.mode = GetParam();
  const Eigen::MatrixXd out = arap_deform(s.mesh, s.roi, {s.handle}, s.mesh.V.row(s.handle), opt);
  EXPECT_LE((out - s.mesh.V).cwiseAbs().maxCoeff(), 1e-9);
}

INSTANTIATE_TEST_SUITE_P(Cgal, ArapModes, ::testing::Values(ArapMode::SreArap, ArapMode::Arap));

TEST(Arap, ModesDiffer) {
  const CapCase s = sphere_cap();
  const Eigen::MatrixXd target = s.mesh.V.row(s.handle) + Eigen::RowVector3d(0.3, 0, 0.2);
  const Eigen::MatrixXd a = arap_deform(s.mesh, s.roi, {s.handle}, target, {ArapMode::Arap});
  const Eigen::MatrixXd b = arap_deform(s.mesh, s.roi, {s.handle}, target, {ArapMode::SreArap});
  EXPECT_GT((a - b).cwiseAbs().maxCoeff(), 1e-6);
}

TEST(Arap, BadInputsAreOneLineErrors) {
  const CapCase s = sphere_cap();
  const Eigen::MatrixXd t = s.mesh.V.row(s.handle);
  EXPECT_THROW(arap_deform(s.mesh, s.roi, {}, Eigen::MatrixXd(0, 3)), InvalidInput);
  EXPECT_THROW(arap_deform(s.mesh, s.roi, {s.mesh.num_vertices()}, t), InvalidInput);
  EXPECT_THROW(arap_deform(s.mesh, {s.mesh.num_faces()}, {s.handle}, t), InvalidInput);
  Eigen::MatrixXd nan_t = t;
  nan_t(0, 1) = std::nan("");
  EXPECT_THROW(arap_deform(s.mesh, s.roi, {s.handle}, nan_t), InvalidInput);
  // A control on the fixed boundary: the south pole region does not contain the north handle.
  int south = -1;
  (s.mesh.V.rowwise() - Eigen::RowVector3d(0, 0, -1)).rowwise().squaredNorm().minCoeff(&south);
  try {
    arap_deform(s.mesh, s.roi, {south}, s.mesh.V.row(south));
    ADD_FAILURE() << "accepted a control outside the region";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("not in the region"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace dragd3d
