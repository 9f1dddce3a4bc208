// Multi-material meshes through the loaders and make_render_mesh(): an OBJ the test writes (six
// quads, six materials: textures of different sizes and channel counts, one texture shared by two
// materials, UVs beyond [0, 1], one material with Kd only) renders each face in its own
// material's colour, without a warning; the same mesh as glTF renders baseColorFactor ×
// baseColorTexture; a texture file that is missing is named in a warning and leaves Kd.
#include <ATen/ATen.h>
#include <c10/core/GradMode.h>
#include <gtest/gtest.h>
#include <spdlog/sinks/base_sink.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <array>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/render/image_io.h"
#include "dragd3d/render/renderer.h"
#include "dragd3d/render/shade.h"
#include "render/render_fixtures.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

// Collects warnings (and worse) logged while it is installed on the default logger.
class WarningSink : public spdlog::sinks::base_sink<std::mutex> {
 public:
  std::vector<std::string> messages;

 protected:
  void sink_it_(const spdlog::details::log_msg& msg) override {
    if (msg.level >= spdlog::level::warn) messages.emplace_back(msg.payload.data(), msg.payload.size());
  }
  void flush_() override {}
};

struct CapturedWarnings {
  std::shared_ptr<WarningSink> sink = std::make_shared<WarningSink>();
  CapturedWarnings() { spdlog::default_logger()->sinks().push_back(sink); }
  ~CapturedWarnings() {
    auto& sinks = spdlog::default_logger()->sinks();
    sinks.erase(std::remove(sinks.begin(), sinks.end(), sink), sinks.end());
  }
};

struct SolidTexture {
  std::string file;
  int width, height, channels;
  std::array<int, 3> rgb;  // 8-bit sRGB (grey: rgb[0])
};

struct MaterialSpec {
  std::string name;
  int texture;  // index into kTextures, −1: none
  std::array<double, 3> Kd;
};

const std::vector<SolidTexture> kTextures = {
    {"red.png", 1, 1, 3, {200, 30, 30}},
    {"green_rgba.png", 3, 5, 4, {30, 200, 40}},
    {"grey.png", 8, 8, 1, {90, 90, 90}},
    {"yellow.png", 2, 7, 3, {230, 220, 20}},
};
const std::vector<MaterialSpec> kMaterials = {
    {"Skin", 0, {0.8, 0.8, 0.8}},      {"Leg", 1, {0.8, 0.8, 0.8}}, {"Eye", 2, {1, 1, 1}},
    {"Fangs", 3, {0.5, 0.5, 0.5}},     {"Plain", -1, {0.2, 0.6, 0.8}},
    {"SkinToo", 0, {0.1, 0.1, 0.1}},  // shares red.png; an OBJ's map_Kd replaces Kd
};

void write_solid_png(const fs::path& path, const SolidTexture& t) {
  Image img(t.width, t.height, t.channels);
  for (int y = 0; y < t.height; ++y)
    for (int x = 0; x < t.width; ++x) {
      std::uint8_t* p = img.at(x, y);
      for (int c = 0; c < std::min(t.channels, 3); ++c) p[c] = static_cast<std::uint8_t>(t.rgb[static_cast<size_t>(c)]);
      if (t.channels == 4) p[3] = 128;
    }
  write_png(path, img);
}

// Six quads side by side in z = 0, quad i in material i; quad 3's UVs span [0, 3]² (Repeat).
fs::path write_multi_material_obj(const fs::path& dir, const std::string& missing_texture = "") {
  fs::create_directories(dir);
  for (const SolidTexture& t : kTextures) write_solid_png(dir / t.file, t);
  std::ofstream mtl(dir / "spiderish.mtl");
  for (size_t i = 0; i < kMaterials.size(); ++i) {
    const MaterialSpec& m = kMaterials[i];
    mtl << "newmtl " << m.name << "\nKd " << m.Kd[0] << " " << m.Kd[1] << " " << m.Kd[2] << "\n";
    if (i == 1 && !missing_texture.empty()) {
      mtl << "map_Kd " << missing_texture << "\n";
    } else if (m.texture >= 0) {
      mtl << "map_Kd " << kTextures[static_cast<size_t>(m.texture)].file << "\n";
    }
  }
  mtl.close();
  std::ofstream obj(dir / "spiderish.obj");
  obj << "mtllib spiderish.mtl\n";
  for (size_t i = 0; i < kMaterials.size(); ++i) {
    const double x0 = -0.9 + 0.3 * static_cast<double>(i), x1 = x0 + 0.3;
    obj << "v " << x0 << " -0.3 0\nv " << x1 << " -0.3 0\nv " << x1 << " 0.3 0\nv " << x0 << " 0.3 0\n";
    const double s = i == 3 ? 3.0 : 1.0;
    obj << "vt 0 0\nvt " << s << " 0\nvt " << s << " " << s << "\nvt 0 " << s << "\n";
  }
  for (size_t i = 0; i < kMaterials.size(); ++i) {
    const size_t b = 4 * i + 1;
    obj << "usemtl " << kMaterials[i].name << "\nf " << b << "/" << b << " " << b + 1 << "/" << b + 1 << " " << b + 2
        << "/" << b + 2 << " " << b + 3 << "/" << b + 3 << "\n";
  }
  return dir / "spiderish.obj";
}

