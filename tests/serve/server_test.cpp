// `dragd3d serve` in-process: the files it refuses, the errors it answers, a job driven through
// the API (targets changed while it runs, cancelled, saved, replayed), the event stream, the
// orphan timeout, and a randomised request loop.
#include "dragd3d/serve/server.h"

#include <gtest/gtest.h>
#include <unistd.h>

#include <fstream>
#include <nlohmann/json.hpp>
#include <random>
#include <thread>

#include "dragd3d/core/error.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/serve/file_access.h"
#include "dragd3d/serve/web_assets.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

#include "running_server.h"  // last: it includes <httplib.h>

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

constexpr const char* kSecret = "the secret outside the root";

// A served folder with a grid mesh (and a secret file beside it, outside the root), and a server
// on a free loopback port.
class Served : public ::testing::Test {
 protected:
  void start(std::chrono::seconds orphan = std::chrono::seconds(30)) {
    base_ = test::temp_dir("serve");
    root_ = base_ / "root";
    fs::create_directories(root_ / "sub");
    std::ofstream(base_ / "secret.txt") << kSecret;
    fs::create_symlink(base_ / "secret.txt", root_ / "link.txt");
    fs::create_directory_symlink(base_, root_ / "up");
    Mesh m;
    test::grid_mesh(20, 20, m.V, m.F);
    write_mesh(m, root_ / "grid.obj");
    rest_ = m.V;
    serve::ServerOptions o;
    o.root = root_;
    o.port = 0;
    o.orphan_timeout = orphan;
    running_ = std::make_unique<test::RunningServer>(o);
    client_ = &running_->client();
    port_ = running_->port();
  }
  void TearDown() override { running_.reset(); }

  // The spec the editor sends: the centre vertex pulled up, a sphere region.
  json spec(int iterations = 4000) const {
    const int centre = 10 * 21 + 10;
    return json{{"mesh", "grid.obj"},
                {"prior", "none"},
                {"iterations", iterations},
                {"region", {{"sphere", {{"center", {0.5, 0.5, 0}}, {"radius", 0.3}}}}},
                {"handles", {{{"vertex", centre}, {"offset", {0.0, 0.0, 0.15}}}}}};
  }
  httplib::Result post(const std::string& path, const json& body) {
    return client_->Post(path.c_str(), body.dump(), "application/json");
  }
  json get_json(const std::string& path) {
    auto r = client_->Get(path.c_str());
    EXPECT_TRUE(r) << path;
    return r ? json::parse(r->body) : json();
  }
  json wait_for(const std::string& id, const std::function<bool(const json&)>& done, std::chrono::seconds limit = 60s) {
    const auto end = std::chrono::steady_clock::now() + limit;
    json s;
    while (std::chrono::steady_clock::now() < end) {
      s = get_json("/api/jobs/" + id);
      if (done(s)) return s;
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "timed out waiting on job " << id << ": " << s.dump();
    return s;
  }
  Eigen::MatrixXd vertices(const std::string& id) {
    auto r = client_->Get(("/api/jobs/" + id + "/vertices?format=f64").c_str());
    EXPECT_TRUE(r && r->status == 200);
    Eigen::MatrixXd V(rest_.rows(), 3);
    EXPECT_EQ(r->body.size(), static_cast<size_t>(V.size()) * sizeof(double));
    const double* d = reinterpret_cast<const double*>(r->body.data());
    for (Eigen::Index i = 0; i < V.rows(); ++i)
      for (int c = 0; c < 3; ++c) V(i, c) = d[3 * i + c];
    return V;
  }

  fs::path base_, root_;
  Eigen::MatrixXd rest_;
  std::unique_ptr<test::RunningServer> running_;
  int port_ = 0;
  httplib::Client* client_ = nullptr;
};

TEST_F(Served, TraversalAttemptsAreRefusedAndReadNothing) {
  start();
  for (const std::string& path : std::vector<std::string>{"/api/file?path=../secret.txt", "/api/file?path=%2e%2e/secret.txt", "/api/file?path=..%2fsecret.txt",
        "/api/file?path=%2e%2e%2fsecret.txt", "/api/file?path=sub/../../secret.txt",
        "/api/file?path=" + (base_ / "secret.txt").string(), "/api/file?path=link.txt",
        "/api/file?path=up/secret.txt", "/api/mesh?path=../secret.txt", "/api/spec?path=up/secret.txt",
        "/../secret.txt", "/%2e%2e/secret.txt", "/..%2fsecret.txt", "/vendor/../../secret.txt"}) {
    auto r = client_->Get(path.c_str());
    ASSERT_TRUE(r) << path;
    EXPECT_TRUE(r->status == 403 || r->status == 404) << path << " -> " << r->status;
    EXPECT_EQ(r->body.find(kSecret), std::string::npos) << path;
  }
  // Inside the root it reads.
  auto r = client_->Get("/api/file?path=grid.obj");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->body.rfind("v ", 0) == 0 || r->body.find("\nv ") != std::string::npos, true);
  // The listing never shows what a symlink out of the root holds.
  const json files = get_json("/api/files");
  EXPECT_EQ(files["meshes"], json::array({"grid.obj"}));
}

