// The Edit's fold guard, pins and regions of several components (issue 35): a drag that folds
// the released code's model folds nothing with the guard (every accepted iterate, not only the
// last), the guard's terms pass finite differences through the whole chain, an edit that never
// nears a fold is the same with and without it (up to rounding); a zero-offset handle is held exactly; two
// painted areas with a handle each are both edited.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <cmath>

#include "deform_test_util.h"
#include "dragd3d/deform/edit.h"
#include "support/gradcheck.h"
#include "support/mesh_gen.h"

namespace dragd3d {
namespace {

// An n×n grid of the unit square; the region is the disc of radius 0.3 around the centre and the
// handle at the centre face is pulled in the plane by `pull` along x: the faces ahead of it are
// squeezed, which the released model meets by folding them over.
EditSettings squeeze_settings(const Eigen::MatrixXd& V, const Eigen::MatrixXi& F, double pull) {
  EditSettings s = test::grid_edit_settings(V, F, 0.3);
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  for (int c = 0; c < 3; ++c) p += s.handles[0].barycentric[c] * V.row(F(s.handles[0].face, c)).transpose();
  s.handles[0].target = p + Eigen::Vector3d(pull, 0, 0);
  return s;
}

TEST(FoldGuard, ASqueezeThatFoldsTheReleasedModelFoldsNothingWithTheGuard) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(16, 16, V, F);
  EditSettings s = squeeze_settings(V, F, 0.22);
  s.fold_guard = false;
  Edit released(V, F, s);
  for (int i = 0; i < 600; ++i) released.step();
  const int released_flips = released.flipped_faces();
  ASSERT_GT(released_flips, 0) << "the case must fold without the guard";

  s.fold_guard = true;
  Edit guarded(V, F, s);
  ASSERT_TRUE(guarded.fold_guard());
  int halvings = 0;
  for (int i = 0; i < 600; ++i) {
    halvings += guarded.step().refused_halvings;
    ASSERT_EQ(guarded.flipped_faces(), 0) << "iteration " << i + 1;  // every accepted iterate
  }
  const LossTerms t = guarded.evaluate();
  std::cout << "released: " << released_flips << " flipped faces, handle error "
            << released.evaluate().max_handle_error_pct << " %; guarded: 0 flipped, " << t.max_handle_error_pct
            << " %, " << halvings << " step halvings\n";
  EXPECT_LT(t.max_handle_error_pct, 2.0);
}

TEST(FoldGuard, ChainGradientsMatchFiniteDifferencesInsideTheBarrier) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  Edit edit(V, F, test::grid_edit_settings(V, F));
  // Far from the identity, so that faces and creases are inside their barriers.
  const DeformParameters p0 = test::perturbed(edit.parameters(), 0.45, 11);
  const Edit::LossTensors l = edit.losses(p0);
  ASSERT_GT(l.fold_stats.active_faces + l.fold_stats.active_creases, 3) << "the point must reach into the barrier";
  ASSERT_GT(l.fold.item<double>(), 0);
  test::GradcheckOptions o;
  o.max_entries = 200;
  o.rtol = 1e-5;
  o.eps = 1e-7;
  const at::Tensor x0 = test::flatten(p0);
  for (const bool total : {false, true}) {
    const auto r = test::gradcheck(
        [&](const at::Tensor& x) {
          const Edit::LossTensors f = edit.losses(test::unflatten(x, p0));
          return total ? f.total : f.fold;
        },
        x0, o);
    EXPECT_LT(r.rel_error, 1e-5) << (total ? "total" : "fold") << ": " << r.report;
    EXPECT_GT(r.max_abs_numeric, 0);
  }
}

TEST(FoldGuard, AnEditThatNeverNearsAFoldIsTheSameWithAndWithoutIt) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(10, 10, V, F);
  EditSettings s = squeeze_settings(V, F, 0.02);
  Edit with(V, F, s);
  s.fold_guard = false;
  Edit without(V, F, s);
  for (int i = 0; i < 200; ++i) {
    const LossTerms a = with.step();
    without.step();
    ASSERT_EQ(a.fold_active_faces + a.fold_active_creases, 0) << "iteration " << i + 1;
  }
  // The same up to the rounding of L_bd's reference (the solved rest pose with the guard, the
  // rest positions without: 1e-16 apart), which Adan's normalised steps carry to ~1e-4 here.
  EXPECT_LE((with.vertices() - without.vertices()).cwiseAbs().maxCoeff(), 1e-3);
}