// The linear albedo material i's faces must show (OBJ: the texture alone; `kd_scales` as glTF).
std::array<double, 3> expected_linear(size_t i, bool kd_scales) {
  const MaterialSpec& m = kMaterials[i];
  std::array<double, 3> e{};
  for (size_t c = 0; c < 3; ++c) {
    if (m.texture < 0) {
      e[c] = m.Kd[c];
    } else {
      const SolidTexture& t = kTextures[static_cast<size_t>(m.texture)];
      e[c] = srgb_to_linear(t.rgb[t.channels == 1 ? 0 : c] / 255.0) * (kd_scales ? m.Kd[c] : 1.0);
    }
  }
  return e;
}

// Renders `mesh` unlit (the image is the albedo, linear) and checks every interior pixel (its
// 3×3 neighbourhood on faces of one material) against `expected(material)`. Returns the pixel
// count per material.
std::vector<int> check_material_colours(const Mesh& mesh, const std::function<std::array<double, 3>(size_t)>& expected) {
  c10::AutoGradMode no_grad(false);
  const RenderMesh rm = make_render_mesh(mesh, bounding_box_normalisation(mesh.V), at::kDouble);
  RenderOptions o;
  o.ambient = 1.0;
  o.light_power = 0.0;
  o.srgb = false;
  o.antialias = false;
  const Camera cam = test::front_camera(120);
  const RenderResult r = render_full(rm, {cam}, o);
  const auto img = r.image.accessor<double, 4>();
  const auto rast = r.rast.accessor<double, 4>();
  std::vector<int> count(mesh.materials.size(), 0);
  const int H = static_cast<int>(r.image.size(1)), W = static_cast<int>(r.image.size(2));
  for (int y = 1; y + 1 < H; ++y)
    for (int x = 1; x + 1 < W; ++x) {
      int material = -2;
      bool uniform = true;
      for (int dy = -1; dy <= 1 && uniform; ++dy)
        for (int dx = -1; dx <= 1 && uniform; ++dx) {
          const int f = static_cast<int>(rast[0][y + dy][x + dx][3]) - 1;
          const int mi = f < 0 ? -1 : mesh.face_material(f);
          if (material == -2) material = mi;
          uniform = f >= 0 && mi == material;
        }
      if (!uniform) continue;
      const std::array<double, 3> e = expected(static_cast<size_t>(material));
      for (int c = 0; c < 3; ++c)
        EXPECT_NEAR(img[0][y][x][c], e[static_cast<size_t>(c)], 1e-6)
            << "material " << mesh.materials[static_cast<size_t>(material)].name << " pixel " << x << "," << y
            << " channel " << c;
      ++count[static_cast<size_t>(material)];
    }
  return count;
}

TEST(RenderMultiMaterial, ObjEachMaterialShowsItsOwnTextureWithoutWarning) {
  const fs::path dir = test::temp_dir("multi_material_obj");
  const Mesh mesh = read_mesh(write_multi_material_obj(dir));
  ASSERT_EQ(mesh.materials.size(), kMaterials.size());
  CapturedWarnings warnings;
  const std::vector<int> count = check_material_colours(mesh, [](size_t i) { return expected_linear(i, false); });
  for (size_t i = 0; i < count.size(); ++i) EXPECT_GT(count[i], 50) << kMaterials[i].name;
  EXPECT_TRUE(warnings.sink->messages.empty()) << warnings.sink->messages.front();
  // Five materials use four files: one texture array of four layers, read once each.
  const RenderMesh rm = make_render_mesh(mesh, bounding_box_normalisation(mesh.V), at::kDouble);
  ASSERT_TRUE(rm.texture_layout.defined());
  EXPECT_EQ(rm.texture_layout.size(0), 4);
  EXPECT_EQ(rm.texture.size(0), 1 * 1 + 3 * 5 + 8 * 8 + 2 * 7);
}

TEST(RenderMultiMaterial, GltfBaseColorFactorTimesBaseColorTexture) {
  const fs::path dir = test::temp_dir("multi_material_gltf");
  const Mesh obj = read_mesh(write_multi_material_obj(dir / "obj"));
  fs::create_directories(dir / "gltf");
  write_mesh(obj, dir / "gltf" / "spiderish.gltf");
  const Mesh mesh = read_mesh(dir / "gltf" / "spiderish.gltf");
  ASSERT_EQ(mesh.materials.size(), kMaterials.size());
  CapturedWarnings warnings;
  const std::vector<int> count = check_material_colours(mesh, [](size_t i) { return expected_linear(i, true); });
  for (size_t i = 0; i < count.size(); ++i) EXPECT_GT(count[i], 50) << kMaterials[i].name;
  EXPECT_TRUE(warnings.sink->messages.empty()) << warnings.sink->messages.front();
}

TEST(RenderMultiMaterial, MissingTextureIsNamedAndLeavesKd) {
  const fs::path dir = test::temp_dir("multi_material_missing");
  const Mesh mesh = read_mesh(write_multi_material_obj(dir, "no_such_texture.png"));
  CapturedWarnings warnings;
  const std::vector<int> count = check_material_colours(mesh, [](size_t i) {
    return i == 1 ? std::array<double, 3>{0.8, 0.8, 0.8} : expected_linear(i, false);
  });
  EXPECT_GT(count[1], 50);
  ASSERT_EQ(warnings.sink->messages.size(), 1u);
  EXPECT_NE(warnings.sink->messages[0].find("no_such_texture.png"), std::string::npos) << warnings.sink->messages[0];
  EXPECT_NE(warnings.sink->messages[0].find("'Leg'"), std::string::npos) << warnings.sink->messages[0];
}

}  // namespace
}  // namespace dragd3d
