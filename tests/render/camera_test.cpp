// Camera convention (DESIGN §1.6, §1.7): the chair case's screen handles pick the faces and
// barycentrics of its edit.json; look-at/perspective properties; random and canonical views.
#include "dragd3d/render/camera.h"
#include "dragd3d/core/error.h"

#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "render/render_test_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

nlohmann::json read_json(const std::filesystem::path& p) {
  std::ifstream in(p);
  return nlohmann::json::parse(in);
}

TEST(Camera, ChairScreenHandlesPickTheCaseFaces) {
  const auto dir = test::shared_dir() / "cases" / "chair";
  DRAGD3D_REQUIRE_DATA(dir / "edit_screen.json", "chair case");
  const auto screen = read_json(dir / "edit_screen.json");
  const auto edit = read_json(dir / "edit.json");
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::read_obj_vf(dir / "mesh.obj", V, F);
  ASSERT_EQ(F.rows(), 5542);
  Normalisation n;
  for (int k = 0; k < 3; ++k) n.center(k) = screen["normalisation"]["center"][k].get<double>();
  n.scale = screen["normalisation"]["scale"].get<double>();
  const Eigen::MatrixXd Vn = apply_normalisation(V, n);
  const auto& rv = screen["reference_view"];
  Camera cam;
  cam.elevation_deg = rv["elevation_deg"];
  cam.azimuth_deg = rv["azimuth_deg"];
  cam.distance = rv["distance"];
  cam.fov_deg = rv["fov_deg"];
  cam.width = cam.height = rv["resolution"];
  for (int k = 0; k < 3; ++k) cam.up(k) = rv["up"][k].get<double>();

  ASSERT_EQ(screen["handles"].size(), 2u);
  const int expected_faces[2] = {4897, 3921};
  for (int h = 0; h < 2; ++h) {
    const int x = screen["handles"][h]["screen"][0], y = screen["handles"][h]["screen"][1];
    const SurfacePick pick = pick_surface_point(Vn, F, cam, x, y);
    EXPECT_EQ(pick.face, expected_faces[h]) << "handle " << h;
    EXPECT_EQ(pick.face, edit["handles"][h]["face"].get<int>());
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(pick.barycentric(k), edit["handles"][h]["barycentric"][k].get<double>(), 1e-3) << "handle " << h;
    // The case's target is the target click unprojected at the handle's NDC depth (no half-pixel).
    const double tx = screen["handles"][h]["target_screen"][0], ty = screen["handles"][h]["target_screen"][1];
    const Eigen::Vector3d target_n = unproject_ndc(cam, tx / (cam.width / 2.0) - 1, ty / (cam.height / 2.0) - 1,
                                                   pick.ndc_depth);
    const Eigen::Vector3d target = target_n / n.scale + n.center;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(target(k), edit["handles"][h]["target"][k].get<double>(), 2e-3);
    const Eigen::Vector3d src = pick.point / n.scale + n.center;
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(src(k), edit["handles"][h]["source_position"][k].get<double>(), 1e-3);
  }
}

TEST(Camera, LookAtAndPerspectiveProperties) {
  Camera cam;
  cam.elevation_deg = 30;
  cam.azimuth_deg = 40;
  cam.distance = 4;
  const Eigen::Vector3d e = cam.eye();
  EXPECT_NEAR(e.norm(), 4.0, 1e-12);
  EXPECT_NEAR(e.y(), 4.0 * std::sin(30 * M_PI / 180), 1e-12);
  // The origin projects to the image centre; the eye maps to the camera-space origin.
  EXPECT_NEAR(project_to_ndc(cam, Eigen::Vector3d::Zero()).head<2>().norm(), 0.0, 1e-12);
  EXPECT_NEAR((cam.view() * e.homogeneous()).head<3>().norm(), 0.0, 1e-12);
  // World up (+y) appears towards row 0 (NDC y < 0) because up = (0, −1, 0).
  EXPECT_LT(project_to_ndc(cam, Eigen::Vector3d(0, 0.5, 0)).y(), 0.0);
  // Near and far planes map to NDC z = −1 and +1.
  const Eigen::Vector3d dir = -e.normalized();
  EXPECT_NEAR(project_to_ndc(cam, e + cam.near * dir).z(), -1.0, 1e-9);
  EXPECT_NEAR(project_to_ndc(cam, e + cam.far * dir).z(), 1.0, 1e-9);
  // unproject ∘ project = identity.
  const Eigen::Vector3d p(0.3, -0.2, 0.4);
  const Eigen::Vector3d q = project_to_ndc(cam, p);
  EXPECT_NEAR((unproject_ndc(cam, q.x(), q.y(), q.z()) - p).norm(), 0.0, 1e-9);
  // The vertical fov: a point at the top edge of the frustum at distance d is at NDC |y| = 1.
  const Camera c0;
  const double h = 3.0 * std::tan(30 * M_PI / 180);
  Camera flat = c0;
  flat.elevation_deg = 0;
  EXPECT_NEAR(std::abs(project_to_ndc(flat, Eigen::Vector3d(0, h * 0.5, 1.5)).y()), 1.0, 1e-9);
}

TEST(Camera, RandomViewsFollowTheReleasedDistribution) {
  RandomViewSampler a(7), b(7), c(8);
  const auto va = a.sample(4000), vb = b.sample(4000), vc = c.sample(1);
  double mean_el = 0, mean_az = 0, mean_d = 0;
  for (size_t i = 0; i < va.size(); ++i) {
    EXPECT_EQ(va[i].azimuth_deg, vb[i].azimuth_deg);
    EXPECT_GE(va[i].azimuth_deg, -180.0);
    EXPECT_LT(va[i].azimuth_deg, 180.0);
    EXPECT_GE(va[i].elevation_deg, 0.0);
    EXPECT_LE(va[i].elevation_deg, 90.0);
    EXPECT_GE(va[i].distance, 3.0);
    EXPECT_LE(va[i].distance, 5.0);
    EXPECT_EQ(va[i].fov_deg, 60.0);
    mean_el += va[i].elevation_deg / va.size();
    mean_az += va[i].azimuth_deg / va.size();
    mean_d += va[i].distance / va.size();
  }
  EXPECT_NE(va[0].azimuth_deg, vc[0].azimuth_deg);
  EXPECT_NEAR(mean_el, 90.0 / 6.0, 0.6);  // E[Beta(1,5)] = 1/6
  EXPECT_NEAR(mean_az, 0.0, 4.0);
  EXPECT_NEAR(mean_d, 4.0, 0.05);
}

TEST(Camera, CanonicalAndTurntableViews) {
  const auto v = canonical_views("front,side,back,top", 256);
  ASSERT_EQ(v.size(), 4u);
  EXPECT_EQ(v[0].azimuth_deg, 0);
  EXPECT_EQ(v[1].azimuth_deg, 90);
  EXPECT_EQ(v[2].azimuth_deg, -180);
  EXPECT_GT(v[3].elevation_deg, 80);
  EXPECT_EQ(v[3].width, 256);
  EXPECT_NO_THROW(v[3].view_projection());
  EXPECT_THROW(canonical_view("left"), InvalidInput);
  const auto t = turntable_views(8);
  ASSERT_EQ(t.size(), 8u);
  EXPECT_EQ(t[4].azimuth_deg, -180);
  EXPECT_EQ(t[1].azimuth_deg, 45);
}

}  // namespace
}  // namespace dragd3d
