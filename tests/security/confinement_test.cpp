// Rows 1-4 of issue 34: no file outside the root is read, through uploads, material libraries,
// textures, models or specifications, and outside paths answer alike whether they exist or not.
#include <cstdlib>
#include <vector>

#include "security_fixture.h"  // last: it includes <httplib.h>

namespace dragd3d::test {
namespace {

// Row 1: an upload whose MTL statements name an outside texture, used as the library of a second
// upload, then a job and a save: refused before the texture is opened, nothing copied.
TEST_F(SecureServer, Row01_AnUploadedMaterialLibraryCannotPullInAnOutsideTexture) {
  start();
  const std::string lib = "newmtl m\nmap_Kd " + (outside_ / "secret.txt").string() + "\n" + obj_;
  auto r = upload("lib.obj", lib);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  r = upload("tex.obj", "mtllib lib.obj\nusemtl m\n" + obj_);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const std::string tex = json::parse(r->body)["path"];

  r = get("/api/mesh?path=" + tex);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  expect_nothing_leaked(r->body);
  r = post("/api/jobs", json{{"method", "arap"}, {"spec", spec_for(tex)}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  EXPECT_NE(r->body.find("outside the served folder"), std::string::npos) << r->body;
  expect_nothing_leaked(r->body);
  // Nothing under the root holds the secret's bytes.
  for (const auto& e : fs::recursive_directory_iterator(root_)) {
    if (!e.is_regular_file()) continue;
    EXPECT_EQ(slurp(e.path()).find(kSecret), std::string::npos) << e.path();
  }
}

// Row 2: CR-only line ends hide `mtllib` from a check that splits on LF; the reader itself reads
// the upload, so the outside library is never opened and its first word never quoted.
TEST_F(SecureServer, Row02_AnUploadWithCrLineEndsCannotNameAnOutsideLibrary) {
  start();
  for (const std::string eol : {"\r", "\r\n", "\n"}) {
    std::string obj = "v 0 0 0" + eol + "mtllib " + (outside_ / "secret.txt").string() + eol;
    obj += "v 1 0 0" + eol + "v 0 1 0" + eol + "f 1 2 3" + eol;
    auto r = upload("cr.obj", obj);
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << r->body;
    EXPECT_EQ(r->body.find("root:x"), std::string::npos) << r->body;
    expect_nothing_leaked(r->body);
  }
  EXPECT_FALSE(fs::exists(root_ / "uploads" / "cr.obj"));
}

// Row 3: `model` naming an outside file or folder is refused before anything is read; a model id
// not in the cache answers without the cache's path.
TEST_F(SecureServer, Row03_AModelOutsideTheRootIsNeverReadAndTheCacheNeverShown) {
  const fs::path cache = temp_dir("security-hf");
  ::setenv("HF_HUB_CACHE", cache.c_str(), 1);
  start();
  for (const std::string& model : std::vector<std::string>{(outside_ / "secret.txt").string(), outside_.string(), std::string("/etc"),
                                  std::string("../outside/secret.txt")}) {
    json spec = spec_for("grid.obj");
    spec["prior"] = "dds";
    spec["model"] = model;
    auto r = post("/api/jobs", json{{"spec", spec}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 403) << model << ": " << r->body;
    EXPECT_EQ(r->body.find("header length"), std::string::npos) << r->body;
    expect_nothing_leaked(r->body);
  }
  json spec = spec_for("grid.obj");
  spec["prior"] = "dds";
  spec["model"] = "org/nothere";
  auto r = post("/api/jobs", json{{"spec", spec}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_EQ(r->body.find(cache.string()), std::string::npos) << r->body;
  expect_nothing_leaked(r->body);
  ::unsetenv("HF_HUB_CACHE");
}

// Row 4: an outside mesh answers the same 403 whether it exists or not, also through a symlinked
// folder; listings and errors show no absolute path.
TEST_F(SecureServer, Row04_OutsidePathsAnswerAlikeWhetherTheyExistOrNot) {
  start();
  fs::create_directory_symlink(outside_, root_ / "link");
  std::ofstream(outside_ / "there.obj") << obj_;
  const auto answer = [&](const std::string& mesh) {
    auto r = post("/api/spec/resolve", json{{"spec", spec_for(mesh)}});
    EXPECT_TRUE(r);
    expect_nothing_leaked(r->body);
    return std::make_pair(r->status, json::parse(r->body)["error"].get<std::string>());
  };
  const std::string there = (outside_ / "there.obj").string(), nothere = (outside_ / "nothere.obj").string();
  const auto a = answer(there), b = answer(nothere);
  EXPECT_EQ(a.first, 403);
  EXPECT_EQ(b.first, 403);
  EXPECT_EQ(a.second.substr(0, a.second.find('"')), b.second.substr(0, b.second.find('"')));
  EXPECT_NE(a.second.find(there), std::string::npos) << a.second;  // the path as the client wrote it
  const auto c = answer("link/there.obj"), d = answer("link/nothere.obj");
  EXPECT_EQ(c.first, 403);
  EXPECT_EQ(d.first, 403);
  const auto e = answer("../outside/there.obj"), f = answer("../outside"), g = answer("link");
  EXPECT_EQ(e.first, 403);
  EXPECT_EQ(f.first, 403);
  EXPECT_EQ(g.first, 403);
  for (const std::string& p : std::vector<std::string>{"link/there.obj", "link/nothere.obj", there, nothere}) {
    auto r = get("/api/mesh?path=" + httplib::detail::encode_query_param(p));
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 403) << p;
  }
  // A missing mesh under the root: an error relative to the root.
  const auto h = answer("nothere.obj");
  EXPECT_EQ(h.first, 400);
  auto r = get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  expect_nothing_leaked(r->body);
}

}  // namespace
}  // namespace dragd3d::test
