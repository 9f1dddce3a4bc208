// Readers and writers: the chair's OBJ round trip (positions, corners, UVs, normals, materials,
// texture reference, the file's vertex order), polygons/groups/materials, PLY in all three
// encodings, OFF variants, glTF, and the errors a broken file must give.
#include "dragd3d/mesh/mesh_io.h"

#include <gtest/gtest.h>

#include <chrono>

#include <cstring>
#include <random>
#include <sstream>
#include <spdlog/sinks/ostream_sink.h>
#include <spdlog/spdlog.h>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/gltf_io.h"
#include "dragd3d/mesh/ply_io.h"
#include "mesh/mesh_test_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using test::read_text;
using test::write_text;

/// The `v` and `f` records of an OBJ, parsed independently of dragd3d (strtod, corner triples).
struct RawObj {
  std::vector<std::array<double, 3>> v;
  std::vector<std::vector<std::array<int, 3>>> f;  // 0-based v/vt/vn, -1 absent
};

RawObj parse_raw_obj(const fs::path& p) {
  RawObj r;
  std::istringstream in(read_text(p));
  std::string line;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string key;
    ls >> key;
    if (key == "v") {
      std::string a, b, c;
      ls >> a >> b >> c;
      r.v.push_back({std::strtod(a.c_str(), nullptr), std::strtod(b.c_str(), nullptr),
                     std::strtod(c.c_str(), nullptr)});
    } else if (key == "f") {
      std::vector<std::array<int, 3>> poly;
      std::string c;
      while (ls >> c) {
        std::array<int, 3> idx{-1, -1, -1};
        size_t start = 0;
        for (int k = 0; k < 3 && start <= c.size(); ++k) {
          const size_t slash = c.find('/', start);
          const std::string part = c.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
          if (!part.empty()) idx[static_cast<size_t>(k)] = std::stoi(part) - 1;
          if (slash == std::string::npos) break;
          start = slash + 1;
        }
        poly.push_back(idx);
      }
      r.f.push_back(poly);
    }
  }
  return r;
}

void expect_same_mesh(const Mesh& a, const Mesh& b) {
  EXPECT_EQ(a.V, b.V);
  EXPECT_EQ(a.F, b.F);
  EXPECT_EQ(a.UV, b.UV);
  EXPECT_EQ(a.FUV, b.FUV);
  EXPECT_EQ(a.N, b.N);
  EXPECT_EQ(a.FN, b.FN);
  EXPECT_EQ(a.C, b.C);
  EXPECT_EQ(a.face_material, b.face_material);
  EXPECT_EQ(a.face_group, b.face_group);
  EXPECT_EQ(a.groups, b.groups);
  EXPECT_EQ(a.face_polygon, b.face_polygon);
  EXPECT_EQ(a.polygon_sizes, b.polygon_sizes);
  ASSERT_EQ(a.materials.size(), b.materials.size());
  for (size_t i = 0; i < a.materials.size(); ++i) {
    EXPECT_EQ(a.materials[i].name, b.materials[i].name);
    EXPECT_EQ(a.materials[i].Kd, b.materials[i].Kd);
    EXPECT_EQ(a.materials[i].Ka, b.materials[i].Ka);
    EXPECT_EQ(a.materials[i].Ks, b.materials[i].Ks);
    EXPECT_EQ(a.materials[i].Ns, b.materials[i].Ns);
    EXPECT_EQ(a.materials[i].d, b.materials[i].d);
    EXPECT_EQ(a.materials[i].illum, b.materials[i].illum);
    EXPECT_EQ(a.materials[i].extra_lines, b.materials[i].extra_lines);
    EXPECT_EQ(a.materials[i].map_Kd, b.materials[i].map_Kd);
  }
}

