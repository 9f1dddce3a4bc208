// The Edit: finite differences through the whole chain parameters → M → Poisson → vertices →
// losses, and the chair case geometry-only (handle error, untouched vertices outside the ROI,
// flips, stretch-only and rigidity-mask behaviour).
#include "dragd3d/deform/edit.h"

#include <gtest/gtest.h>

#include "dragd3d/core/error.h"
#include <torch/torch.h>

#include <chrono>
#include <cstdio>
#include <cstring>
#include <map>

#include "deform_test_util.h"
#include "dragd3d/deform/edit_spec.h"
#include "dragd3d/deform/rotation6d.h"
#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"
#include "support/gradcheck.h"

namespace dragd3d {
namespace {

using test::flatten;
using test::perturbed;
using test::unflatten;

void check_chain(Edit& edit, const char* what, double scale = 0.05) {
  const DeformParameters p0 = perturbed(edit.parameters(), scale, 7);
  const at::Tensor x0 = flatten(p0);
  test::GradcheckOptions o;
  o.max_entries = 150;
  o.rtol = 1e-5;
  using Pick = at::Tensor (*)(const Edit::LossTensors&);
  const std::pair<const char*, Pick> terms[] = {
      {"user", [](const Edit::LossTensors& l) { return l.user; }},
      {"reg", [](const Edit::LossTensors& l) { return l.reg; }},
      {"boundary", [](const Edit::LossTensors& l) { return l.boundary; }},
      {"total", [](const Edit::LossTensors& l) { return l.total; }},
  };
  for (const auto& [name, pick] : terms) {
    if (std::string(name) == "boundary" && edit.roi().boundary_vertices.empty()) continue;  // constant 0
    const auto r = test::gradcheck([&](const torch::Tensor& x) { return pick(edit.losses(unflatten(x, p0))); }, x0, o);
    EXPECT_LT(r.rel_error, 1e-5) << what << " / " << name << ": " << r.report;
    EXPECT_GT(r.max_abs_numeric, 0) << what << " / " << name << " has no gradient";
  }
}

TEST(EditChain, GradcheckSoftBoundary) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  EditSettings s = test::grid_edit_settings(V, F);
  Edit edit(V, F, s);
  ASSERT_GT(edit.roi().boundary_vertices.size(), 0u);
  check_chain(edit, "soft/l2");
}

TEST(EditChain, GradcheckHardSquaredFreeRigid) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  {
    EditSettings s = test::grid_edit_settings(V, F);
    s.boundary = BoundaryMode::Hard;
    s.reg_norm = RegNorm::Squared;
    s.rigid_faces = {s.region_faces[0], s.region_faces[1], s.region_faces[2]};
    s.weights.mode = DeformMode::Stretch;
    Edit edit(V, F, s);
    check_chain(edit, "hard/squared/stretch/rigid");
  }
  {
    EditSettings s = test::grid_edit_settings(V, F);
    s.parameterisation = Parameterisation::Free;
    Edit edit(V, F, s);
    check_chain(edit, "free");
  }
}

TEST(EditChain, GradcheckWholeMeshWithTranslation) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  EditSettings s;
  s.normalisation = bounding_box_normalisation(V);
  SurfaceHandle h;
  h.face = 3;
  h.barycentric = Eigen::Vector3d(0.3, 0.3, 0.4);
  h.target = Eigen::Vector3d(0.5, 1.5, 0.2);
  s.handles.push_back(h);
  Edit edit(V, F, s);
  ASSERT_TRUE(edit.has_translation());
  EXPECT_TRUE(edit.roi().boundary_vertices.empty());
  check_chain(edit, "whole mesh");
  EXPECT_THROW(
      {
        EditSettings hs = s;
        hs.boundary = BoundaryMode::Hard;
        Edit bad(V, F, hs);
      },
      InvalidInput);
}

