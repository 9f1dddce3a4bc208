// Forward renderer against analytic images: a flat and a textured quad, antialiased coverage, a
// cube (coverage and Lambert colours), depth order of interpenetrating triangles, a watertight
// ~100k-face sphere, and the chair's silhouette against the case's reference render.
#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <deque>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dragd3d/render/camera.h"
#include "dragd3d/render/image_io.h"
#include "dragd3d/render/rasterize.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/render/shade.h"
#include "render/render_fixtures.h"
#include "render/render_test_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

constexpr double kInvPi = 0.31830988618379067154;

RenderOptions lit(double ambient) {
  RenderOptions o;
  o.ambient = ambient;
  return o;
}

double face_id(const at::Tensor& rast, int y, int x) { return rast[0][y][x][3].item<double>(); }

TEST(RenderForward, FlatQuadCoverageAndLambertColours) {
  c10::AutoGradMode no_grad(false);
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::quad(-0.5, 0.4, -0.3, 0.6, 0.0, V, F);
  const Camera cam = test::front_camera(64);
  const RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  const RenderResult r = render_full(mesh, {cam}, lit(0.1));
  ASSERT_EQ(r.image.sizes(), (at::IntArrayRef{1, 64, 64, 3}));
  int inside_count = 0, checked_colours = 0;
  std::vector<int> inside(64 * 64, 0);
  for (int y = 0; y < 64; ++y)
    for (int x = 0; x < 64; ++x) {
      Eigen::Vector3d o, d;
      test::pixel_ray(cam, x, y, o, d);
      const Eigen::Vector3d hit = o + (-o.z() / d.z()) * d;
      const double margin = std::min({hit.x() + 0.5, 0.4 - hit.x(), hit.y() + 0.3, 0.6 - hit.y()});
      inside[y * 64 + x] = margin > 0;
      if (std::abs(margin) < 1e-3) continue;
      EXPECT_EQ(face_id(r.rast, y, x) > 0, margin > 0) << "pixel " << x << "," << y;
      inside_count += margin > 0;
    }
  EXPECT_GT(inside_count, 200);
  for (int y = 1; y < 63; ++y)
    for (int x = 1; x < 63; ++x) {
      if (!(inside[y * 64 + x] && inside[y * 64 + x - 1] && inside[y * 64 + x + 1] && inside[(y - 1) * 64 + x] &&
            inside[(y + 1) * 64 + x]))
        continue;
      Eigen::Vector3d o, d;
      test::pixel_ray(cam, x, y, o, d);
      const Eigen::Vector3d hit = o + (-o.z() / d.z()) * d;
      const double c = (cam.eye() - hit).normalized().z();
      const double expected = linear_to_srgb(0.5 * (0.1 + 5.0 * kInvPi * c));
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(r.image[0][y][x][k].item<double>(), expected, 1.0 / 255) << x << "," << y;
      ++checked_colours;
    }
  EXPECT_GT(checked_colours, 150);
  // Background pixels are exactly the background colour.
  EXPECT_EQ(r.image[0][0][0][0].item<double>(), 0.0);
}

// Bilinear reference with OBJ's v-up convention and GL_REPEAT.
double bilinear(const at::Tensor& tex, double u, double v, int c) {
  const int64_t Ht = tex.size(0), Wt = tex.size(1);
  const double x = u * Wt - 0.5, y = (1 - v) * Ht - 0.5;
  const double x0 = std::floor(x), y0 = std::floor(y), fx = x - x0, fy = y - y0;
  auto T = [&](int64_t i, int64_t j) {
    i = ((i % Ht) + Ht) % Ht;
    j = ((j % Wt) + Wt) % Wt;
    return tex[i][j][c].item<double>();
  };
  const int64_t i = static_cast<int64_t>(y0), j = static_cast<int64_t>(x0);
  return (1 - fx) * (1 - fy) * T(i, j) + fx * (1 - fy) * T(i, j + 1) + (1 - fx) * fy * T(i + 1, j) +
         fx * fy * T(i + 1, j + 1);
}