TEST(ObjIo, ChairRoundTripKeepsEverythingAndTheFilesVertexOrder) {
  const fs::path chair = test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases/chair/mesh.obj";
  DRAGD3D_REQUIRE_DATA(chair, "the chair case");
  const Mesh a = read_mesh(chair);
  const RawObj raw = parse_raw_obj(chair);

  // Vertex order and values: row i is the file's i-th `v`, exactly (strtod is correctly rounded).
  ASSERT_EQ(a.num_vertices(), static_cast<int>(raw.v.size()));
  for (size_t i = 0; i < raw.v.size(); ++i)
    for (int k = 0; k < 3; ++k) ASSERT_EQ(a.V(static_cast<Eigen::Index>(i), k), raw.v[i][static_cast<size_t>(k)]) << "v " << i;
  // Corners: the chair is all triangles, so face i is the file's i-th `f` as written.
  ASSERT_EQ(a.num_faces(), static_cast<int>(raw.f.size()));
  ASSERT_TRUE(a.has_uvs());
  ASSERT_TRUE(a.has_normals());
  for (size_t f = 0; f < raw.f.size(); ++f) {
    ASSERT_EQ(raw.f[f].size(), 3u);
    for (int k = 0; k < 3; ++k) {
      const auto& c = raw.f[f][static_cast<size_t>(k)];
      ASSERT_EQ(a.F(static_cast<Eigen::Index>(f), k), c[0]);
      ASSERT_EQ(a.FUV(static_cast<Eigen::Index>(f), k), c[1]);
      ASSERT_EQ(a.FN(static_cast<Eigen::Index>(f), k), c[2]);
    }
  }
  ASSERT_EQ(a.materials.size(), 1u);
  EXPECT_EQ(a.materials[0].name, "material_0");
  EXPECT_EQ(a.materials[0].map_Kd, "albedo.png");
  EXPECT_EQ(a.materials[0].map_Kd_path, chair.parent_path() / "albedo.png");
  EXPECT_EQ(a.materials[0].extra_lines, std::vector<std::string>{"Tr 1.000000"});
  EXPECT_TRUE((a.face_material.array() == 0).all());

  const fs::path dir = test::temp_dir("chair-roundtrip");
  write_mesh(a, dir / "out.obj");
  ASSERT_TRUE(fs::exists(dir / "out.mtl"));
  const Mesh b = read_mesh(dir / "out.obj");
  expect_same_mesh(a, b);
  // The texture resolves from the output folder and is the same image.
  ASSERT_EQ(b.materials[0].map_Kd_path, dir / "albedo.png");
  EXPECT_EQ(read_text(b.materials[0].map_Kd_path), read_text(a.materials[0].map_Kd_path));
  // And the output's own `v` lines are in the input's order.
  const RawObj raw_b = parse_raw_obj(dir / "out.obj");
  ASSERT_EQ(raw_b.v.size(), raw.v.size());
  for (size_t i = 0; i < raw.v.size(); ++i) ASSERT_EQ(raw_b.v[i], raw.v[i]);
  fs::remove_all(dir);
}