TEST(FileAccess, ResolvesOnlyUnderTheRoot) {
  const fs::path d = test::temp_dir("file_access");
  fs::create_directories(d / "root" / "a");
  std::ofstream(d / "root" / "a" / "f.txt") << "x";
  std::ofstream(d / "out.txt") << "x";
  fs::create_symlink(d / "out.txt", d / "root" / "ln");
  const serve::FileAccess fa(d / "root");
  EXPECT_TRUE(fa.resolve("a/f.txt"));
  EXPECT_TRUE(fa.resolve("a/./f.txt"));
  EXPECT_TRUE(fa.resolve("a/../a/f.txt"));  // ".." that stays under the root
  EXPECT_FALSE(fa.resolve("a/../../out.txt"));
  EXPECT_FALSE(fa.resolve("ln/../out.txt"));  // ".." after a link goes up from where the link leads
  EXPECT_FALSE(fa.resolve("ln", false));
  EXPECT_FALSE(fa.locate("a/f.txt", d));  // relative to a base outside the root
  fs::create_symlink(d / "nowhere", d / "root" / "dangling");  // a dangling link out: refused alike
  EXPECT_FALSE(fa.resolve("dangling", false));
  EXPECT_FALSE(fa.resolve("dangling/x", false));
  EXPECT_FALSE(fa.resolve("../out.txt"));
  EXPECT_FALSE(fa.resolve((d / "out.txt").string()));
  EXPECT_FALSE(fa.resolve("ln"));
  EXPECT_FALSE(fa.resolve(std::string("a/f.txt\0x", 9)));
  EXPECT_FALSE(fa.resolve("a/missing"));
  EXPECT_TRUE(fa.resolve("a/missing", false));
  EXPECT_EQ(fa.relative(d / "root" / "a" / "f.txt"), "a/f.txt");
}