// Optimiser::AdanProx logs the same objective as Adan (the step's terms at the same parameters)
// and lands boundary faces exactly on the identity, where the kink of L_bd's ‖s_f − s_I‖ holds
// them; Adan's gradient steps never land there (they jump across it).
TEST(EditOptimiser, ProximalStepKeepsTheObjectiveAndLandsOnTheKink) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(10, 10, V, F);
  EditSettings s = test::grid_edit_settings(V, F, 0.35);
  EXPECT_EQ(s.optimiser, Optimiser::AdanProx);  // the default
  Edit prox(V, F, s);
  s.optimiser = Optimiser::Adan;
  Edit adan(V, F, s);
  const LossTerms a0 = adan.step(), p0 = prox.step();
  EXPECT_NEAR(p0.total, a0.total, 1e-13 * a0.total);
  EXPECT_NEAR(p0.reg, a0.reg, 1e-13);
  EXPECT_NEAR(p0.boundary, a0.boundary, 1e-13);
  for (int i = 0; i < 300; ++i) prox.step(), adan.step();
  auto at_identity = [](Edit& e) {
    const at::Tensor S = e.parameters().stretch.detach();
    int count = 0;
    for (int f : e.roi().boundary_faces) {
      bool same = true;
      for (int k = 0; k < 6; ++k) same &= S[f][k].item<double>() == kIdentityStretch6d[k];
      count += same;
    }
    return count;
  };
  const int p_id = at_identity(prox), a_id = at_identity(adan);
  std::printf("boundary faces exactly at the identity stretch after 301 steps: adan_prox %d, adan %d of %zu\n", p_id,
              a_id, prox.roi().boundary_faces.size());
  EXPECT_GT(p_id, 0);
  EXPECT_EQ(a_id, 0);
  // The objective the step logs is the one losses() differentiates.
  const LossTerms e = prox.evaluate();
  EXPECT_NEAR(e.total, prox.losses(prox.parameters(), false).total.item<double>(), 1e-12 * e.total);
  EXPECT_THROW(parse_optimiser("sgd"), InvalidInput);
  EXPECT_EQ(parse_optimiser(to_string(Optimiser::Adan)), Optimiser::Adan);
  EXPECT_EQ(parse_optimiser(to_string(Optimiser::AdanProx)), Optimiser::AdanProx);
}

TEST(Edit, IdentityStartReproducesInputAndRejectsBadHandles) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(6, 6, V, F);
  EditSettings s = test::grid_edit_settings(V, F);
  Edit edit(V, F, s);
  EXPECT_LT((edit.vertices() - V).cwiseAbs().maxCoeff(), 1e-12);
  EXPECT_EQ(edit.flipped_faces(), 0);
  const LossTerms t = edit.evaluate();
  EXPECT_NEAR(t.reg, 0.0, 1e-12);
  EXPECT_NEAR(t.boundary, 0.0, 1e-20);
  EXPECT_GT(t.user, 0);
  EditSettings bad = s;
  bad.handles[0].face = 0;  // a corner face, outside the central region
  EXPECT_THROW(Edit(V, F, bad), InvalidInput);
  bad = s;
  bad.device = "cuda";
  if (!torch::cuda::is_available()) {
    EXPECT_THROW(Edit(V, F, bad), InvalidInput);
  }
}

TEST(Edit, WholeMeshTranslationMovesFreely) {
  // A pure translation target on a closed sphere: the translation parameter takes it exactly.
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(2, V, F);
  EditSettings s;
  s.normalisation = bounding_box_normalisation(V);
  for (int f : {0, 40, 90}) {
    SurfaceHandle h;
    h.face = f;
    h.barycentric = Eigen::Vector3d(1, 1, 1) / 3;
    for (int c = 0; c < 3; ++c) h.target += V.row(F(f, c)).transpose() / 3;
    h.target += Eigen::Vector3d(0.3, 0, 0);
    s.handles.push_back(h);
  }
  s.learning_rate = 0.02;
  Edit edit(V, F, s);
  for (int i = 0; i < 600; ++i) edit.step();
  EXPECT_LT(edit.evaluate().max_handle_error, 0.01);
  EXPECT_NEAR(edit.parameters().translation[0].item<double>() / s.normalisation.scale, 0.3, 0.01);
}

// ---- the paper's ablations (§4): vertex displacements, no regulariser -------------------------