TEST(RenderForward, TexturedQuadMatchesBilinearSamplingOfTheAnalyticUVs) {
  c10::AutoGradMode no_grad(false);
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::quad(-0.7, 0.6, -0.5, 0.8, 0.1, V, F);
  const Camera cam = test::front_camera(80);
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  at::manual_seed(3);
  mesh.texture = at::rand({5, 7, 3}, at::kDouble);
  mesh.UV = at::tensor({0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0}, at::kDouble).reshape({4, 2});
  mesh.FUV = mesh.F.clone();
  RenderOptions o;
  o.ambient = 1.0;
  o.light_power = 0.0;  // unlit: the image is the albedo
  const RenderResult r = render_full(mesh, {cam}, o);
  int checked = 0;
  for (int y = 1; y < 79; ++y)
    for (int x = 1; x < 79; ++x) {
      bool all_in = true;
      Eigen::Vector3d hit;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) {
          Eigen::Vector3d o2, d;
          test::pixel_ray(cam, x + dx, y + dy, o2, d);
          const Eigen::Vector3d h = o2 + ((0.1 - o2.z()) / d.z()) * d;
          all_in = all_in && h.x() > -0.7 && h.x() < 0.6 && h.y() > -0.5 && h.y() < 0.8;
          if (dx == 0 && dy == 0) hit = h;
        }
      if (!all_in) continue;
      const double u = (hit.x() + 0.7) / 1.3, v = (hit.y() + 0.5) / 1.3;
      for (int c = 0; c < 3; ++c) {
        const double expected = linear_to_srgb(bilinear(mesh.texture, u, v, c));
        EXPECT_NEAR(r.image[0][y][x][c].item<double>(), expected, 1e-6) << x << "," << y;
        EXPECT_NEAR(r.image[0][y][x][c].item<double>(), expected, 1.0 / 255);
      }
      ++checked;
    }
  EXPECT_GT(checked, 600);
}

TEST(RenderForward, MixedTexturedAndMaterialFacesAndVertexColours) {
  c10::AutoGradMode no_grad(false);
  // Two side-by-side quads: the left one textured (constant 0.25 texture), the right one with a
  // material colour (face_albedo); unlit, linear output, so each pixel is its albedo.
  Eigen::MatrixXd V(6, 3);
  V << -0.8, -0.4, 0, 0, -0.4, 0, 0, 0.4, 0, -0.8, 0.4, 0, 0.8, -0.4, 0, 0.8, 0.4, 0;
  Eigen::MatrixXi F(4, 3);
  F << 0, 1, 2, 0, 2, 3, 1, 4, 5, 1, 5, 2;
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  mesh.texture = at::full({2, 2, 3}, 0.25, at::kDouble);
  mesh.UV = at::zeros({6, 2}, at::kDouble);
  mesh.FUV = mesh.F.clone();
  mesh.face_textured = at::tensor({1, 1, 0, 0}, at::kLong).to(at::kBool);
  mesh.face_albedo.select(1, 0).fill_(0.9);
  RenderOptions o;
  o.ambient = 1.0;
  o.light_power = 0.0;
  o.srgb = false;
  const Camera cam = test::front_camera(64);
  RenderResult r = render_full(mesh, {cam}, o);
  // World +x appears on the image's left with this camera (up = (0, −1, 0)).
  const Eigen::Vector2d left = project_to_pixel(cam, Eigen::Vector3d(-0.4, 0, 0));
  const Eigen::Vector2d right = project_to_pixel(cam, Eigen::Vector3d(0.4, 0, 0));
  const auto px = [&](const Eigen::Vector2d& p, int c) {
    return r.image[0][static_cast<int>(p.y())][static_cast<int>(p.x())][c].item<double>();
  };
  for (int c = 0; c < 3; ++c) EXPECT_NEAR(px(left, c), 0.25, 1e-12);
  EXPECT_NEAR(px(right, 0), 0.9, 1e-12);
  EXPECT_NEAR(px(right, 1), 0.5, 1e-12);
  // Vertex colours multiply the albedo: the texture of textured faces, face_albedo of the others.
  mesh.vertex_colors = at::zeros({6, 3}, at::kDouble);
  mesh.vertex_colors.select(1, 2).fill_(0.6);
  mesh.vertex_colors.select(1, 0).fill_(0.5);
  r = render_full(mesh, {cam}, o);
  EXPECT_NEAR(px(left, 2), 0.25 * 0.6, 1e-12);
  EXPECT_NEAR(px(left, 1), 0.0, 1e-12);
  EXPECT_NEAR(px(right, 0), 0.9 * 0.5, 1e-12);
  EXPECT_NEAR(px(right, 2), 0.5 * 0.6, 1e-12);
  // No texture: the same product (per-pixel albedo), and with face_albedo 1 the colours alone.
  mesh.texture = at::Tensor();
  r = render_full(mesh, {cam}, o);
  EXPECT_NEAR(px(right, 0), 0.9 * 0.5, 1e-12);
  EXPECT_NEAR(px(right, 2), 0.5 * 0.6, 1e-12);
  mesh.face_albedo.fill_(1.0);
  r = render_full(mesh, {cam}, o);
  EXPECT_NEAR(px(right, 2), 0.6, 1e-12);
  EXPECT_NEAR(px(right, 0), 0.5, 1e-12);
}