TEST(Pins, APinAloneMovesNothingAndAddsNoLoss) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  EditSettings s = test::grid_edit_settings(V, F);
  s.handles[0].target = Eigen::Vector3d::Zero();  // the handle's target is its own rest point: a pin
  for (int c = 0; c < 3; ++c)
    s.handles[0].target += s.handles[0].barycentric[c] * V.row(F(s.handles[0].face, c)).transpose();
  Edit edit(V, F, s);
  const LossTerms t0 = edit.evaluate();
  EXPECT_LE(t0.total, 1e-30);
  double worst_reg = 0;
  for (int i = 0; i < 100; ++i) worst_reg = std::max(worst_reg, edit.step().reg);
  EXPECT_LE(worst_reg, 1e-30);
  EXPECT_LE((edit.vertices() - V).cwiseAbs().maxCoeff(), 1e-9);
}

TEST(Pins, APinHoldsItsCornersWhileAnotherHandleDrags) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(12, 12, V, F);
  EditSettings s = test::grid_edit_settings(V, F, 0.4);
  // A vertex pin at a region face 0.2 from the dragged centre.
  int pin_face = -1;
  for (int f : s.region_faces) {
    const Eigen::Vector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))).transpose() / 3.0;
    if (std::abs(c.x() - 0.7) < 0.05 && std::abs(c.y() - 0.5) < 0.05) pin_face = f;
  }
  ASSERT_GE(pin_face, 0);
  SurfaceHandle pin;
  pin.face = pin_face;
  pin.barycentric = Eigen::Vector3d(1, 0, 0);
  pin.target = V.row(F(pin_face, 0)).transpose();
  s.handles.push_back(pin);
  Edit edit(V, F, s);
  for (int i = 0; i < 400; ++i) edit.step();
  const Eigen::MatrixXd R = edit.vertices();
  EXPECT_LE((R.row(F(pin_face, 0)) - V.row(F(pin_face, 0))).norm(), 1e-9);
  EXPECT_LT(edit.evaluate().max_handle_error_pct, 2.0);  // the drag still reaches its target
  // Giving the pin a target releases it: it moves there from now on.
  std::vector<Eigen::Vector3d> targets = {s.handles[0].target, pin.target + Eigen::Vector3d(0, 0, 0.1)};
  edit.set_targets(targets);
  for (int i = 0; i < 400; ++i) edit.step();
  EXPECT_GT((edit.vertices().row(F(pin_face, 0)) - V.row(F(pin_face, 0))).norm(), 0.05);
}

TEST(Components, TwoPaintedAreasWithAHandleEachAreBothEdited) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(16, 16, V, F);
  const Eigen::Vector3d centres[2] = {{0.28, 0.5, 0}, {0.72, 0.5, 0}};
  for (BoundaryMode mode : {BoundaryMode::Soft, BoundaryMode::Hard}) {
    EditSettings s;
    s.normalisation = bounding_box_normalisation(V);
    s.boundary = mode;
    for (const Eigen::Vector3d& centre : centres) {
      int best = -1;
      double best_d = 1e9;
      for (int f = 0; f < F.rows(); ++f) {
        const Eigen::Vector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))).transpose() / 3.0;
        const double d = (c - centre).norm();
        if (d < 0.17) s.region_faces.push_back(f);
        if (d < best_d) best_d = d, best = f;
      }
      SurfaceHandle h;
      h.face = best;
      h.barycentric = Eigen::Vector3d(1, 1, 1) / 3;
      for (int c = 0; c < 3; ++c) h.target += V.row(F(best, c)).transpose() / 3;
      h.target += Eigen::Vector3d(0, 0, centre.x() < 0.5 ? 0.1 : -0.08);
      s.handles.push_back(h);
    }
    Edit edit(V, F, s);
    for (int i = 0; i < 800; ++i) edit.step();
    const LossTerms t = edit.evaluate();
    // Unedited, the handles would be 7 % of the diagonal from their targets.
    EXPECT_LT(t.max_handle_error_pct, 2.0) << (mode == BoundaryMode::Soft ? "soft" : "hard");
    const Eigen::MatrixXd R = edit.vertices();
    std::vector<char> in_region(V.rows(), 0);
    for (int f : s.region_faces)
      for (int c = 0; c < 3; ++c) in_region[F(f, c)] = 1;
    double outside = 0;
    for (Eigen::Index v = 0; v < V.rows(); ++v)
      if (!in_region[v]) outside = std::max(outside, (R.row(v) - V.row(v)).cwiseAbs().maxCoeff());
    EXPECT_EQ(outside, 0.0);
    EXPECT_EQ(edit.flipped_faces(), 0);
  }
}

}  // namespace
}  // namespace dragd3d
