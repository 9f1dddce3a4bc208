// `dragd3d serve [MESH|SPEC]`: the browser editor on this machine (docs/serve.md). Serves the
// files under one root folder and the editor built into the binary; prints the URL to open.
// Ctrl-C stops the server and the jobs it runs.
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "command.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/log.h"
#include "dragd3d/serve/auth.h"
#include "dragd3d/serve/file_access.h"
#include "dragd3d/serve/server.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;

struct ServeArgs {
  std::string path, root, host = "127.0.0.1", web_dir, token_file;
  std::vector<std::string> allowed_hosts;
  int port = 8080, orphan_timeout = 30, max_upload_mib = 48;
  bool open = false, generate_token = false, temp_root = false, stop_on_stdin_eof = false;
};

serve::EditorServer* g_server = nullptr;
extern "C" void on_signal(int) {
  if (g_server) g_server->stop();
}

// --stop-on-stdin-eof: the server, while it runs, for the stdin watcher (which must never stop a
// destroyed one).
std::mutex g_watched_mutex;
serve::EditorServer* g_watched = nullptr;

// Blocks on stdin; at its end (the client that holds the pipe's other end exited, however it
// exited) stops the server, again every 100 ms until it has: a stop() before run() is lost.
void watch_stdin() {
  char buf[256];
  for (;;) {
    const ssize_t n = ::read(STDIN_FILENO, buf, sizeof buf);
    if (n == 0 || (n < 0 && errno != EINTR)) break;
  }
  for (;;) {
    {
      std::lock_guard<std::mutex> lock(g_watched_mutex);
      if (!g_watched) return;
      g_watched->stop();
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
}

// --temp-root: a private folder of the server's own, removed with everything in it when the
// server ends (also when it fails to start).
struct TempRoot {
  fs::path path;
  TempRoot() {
    std::string t = (fs::temp_directory_path() / "dragd3d-serve-XXXXXX").string();
    DRAGD3D_CHECK(::mkdtemp(t.data()) != nullptr, "--temp-root: cannot make a folder in {}", fs::temp_directory_path().string());
    path = t;
  }
  ~TempRoot() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
  TempRoot(const TempRoot&) = delete;
  TempRoot& operator=(const TempRoot&) = delete;
};

// Opens `url` in the desktop's browser when there is one (xdg-open), without waiting for it.
void open_browser(const std::string& url) {
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::execlp("xdg-open", "xdg-open", url.c_str(), static_cast<char*>(nullptr));
    ::_exit(127);
  }
  if (pid < 0) log::warn("--open: could not start xdg-open; open {} yourself", url);
}

int run_serve(const ServeArgs& a) {
  serve::ServerOptions o;
  std::error_code ec;
  DRAGD3D_CHECK(!a.temp_root || (a.root.empty() && a.path.empty()), "--temp-root: give no --root and no PATH with it");
  std::unique_ptr<TempRoot> temp;
  if (a.temp_root) temp = std::make_unique<TempRoot>();
  if (!a.path.empty()) {
    DRAGD3D_CHECK(fs::exists(a.path, ec), "{}: no such file (a mesh or an edit specification)", a.path);
    DRAGD3D_CHECK(fs::is_regular_file(a.path, ec), "{}: expected a mesh or an edit specification file", a.path);
  }
  if (temp)
    o.root = temp->path;
  else if (!a.root.empty())
    o.root = a.root;
  else if (!a.path.empty())
    o.root = fs::absolute(a.path).parent_path();
  else
    o.root = fs::current_path();
  DRAGD3D_CHECK(fs::is_directory(o.root, ec), "--root = {}: not a folder", o.root.string());
  const serve::FileAccess files(o.root);
  if (!a.path.empty()) {
    DRAGD3D_CHECK(files.contains(fs::absolute(a.path)), "{}: not under --root {}", a.path, files.root().string());
    o.open = files.relative(fs::absolute(a.path));
  }
  DRAGD3D_CHECK(a.port >= 0 && a.port <= 65535, "--port = {}: expected 0 to 65535 (0: any free port)", a.port);
  DRAGD3D_CHECK(a.orphan_timeout >= 1, "--orphan-timeout = {} must be >= 1 second", a.orphan_timeout);
  DRAGD3D_CHECK(a.max_upload_mib >= 1, "--max-upload = {} must be >= 1 (MiB)", a.max_upload_mib);
  o.max_upload = static_cast<std::size_t>(a.max_upload_mib) << 20;
  o.host = a.host;
  o.allowed_hosts = a.allowed_hosts;
  o.port = a.port;
  o.orphan_timeout = std::chrono::seconds(a.orphan_timeout);
  if (!a.web_dir.empty()) o.web_dir = a.web_dir;
  DRAGD3D_CHECK(a.token_file.empty() || !a.generate_token, "--token-file and --generate-token: give one of them");
  if (!a.token_file.empty()) {
    o.token = serve::read_token_file(a.token_file);
    // On stderr: clients (the Blender add-on, scripts) read the address from stdout's first line.
    if (const std::string w = serve::token_file_warning(a.token_file); !w.empty())
      std::fprintf(stderr, "dragd3d serve: warning: %s\n", w.c_str());
  }
  if (a.generate_token) o.token = serve::generate_token();
  // Off this machine, the token is what stands between the port and the meshes.
  DRAGD3D_CHECK(serve::is_loopback(o.host) || !o.token.empty(),
                "--host {} is not a loopback address: pass --token-file F (or --generate-token) so that only "
                "clients holding the token can read the meshes under {} and start jobs",
                o.host, files.root().string());

  serve::EditorServer server(o);
  const int port = server.bind();
  const std::string shown = o.host.find(':') != std::string::npos ? "[" + o.host + "]" : o.host;
  const std::string url = fmt::format("http://{}:{}/", shown == "0.0.0.0" ? "127.0.0.1" : shown, port);
  // With a token the page's address carries it once (percent-encoded: a base64 token has + / =);
  // the server trades it for a cookie (auth.h). A token from a file is never printed: the line
  // says where to put it.
  std::string page = url;
  if (!o.token.empty()) {
    page += "?token=";
    for (unsigned char c : o.token)
      page += std::isalnum(c) || c == '-' || c == '_' || c == '.' || c == '~' ? std::string(1, static_cast<char>(c))
                                                                            : fmt::format("%{:02X}", c);
  }
  const std::string shown_page = a.token_file.empty() ? page : url + "?token=<the token in " + a.token_file + ">";
  std::printf("dragd3d serve: %s (files under %s); Ctrl-C stops\nopen %s\n", url.c_str(),
              files.root().string().c_str(), shown_page.c_str());
  if (a.generate_token) std::printf("token: %s\n", o.token.c_str());
  std::fflush(stdout);
  g_server = &server;
  auto prev_int = std::signal(SIGINT, on_signal);
  auto prev_term = std::signal(SIGTERM, on_signal);
  if (a.open) open_browser(page);
  if (a.stop_on_stdin_eof) {
    {
      std::lock_guard<std::mutex> lock(g_watched_mutex);
      g_watched = &server;
    }
    std::thread(watch_stdin).detach();
  }
  server.run();
  {
    std::lock_guard<std::mutex> lock(g_watched_mutex);
    g_watched = nullptr;
  }
  std::signal(SIGINT, prev_int == SIG_ERR ? SIG_DFL : prev_int);
  std::signal(SIGTERM, prev_term == SIG_ERR ? SIG_DFL : prev_term);
  g_server = nullptr;
  std::printf("dragd3d serve: stopped\n");
  return 0;
}

const Registrar register_serve(60, [](CLI::App& parent) {
  auto args = std::make_shared<ServeArgs>();
  CLI::App* sub = parent.add_subcommand(
      "serve", "The editor in the browser: click handles, drag them live, paint the region and the rigidity mask, "
               "run the edit with or without the prior, compare with ARAP (docs/serve.md)");
  sub->add_option("path", args->path,
                  "A mesh or an edit specification to open first; its folder is the root unless --root is given");
  sub->add_option("--root", args->root,
                  "The folder whose meshes and specifications are served; nothing outside it is read (default: "
                  "the folder of PATH, else the current folder)");
  sub->add_option("--host", args->host,
                  "Address to listen on (default 127.0.0.1: this machine only; any other address needs "
                  "--token-file or --generate-token)");
  sub->add_option("--allowed-host", args->allowed_hosts,
                  "A host name the browser may reach this server by, besides localhost, loopback addresses and "
                  "--host (repeatable): requests naming any other Host are refused, against DNS rebinding")
      ->allow_extra_args(false);
  sub->add_option("--token-file", args->token_file,
                  "A file whose first line is the API token (at least 16 characters): every /api/ request must "
                  "send `Authorization: Bearer <token>`");
  sub->add_flag("--generate-token", args->generate_token,
                "Make a random API token and print it at start (`token: ...`), instead of --token-file");
  sub->add_option("--port", args->port, "Port (default 8080; 0: any free port, printed)");
  sub->add_flag("--open", args->open, "Open the URL in the desktop's browser (xdg-open)");
  sub->add_option("--orphan-timeout", args->orphan_timeout,
                  "Seconds after the last browser tab watching a job went away before the job is cancelled "
                  "(default 30)");
  sub->add_option("--max-upload", args->max_upload_mib,
                  "The largest mesh upload (POST /api/meshes) in MiB (default 48: a 2M-face mesh as binary PLY); "
                  "larger ones get 413");
  sub->add_flag("--temp-root", args->temp_root,
                "Serve a new private temporary folder (TMPDIR/dragd3d-serve-XXXXXX) instead of --root, and remove "
                "it with everything in it when the server stops");
  sub->add_flag("--stop-on-stdin-eof", args->stop_on_stdin_eof,
                "Stop when standard input reaches its end: a client that starts the server with a pipe as its "
                "stdin (the Blender add-on) takes it down when it exits, however it exits");
  sub->add_option("--web-dir", args->web_dir,
                  "Serve the page from this folder (laid out like web/, with node_modules) instead of the files "
                  "built into the binary: for working on the editor");
  return std::pair<CLI::App*, Action>{sub, [args] { return run_serve(*args); }};
});

}  // namespace
}  // namespace dragd3d::app