TEST_F(Served, BadRequestsGetTheirStatusAndAOneLineMessage) {
  start();
  // Oversized body.
  auto r = client_->Post("/api/jobs", std::string(9u << 20, 'x'), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  // Malformed JSON.
  r = client_->Post("/api/jobs", "{\"spec\": ", "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(json::parse(r->body)["error"].get<std::string>().find("not valid JSON"), std::string::npos);
  // A bad field: the spec parser's own message, as the CLI prints it.
  json bad = spec();
  bad["iterations"] = 0;
  r = post("/api/jobs", {{"spec", bad}, {"name", "edit.json"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  std::string cli;
  try {
    load_edit_spec_json(bad, root_, "edit.json");
  } catch (const InvalidInput& e) {
    cli = e.what();
  }
  EXPECT_EQ(json::parse(r->body)["error"], cli);
  EXPECT_EQ(cli, "edit.json: iterations = 0 must be positive");
  // A mesh outside the root, an unknown method, a bad handle (resolution error), an unknown job.
  bad = spec();
  bad["mesh"] = "../secret.txt";
  r = post("/api/jobs", {{"spec", bad}});
  ASSERT_TRUE(r);
  EXPECT_TRUE(r->status == 403 || r->status == 400) << r->status;
  r = post("/api/jobs", {{"spec", spec()}, {"method", "magic"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  bad = spec();
  bad["handles"][0]["vertex"] = 0;  // a corner: outside the region
  r = post("/api/jobs", {{"spec", bad}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_EQ(json::parse(r->body)["error"].get<std::string>().find('\n'), std::string::npos);
  r = client_->Get("/api/jobs/999");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

TEST_F(Served, AJobFollowsNewTargetsWithoutRestartingAndItsSavedSpecReplaysIt) {
  start();
  auto r = post("/api/jobs", {{"spec", spec(1000000)}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const json started = json::parse(r->body);
  const std::string id = started["id"];
  wait_for(id, [](const json& s) { return s["iteration"].get<int>() >= 30; });
  // A second job on the same mesh is refused while this one runs.
  r = post("/api/jobs", {{"spec", spec(1000000)}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 409);
  // Move the target.
  const json status = get_json("/api/jobs/" + id);
  std::vector<double> t = status["targets"][0];
  const Eigen::Vector3d moved(t[0] + 0.08, t[1] - 0.05, t[2] + 0.05);
  r = post("/api/jobs/" + id + "/targets", {{"targets", {{moved[0], moved[1], moved[2]}}}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const int64_t at_change = json::parse(r->body)["iteration"];
  const json later = wait_for(id, [&](const json& s) { return s["iteration"].get<int64_t>() >= at_change + 600; });
  EXPECT_EQ(later["id"], id);
  EXPECT_EQ(later["status"], "running");
  EXPECT_EQ(later["target_schedule"].size(), 1u);
  r = post("/api/jobs/" + id + "/cancel", json::object());
  ASSERT_TRUE(r);
  const json end = wait_for(id, [](const json& s) { return s["status"] == "stopped"; });
  EXPECT_LT(end["summary"]["max_handle_error_pct"].get<double>(), 1.0);
  // The handle is at the new target, and nothing outside the region moved (bit-equal).
  const Eigen::MatrixXd V = vertices(id);
  const int centre = 10 * 21 + 10;
  EXPECT_LT((V.row(centre).transpose() - moved).norm(), 0.01 * std::sqrt(2.0));
  int outside = 0;
  for (Eigen::Index v = 0; v < V.rows(); ++v) {
    // Vertices farther than the region's radius plus one grid cell are on no region face.
    if ((rest_.row(v) - Eigen::RowVector3d(0.5, 0.5, 0)).norm() < 0.3 + 0.08) continue;
    ++outside;
    EXPECT_EQ(V.row(v), rest_.row(v)) << "vertex " << v << " outside the region moved";
  }
  EXPECT_GT(outside, 100);
  // Save twice: two new names, nothing overwritten.
  r = post("/api/jobs/" + id + "/save", json::object());
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const json saved = json::parse(r->body);
  EXPECT_EQ(saved["mesh"], "grid-edit.obj");
  EXPECT_EQ(saved["spec"], "grid-edit.spec.json");
  r = post("/api/jobs/" + id + "/save", json::object());
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["mesh"], "grid-edit-2.obj");
  r = post("/api/jobs/" + id + "/save", {{"name", "../evil"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  // The saved spec replays the session: the same vertices, bit for bit.
  const EditSpec replay = load_edit_spec(root_ / "grid-edit.spec.json");
  EXPECT_EQ(replay.target_schedule.size(), 1u);
  EditJobOptions o;
  o.write_outputs = false;
  EditJob job(replay, o);
  EXPECT_EQ(job.run().vertices, V);
  EXPECT_EQ(read_mesh(root_ / "grid-edit.obj").V.rows(), V.rows());
}

TEST_F(Served, TheEventStreamSendsStartFramesProgressAndDone) {
  start();
  auto r = post("/api/jobs", {{"spec", spec(300)}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const std::string id = json::parse(r->body)["id"];
  std::string stream;
  httplib::Client c("127.0.0.1", port_);
  c.set_read_timeout(30, 0);
  auto res = c.Get(("/api/jobs/" + id + "/events").c_str(), [&](const char* data, size_t n) {
    stream.append(data, n);
    return true;
  });
  ASSERT_TRUE(res);
  EXPECT_EQ(res->get_header_value("Content-Type"), "text/event-stream");
  EXPECT_EQ(stream.rfind("event: start\n", 0), 0u) << stream.substr(0, 200);
  EXPECT_NE(stream.find("event: frame\n"), std::string::npos);
  EXPECT_NE(stream.find("event: progress\n"), std::string::npos);
  const auto done = stream.rfind("event: done\n");
  ASSERT_NE(done, std::string::npos);
  const json d = json::parse(stream.substr(done + 18, stream.find('\n', done + 18) - done - 18));
  EXPECT_EQ(d["status"], "done");
  EXPECT_EQ(d["summary"]["iterations_done"], 300);
  // The last frame is the final pose (float32 of it).
  const auto last = stream.rfind("event: frame\n");
  const json f = json::parse(stream.substr(last + 19, stream.find('\n', last + 19) - last - 19));
  EXPECT_EQ(f["iteration"], 300);
}

TEST_F(Served, AJobNobodyWatchesIsCancelledAfterTheOrphanTimeout) {
  start(std::chrono::seconds(1));
  auto r = post("/api/jobs", {{"spec", spec(100000)}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const std::string id = json::parse(r->body)["id"];
  const json s = wait_for(id, [](const json& j) { return j["status"] != "running" && j["status"] != "loading"; }, 30s);
  EXPECT_EQ(s["status"], "stopped");
  EXPECT_LT(s["iteration"].get<int>(), 100000);
}

TEST_F(Served, TheEmbeddedPageIsServedFromTheBinary) {
  start();
  ASSERT_GE(serve::web_asset_count(), 1u);
  auto r = client_->Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(r->get_header_value("Content-Type"), "text/html; charset=utf-8");
  EXPECT_NE(r->body.find("<"), std::string::npos);
  for (size_t i = 0; i < serve::web_asset_count(); ++i) {
    const std::string path(serve::web_asset(i).path);
    auto a = client_->Get(path.c_str());
    ASSERT_TRUE(a) << path;
    EXPECT_EQ(a->status, 200) << path;
    EXPECT_EQ(a->body, std::string(serve::web_asset(i).data)) << path;
  }
  EXPECT_EQ(client_->Get("/no/such/file.js")->status, 404);
}

long resident_kib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  return 0;
}

TEST_F(Served, ARandomisedRequestLoopLeavesTheServerAnsweringWithBoundedMemory) {
  start();
  std::mt19937 rng(7);
  const std::vector<std::string> paths = {"/api/files", "/api/mesh?path=grid.obj", "/api/mesh?path=%00", "/api/file?path=",
                                          "/api/spec?path=grid.obj", "/api/jobs", "/api/jobs/1", "/api/jobs/1/vertices",
                                          "/api/jobs/abc", "/", "/src/none.js", "/api/nothing", "/%ff%fe",
                                          "/api/file?path=" + std::string(3000, 'a')};
  const std::vector<std::string> bodies = {"", "{", "[]", "null", "{\"spec\": 1}", "{\"spec\": {}}",
                                           "{\"targets\": [[1, 2]]}", "{\"name\": \"x\"}", std::string(5000, '{'),
                                           "{\"spec\": {\"mesh\": \"grid.obj\", \"handles\": [{\"vertex\": 99999}]}}"};
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < 50; ++i) client_->Get("/api/mesh?path=grid.obj");  // warm the allocator
  const long before = resident_kib();
  int answered = 0;
  for (int i = 0; i < 1000; ++i) {
    const bool get = rng() % 2;
    const std::string target = std::vector<std::string>{"/api/jobs", "/api/jobs/1/targets", "/api/jobs/1/cancel",
                                                        "/api/jobs/1/save", "/api/files"}[rng() % 5];
    const std::string& path = paths[rng() % paths.size()];
    const std::string& body = bodies[rng() % bodies.size()];
    httplib::Result r = get ? client_->Get(path.c_str()) : client_->Post(target.c_str(), body, "application/json");
    if (r) {
      ++answered;
      EXPECT_NE(r->status, 500) << "request " << i << ": " << r->body;
    }
  }
  EXPECT_EQ(answered, 1000);
  EXPECT_LT(std::chrono::steady_clock::now() - t0, 120s);
  auto r = client_->Get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_LT(resident_kib() - before, 100 * 1024) << "resident memory grew by more than 100 MiB";
}

}  // namespace
}  // namespace dragd3d