// Coverage of a white quad on black (linear output, unlit): the antialiased value of each pixel
// approximates the area of the pixel square that the projected quad covers.
struct CoverageStats {
  double max_edge_error = 0, total = 0, analytic_total = 0;
};

CoverageStats coverage_stats(double angle_deg, int res) {
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::quad(-0.45, 0.5, -0.4, 0.35, 0.0, V, F);
  const Eigen::Matrix3d R = Eigen::AngleAxisd(angle_deg * M_PI / 180, Eigen::Vector3d::UnitZ()).toRotationMatrix();
  V = (V * R.transpose()).eval();
  const Camera cam = test::front_camera(res);
  RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  mesh.face_albedo.fill_(1.0);
  RenderOptions o;
  o.ambient = 1.0;
  o.light_power = 0.0;
  o.srgb = false;
  const at::Tensor img = render(mesh, {cam}, o).select(3, 0)[0];
  // Analytic coverage by 32×32 supersampling of the projected quad (a parallelogram: the quad
  // plane is parallel to the image plane, so the projection is affine).
  std::vector<Eigen::Vector2d> P;
  for (int i = 0; i < 4; ++i) P.push_back(project_to_pixel(cam, V.row(i).transpose()));
  auto inside = [&](double x, double y) {
    int sign = 0;
    for (int i = 0; i < 4; ++i) {
      const Eigen::Vector2d a = P[static_cast<size_t>(i)], b = P[static_cast<size_t>((i + 1) % 4)];
      const double e = (b.x() - a.x()) * (y - a.y()) - (b.y() - a.y()) * (x - a.x());
      const int s = e > 0 ? 1 : -1;
      if (sign == 0) sign = s;
      if (s != sign) return false;
    }
    return true;
  };
  CoverageStats st;
  const double* p = img.contiguous().data_ptr<double>();
  for (int y = 0; y < res; ++y)
    for (int x = 0; x < res; ++x) {
      double cov = 0;
      for (int sy = 0; sy < 32; ++sy)
        for (int sx = 0; sx < 32; ++sx) cov += inside(x + (sx + 0.5) / 32, y + (sy + 0.5) / 32) ? 1.0 / 1024 : 0.0;
      bool near_corner = false;
      for (const auto& c : P) near_corner = near_corner || (std::abs(c.x() - x - 0.5) < 1.5 && std::abs(c.y() - y - 0.5) < 1.5);
      if (!near_corner && std::abs(p[y * res + x] - cov) > 0.2 && std::getenv("DRAGD3D_DEBUG_AA"))
        std::printf("px %d %d ours %.3f cov %.3f id %g\n", x, y, p[y * res + x], cov, 0.0);
      if (!near_corner) st.max_edge_error = std::max(st.max_edge_error, std::abs(p[y * res + x] - cov));
      st.total += p[y * res + x];
      st.analytic_total += cov;
    }
  return st;
}

