// Edit::set_targets and Edit::restore_parameters: what the editor needs to move a target while an
// edit runs, and to carry the pose over when a handle is added.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include "deform_test_util.h"
#include "dragd3d/core/error.h"
#include "dragd3d/deform/edit.h"

namespace dragd3d {
namespace {

struct Grid {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  Grid() { test::grid_mesh(12, 12, V, F); }
};

TEST(EditTargets, NewTargetsContinueFromTheCurrentPose) {
  const Grid g;
  const EditSettings s = test::grid_edit_settings(g.V, g.F);
  Edit e(g.V, g.F, s);
  for (int i = 0; i < 100; ++i) e.step();
  const at::Tensor before = test::flatten(e.parameters()).clone();
  const Eigen::MatrixXd pose = e.vertices();
  const Eigen::Vector3d moved = s.handles[0].target + Eigen::Vector3d(-0.1, 0.05, -0.1);
  e.set_targets({moved});
  // Only L_user's data changed: the parameters, the pose and the iteration count are as they were.
  EXPECT_TRUE(torch::equal(test::flatten(e.parameters()), before));
  EXPECT_EQ(e.vertices(), pose);
  EXPECT_EQ(e.iteration(), 100);
  EXPECT_EQ(e.settings().handles[0].target, moved);
  // The handle error is now measured against the new target.
  const LossTerms t = e.evaluate();
  const Eigen::Vector3d p = e.handle_positions().row(0).transpose();
  EXPECT_NEAR(t.max_handle_error, (p - moved).norm(), 1e-12);
  for (int i = 0; i < 400; ++i) e.step();
  const double after = e.evaluate().max_handle_error;
  EXPECT_LT(after, 0.1 * t.max_handle_error) << "the edit did not follow the new target";
}

TEST(EditTargets, RejectsAWrongCountOrANonFiniteTarget) {
  const Grid g;
  Edit e(g.V, g.F, test::grid_edit_settings(g.V, g.F));
  EXPECT_THROW(e.set_targets({}), InvalidInput);
  EXPECT_THROW(e.set_targets({Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero()}), InvalidInput);
  EXPECT_THROW(e.set_targets({Eigen::Vector3d(0, std::nan(""), 0)}), InvalidInput);
}

TEST(EditTargets, RestoredParametersGiveTheSamePose) {
  const Grid g;
  const EditSettings s = test::grid_edit_settings(g.V, g.F);
  Edit a(g.V, g.F, s);
  for (int i = 0; i < 60; ++i) a.step();
  EditSettings s2 = s;
  SurfaceHandle extra = s.handles[0];
  extra.face = s.region_faces.front();
  s2.handles.push_back(extra);  // a handle added: same region, same parameters' shapes
  Edit b(g.V, g.F, s2);
  b.restore_parameters(a.parameters());
  EXPECT_EQ(b.vertices(), a.vertices());
  EXPECT_EQ(b.iteration(), 0);
  // Another region has other shapes.
  Edit c(g.V, g.F, test::grid_edit_settings(g.V, g.F, 0.2));
  EXPECT_THROW(c.restore_parameters(a.parameters()), InvalidInput);
}

}  // namespace
}  // namespace dragd3d