TEST(EditAblation, VertexDisplacementGradientsAndBoundary) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  for (BoundaryMode mode : {BoundaryMode::Soft, BoundaryMode::Hard}) {
    EditSettings s = test::grid_edit_settings(V, F);
    s.parameterisation = Parameterisation::Vertex;
    s.boundary = mode;
    Edit edit(V, F, s);
    const int64_t n = edit.roi().V.rows();
    ASSERT_EQ(edit.parameters().displacement.sizes(), (at::IntArrayRef{n, 3}));
    EXPECT_FALSE(edit.has_translation());
    EXPECT_THROW(edit.face_rotations(), InvalidInput);
    // V = V_rest + D: L_user's and L_bd's gradients against finite differences.
    const DeformParameters p0 = perturbed(edit.parameters(), 0.05, 3);
    test::GradcheckOptions o;
    o.max_entries = 150;
    o.rtol = 1e-5;
    const auto user = test::gradcheck([&](const torch::Tensor& x) { return edit.losses(unflatten(x, p0)).user; },
                                      flatten(p0), o);
    EXPECT_LT(user.rel_error, 1e-5) << user.report;
    EXPECT_GT(user.max_abs_numeric, 0);
    const Edit::LossTensors l = edit.losses(p0);
    EXPECT_EQ(l.reg.item<double>(), 0.0);  // eq. (geo_reg) has no R, S here
    if (mode == BoundaryMode::Soft) {
      const auto bd = test::gradcheck([&](const torch::Tensor& x) { return edit.losses(unflatten(x, p0)).boundary; },
                                      flatten(p0), o);
      EXPECT_LT(bd.rel_error, 1e-5) << bd.report;
      EXPECT_GT(l.boundary.item<double>(), 0);
    } else {
      EXPECT_EQ(l.boundary.item<double>(), 0.0);  // held boundary vertices: exactly at rest
    }
    for (int i = 0; i < 400; ++i) edit.step();
    const Eigen::MatrixXd R = edit.vertices();
    EXPECT_LT(edit.evaluate().max_handle_error_pct, 1.0);
    std::vector<char> in_roi(V.rows(), 0);
    for (int v : edit.roi().vertex_to_full) in_roi[v] = 1;
    for (Eigen::Index v = 0; v < V.rows(); ++v) {
      if (!in_roi[v]) {
        EXPECT_EQ(R.row(v), V.row(v)) << "vertex " << v << " outside the region moved";
      }
    }
    if (mode == BoundaryMode::Hard)
      for (int b : edit.roi().boundary_vertices) {
        const int v = edit.roi().vertex_to_full[b];
        EXPECT_EQ(R.row(v), V.row(v)) << "held boundary vertex " << v << " moved";
      }
  }
  EXPECT_EQ(parse_parameterisation("vertex"), Parameterisation::Vertex);
  EXPECT_EQ(to_string(Parameterisation::Vertex), "vertex");
}

TEST(EditAblation, RegulariserOffRemovesLReg) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::grid_mesh(8, 8, V, F);
  EditSettings s = test::grid_edit_settings(V, F);
  Edit with(V, F, s);
  s.regulariser = false;
  Edit without(V, F, s);
  const DeformParameters p = perturbed(with.parameters(), 0.05, 11);
  const Edit::LossTensors a = with.losses(p), b = without.losses(p);
  EXPECT_GT(a.reg.item<double>(), 0);
  EXPECT_EQ(b.reg.item<double>(), 0.0);
  EXPECT_EQ(b.user.item<double>(), a.user.item<double>());
  EXPECT_EQ(b.boundary.item<double>(), a.boundary.item<double>());
  EXPECT_NEAR(b.total.item<double>(), a.total.item<double>() - a.reg.item<double>(), 1e-12);
  for (int i = 0; i < 50; ++i) without.step();
  EXPECT_EQ(without.evaluate().reg, 0.0);
}

// ---- the chair case (../shared/cases/chair), geometry-only, 2000 iterations -------------------

struct ChairRun {
  LossTerms final_terms;
  Eigen::MatrixXd V;
  int flips = 0;
  double mean_R_dev = 0, mean_S_dev_masked = 0;
  double seconds = 0;
};

const std::filesystem::path kChairDir = test::shared_dir().empty() ? "" : test::shared_dir() / "cases" / "chair";

std::vector<int> chair_mask(const Mesh& mesh, const ResolvedEdit& r) {
  // Back-rest faces near the handles: every ROI face with a corner within 0.08 of a handle.
  std::vector<int> mask;
  for (int f : r.settings.region_faces)
    for (int c = 0; c < 3; ++c) {
      bool near = false;
      for (const auto& p : r.handle_points) near |= (mesh.V.row(mesh.F(f, c)).transpose() - p).norm() < 0.08;
      if (near) {
        mask.push_back(f);
        break;
      }
    }
  return mask;
}

