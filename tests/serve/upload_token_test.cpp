// `dragd3d serve`'s upload endpoint (POST /api/meshes: size limit, name clashes, names that try to
// leave the upload folder) and its API token (missing, wrong, right; loopback without a token; a
// non-loopback host without one refuses to start), in-process and through the binary.
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "dragd3d/core/error.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/serve/auth.h"
#include "dragd3d/serve/server.h"
#include "support/fixtures.h"
#include "support/mesh_gen.h"

#include "running_server.h"  // last: it includes <httplib.h>

namespace dragd3d {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

std::string slurp(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// Every regular file under `dir` (recursively, symlinks not followed), relative.
std::vector<std::string> files_under(const fs::path& dir) {
  std::vector<std::string> out;
  std::error_code ec;
  for (fs::recursive_directory_iterator it(dir, ec), end; !ec && it != end; it.increment(ec))
    if (it->is_regular_file() && !it->is_symlink()) out.push_back(fs::relative(it->path(), dir).generic_string());
  std::sort(out.begin(), out.end());
  return out;
}

// A grid mesh as OBJ text, and a server on a free loopback port over an empty root (with a folder
// outside it that nothing may reach).
class UploadServer : public ::testing::Test {
 protected:
  void start(const std::string& token = "", std::size_t max_upload = 48u << 20) {
    base_ = test::temp_dir("serve_upload");
    root_ = base_ / "root";
    outside_ = base_ / "outside";
    fs::create_directories(root_);
    fs::create_directories(outside_);
    Mesh m;
    test::grid_mesh(6, 6, m.V, m.F);
    write_mesh(m, base_ / "grid.obj");
    obj_ = slurp(base_ / "grid.obj");
    serve::ServerOptions o = test::loopback_options(root_, token);
    o.max_upload = max_upload;
    running_ = std::make_unique<test::RunningServer>(o);
    client_ = &running_->client();
    port_ = running_->port();
  }
  void TearDown() override { running_.reset(); }
  httplib::Result upload(const std::string& name, const std::string& bytes, const httplib::Headers& h = {}) {
    return client_->Post(("/api/meshes?name=" + httplib::detail::encode_query_param(name)).c_str(), h, bytes,
                         "application/octet-stream");
  }
  static std::string error_of(const httplib::Result& r) { return json::parse(r->body).value("error", ""); }

  fs::path base_, root_, outside_;
  std::string obj_;
  std::unique_ptr<test::RunningServer> running_;
  int port_ = 0;
  httplib::Client* client_ = nullptr;
};

TEST_F(UploadServer, StoresUnderANewNameNeverOverwritingAndTheMeshCanBeEdited) {
  start();
  auto r = upload("grid.obj", obj_);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  json a = json::parse(r->body);
  EXPECT_EQ(a["path"], "uploads/grid.obj");
  EXPECT_EQ(a["vertex_count"], 49);
  EXPECT_EQ(a["face_count"], 72);
  EXPECT_EQ(slurp(root_ / "uploads" / "grid.obj"), obj_);
  // The same name again, with other bytes: a new name, the first file untouched.
  const std::string other = obj_ + "# another upload\n";
  r = upload("grid.obj", other);
  ASSERT_TRUE(r);
  ASSERT_EQ(r->status, 201) << r->body;
  EXPECT_EQ(json::parse(r->body)["path"], "uploads/grid-2.obj");
  EXPECT_EQ(slurp(root_ / "uploads" / "grid.obj"), obj_);
  EXPECT_EQ(slurp(root_ / "uploads" / "grid-2.obj"), other);
  r = upload("grid.obj", obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(json::parse(r->body)["path"], "uploads/grid-3.obj");
  EXPECT_EQ(files_under(root_), (std::vector<std::string>{"uploads/grid-2.obj", "uploads/grid-3.obj", "uploads/grid.obj"}));
  // It is listed and served like any mesh under the root, and a job runs on it.
  auto l = client_->Get("/api/files");
  ASSERT_TRUE(l);
  EXPECT_EQ(json::parse(l->body)["meshes"], json::array({"uploads/grid-2.obj", "uploads/grid-3.obj", "uploads/grid.obj"}));
  const json spec{{"mesh", "uploads/grid.obj"}, {"prior", "none"}, {"iterations", 5}, {"region", "all"},
                  {"handles", {{{"vertex", 24}, {"offset", {0.0, 0.0, 0.1}}}}}};
  r = client_->Post("/api/jobs", json{{"spec", spec}}.dump(), "application/json");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
}

TEST_F(UploadServer, ABodyOverTheLimitGets413AndStoresNothing) {
  start("", 64u << 10);
  std::string big = obj_;
  while (big.size() <= (64u << 10)) big += "# padding to pass the body limit ...............................\n";
  auto r = upload("big.obj", big);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 413);
  // The size, the limit and the option that raises it (issue 36).
  EXPECT_EQ(json::parse(r->body)["error"],
            fmt::format("request body too large: {:.1f} MiB, the limit is 0.1 MiB for mesh uploads (dragd3d serve "
                        "--max-upload MIB raises it)",
                        static_cast<double>(big.size()) / (1u << 20)));
  EXPECT_TRUE(files_under(root_).empty());
  // Just under the limit is stored.
  r = upload("small.obj", obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 201) << r->body;
}

TEST_F(UploadServer, NamesThatLeaveTheFolderOrAreNotMeshesAreRefusedAndWriteNothing) {
  start();
  for (const std::string& name :
       {std::string("../grid.obj"), std::string("../../outside/grid.obj"), std::string("sub/grid.obj"),
        std::string("..\\grid.obj"), (outside_ / "grid.obj").string(), std::string(".hidden.obj"),
        std::string("grid.gltf"), std::string("grid.txt"), std::string(".."), std::string(""),
        std::string("grid\0.obj", 9), std::string("uploads/../../grid.obj")}) {
    auto r = upload(name, obj_);
    ASSERT_TRUE(r) << name;
    EXPECT_EQ(r->status, 400) << name << ": " << r->body;
    EXPECT_EQ(error_of(r).find('\n'), std::string::npos);
  }
  // A percent-encoded traversal arrives decoded, and is refused the same way.
  auto r = client_->Post("/api/meshes?name=..%2fgrid.obj", obj_, "application/octet-stream");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400);
  EXPECT_NE(error_of(r).find("no folders"), std::string::npos) << r->body;
  EXPECT_TRUE(files_under(root_).empty());
  EXPECT_TRUE(files_under(outside_).empty());
  EXPECT_EQ(files_under(base_), (std::vector<std::string>{"grid.obj"}));
  // Bytes that are not a mesh, and an OBJ that would pull a material library from another folder.
  r = upload("bad.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(error_of(r).find("bad.off"), std::string::npos) << r->body;
  r = upload("mat.obj", "mtllib ../../outside/x.mtl\n" + obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 400) << r->body;
  EXPECT_NE(error_of(r).find("in another folder"), std::string::npos) << r->body;
  EXPECT_TRUE(files_under(root_).empty());
}

TEST_F(UploadServer, AnUploadFolderThatLeadsOutOfTheRootIsRefused) {
  start();
  fs::create_directory_symlink(outside_, root_ / "uploads");
  auto r = upload("grid.obj", obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 403) << r->body;
  EXPECT_TRUE(files_under(outside_).empty());
}

constexpr const char* kToken = "0123456789abcdef-test-token";

TEST_F(UploadServer, WithATokenEveryAPIRequestMustCarryIt) {
  start(kToken);
  const httplib::Headers right{{"Authorization", std::string("Bearer ") + kToken}};
  const httplib::Headers wrong{{"Authorization", "Bearer 0123456789abcdef-test-tokem"}};
  const httplib::Headers prefix{{"Authorization", "Bearer 0123456789abcdef"}};
  const httplib::Headers basic{{"Authorization", std::string("Basic ") + kToken}};
  for (const char* path : {"/api/files", "/api/jobs", "/api/jobs/1", "/api/mesh?path=x.obj", "/api/nothing"}) {
    auto r = client_->Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_EQ(r->status, 401) << path;
    EXPECT_NE(error_of(r).find("needs a token"), std::string::npos) << r->body;
    EXPECT_EQ(r->get_header_value("WWW-Authenticate"), "Bearer");
    for (const auto& h : {wrong, prefix, basic}) {
      r = client_->Get(path, h);
      ASSERT_TRUE(r) << path;
      EXPECT_EQ(r->status, 401) << path;
      EXPECT_NE(error_of(r).find("wrong token"), std::string::npos) << r->body;
    }
  }
  // Spellings of an API path that must not slip past the check.
  for (const char* path : {"/%61pi/files", "/api/../api/files", "//api/files", "/api/files/", "/api/files?x=1"}) {
    auto r = client_->Get(path);
    ASSERT_TRUE(r) << path;
    EXPECT_NE(r->status, 200) << path;
    EXPECT_EQ(r->body.find("\"meshes\""), std::string::npos) << path;
  }
  auto r = upload("grid.obj", obj_);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = upload("grid.obj", obj_, wrong);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_TRUE(files_under(root_).empty());
  // The right token: everything answers as without one.
  r = client_->Get("/api/files", right);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = upload("grid.obj", obj_, right);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 201);
  r = client_->Get("/api/mesh?path=uploads/grid.obj", right);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  EXPECT_EQ(json::parse(r->body)["vertex_count"], 49);
  // The page itself is the same in every binary: it needs no token.
  r = client_->Get("/");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

// The page: a browser cannot set a header on an EventSource, so `/?token=T` trades the token for an
// HttpOnly, SameSite=Strict cookie that every API request then carries.
TEST_F(UploadServer, ThePageTradesTheTokenForACookieThatTheAPIAccepts) {
  start(kToken);
  auto r = client_->Get("/?token=0123456789abcdef-test-tokem");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  EXPECT_FALSE(r->has_header("Set-Cookie"));
  EXPECT_NE(error_of(r).find("wrong token"), std::string::npos) << r->body;
  r = client_->Get(std::string("/?token=") + kToken);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 303);
  EXPECT_EQ(r->get_header_value("Location"), "/");
  const std::string cookie = r->get_header_value("Set-Cookie");
  const std::string name = serve::token_cookie_name(port_);
  EXPECT_EQ(cookie, name + "=" + kToken + "; Path=/; HttpOnly; SameSite=Strict");
  const std::string pair = cookie.substr(0, cookie.find(';'));
  r = client_->Get("/api/files", {{"Cookie", "theme=dark; " + pair}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = client_->Get("/api/jobs/1/events", {{"Cookie", pair}});  // the EventSource's request
  ASSERT_TRUE(r);
  EXPECT_NE(r->status, 401);
  for (const std::string& bad : {name + "=0123456789abcdef-test-tokem", name + "=", std::string("x") + pair,
                                std::string("dragd3d_token=") + kToken}) {
    r = client_->Get("/api/files", {{"Cookie", bad}});
    ASSERT_TRUE(r) << bad;
    EXPECT_EQ(r->status, 401) << bad;
  }
  EXPECT_EQ(serve::token_cookie("a=1; dragd3d_token_80=xyz; b=2", "dragd3d_token_80"), "xyz");
  EXPECT_EQ(serve::token_cookie("a=1;dragd3d_token_80=xyz", "dragd3d_token_80"), "xyz");
  EXPECT_EQ(serve::token_cookie("xdragd3d_token_80=xyz", "dragd3d_token_80"), "");
  EXPECT_EQ(serve::token_cookie("dragd3d_token_8080=xyz", "dragd3d_token_80"), "");
  EXPECT_EQ(serve::token_cookie("", "dragd3d_token_80"), "");
}

TEST_F(UploadServer, OnLoopbackWithoutATokenTheAPIAnswers) {
  start();
  auto r = client_->Get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
  r = client_->Get("/api/files", {{"Authorization", "Bearer whatever-the-client-sends"}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

TEST(ServeToken, BearerMatchingAndTokenFiles) {
  EXPECT_TRUE(serve::bearer_token_matches("Bearer abc", "abc"));
  EXPECT_FALSE(serve::bearer_token_matches("Bearer abd", "abc"));
  EXPECT_FALSE(serve::bearer_token_matches("Bearer abc ", "abc"));
  EXPECT_TRUE(serve::bearer_token_matches("bearer abc", "abc"));  // RFC 7235: the scheme in any case
  EXPECT_TRUE(serve::bearer_token_matches("BEARER  abc", "abc"));
  EXPECT_FALSE(serve::bearer_token_matches("Bearerabc", "abc"));
  EXPECT_FALSE(serve::bearer_token_matches("Bearer    ", "abc"));
  EXPECT_FALSE(serve::bearer_token_matches("Bearer ", ""));
  EXPECT_FALSE(serve::bearer_token_matches("", ""));
  const std::string a = serve::generate_token(), b = serve::generate_token();
  EXPECT_EQ(a.size(), 32u);
  EXPECT_NE(a, b);
  EXPECT_EQ(a.find_first_not_of("0123456789abcdef"), std::string::npos);
  const fs::path d = test::temp_dir("token_file");
  std::ofstream(d / "good") << "  " << kToken << "  \nsecond line ignored\n";
  EXPECT_EQ(serve::read_token_file(d / "good"), kToken);
  std::ofstream(d / "short") << "tooshort\n";
  EXPECT_THROW(serve::read_token_file(d / "short"), InvalidInput);
  std::ofstream(d / "space") << "0123456789 abcdef0123\n";
  EXPECT_THROW(serve::read_token_file(d / "space"), InvalidInput);
  EXPECT_THROW(serve::read_token_file(d / "missing"), InvalidInput);
}

// The binary: `dragd3d serve` started as a user starts it.
std::string quote(const fs::path& p) {
  std::string out = "'";
  for (char c : p.string()) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

TEST(ServeCommand, ANonLoopbackHostWithoutATokenRefusesToStart) {
  const fs::path d = test::temp_dir("serve_refuse");
  // `timeout`: were it to start after all, the test fails instead of hanging.
  const auto r = test::run_command("timeout 20 " + quote(test::dragd3d_binary()) + " serve --root " + quote(d) +
                                   " --host 0.0.0.0 --port 0");
  EXPECT_NE(r.exit_code, 0) << r.out;
  EXPECT_NE(r.exit_code, 124) << "it started: " << r.out;
  EXPECT_NE(r.out.find("--host 0.0.0.0 is not a loopback address: pass --token-file"), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("dragd3d serve: http"), std::string::npos) << r.out;
  std::ofstream(d / "short") << "short\n";
  const auto s = test::run_command("timeout 20 " + quote(test::dragd3d_binary()) + " serve --root " + quote(d) +
                                   " --token-file " + quote(d / "short") + " --port 0");
  EXPECT_NE(s.exit_code, 0) << s.out;
  EXPECT_NE(s.exit_code, 124) << s.out;
  EXPECT_NE(s.out.find("expected at least 16"), std::string::npos) << s.out;
}

// Starts `dragd3d serve ARGS` on a free loopback port, reads its first lines (the URL, the token),
// and stops it at the end.
class ServeProcess {
 public:
  explicit ServeProcess(const std::string& args) {
    int fd[2];
    EXPECT_EQ(::pipe(fd), 0);
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(fd[1], 1);
      ::close(fd[0]);
      ::execl("/bin/sh", "sh", "-c", ("exec " + quote(test::dragd3d_binary()) + " serve " + args).c_str(),
              static_cast<char*>(nullptr));
      ::_exit(127);
    }
    ::close(fd[1]);
    out_ = ::fdopen(fd[0], "r");
  }
  ~ServeProcess() {
    if (pid_ > 0) {
      ::kill(pid_, SIGTERM);
      int st = 0;
      ::waitpid(pid_, &st, 0);
    }
    if (out_) std::fclose(out_);
  }
  std::string line() {
    char buf[1024];
    return std::fgets(buf, sizeof buf, out_) ? std::string(buf) : std::string();
  }

 private:
  pid_t pid_ = -1;
  FILE* out_ = nullptr;
};

int port_of(const std::string& line) {
  const auto p = line.find("127.0.0.1:");
  return p == std::string::npos ? 0 : std::stoi(line.substr(p + 10));
}

TEST(ServeCommand, AGeneratedTokenIsPrintedAndRequired) {
  const fs::path d = test::temp_dir("serve_token");
  ServeProcess p("--root " + quote(d) + " --port 0 --generate-token");
  const int port = port_of(p.line());
  ASSERT_GT(port, 0);
  const std::string open = p.line();
  EXPECT_NE(open.find("open http://127.0.0.1:"), std::string::npos);
  std::string t = p.line();
  ASSERT_EQ(t.rfind("token: ", 0), 0u) << t;
  t = t.substr(7, t.find_last_not_of("\r\n") - 6);
  EXPECT_EQ(t.size(), 32u);
  EXPECT_NE(open.find("/?token=" + t), std::string::npos) << open;  // the page's address carries it
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 401);
  r = c.Get("/api/files", {{"Authorization", "Bearer " + t}});
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

TEST(ServeCommand, ATokenFileIsRequiredAndLoopbackWithoutOneStillWorks) {
  const fs::path d = test::temp_dir("serve_token_file");
  std::ofstream(d / "token") << kToken << "\n";
  fs::permissions(d / "token", fs::perms::owner_read | fs::perms::owner_write);  // else a warning comes first
  {
    ServeProcess p("--root " + quote(d) + " --port 0 --token-file " + quote(d / "token"));
    const int port = port_of(p.line());
    ASSERT_GT(port, 0);
    httplib::Client c("127.0.0.1", port);
    auto r = c.Get("/api/files", {{"Authorization", "Bearer wrong-wrong-wrong-wrong"}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 401);
    r = c.Get("/api/files", {{"Authorization", std::string("Bearer ") + kToken}});
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 200);
  }
  {  // A base64 token (+ / =): a token from a file is never printed; the page's address, with the
     // token percent-encoded, sets the cookie.
    const std::string b64 = "AbC+dEf/GhI+jKl/mNo=";
    std::ofstream(d / "token64") << b64 << "\n";
    fs::permissions(d / "token64", fs::perms::owner_read | fs::perms::owner_write);
    ServeProcess p("--root " + quote(d) + " --port 0 --token-file " + quote(d / "token64"));
    const int port = port_of(p.line());
    ASSERT_GT(port, 0);
    const std::string open = p.line();
    EXPECT_EQ(open.find(b64), std::string::npos) << open;
    EXPECT_NE(open.find("/?token=<the token in "), std::string::npos) << open;
    httplib::Client c("127.0.0.1", port);
    auto r = c.Get("/?token=AbC%2BdEf%2FGhI%2BjKl%2FmNo%3D");
    ASSERT_TRUE(r);
    EXPECT_EQ(r->status, 303);
    EXPECT_EQ(r->get_header_value("Set-Cookie").rfind(serve::token_cookie_name(port) + "=" + b64 + ";", 0), 0u);
  }
  ServeProcess p("--root " + quote(d) + " --port 0");
  const int port = port_of(p.line());
  ASSERT_GT(port, 0);
  httplib::Client c("127.0.0.1", port);
  auto r = c.Get("/api/files");
  ASSERT_TRUE(r);
  EXPECT_EQ(r->status, 200);
}

}  // namespace
}  // namespace dragd3d