TEST(RenderForward, AntialiasedCoverageOfAxisAlignedEdgesIsExact) {
  c10::AutoGradMode no_grad(false);
  const CoverageStats st = coverage_stats(0.0, 64);
  // Exact up to the 32-sample quantisation of the reference along each axis (1/64).
  EXPECT_LT(st.max_edge_error, 1.0 / 64 + 1e-9);
  // The total includes the four corner pixels, where the separable filter is approximate.
  EXPECT_NEAR(st.total, st.analytic_total, 3e-3 * st.analytic_total);
}

TEST(RenderForward, AntialiasedCoverageOfSlantedEdgesIsClose) {
  c10::AutoGradMode no_grad(false);
  for (double angle : {17.0, 33.0, 45.0}) {
    const CoverageStats st = coverage_stats(angle, 64);
    // Separable edge antialiasing approximates the box filter: per-pixel errors stay well below
    // the 0.5 of an aliased image, and the total coverage is nearly exact.
    EXPECT_LT(st.max_edge_error, 0.15) << angle;
    std::printf("angle %.0f: max per-pixel coverage error %.3f, total %.3f vs %.3f\n", angle, st.max_edge_error, st.total, st.analytic_total);
    EXPECT_NEAR(st.total, st.analytic_total, 5e-3 * st.analytic_total) << angle;
  }
}

// Ray/box intersection: the entering face normal and distance, or false.
bool ray_box(const Eigen::Vector3d& o, const Eigen::Vector3d& d, double s, double& t_hit, Eigen::Vector3d& n) {
  double t0 = -1e30, t1 = 1e30;
  int axis = -1;
  for (int k = 0; k < 3; ++k) {
    double a = (-s - o(k)) / d(k), b = (s - o(k)) / d(k);
    if (a > b) std::swap(a, b);
    if (a > t0) {
      t0 = a;
      axis = k;
    }
    t1 = std::min(t1, b);
  }
  if (t0 > t1 || t1 < 0) return false;
  t_hit = t0;
  n = Eigen::Vector3d::Zero();
  n(axis) = o(axis) + t0 * d(axis) > 0 ? 1 : -1;
  return true;
}

TEST(RenderForward, CubeMatchesAnalyticCoverageAndFlatLambert) {
  c10::AutoGradMode no_grad(false);
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::cube(0.5, V, F);
  Camera cam;
  cam.elevation_deg = 25;
  cam.azimuth_deg = 35;
  cam.width = cam.height = 96;
  const RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
  RenderOptions o = lit(0.1);
  o.smooth_normals = false;
  const RenderResult r = render_full(mesh, {cam}, o);
  const int N = 96;
  std::vector<int> cls(N * N, -1);  // expected face class: −1 background, else 2·axis + (n > 0)
  std::vector<double> expected(N * N, 0.0);
  for (int y = 0; y < N; ++y)
    for (int x = 0; x < N; ++x) {
      Eigen::Vector3d org, d, n;
      test::pixel_ray(cam, x, y, org, d);
      double t;
      if (!ray_box(org, d, 0.5, t, n)) continue;
      int axis = 0;
      n.cwiseAbs().maxCoeff(&axis);
      cls[y * N + x] = 2 * axis + (n(axis) > 0);
      const Eigen::Vector3d hit = org + t * d;
      expected[y * N + x] = linear_to_srgb(0.5 * (0.1 + 5.0 * kInvPi * std::max(0.0, n.dot((cam.eye() - hit).normalized()))));
    }
  int covered = 0, coloured = 0;
  for (int y = 1; y < N - 1; ++y)
    for (int x = 1; x < N - 1; ++x) {
      const int c = cls[y * N + x];
      const bool uniform = cls[y * N + x - 1] == c && cls[y * N + x + 1] == c && cls[(y - 1) * N + x] == c &&
                           cls[(y + 1) * N + x] == c;
      if (!uniform) continue;
      EXPECT_EQ(face_id(r.rast, y, x) > 0, c >= 0) << x << "," << y;
      if (c < 0) continue;
      ++covered;
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(r.image[0][y][x][k].item<double>(), expected[y * N + x], 1.0 / 255);
      ++coloured;
    }
  EXPECT_GT(covered, 800);
  EXPECT_GT(coloured, 800);
}