TEST(ObjIo, PolygonsGroupsAndSeveralMaterials) {
  const fs::path dir = test::temp_dir("obj-poly");
  fs::create_directories(dir / "tex");
  write_text(dir / "tex" / "a.png", "not really a png");
  write_text(dir / "lib.mtl",
             "newmtl red\nKd 1 0 0\nmap_Kd tex/a.png\nNi 1.5\n\nnewmtl blue\nKd 0 0 1\nd 0.5\nillum 2\n");
  write_text(dir / "m.obj",
             "mtllib lib.mtl\n"
             "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 2 0 0\nv 2 1 0\nv 1.5 2 0  # comment\n"
             "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
             "vn 0 0 1\n"
             "g left\nusemtl red\n"
             "f 1/1/1 2/2/1 3/3/1 4/4/1\n"
             "g right\nusemtl blue\n"
             "f 2//1 5//1 6//1 7//1 3//1\n"
             "f -6 -3 -2\n");
  const Mesh m = read_mesh(dir / "m.obj");
  EXPECT_EQ(m.num_vertices(), 7);
  EXPECT_EQ(m.num_faces(), 2 + 3 + 1);
  EXPECT_EQ(m.polygon_sizes, (std::vector<int>{4, 5, 3}));
  EXPECT_EQ(m.face_polygon, (Eigen::VectorXi(6) << 0, 0, 1, 1, 1, 2).finished());
  EXPECT_EQ(m.F.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(m.F.row(1), Eigen::RowVector3i(0, 2, 3));
  EXPECT_EQ(m.F.row(4), Eigen::RowVector3i(1, 6, 2));
  EXPECT_EQ(m.F.row(5), Eigen::RowVector3i(1, 4, 5));  // negative (relative) indices
  EXPECT_EQ(m.groups, (std::vector<std::string>{"left", "right"}));
  EXPECT_EQ(m.face_group, (Eigen::VectorXi(6) << 0, 0, 1, 1, 1, 1).finished());
  EXPECT_EQ(m.face_material, (Eigen::VectorXi(6) << 0, 0, 1, 1, 1, 1).finished());
  EXPECT_EQ(m.FUV.row(0), Eigen::RowVector3i(0, 1, 2));
  EXPECT_EQ(m.FUV.row(2), Eigen::RowVector3i(-1, -1, -1));  // mixed file: corners without UVs
  ASSERT_EQ(m.materials.size(), 2u);
  EXPECT_EQ(m.materials[0].map_Kd_path, dir / "tex" / "a.png");
  EXPECT_EQ(m.materials[0].extra_lines, std::vector<std::string>{"Ni 1.5"});
  EXPECT_EQ(m.materials[1].d, 0.5);
  EXPECT_EQ(m.materials[1].illum, 2);
  EXPECT_EQ(m.C.size(), 0);

  const fs::path out = dir / "out";
  fs::create_directories(out);
  write_mesh(m, out / "m2.obj");
  const std::string text = read_text(out / "m2.obj");
  EXPECT_NE(text.find("f 1/1/1 2/2/1 3/3/1 4/4/1\n"), std::string::npos) << text;
  EXPECT_NE(text.find("f 2//1 5//1 6//1 7//1 3//1\n"), std::string::npos) << text;
  EXPECT_EQ(read_text(out / "tex" / "a.png"), "not really a png");
  const Mesh back = read_mesh(out / "m2.obj");
  expect_same_mesh(m, back);

  // A changed triangulation (the quad's diagonal flipped) is written as triangles.
  Mesh flipped = m;
  flipped.F.row(0) << 0, 1, 3;
  flipped.F.row(1) << 1, 2, 3;
  write_mesh(flipped, out / "flipped.obj");
  const Mesh fb = read_mesh(out / "flipped.obj");
  EXPECT_EQ(fb.F, flipped.F);
  EXPECT_EQ(fb.polygon_sizes.size(), 4u);
  fs::remove_all(dir);
}

TEST(ObjIo, VertexColoursOnlyWhenTheFileHasThem) {
  const fs::path dir = test::temp_dir("obj-colour");
  write_text(dir / "c.obj", "v 0 0 0 1 0 0\nv 1 0 0 0 1 0\nv 0 1 0 0 0 0.5\nf 1 2 3\n");
  write_text(dir / "n.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const Mesh c = read_mesh(dir / "c.obj");
  ASSERT_EQ(c.C.rows(), 3);
  EXPECT_EQ(c.C.row(2), Eigen::RowVector3d(0, 0, 0.5));
  EXPECT_EQ(read_mesh(dir / "n.obj").C.size(), 0);
  write_mesh(c, dir / "c2.obj");
  EXPECT_EQ(read_mesh(dir / "c2.obj").C, c.C);
  fs::remove_all(dir);
}

TEST(ObjIo, ExactDecimalsAndNaNSurviveTheRoundTrip) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> U(-1e3, 1e3);
  Mesh m;
  m.V.resize(200, 3);
  for (Eigen::Index i = 0; i < m.V.size(); ++i) m.V.data()[i] = U(rng) * (i % 5 == 0 ? 1e-9 : 1.0);
  m.V(7, 1) = std::numeric_limits<double>::quiet_NaN();
  m.F.resize(1, 3);
  m.F << 0, 1, 2;
  const fs::path dir = test::temp_dir("obj-exact");
  write_mesh(m, dir / "x.obj");
  Mesh b = read_mesh(dir / "x.obj");
  EXPECT_TRUE(std::isnan(b.V(7, 1)));
  m.V(7, 1) = b.V(7, 1) = 0.0;
  EXPECT_EQ(b.V, m.V);
  fs::remove_all(dir);
}

TEST(MeshIo, NeverOverwritesTheInput) {
  const fs::path dir = test::temp_dir("no-overwrite");
  write_text(dir / "m.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  const Mesh m = read_mesh(dir / "m.obj");
  EXPECT_THROW(write_mesh(m, dir / "m.obj"), IoError);
  EXPECT_THROW(write_mesh(m, dir / "." / "m.obj"), IoError);
  EXPECT_EQ(read_text(dir / "m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  EXPECT_THROW(write_mesh(m, dir / "m.stl"), IoError);
  EXPECT_THROW(write_mesh(m, dir / "missing-folder" / "x.obj"), IoError);
  EXPECT_FALSE(fs::exists(dir / "missing-folder"));
  fs::remove_all(dir);
}

TEST(ObjIo, BrokenFilesGiveOneLineErrorsNamingTheFile) {
  const fs::path dir = test::temp_dir("obj-broken");
  const std::vector<std::pair<std::string, std::string>> cases = {
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", "refers to vertex 4"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", "case1.obj:4: face corner 3 ('0') has a vertex index 0"},  // not tinyobjloader's "zero value"
      {"v 0 0 0\nv 1 0\n", "vertex 1 has 2 coordinates"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "face has 2 corners"},
      {"v 0 0 x\n", "'x' is not a number"},
      {"", "empty file"},
      {std::string("v 0 0 0\n\0\x01\x02", 11), "binary data"},
      {"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/5 2/1 3/1\nvt 0 0\n", "texture coordinate"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const fs::path p = dir / ("case" + std::to_string(i) + ".obj");
    write_text(p, cases[i].first);
    try {
      read_mesh(p);
      ADD_FAILURE() << "case " << i << " was accepted";
    } catch (const IoError& e) {
      const std::string msg = e.what();
      EXPECT_NE(msg.find(p.string()), std::string::npos) << msg;
      EXPECT_NE(msg.find(cases[i].second), std::string::npos) << "case " << i << ": " << msg;
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
    }
  }
  EXPECT_THROW(read_mesh(dir / "missing.obj"), IoError);
  fs::remove_all(dir);
}

Mesh attribute_mesh() {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> U(-5, 5);
  Mesh m = test::cube_mesh();
  for (Eigen::Index i = 0; i < m.V.size(); ++i) m.V.data()[i] += U(rng) * 1e-3;
  m.N = m.V.rowwise().normalized();
  m.FN = m.F;
  m.UV = m.V.leftCols(2);
  m.FUV = m.F;
  m.C.resize(8, 3);
  for (Eigen::Index i = 0; i < m.C.size(); ++i) m.C.data()[i] = static_cast<double>((i * 37) % 256) / 255.0;
  return m;
}

TEST(PlyIo, RoundTripInAllThreeEncodings) {
  const fs::path dir = test::temp_dir("ply");
  const Mesh m = attribute_mesh();
  for (PlyEncoding enc : {PlyEncoding::Ascii, PlyEncoding::BinaryLittleEndian, PlyEncoding::BinaryBigEndian}) {
    const fs::path p = dir / ("m" + std::to_string(static_cast<int>(enc)) + ".ply");
    write_ply(m, p, enc);
    const Mesh b = read_mesh(p);
    EXPECT_EQ(b.V, m.V);
    EXPECT_EQ(b.F, m.F);
    EXPECT_EQ(b.N, m.N);
    EXPECT_EQ(b.UV, m.UV);
    EXPECT_EQ(b.FUV, m.F);
    EXPECT_TRUE(b.C.isApprox(m.C, 0.0)) << b.C - m.C;
  }
  fs::remove_all(dir);
}

void put_be(std::string& s, const void* p, size_t n) {
  const auto* c = static_cast<const char*>(p);
  for (size_t i = 0; i < n; ++i) s += c[n - 1 - i];
}

TEST(PlyIo, ReadsOtherWritersTypesNamesAndPolygons) {
  // Big endian, float positions, uchar colours, an extra element, `vertex_index` with a
  // ushort count, and a quad.
  std::string s =
      "ply\nformat binary_big_endian 1.0\ncomment by hand\nelement vertex 4\nproperty float x\n"
      "property float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\n"
      "element face 1\nproperty list ushort uint vertex_index\nelement junk 2\nproperty short j\nend_header\n";
  const float xyz[4][3] = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}};
  for (int i = 0; i < 4; ++i) {
    for (float x : xyz[i]) put_be(s, &x, 4);
    s += static_cast<char>(255);
    s += static_cast<char>(0);
    s += static_cast<char>(51 * i);
  }
  const uint16_t four = 4;
  put_be(s, &four, 2);
  for (uint32_t v : {0u, 1u, 2u, 3u}) put_be(s, &v, 4);
  s += std::string(4, '\0');
  const fs::path dir = test::temp_dir("ply-types");
  write_text(dir / "q.ply", s);
  const Mesh m = read_mesh(dir / "q.ply");
  ASSERT_EQ(m.num_faces(), 2);
  EXPECT_EQ(m.F.row(1), Eigen::RowVector3i(0, 2, 3));
  EXPECT_EQ(m.polygon_sizes, std::vector<int>{4});
  EXPECT_EQ(m.V.row(2), Eigen::RowVector3d(1, 1, 0));
  EXPECT_DOUBLE_EQ(m.C(3, 2), 153.0 / 255.0);
  // ASCII with per-corner texcoords (MeshLab) and comments.
  write_text(dir / "t.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\n"
             "element face 1\nproperty list uchar int vertex_indices\nproperty list uchar float texcoord\n"
             "end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2 6 0 0 1 0 0 1\n");
  const Mesh t = read_mesh(dir / "t.ply");
  ASSERT_TRUE(t.has_uvs());
  EXPECT_EQ(t.UV(t.FUV(0, 1), 0), 1.0);
  fs::remove_all(dir);
}

TEST(PlyIo, AHeaderThatLiesIsAnErrorNotACrash) {
  const fs::path dir = test::temp_dir("ply-lies");
  const std::string head = "ply\nformat binary_little_endian 1.0\nelement vertex ";
  const std::string props = "\nproperty float x\nproperty float y\nproperty float z\nelement face 1\n"
                            "property list uchar int vertex_indices\nend_header\n";
  const std::vector<std::pair<std::string, std::string>> cases = {
      {head + "2000000000" + props + std::string(40, '\0'), "header declares 2000000000 'vertex'"},
      {head + "3" + props + std::string(36, '\0') + "\xff" + std::string(8, '\0'), "list length 255 exceeds"},
      {head + "3" + props + std::string(20, '\0'), "header declares"},
      {"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n2\n3\n", "lacks x, y or z"},
      {"ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header"},
      {"ply\nformat ascii 1.0\nelement vertex 99999999999999999999\nend_header\n", "expected 'element NAME COUNT'"},
      {"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
       "element face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n",
       "refers to vertex 7"},
  };
  for (size_t i = 0; i < cases.size(); ++i) {
    const fs::path p = dir / ("lie" + std::to_string(i) + ".ply");
    write_text(p, cases[i].first);
    try {
      read_mesh(p);
      ADD_FAILURE() << "case " << i << " was accepted";
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find(cases[i].second), std::string::npos) << "case " << i << ": " << e.what();
    }
  }
  fs::remove_all(dir);
}

// Found by fuzz_ply: an element with no properties and a count of 3·10¹³ made the reader skip
// 3·10¹³ empty items (a hang). Such an element has no data; it is skipped at once.
TEST(PlyIo, AnElementWithoutPropertiesIsSkippedWhateverItsCount) {
  const fs::path dir = test::temp_dir("ply-empty-element");
  write_text(dir / "e.ply",
             "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
             "element face 1\nproperty list uchar int vertex_indices\nelement note 33333333333331\nend_header\n"
             "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  const auto t0 = std::chrono::steady_clock::now();
  const Mesh m = read_mesh(dir / "e.ply");
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count(), 1.0);
  EXPECT_EQ(m.num_vertices(), 3);
  EXPECT_EQ(m.num_faces(), 1);
  fs::remove_all(dir);
}

// Exporters write free text in the header ("Created by ..."); MeshLab and Blender read such files,
// so dragd3d does too: a comment, with one warning naming the first such line.
TEST(PlyIo, AHeaderLineThatIsNoKeywordIsACommentWithAWarning) {
  const fs::path dir = test::temp_dir("ply-created-by");
  write_text(dir / "c.ply",
             "ply\nformat ascii 1.0\nCreated by SomeScanner 2.1\nelement vertex 3\nproperty float x\n"
             "property float y\nproperty float z\nExported 2026-12-01\nelement face 1\n"
             "property list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n");
  std::ostringstream captured;
  auto sink = std::make_shared<spdlog::sinks::ostream_sink_mt>(captured);
  spdlog::default_logger()->sinks().push_back(sink);
  Mesh m;
  EXPECT_NO_THROW(m = read_mesh(dir / "c.ply"));
  spdlog::default_logger()->sinks().pop_back();
  EXPECT_EQ(m.num_vertices(), 3);
  EXPECT_EQ(m.num_faces(), 1);
  EXPECT_NE(captured.str().find("c.ply: header line 3 ('Created') and 1 more lines are not PLY keywords; read as "
                                "comments"),
            std::string::npos)
      << captured.str();
  // A header without end_header is still an error, free text or not.
  write_text(dir / "d.ply", "ply\nformat ascii 1.0\nCreated by x\nelement vertex 0\n");
  EXPECT_THROW(read_mesh(dir / "d.ply"), IoError);
  fs::remove_all(dir);
}

TEST(OffIo, VariantsCommentsPolygonsAndRoundTrip) {
  const fs::path dir = test::temp_dir("off");
  write_text(dir / "c.off",
             "COFF # colours\n# a comment line\n5 2 0\n\n0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n"
             "1 1 0 0 0 255 255\n0 1 0 10 10 10 255\n2 0 0 0 0 0 255\n4 0 1 2 3\n3 1 4 2  1 0 0\n");
  const Mesh m = read_mesh(dir / "c.off");
  EXPECT_EQ(m.num_faces(), 3);
  EXPECT_EQ(m.polygon_sizes, (std::vector<int>{4, 3}));
  EXPECT_EQ(m.C(1, 1), 1.0);
  EXPECT_DOUBLE_EQ(m.C(3, 0), 10.0 / 255.0);
  write_text(dir / "n.off", "NOFF 3 1 0\n0 0 0 0 0 1\n1 0 0 0 0 1\n0 1 0 0 0 1\n3 0 1 2\n");
  EXPECT_EQ(read_mesh(dir / "n.off").FN.rows(), 1);
  const Mesh a = attribute_mesh();
  write_mesh(a, dir / "a.off");
  const Mesh b = read_mesh(dir / "a.off");
  EXPECT_EQ(b.V, a.V);
  EXPECT_EQ(b.F, a.F);
  EXPECT_EQ(b.N, a.N);
  EXPECT_EQ(b.C, a.C);
  for (const auto& [text, what] : std::vector<std::pair<std::string, std::string>>{
           {"OFF\n3 1 0\n0 0 0\n1 0 0\n", "only 2 data lines"},
           {"OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 3\n", "refers to vertex 3"},
           {"OFF\n3 1 0\n0 0 0\n1 0 nan\n0 1 0\n3 0 1 2\n", ""},
           {"PLY\n", "not an OFF file"},
           {"4OFF\n1 0 0\n0 0 0 0\n", "not supported"}}) {
    write_text(dir / "bad.off", text);
    if (what.empty()) {
      EXPECT_TRUE(std::isnan(read_mesh(dir / "bad.off").V(1, 2)));
      continue;
    }
    try {
      read_mesh(dir / "bad.off");
      ADD_FAILURE() << text;
    } catch (const IoError& e) {
      EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
    }
  }
  fs::remove_all(dir);
}

TEST(GltfIo, RoundTripGltfAndGlb) {
  if (!gltf_supported()) GTEST_SKIP() << "built without tinygltf";
  const fs::path dir = test::temp_dir("gltf");
  Mesh m = attribute_mesh();
  m.V = m.V.cast<float>().cast<double>();  // glTF stores float32
  m.N = m.N.cast<float>().cast<double>();
  m.UV = m.UV.cast<float>().cast<double>();
  m.C = m.C.cast<float>().cast<double>();
  Material mat;
  mat.name = "paint";
  mat.Kd = Eigen::Vector3d(0.25, 0.5, 1.0);
  write_text(dir / "t.png", "png bytes");
  mat.map_Kd = "t.png";
  mat.map_Kd_path = dir / "t.png";
  m.materials = {mat};
  m.face_material = Eigen::VectorXi::Zero(12);
  for (const char* name : {"m.gltf", "m.glb"}) {
    write_mesh(m, dir / name);
    const Mesh b = read_mesh(dir / name);
    EXPECT_EQ(b.V, m.V) << name;
    EXPECT_EQ(b.F, m.F);
    EXPECT_EQ(b.N, m.N);
    EXPECT_TRUE(b.UV.isApprox(m.UV, 1e-7));
    EXPECT_EQ(b.C, m.C);
    ASSERT_EQ(b.materials.size(), 1u);
    EXPECT_EQ(b.materials[0].Kd, mat.Kd);
    EXPECT_EQ(b.materials[0].map_Kd, "t.png");
    EXPECT_EQ(b.face_material, m.face_material);
  }
  write_text(dir / "bad.gltf", "{\"asset\": {\"version\": \"2.0\"}, \"meshes\": [");
  EXPECT_THROW(read_mesh(dir / "bad.gltf"), IoError);
  write_text(dir / "bad.glb", "glTF garbage");
  EXPECT_THROW(read_mesh(dir / "bad.glb"), IoError);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace dragd3d
