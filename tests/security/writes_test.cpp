// Row 10 of issue 34: saves and uploads never write through a link planted by a local user who
// can write in the root, and never replace a file (a texture copy included).
#include <unistd.h>

#include <set>
#include <thread>

#include "security_fixture.h"  // last: it includes <httplib.h>

namespace dragd3d::test {
namespace {

// The files under `dir`, links included.
std::set<std::string> entries(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) out.insert(e.path().lexically_relative(dir).string());
  return out;
}

// Links at every name the old server's temporary files took (`<name>.tmp-<pid>-<n>`,
// `.incoming/<pid>-<n><ext>`), each to a file outside the root that does not exist yet.
void plant(const fs::path& dir, const std::string& prefix, const std::string& suffix, const fs::path& outside) {
  for (int n = 0; n < 400; ++n) {
    const std::string name = prefix + std::to_string(::getpid()) + "-" + std::to_string(n) + suffix;
    fs::create_symlink(outside / ("planted-" + name), dir / name);
  }
}

std::string finished_job(SecureServer& s, httplib::Client& c, const json& spec) {
  auto r = c.Post("/api/jobs", {{"X-DragD3D", "1"}}, json{{"method", "arap"}, {"spec", spec}}.dump(), "application/json");
  EXPECT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
  const std::string id = json::parse(r->body)["id"].get<std::string>();
  for (int i = 0; i < 200; ++i) {
    auto st = c.Get(("/api/jobs/" + id).c_str());
    if (st && json::parse(st->body)["status"] == "done") break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return id;
}

TEST_F(SecureServer, Row10_SavesAndUploadsNeverWriteThroughAPlantedLink) {
  start();
  const std::set<std::string> outside_before = entries(outside_);
  plant(root_, "grid-edit.obj.tmp-", "", outside_);
  plant(root_, "grid-edit.spec.json.tmp-", "", outside_);
  const std::string id = finished_job(*this, running_->client(), spec_for("grid.obj"));
  auto r = post("/api/jobs/" + id + "/save", json{{"name", "grid-edit"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
  EXPECT_TRUE(fs::is_regular_file(fs::symlink_status(root_ / "grid-edit.obj")));
  // Saved again: a new name, the first result untouched.
  const std::string first = slurp(root_ / "grid-edit.obj");
  r = post("/api/jobs/" + id + "/save", json{{"name", "grid-edit"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["mesh"], "grid-edit-2.obj") << r->body;
  EXPECT_EQ(slurp(root_ / "grid-edit.obj"), first);

  fs::create_directories(root_ / "uploads" / ".incoming");
  plant(root_ / "uploads" / ".incoming", "", ".obj", outside_);
  r = upload("up.obj", obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
  r = upload("bad.obj", "not a mesh\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_EQ(entries(outside_), outside_before);  // nothing written outside the root
}

// A texture the save must copy (it lies in another folder) takes a fresh name: it never replaces
// a file of its name beside the mesh (another client's upload, say).
TEST_F(SecureServer, Row10_ATextureCopyTakesAFreshName) {
  start();
  fs::create_directories(root_ / "tex");
  fs::create_directories(root_ / "sub");
  std::ofstream(root_ / "tex" / "a.png") << "the texture";
  std::ofstream(root_ / "sub" / "a.png") << "another client's file";
  std::ofstream(root_ / "sub" / "m.mtl") << "newmtl m\nmap_Kd ../tex/a.png\n";
  std::ofstream(root_ / "sub" / "m.obj") << "mtllib m.mtl\nusemtl m\n" << obj_;
  const std::string id = finished_job(*this, running_->client(), spec_for("sub/m.obj"));
  auto r = post("/api/jobs/" + id + "/save", json{{"name", "m-edit"}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  EXPECT_EQ(slurp(root_ / "sub" / "a.png"), "another client's file");
  EXPECT_EQ(slurp(root_ / "sub" / "m-edit-a.png"), "the texture");
  EXPECT_NE(slurp(root_ / "sub" / "m-edit.mtl").find("map_Kd m-edit-a.png"), std::string::npos);
}

}  // namespace
}  // namespace dragd3d::test
