// `dragd3d info` on a generated corpus of broken inputs: each gives its own one-line message and
// a non-zero exit (3: read but has problems; 1: unreadable), never a crash; a clean mesh exits 0.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <set>

#include "edit_cli_util.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

void write(const fs::path& p, const std::string& s) { std::ofstream(p, std::ios::binary) << s; }


struct Case {
  std::string file;
  std::string contents;
  int exit_code;
  std::string expect;  // substring of the one stderr line
};

std::vector<Case> broken_corpus() {
  const std::string tetra_v = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
  const std::string tetra_f = "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n";
  std::string ply_head =
      "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  std::string ply_full = ply_head + std::string(36, '\0') + "\x03" + std::string(12, '\0');
  std::string garbage;
  uint32_t x = 12345;
  for (int i = 0; i < 4096; ++i) {
    x = x * 1664525u + 1013904223u;
    garbage += static_cast<char>(x >> 24);
  }
  return {
      {"non_manifold_edge.obj", "v 0 0 0\nv 1 0 0\nv 0.5 1 0\nv 0.5 -1 0\nv 0.5 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n", 3,
       "non-manifold edge: 1 (first: edge 0-1 shared by 3 faces)"},
      {"duplicate_faces.obj", tetra_v + tetra_f + "f 2 4 1\n", 3, "duplicate face: 1 (first: face 4 repeats face 1)"},
      {"zero_area_face.off", "OFF\n5 5 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n0.5 0.5 0\n3 0 2 1\n3 0 1 3\n3 1 2 3\n3 2 0 3\n3 1 4 2\n",
       3, "zero-area face: 1 (first: 4)"},
      {"three_components.off", "OFF\n9 3 0\n0 0 0\n1 0 0\n0 1 0\n2 0 0\n3 0 0\n2 1 0\n4 0 0\n5 0 0\n4 1 0\n3 0 1 2\n3 3 4 5\n3 6 7 8\n",
       3, "3 connected components"},
      {"nan_coordinate.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nv 0 0 1\n" + tetra_f, 3,
       "NaN or infinite coordinate at 1 vertex (first: 1)"},
      {"index_out_of_range.obj", tetra_v + "f 1 2 3\nf 1 2 9\n", 1, "face 1 refers to vertex 9 (the file has 4 vertices)"},
      {"index_zero.obj", tetra_v + "f 1 2 3\nf 1 0 4\n", 1,
       "index_zero.obj:6: face corner 2 ('0') has a vertex index 0; OBJ indices start at 1"},
      {"index_zero_normal.obj", tetra_v + "vn 0 0 1\nf 1//1 2//0 3//1\n", 1,
       "index_zero_normal.obj:6: face corner 2 ('2//0') has a normal index 0"},
      {"truncated.ply", ply_full.substr(0, ply_head.size() + 30), 1, "bytes follow the header"},
      {"truncated.off", "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1", 1, "truncated"},
      {"empty.obj", "", 1, "empty file"},
      {"binary_garbage.obj", garbage, 1, "binary data at byte"},
      {"binary_garbage.ply", garbage, 1, "not a PLY file"},
      {"lying_header.ply",
       "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\n"
       "property float z\nelement face 0\nproperty list uchar int vertex_indices\nend_header\n" + std::string(64, '\0'),
       1, "header declares 1000000000 'vertex' elements"},
  };
}

TEST(InfoCli, BrokenCorpusGivesOneLineEachAndANonZeroExit) {
  const fs::path dir = test::temp_dir("info-corpus");
  std::set<std::string> messages;
  for (const Case& c : broken_corpus()) {
    SCOPED_TRACE(c.file);
    write(dir / c.file, c.contents);
    // stdout (the report) discarded: what is left is the stderr line.
    // In a subshell, so that run_command's own 2>&1 sees only that line. Built by appending: GCC 12
    // warns falsely (-Wrestrict) on "(" + std::string.
    std::string command = "(";
    command += test::quote(test::dragd3d_binary()) + " info " + test::quote(dir / c.file) + " 2>&1 >/dev/null)";
    const auto r = test::run_command(command);
    EXPECT_EQ(r.exit_code, c.exit_code) << r.out;
    EXPECT_LT(r.exit_code, 128) << "crashed: " << r.out;
    ASSERT_FALSE(r.out.empty());
    EXPECT_EQ(r.out.find('\n'), r.out.size() - 1) << "not one line: " << r.out;
    EXPECT_NE(r.out.find((dir / c.file).string()), std::string::npos) << r.out;
    EXPECT_NE(r.out.find(c.expect), std::string::npos) << r.out;
    EXPECT_EQ(r.out.rfind("dragd3d: ", 0), 0u) << r.out;
    std::string without_path = r.out;
    without_path.erase(0, without_path.find(c.file) + c.file.size());
    messages.insert(without_path);
  }
  EXPECT_EQ(messages.size(), broken_corpus().size()) << "two inputs gave the same message";
  fs::remove_all(dir);
}

TEST(InfoCli, CleanMeshExitsZeroAndReportsJson) {
  const fs::path dir = test::temp_dir("info-clean");
  write(dir / "tetra.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 2 3 4\nf 3 1 4\n");
  const auto text = test::run_command(test::quote(test::dragd3d_binary()) + " info " + test::quote(dir / "tetra.obj"));
  EXPECT_EQ(text.exit_code, 0) << text.out;
  EXPECT_NE(text.out.find("problems        none"), std::string::npos) << text.out;
  const auto js = test::run_command(test::quote(test::dragd3d_binary()) + " info --json " + test::quote(dir / "tetra.obj") + " 2>/dev/null");
  ASSERT_EQ(js.exit_code, 0) << js.out;
  const auto j = nlohmann::json::parse(js.out);
  EXPECT_EQ(j["vertices"], 4);
  EXPECT_EQ(j["faces"], 4);
  EXPECT_EQ(j["components"], 1);
  EXPECT_EQ(j["boundary_loops"], 0);
  EXPECT_EQ(j["clean"], true);
  EXPECT_DOUBLE_EQ(j["bounding_box"]["diagonal"].get<double>(), std::sqrt(3.0));
  fs::remove_all(dir);
}

TEST(InfoCli, ChairAndCgalMeshes) {
  const fs::path chair = test::shared_dir().empty() ? fs::path() : test::shared_dir() / "cases/chair/mesh.obj";
  DRAGD3D_REQUIRE_DATA(chair, "the chair case");
  const auto r = test::run_command(test::quote(test::dragd3d_binary()) + " info --json " + test::quote(chair) + " 2>/dev/null");
  ASSERT_LT(r.exit_code, 4) << r.out;
  const auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["vertices"], 2749);
  EXPECT_EQ(j["faces"], 5542);
  EXPECT_EQ(j["uvs"], 4774);
  EXPECT_EQ(j["normals"], 2749);
  EXPECT_EQ(j["materials"], 1);
  std::cout << "chair: " << j["components"] << " components, " << j["boundary_loops"] << " boundary loops, problems "
            << j["problems"].dump() << "\n";
}

}  // namespace
}  // namespace dragd3d