ChairRun run_chair_uncached(DeformMode mode, bool with_mask) {
  const EditSpec spec = parse_edit_spec(kChairDir / "edit.json");
  const Mesh mesh = read_mesh(spec.mesh);
  ResolvedEdit r = resolve_edit_spec(spec, mesh);
  r.settings.weights.mode = mode;
  if (with_mask) r.settings.rigid_faces = chair_mask(mesh, r);
  Edit edit(mesh.V, mesh.F, r.settings);
  const auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 2000; ++i) edit.step();
  ChairRun out;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.final_terms = edit.evaluate();
  out.V = edit.vertices();
  out.flips = edit.flipped_faces();
  const at::Tensor R = edit.face_rotations(), S = edit.face_stretches();
  const at::Tensor I = torch::eye(3, torch::kFloat64);
  out.mean_R_dev = (R - I).flatten(1).norm(2, {1}).mean().item<double>();
  const std::vector<int> measured = chair_mask(mesh, r);
  double sum = 0;
  int count = 0;
  for (int f : measured) {
    const int local = edit.roi().face_from_full[f];
    if (local < 0) continue;
    sum += (S[local] - I).norm().item<double>();
    ++count;
  }
  out.mean_S_dev_masked = count ? sum / count : 0;
  return out;
}

// Each configuration runs once per test process (several tests compare the same runs).
const ChairRun& run_chair(DeformMode mode, bool with_mask) {
  static std::map<std::pair<int, bool>, ChairRun> cache;
  const auto key = std::make_pair(static_cast<int>(mode), with_mask);
  auto it = cache.find(key);
  if (it == cache.end()) it = cache.emplace(key, run_chair_uncached(mode, with_mask)).first;
  return it->second;
}

TEST(ChairEdit, DefaultWeights2000Iterations) {
  DRAGD3D_REQUIRE_DATA(kChairDir / "edit.json", "chair case");
  const EditSpec spec = parse_edit_spec(kChairDir / "edit.json");
  const Mesh mesh = read_mesh(spec.mesh);
  const ResolvedEdit r = resolve_edit_spec(spec, mesh);
  const ChairRun& run = run_chair(DeformMode::Default, false);
  std::printf("[chair] default: max handle error %.5g (%.3f%% of diagonal), flips %d, %.2f s (%.0f it/s)\n",
              run.final_terms.max_handle_error, run.final_terms.max_handle_error_pct, run.flips, run.seconds,
              2000 / run.seconds);
  EXPECT_LE(run.final_terms.max_handle_error_pct, 2.0);
  EXPECT_EQ(run.flips, 0);
  std::vector<char> in_roi(mesh.num_vertices(), 0);
  for (int f : r.settings.region_faces)
    for (int c = 0; c < 3; ++c) in_roi[mesh.F(f, c)] = 1;
  int moved_outside = 0, moved_inside = 0;
  for (int v = 0; v < mesh.num_vertices(); ++v) {
    bool same = true;
    for (int k = 0; k < 3; ++k) same &= std::memcmp(&run.V(v, k), &mesh.V(v, k), sizeof(double)) == 0;
    if (!in_roi[v] && !same) ++moved_outside;
    if (in_roi[v] && !same) ++moved_inside;
  }
  EXPECT_EQ(moved_outside, 0);
  EXPECT_GT(moved_inside, 100);
}

TEST(ChairEdit, StretchOnlyInhibitsRotation) {
  DRAGD3D_REQUIRE_DATA(kChairDir / "edit.json", "chair case");
  const ChairRun& def = run_chair(DeformMode::Default, false);
  const ChairRun& str = run_chair(DeformMode::Stretch, false);
  std::printf("[chair] mean |R-I| over ROI faces: default %.5g, stretch %.5g (ratio %.4f); stretch handle error %.3f%%\n",
              def.mean_R_dev, str.mean_R_dev, str.mean_R_dev / def.mean_R_dev, str.final_terms.max_handle_error_pct);
  EXPECT_LE(str.mean_R_dev, def.mean_R_dev / 10);
}

TEST(ChairEdit, RigidityMaskKeepsMaskedFacesUnstretched) {
  DRAGD3D_REQUIRE_DATA(kChairDir / "edit.json", "chair case");
  const ChairRun& without = run_chair(DeformMode::Default, false);
  const ChairRun& with = run_chair(DeformMode::Default, true);
  std::printf("[chair] mean |S-I| over masked faces: without mask %.5g, with mask %.5g (ratio %.4f); "
              "handle error with mask %.3f%%\n",
              without.mean_S_dev_masked, with.mean_S_dev_masked, with.mean_S_dev_masked / without.mean_S_dev_masked,
              with.final_terms.max_handle_error_pct);
  EXPECT_LE(with.mean_S_dev_masked, without.mean_S_dev_masked / 5);
  EXPECT_EQ(with.flips, 0);
}

}  // namespace
}  // namespace dragd3d