TEST(RenderForward, InterpenetratingTrianglesShowTheNearerSurface) {
  c10::AutoGradMode no_grad(false);
  // T0 in z = 0; T1 in z = 0.6·x (they cross along x = 0). Listed both ways round.
  for (int order = 0; order < 2; ++order) {
    Eigen::MatrixXd V(6, 3);
    V << -0.8, -0.7, 0.0, 0.8, -0.7, 0.0, 0.0, 0.8, 0.0,  //
        -0.8, 0.7, -0.48, 0.8, 0.7, 0.48, 0.0, -0.8, 0.0;
    Eigen::MatrixXi F(2, 3);
    if (order == 0) F << 0, 1, 2, 3, 4, 5;
    else F << 3, 4, 5, 0, 1, 2;
    const Camera cam = test::front_camera(64);
    const RenderMesh mesh = make_render_mesh(V, F, at::kDouble);
    const RenderResult r = render_full(mesh, {cam}, lit(0.1));
    int checked = 0;
    for (int y = 0; y < 64; ++y)
      for (int x = 0; x < 64; ++x) {
        Eigen::Vector3d o, d;
        test::pixel_ray(cam, x, y, o, d);
        double best_t = 1e30;
        int best = -1;
        bool ambiguous = false;
        for (int f = 0; f < 2; ++f) {
          const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
          const Eigen::Vector3d nrm = (b - a).cross(c - a);
          const double t = nrm.dot(a - o) / nrm.dot(d);
          const Eigen::Vector3d h = o + t * d;
          // Barycentric inside test with a margin.
          const double A = nrm.norm();
          const double l0 = (c - b).cross(h - b).dot(nrm) / (A * A), l1 = (a - c).cross(h - c).dot(nrm) / (A * A);
          const double l2 = 1 - l0 - l1;
          const double m = std::min({l0, l1, l2});
          if (std::abs(m) < 1e-2) ambiguous = true;
          if (m <= 0) continue;
          if (std::abs(t - best_t) < 1e-2) ambiguous = true;
          if (t < best_t) {
            best_t = t;
            best = f;
          }
        }
        if (ambiguous) continue;
        EXPECT_EQ(static_cast<int>(face_id(r.rast, y, x)) - 1, best) << "order " << order << " pixel " << x << "," << y;
        if (best >= 0) {
          const Eigen::Vector3d ndc = project_to_ndc(cam, o + best_t * d);
          EXPECT_NEAR(r.rast[0][y][x][2].item<double>(), ndc.z(), 1e-9);
          ++checked;
        }
      }
    EXPECT_GT(checked, 400);
  }
}

// Background pixels not connected to the image border are holes in a closed surface.
int enclosed_background(const at::Tensor& rast_view) {
  const int H = static_cast<int>(rast_view.size(0)), W = static_cast<int>(rast_view.size(1));
  const at::Tensor id = rast_view.select(2, 3).contiguous().to(at::kFloat);
  const float* p = id.data_ptr<float>();
  std::vector<char> seen(static_cast<size_t>(H * W), 0);
  std::deque<int> q;
  for (int i = 0; i < H * W; ++i) {
    const int x = i % W, y = i / W;
    if ((x == 0 || y == 0 || x == W - 1 || y == H - 1) && p[i] == 0) {
      seen[static_cast<size_t>(i)] = 1;
      q.push_back(i);
    }
  }
  while (!q.empty()) {
    const int i = q.front();
    q.pop_front();
    const int x = i % W, y = i / W;
    const int nb[4][2] = {{x - 1, y}, {x + 1, y}, {x, y - 1}, {x, y + 1}};
    for (const auto& n : nb) {
      if (n[0] < 0 || n[1] < 0 || n[0] >= W || n[1] >= H) continue;
      const int j = n[1] * W + n[0];
      if (!seen[static_cast<size_t>(j)] && p[j] == 0) {
        seen[static_cast<size_t>(j)] = 1;
        q.push_back(j);
      }
    }
  }
  int holes = 0;
  for (int i = 0; i < H * W; ++i) holes += p[i] == 0 && !seen[static_cast<size_t>(i)];
  return holes;
}

