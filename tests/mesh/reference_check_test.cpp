// read_mesh(path, ReferenceCheck): every file a mesh names is asked about before it is opened,
// and a refusal stops the read (reference_check.h).
#include "dragd3d/mesh/reference_check.h"

#include <gtest/gtest.h>

#include <fstream>
#include <stdexcept>
#include <vector>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "support/fixtures.h"

namespace dragd3d {
namespace {

namespace fs = std::filesystem;

TEST(ReferenceCheck, AsksAboutTheLibraryAndItsTexturesBeforeOpeningThem) {
  const fs::path d = test::temp_dir("reference-check");
  std::ofstream(d / "m.obj") << "mtllib lib.mtl\nusemtl a\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
  std::ofstream(d / "lib.mtl") << "newmtl a\nmap_Kd tex/a.png\n";
  std::vector<std::pair<fs::path, std::string>> asked;
  const Mesh m = read_mesh(d / "m.obj", [&](const fs::path& p, const std::string& w) { asked.emplace_back(p, w); });
  ASSERT_EQ(m.materials.size(), 1u);
  // The library (as written, then as found), the texture likewise.
  ASSERT_EQ(asked.size(), 4u);
  EXPECT_EQ(asked[0], std::make_pair(d / "lib.mtl", std::string("lib.mtl")));
  EXPECT_EQ(asked[2], std::make_pair(d / "tex" / "a.png", std::string("tex/a.png")));

  // A refusal of the library: the library is never read (its bad first line never reported).
  std::ofstream(d / "lib.mtl") << "not-an-mtl-statement\n";
  EXPECT_THROW(read_mesh(d / "m.obj", [](const fs::path& p, const std::string&) {
                 if (p.extension() == ".mtl") throw std::runtime_error("refused");
               }),
               std::runtime_error);
  EXPECT_THROW(read_mesh(d / "m.obj"), IoError);  // without a check it is read, and its error shows
}

}  // namespace
}  // namespace dragd3d
