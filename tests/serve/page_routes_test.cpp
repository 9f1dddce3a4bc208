// The routes the editor page relies on for its feedback (issue 29): a spec checked by the parser
// without running it (POST /api/spec/resolve), the warnings a job logs in its status and events,
// and a job's metrics (GET /api/jobs/ID/metrics).
#include <gtest/gtest.h>

#include <nlohmann/json.hpp>
#include <thread>

#include "dragd3d/core/error.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/serve/server.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

#include "running_server.h"  // last: it includes <httplib.h>

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;
using namespace std::chrono_literals;

constexpr int kN = 20;  // the grid's cells per side: (kN+1)² vertices on [0, 1]²
int vertex(int i, int j) { return j * (kN + 1) + i; }

class PageRoutes : public ::testing::Test {
 protected:
  void SetUp() override {
    root_ = test::temp_dir("serve-page") / "root";
    fs::create_directories(root_);
    Mesh m;
    test::grid_mesh(kN, kN, m.V, m.F);
    write_mesh(m, root_ / "grid.obj");
    serve::ServerOptions o;
    o.root = root_;
    o.port = 0;
    running_ = std::make_unique<test::RunningServer>(o, 30);
    client_ = &running_->client();
    port_ = running_->port();
  }
  void TearDown() override { running_.reset(); }
  httplib::Result post(const std::string& path, const json& body) {
    return client_->Post(path.c_str(), body.dump(), "application/json");
  }
  json get_json(const std::string& path) {
    auto r = client_->Get(path.c_str());
    EXPECT_TRUE(r) << path;
    return r ? json::parse(r->body) : json();
  }
  json wait_ended(const std::string& id) {
    for (int k = 0; k < 3000; ++k) {
      const json s = get_json("/api/jobs/" + id);
      if (s["status"] != "loading" && s["status"] != "running") return s;
      std::this_thread::sleep_for(20ms);
    }
    ADD_FAILURE() << "job " << id << " did not end";
    return json();
  }
  // Two square patches of the grid as the region; the handle pulls the centre of the first.
  static json two_patch_spec(int iterations) {
    json verts = json::array();
    for (int j = 0; j <= kN; ++j)
      for (int i = 0; i <= kN; ++i)
        if ((i >= 2 && i <= 7 && j >= 2 && j <= 7) || (i >= 13 && i <= 18 && j >= 13 && j <= 18)) verts.push_back(vertex(i, j));
    return json{{"mesh", "grid.obj"},
                {"prior", "none"},
                {"iterations", iterations},
                {"region", {{"vertices", verts}}},
                {"handles", {{{"vertex", vertex(4, 4)}, {"offset", {0.0, 0.0, 0.1}}}}}};
  }

  fs::path root_;
  std::unique_ptr<test::RunningServer> running_;
  int port_ = 0;
  httplib::Client* client_ = nullptr;
};

TEST_F(PageRoutes, ResolveChecksASpecWithTheParserWithoutRunningIt) {
  json spec = two_patch_spec(50);
  spec["target_schedule"] = {{{"iteration", 0}, {"targets", {{0.2, 0.2, 0.05}}}},
                             {{"iteration", 20}, {"targets", {{0.25, 0.2, 0.12}}}}};
  auto r = post("/api/spec/resolve", {{"spec", spec}, {"name", "two.json"}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 200) << r->body;
  const json a = json::parse(r->body);
  EXPECT_EQ(a["mesh"], "grid.obj");
  ASSERT_EQ(a["resolved"]["handles"].size(), 1u);
  EXPECT_EQ(a["resolved"]["final_targets"], json({{0.25, 0.2, 0.12}}));
  EXPECT_EQ(a["resolved"]["iterations"], 50);
  EXPECT_GT(a["resolved"]["region_faces"].size(), 0u);
  EXPECT_TRUE(get_json("/api/jobs")["jobs"].empty()) << "resolving started a job";
  // A bad field gets 400 and exactly the parser's one-line message.
  for (const auto& [key, value] : std::vector<std::pair<std::string, json>>{
           {"mode", "banana"}, {"iterations", -5}, {"handles", "oops"}}) {
    json bad = two_patch_spec(50);
    bad[key] = value;
    std::string want;
    try {
      load_edit_spec_json(bad, root_, "bad.json", json::object());
    } catch (const InvalidInput& e) {
      want = e.what();
    }
    ASSERT_FALSE(want.empty()) << key;
    r = post("/api/spec/resolve", {{"spec", bad}, {"name", "bad.json"}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 400) << key;
    EXPECT_EQ(json::parse(r->body)["error"], want.substr(0, want.find('\n'))) << key;
  }
  // A handle on a face that does not exist fails at resolution, with the resolver's message.
  json far = two_patch_spec(50);
  far["handles"] = {{{"face", 99999}, {"barycentric", {1, 0, 0}}, {"offset", {0, 0, 0.1}}}};
  r = post("/api/spec/resolve", {{"spec", far}, {"name", "far.json"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(json::parse(r->body)["error"].get<std::string>().find("99999"), std::string::npos) << r->body;
}

TEST_F(PageRoutes, AJobsWarningsReachItsStatusAndItsMetricsMatchItsSummary) {
  auto r = post("/api/jobs", {{"spec", two_patch_spec(200)}});
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  const json created = json::parse(r->body);
  const std::string id = created["id"];
  const json s = wait_ended(id);
  ASSERT_EQ(s["status"], "done") << s.dump();
  ASSERT_EQ(s["warnings"].size(), 1u) << s.dump();
  EXPECT_NE(s["warnings"][0].get<std::string>().find("1 connected component(s) without a handle are left unchanged"),
            std::string::npos)
      << s["warnings"][0];
  const json m = get_json("/api/jobs/" + id + "/metrics");
  EXPECT_EQ(m["id"], id);
  EXPECT_EQ(m["flipped_faces"]["count"], s["summary"]["flipped_faces"]);
  EXPECT_NEAR(m["handle_error"]["max_pct"].get<double>(), s["summary"]["max_handle_error_pct"].get<double>(), 1e-9);
  EXPECT_EQ(m["self_intersections"]["after"], 0);
  EXPECT_EQ(m["outside_region"]["moved"], 0);
  // A job without such a region logs nothing.
  json one = two_patch_spec(50);
  one["region"] = {{"sphere", {{"center", {0.2, 0.2, 0}}, {"radius", 0.15}}}};
  r = post("/api/jobs", {{"spec", one}});
  ASSERT_TRUE(r);
  const json s2 = wait_ended(json::parse(r->body)["id"]);
  EXPECT_TRUE(s2["warnings"].empty()) << s2.dump();
  r = client_->Get("/api/jobs/999/metrics");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 404);
}

}  // namespace
}  // namespace dragd3d