TEST(RenderForward, ClosedSphereOf100kFacesIsWatertightAt512) {
  c10::AutoGradMode no_grad(false);
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::uv_sphere(0.9, 201, 250, V, F);
  ASSERT_EQ(F.rows(), 100000);
  std::vector<Camera> cams = {test::front_camera(512)};
  RandomViewSampler sampler(11);
  for (const Camera& c : sampler.sample(3)) {
    Camera c2 = c;
    c2.width = c2.height = 512;
    cams.push_back(c2);
  }
  for (auto dtype : {at::kFloat, at::kDouble}) {
    const at::Tensor Vt = test::eigen_to_tensor(V, dtype);
    const at::Tensor clip = transform_to_clip(Vt, camera_matrices(cams, dtype));
    const at::Tensor Ft = test::eigen_to_tensor(F.cast<double>(), at::kDouble).to(at::kLong);
    const at::Tensor rast = rasterize(clip, Ft, 512, 512);
    ASSERT_TRUE(at::isfinite(rast).all().item<bool>());
    for (size_t b = 0; b < cams.size(); ++b) {
      EXPECT_EQ(enclosed_background(rast[static_cast<int64_t>(b)]), 0) << "view " << b;
      // Covered area against the analytic silhouette (a disc of NDC radius tan(asin(r/d))/tan(fov/2)).
      const double alpha = std::asin(0.9 / cams[b].distance);
      const double R = std::tan(alpha) / std::tan(M_PI / 6) * 256;
      const double covered = (rast[static_cast<int64_t>(b)].select(2, 3) > 0).sum().item<double>();
      EXPECT_NEAR(covered, M_PI * R * R, 0.01 * M_PI * R * R) << "view " << b;
    }
  }
}

TEST(RenderForward, ChairSilhouetteMatchesTheReferenceRender) {
  const auto dir = test::shared_dir() / "cases" / "chair";
  DRAGD3D_REQUIRE_DATA(dir / "reference_view.png", "chair case");
  c10::AutoGradMode no_grad(false);
  std::ifstream in(dir / "edit_screen.json");
  const auto js = nlohmann::json::parse(in);
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::read_obj_vf(dir / "mesh.obj", V, F);
  Normalisation n;
  for (int k = 0; k < 3; ++k) n.center(k) = js["normalisation"]["center"][k].get<double>();
  n.scale = js["normalisation"]["scale"].get<double>();
  Camera cam;  // the reference view: elevation 15, azimuth 0, distance 3, fov 60, 512²
  const RenderResult r = render_full(make_render_mesh(apply_normalisation(V, n), F), {cam});
  const Image ref = read_png(dir / "reference_view.png");
  ASSERT_EQ(ref.width, 512);
  ASSERT_EQ(ref.height, 512);
  const at::Tensor ids = r.rast[0].select(2, 3).contiguous();
  const float* id = ids.data_ptr<float>();
  int both = 0, either = 0;
  for (int y = 0; y < 512; ++y)
    for (int x = 0; x < 512; ++x) {
      const std::uint8_t* p = ref.at(x, y);
      const bool marker = (p[0] > 150 && p[1] < 80 && p[2] < 80) || (p[2] > 150 && p[0] < 80 && p[1] < 80);
      if (marker) continue;  // the handle and target dots drawn on the reference
      const bool ref_in = p[0] + p[1] + p[2] > 0, ours = id[y * 512 + x] > 0;
      both += ref_in && ours;
      either += ref_in || ours;
    }
  const double iou = static_cast<double>(both) / either;
  EXPECT_GT(iou, 0.97) << "silhouette IoU " << iou;
  std::printf("chair silhouette IoU against reference_view.png: %.4f\n", iou);
}

}  // namespace
}  // namespace dragd3d
