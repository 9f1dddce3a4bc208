// `dragd3d render` on the chair case: the contact sheet's size, that it is not blank, the red
// handle overlay at the first handle's projected pixel, the per-view PNGs, and bad input; and
// `--render-backend tensor` (the device-generic backend a GPU runs) against `cpu` on the
// project's example meshes.
#include <gtest/gtest.h>

#include <Eigen/Geometry>
#include <cmath>
#include <fstream>
#include <nlohmann/json.hpp>

#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

#define STB_IMAGE_STATIC
#define STB_IMAGE_IMPLEMENTATION
#include <stb/stb_image.h>

namespace dragd3d {
namespace {

struct Png {
  int w = 0, h = 0, c = 0;
  std::vector<unsigned char> px;
  const unsigned char* at(int x, int y) const { return px.data() + (static_cast<size_t>(y) * w + x) * c; }
};

Png load_png(const std::filesystem::path& p) {
  Png img;
  unsigned char* d = stbi_load(p.string().c_str(), &img.w, &img.h, &img.c, 3);
  if (!d) return img;
  img.c = 3;
  img.px.assign(d, d + static_cast<size_t>(img.w) * img.h * 3);
  stbi_image_free(d);
  return img;
}

// The reference camera convention (DESIGN §1.6), written out independently of render/camera.cpp:
// eye = d·(cos e·sin a, sin e, cos e·cos a), OpenGL look-at with up (0, −1, 0), perspective with
// vertical fov 60°, row 0 at NDC y = −1.
Eigen::Vector2d project(const Eigen::Vector3d& p, double elev_deg, double azim_deg, double dist, int res) {
  const double e = elev_deg * M_PI / 180, a = azim_deg * M_PI / 180;
  const Eigen::Vector3d eye = dist * Eigen::Vector3d(std::cos(e) * std::sin(a), std::sin(e), std::cos(e) * std::cos(a));
  const Eigen::Vector3d f = (-eye).normalized();
  const Eigen::Vector3d s = f.cross(Eigen::Vector3d(0, -1, 0)).normalized();
  const Eigen::Vector3d u = s.cross(f);
  const Eigen::Vector3d c(s.dot(p - eye), u.dot(p - eye), -f.dot(p - eye));
  const double fl = 1 / std::tan(M_PI / 6);
  const double nx = fl * c.x() / -c.z(), ny = fl * c.y() / -c.z();
  return {(nx + 1) * 0.5 * res, (ny + 1) * 0.5 * res};
}

TEST(RenderCli, ChairContactSheetWithOverlays) {
  const auto dir = test::shared_dir() / "cases" / "chair";
  DRAGD3D_REQUIRE_DATA(dir / "edit.json", "chair case");
  const auto tmp = test::temp_dir("render_cli_chair");
  const auto sheet = tmp / "sheet.png";
  const auto r = test::run_command(test::dragd3d_binary().string() + " render " + (dir / "mesh.obj").string() +
                                   " --spec " + (dir / "edit.json").string() +
                                   " --views front,side,back,top --res 256 --paper-distance --out " + sheet.string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Png img = load_png(sheet);
  // 4 tiles of 256² in a row, 4-pixel gaps around and between them.
  ASSERT_EQ(img.w, 4 * 256 + 5 * 4);
  ASSERT_EQ(img.h, 256 + 2 * 4);
  for (const char* v : {"front", "side", "back", "top"}) EXPECT_TRUE(std::filesystem::exists(tmp / (std::string("sheet_") + v + ".png"))) << v;

  // Not blank: a good share of pixels differs from the white background, in every tile.
  for (int t = 0; t < 4; ++t) {
    int non_white = 0;
    for (int y = 4; y < 260; ++y)
      for (int x = 4 + t * 260; x < 260 + t * 260; ++x) {
        const unsigned char* p = img.at(x, y);
        non_white += (p[0] < 235 || p[1] < 235 || p[2] < 235);
      }
    EXPECT_GT(non_white, 256 * 256 / 50) << "tile " << t;
  }

  // The first handle (face + barycentric in edit.json) is drawn red in the front tile.
  std::ifstream in(dir / "edit.json");
  const auto spec = nlohmann::json::parse(in);
  const Mesh mesh = read_mesh(dir / "mesh.obj");
  const int face = spec["handles"][0]["face"];
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k)
    point += spec["handles"][0]["barycentric"][k].get<double>() * mesh.V.row(mesh.F(face, k)).transpose();
  Eigen::Vector3d center;
  double scale;
  if (spec.contains("normalisation")) {
    for (int k = 0; k < 3; ++k) center(k) = spec["normalisation"]["center"][k];
    scale = spec["normalisation"]["scale"];
  } else {
    const Eigen::Vector3d lo = mesh.V.colwise().minCoeff(), hi = mesh.V.colwise().maxCoeff();
    center = (lo + hi) / 2;
    scale = 2 / (hi - lo).maxCoeff();
  }
  const Eigen::Vector2d px = project((point - center) * scale, 15, 0, 3, 256);
  const unsigned char* p = img.at(4 + static_cast<int>(px.x()), 4 + static_cast<int>(px.y()));
  EXPECT_GT(p[0], 200) << "at " << px.transpose();
  EXPECT_LT(p[1], 60);
  EXPECT_LT(p[2], 60);
  // Its target is blue.
  Eigen::Vector3d target;
  for (int k = 0; k < 3; ++k) target(k) = spec["handles"][0]["target"][k];
  const Eigen::Vector2d tx = project((target - center) * scale, 15, 0, 3, 256);
  const unsigned char* q = img.at(4 + static_cast<int>(tx.x()), 4 + static_cast<int>(tx.y()));
  EXPECT_LT(q[0], 60) << "at " << tx.transpose();
  EXPECT_GT(q[2], 200);
}

// A handle on the front of a sphere is drawn red in the front view, and not through the sphere in
// the back view: the overlay is depth-tested (a hidden marker is faded, never opaque).
TEST(RenderCli, HandlesHiddenByTheMeshAreNotDrawnOverItInBackViews) {
  const auto tmp = test::temp_dir("render_cli_hidden_handle");
  Eigen::MatrixXd V;
  Eigen::MatrixXi F;
  test::sphere_mesh(3, V, F);
  int front = 0;
  for (Eigen::Index i = 0; i < V.rows(); ++i)
    if (V(i, 2) > V(front, 2)) front = static_cast<int>(i);
  {
    std::ofstream off(tmp / "sphere.off");
    off << "OFF\n" << V.rows() << " " << F.rows() << " 0\n";
    off.precision(17);
    for (Eigen::Index i = 0; i < V.rows(); ++i) off << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
    for (Eigen::Index f = 0; f < F.rows(); ++f) off << "3 " << F(f, 0) << " " << F(f, 1) << " " << F(f, 2) << "\n";
    std::ofstream(tmp / "spec.json") << R"({"mesh": "sphere.off", "handles": [{"vertex": )" << front
                                     << R"(, "offset": [0, 0, 0.3]}]})";
  }
  const auto r = test::run_command(test::dragd3d_binary().string() + " render " + (tmp / "sphere.off").string() +
                                   " --spec " + (tmp / "spec.json").string() +
                                   " --views front,back --res 256 --paper-distance --out " + (tmp / "s.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  auto red = [](const unsigned char* p) { return p[0] > 200 && p[1] < 60 && p[2] < 60; };
  const Eigen::Vector3d handle = V.row(front).transpose();  // the unit sphere: normalisation is the identity
  const Png f = load_png(tmp / "s_front.png"), b = load_png(tmp / "s_back.png");
  ASSERT_EQ(f.w, 256);
  ASSERT_EQ(b.w, 256);
  const Eigen::Vector2d pf = project(handle, 15, 0, 3, 256), pb = project(handle, 15, -180, 3, 256);
  EXPECT_TRUE(red(f.at(static_cast<int>(pf.x()), static_cast<int>(pf.y())))) << "front at " << pf.transpose();
  const unsigned char* p = b.at(static_cast<int>(pb.x()), static_cast<int>(pb.y()));
  EXPECT_FALSE(red(p)) << "back at " << pb.transpose() << ": " << int(p[0]) << " " << int(p[1]) << " " << int(p[2]);
  EXPECT_GT(p[1], 20) << "the sphere shows through the faded marker";
}

TEST(RenderCli, TurntableAndErrors) {
  const auto dir = test::shared_dir() / "cases" / "chair";
  DRAGD3D_REQUIRE_DATA(dir / "mesh.obj", "chair case");
  const auto tmp = test::temp_dir("render_cli_turntable");
  const auto r = test::run_command(test::dragd3d_binary().string() + " render " + (dir / "mesh.obj").string() +
                                   " --turntable 3 --res 64 --out " + (tmp / "tt.png").string());
  ASSERT_EQ(r.exit_code, 0) << r.out;
  const Png img = load_png(tmp / "tt.png");
  EXPECT_EQ(img.w, 3 * 64 + 4 * 4);
  EXPECT_TRUE(std::filesystem::exists(tmp / "tt_turntable_002.png"));
  const auto bad = test::run_command(test::dragd3d_binary().string() + " render " + (dir / "mesh.obj").string() +
                                     " --views front,left --out " + (tmp / "x.png").string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find("left"), std::string::npos) << bad.out;
  EXPECT_FALSE(std::filesystem::exists(tmp / "x.png"));
}

// The tensor backend's contact sheet equals the CPU kernels' within one 8-bit level on every
// pixel, for the chair case (textured) and the meshes of examples/*.json.
TEST(RenderCli, TensorBackendMatchesTheCpuKernelsWithinOneLevel) {
  std::vector<std::filesystem::path> meshes = {test::shared_dir() / "cases" / "chair" / "mesh.obj"};
  for (const char* name : {"elephant.off", "femur.off", "armadillo.off"}) meshes.push_back(test::cgal_mesh_dir() / name);
  for (const auto& m : meshes) DRAGD3D_REQUIRE_DATA(m, m.filename().string());
  const auto tmp = test::temp_dir("render_cli_backends");
  for (const auto& m : meshes) {
    Png img[2];
    for (int i = 0; i < 2; ++i) {
      const std::string backend = i == 0 ? "cpu" : "tensor";
      const auto out = tmp / (m.stem().string() + "_" + backend + ".png");
      const auto r = test::run_command(test::dragd3d_binary().string() + " render " + m.string() +
                                       " --res 256 --render-backend " + backend + " --out " + out.string());
      ASSERT_EQ(r.exit_code, 0) << r.out;
      img[i] = load_png(out);
      ASSERT_GT(img[i].w, 0) << out;
    }
    ASSERT_EQ(img[0].px.size(), img[1].px.size());
    int worst = 0;
    size_t differing = 0, object = 0;
    for (size_t k = 0; k < img[0].px.size(); ++k) {
      const int d = std::abs(int(img[0].px[k]) - int(img[1].px[k]));
      worst = std::max(worst, d);
      differing += d > 0;
      object += img[0].px[k] < 250;  // not the white background
    }
    EXPECT_LE(worst, 1) << m.filename() << ": " << differing << " channel values differ";
    EXPECT_GT(object, img[0].px.size() / 20) << m.filename() << ": the object is missing";
  }
  const auto bad = test::run_command(test::dragd3d_binary().string() + " render " + meshes[1].string() +
                                     " --render-backend gpu --out " + (tmp / "bad.png").string());
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.out.find("--render-backend = \"gpu\""), std::string::npos) << bad.out;
}

}  // namespace
}  // namespace dragd3d
