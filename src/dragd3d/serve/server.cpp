#include "dragd3d/serve/server.h"


#include <algorithm>
#include <atomic>
#include <cctype>
#include <condition_variable>
#include <fstream>
#include <mutex>
#include <nlohmann/json.hpp>
#include <regex>
#include <sstream>
#include <thread>

#include "dragd3d/core/check.h"
#include "dragd3d/core/error.h"
#include "dragd3d/core/log.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/job/report.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/mesh/normals.h"
#include "dragd3d/serve/auth.h"
#include "dragd3d/serve/file_access.h"
#include "dragd3d/serve/header_deadline.h"
#include "dragd3d/diffusion/model_dir.h"
#include "dragd3d/serve/job_metrics.h"
#include "dragd3d/serve/jobs.h"
#include "dragd3d/serve/json_body.h"
#include "dragd3d/serve/mesh_payload.h"
#include "dragd3d/serve/redact.h"
#include "dragd3d/serve/request_guard.h"
#include "dragd3d/serve/save_files.h"
#include "dragd3d/serve/spec_paths.h"
#include "dragd3d/serve/spec_resolve.h"
#include "dragd3d/serve/uploads.h"
#include "dragd3d/serve/web_assets.h"

// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

namespace dragd3d::serve {

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;

namespace {

constexpr auto kProgressInterval = std::chrono::milliseconds(50);  // ≤ 20 progress events a second
constexpr int kMaxConnections = 256;  // each on its own thread; more wait in the listen backlog
constexpr int kMaxEventStreams = 64;  // open at once, all jobs together
// What is read and dropped of a body past the limit; httplib drops larger ones unread (a
// Content-Length over it) or stops reading them (chunked).
constexpr size_t kDrainLimit = 64u << 20;

// An HTTP error with its status and one-line message.
struct HttpError : std::runtime_error {
  int status;
  HttpError(int s, const std::string& m) : std::runtime_error(m), status(s) {}
};

json parse_body(const std::string& body) {
  if (body.empty()) return json::object();
  json j = parse_json_bounded(body, "request body");
  if (!j.is_object()) throw HttpError(400, "request body: expected a JSON object, got " + std::string(j.type_name()));
  return j;
}

// One thread per connection, at most kMaxConnections at once: a slow or idle client, or an event
// stream, holds a thread of its own, never one that other requests queue for. Each connection's
// headers are watched from its accept on (header_deadline.h).
class ConnectionThreads : public httplib::TaskQueue {
 public:
  ConnectionThreads(HeaderDeadlines* deadlines, const std::atomic<int>* port) : deadlines_(deadlines), port_(port) {}
  void enqueue(std::function<void()> fn) override {
    const uint64_t id = deadlines_->accepted(port_->load());
    std::unique_lock<std::mutex> lock(m_);
    cv_.wait(lock, [this] { return active_ < kMaxConnections; });
    ++active_;
    std::thread([this, id, fn = std::move(fn)] {
      HeaderDeadlines::bind_thread(id);
      fn();
      deadlines_->closed();
      HeaderDeadlines::bind_thread(0);
      std::lock_guard<std::mutex> l(m_);
      --active_;
      cv_.notify_all();
    }).detach();
  }
  void shutdown() override {
    std::unique_lock<std::mutex> lock(m_);
    cv_.wait(lock, [this] { return active_ == 0; });
  }

 private:
  HeaderDeadlines* deadlines_;
  const std::atomic<int>* port_;
  std::mutex m_;
  std::condition_variable cv_;
  int active_ = 0;
};

// A redirect target on this server: the path as it is when it is one ("/", "/index.html"),
// else "/" (a "//host/…" path would send the browser to another host).
std::string same_server_path(const std::string& path) {
  const bool ok = !path.empty() && path[0] == '/' && (path.size() == 1 || (path[1] != '/' && path[1] != '\\')) &&
                  path.find('\\') == std::string::npos;
  return ok ? path : "/";
}

std::string string_field(const json& body, const char* key, const std::string& fallback = "") {
  if (!body.contains(key) || body[key].is_null()) return fallback;
  if (!body[key].is_string()) throw HttpError(400, fmt::format("{}: expected a string", key));
  return body[key].get<std::string>();
}


json status_json(const ServerJob& job) {
  const JobSnapshot s = job.snapshot();
  json targets = json::array();
  for (const Eigen::Vector3d& t : job.targets()) targets.push_back({t[0], t[1], t[2]});
  json schedule = json::array();
  for (const TargetChange& c : job.target_schedule()) {
    json t = json::array();
    for (const Eigen::Vector3d& p : c.targets) t.push_back({p[0], p[1], p[2]});
    schedule.push_back({{"iteration", c.iteration}, {"targets", t}});
  }
  return json{{"id", job.id()},
              {"method", job.method()},
              {"mesh", job.mesh_path().filename().string()},
              {"status", s.status},
              {"error", s.error},
              {"resumed_from", s.resumed_from.empty() ? json(nullptr) : json(s.resumed_from)},
              {"iteration", s.iteration},
              {"iterations", job.spec().iterations},
              {"last", s.last_line},
              {"summary", s.summary},
              {"warnings", s.warnings},
              {"targets", targets},
              {"target_schedule", schedule}};
}

// A file stem the user may choose: letters, digits, '.', '_', '-', not starting with '.'.
bool valid_stem(const std::string& s) {
  if (s.empty() || s.size() > 120 || s[0] == '.') return false;
  for (char c : s)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return false;
  return true;
}

}  // namespace

bool is_loopback(const std::string& host) { return is_loopback_host(host); }

struct EditorServer::Impl {
  ServerOptions options;
  FileAccess files;
  Redactor redact;
  RequestGuard guard;
  JobRegistry jobs;
  HeaderDeadlines deadlines;  // outlives http's connection threads: declared before it
  std::atomic<int> port{0};   // the bound port (bind())
  httplib::Server http;
  std::unique_ptr<FileAccess> web;  // --web-dir
  std::atomic<int> streams{0};

  explicit Impl(ServerOptions o)
      : options(std::move(o)),
        files(options.root),
        redact(files.root(), hf_hub_cache_dirs()),
        guard(options.host, options.allowed_hosts),
        jobs(options.orphan_timeout, files.reference_check()),
        deadlines(std::chrono::duration_cast<std::chrono::milliseconds>(options.read_timeout + options.header_deadline)) {
    if (options.web_dir) web = std::make_unique<FileAccess>(*options.web_dir);
    http.new_task_queue = [this] { return new ConnectionThreads(&deadlines, &port); };
    // The next request's headers are watched from the end of each answer (after it is written).
    http.set_logger([this](const httplib::Request&, const httplib::Response&) { deadlines.answered(); });
    // read_body() enforces max_body and max_upload; past both, httplib answers 413 itself.
    http.set_payload_max_length(std::max({options.max_body, options.max_upload, kDrainLimit}));
    http.set_read_timeout(options.read_timeout);
    http.set_write_timeout(options.read_timeout);
    http.set_keep_alive_timeout(options.read_timeout.count());
    http.set_keep_alive_max_count(1000);
    http.set_tcp_nodelay(true);  // Nagle + delayed ACK cost a kept-alive request ~40 ms
    pre_routing();
    routes();
    upload_route();
    // Last (routes match in order): any other POST, its body read within the limits like any.
    post(".*", [](const httplib::Request& req, const std::string&, httplib::Response&) {
      throw HttpError(404, "no such API endpoint: POST " + req.path);
    });
  }

  void send_json(httplib::Response& res, const json& j, int status = 200) const {
    res.status = status;
    // error_handler_t::replace: a path may not be UTF-8.
    res.set_content(redact(j.dump(-1, ' ', false, json::error_handler_t::replace)), "application/json");
  }

  void send_error(httplib::Response& res, int status, const std::string& message) const {
    send_json(res, json{{"error", message.substr(0, message.find('\n'))}}, status);
  }

  std::string sse(const std::string& event, const json& data) const {
    return "event: " + event + "\ndata: " + redact(data.dump(-1, ' ', false, json::error_handler_t::replace)) + "\n\n";
  }

  // Every handler's errors become {"error": one line} with the right status.
  template <typename F>
  httplib::Server::Handler guarded(F f) {
    return [this, f](const httplib::Request& req, httplib::Response& res) {
      try {
        f(req, res);
      } catch (const HttpError& e) {
        send_error(res, e.status, e.what());
      } catch (const OutsideRoot& e) {
        send_error(res, 403, e.what());
      } catch (const Conflict& e) {
        send_error(res, 409, e.what());
      } catch (const InvalidInput& e) {
        send_error(res, 400, e.what());
      } catch (const ModelLoadError& e) {
        send_error(res, 400, e.what());
      } catch (const IoError& e) {
        send_error(res, 400, e.what());
      } catch (const std::exception& e) {
        send_error(res, 500, e.what());
      }
    };
  }

  // POST `pattern`: the body read as it arrives, at most body_limit(req) bytes (chunked bodies
  // included) within options.body_deadline, then `f(req, body, res)` guarded.
  template <typename F>
  void post(const std::string& pattern, F f) {
    http.Post(pattern, [this, f](const httplib::Request& req, httplib::Response& res, const httplib::ContentReader& reader) {
      guarded([&](const httplib::Request& r, httplib::Response& out) { f(r, read_body(r, reader), out); })(req, res);
    });
  }

  // Mesh uploads have their own limit (--max-upload); JSON bodies 8 MiB.
  static bool is_upload(const httplib::Request& req) { return req.path == "/api/meshes"; }
  size_t body_limit(const httplib::Request& req) const { return is_upload(req) ? options.max_upload : options.max_body; }

  // The 413's message: the size (as far as it is known), the limit and, for uploads, the option.
  // The declared Content-Length, if any.
  static std::optional<size_t> content_length(const httplib::Request& req) {
    if (!req.has_header("Content-Length")) return std::nullopt;
    try {
      return static_cast<size_t>(std::stoull(req.get_header_value("Content-Length")));
    } catch (const std::exception&) {
      return std::nullopt;
    }
  }

  std::string too_large_message(const httplib::Request& req, size_t received) const {
    const std::optional<size_t> declared = content_length(req);  // chunked: only what arrived is known
    const auto mib = [](size_t n) { return fmt::format("{:.1f} MiB", static_cast<double>(n) / (1u << 20)); };
    const std::string what = fmt::format("request body too large: {}{}, the limit is {}", declared ? "" : "over ",
                                         mib(declared.value_or(received)), mib(body_limit(req)));
    return is_upload(req) ? what + " for mesh uploads (dragd3d serve --max-upload MIB raises it)" : what;
  }

  std::string read_body(const httplib::Request& req, const httplib::ContentReader& reader) const {
    const size_t limit = body_limit(req), drain = std::max(kDrainLimit, limit);
    const auto deadline = Clock::now() + options.body_deadline;
    // A declared length past the drain limit is skipped by httplib unread.
    bool too_large = content_length(req).value_or(0) > limit, too_slow = false;
    size_t received = 0;
    std::string body;
    // Past the limit the rest is read and dropped (up to kDrainLimit), so that the client reads
    // the 413 instead of a reset connection.
    const bool read = reader([&](const char* data, size_t n) {
      received += n;
      too_slow = Clock::now() > deadline;
      too_large = too_large || received > limit;
      if (!too_large && !too_slow) body.append(data, n);
      return !too_slow && received <= drain;
    });
    if (too_large) throw HttpError(413, too_large_message(req, received));
    if (too_slow)
      throw HttpError(408, fmt::format("request body not received within {} s", options.body_deadline.count()));
    if (!read) throw HttpError(400, "request body: ended before its length, or not valid chunked encoding");
    return body;
  }

  // Outside the root (or behind a symlink that leaves it): 403, whether it exists or not.
  // Under the root but missing: 404.
  fs::path under_root(const std::string& rel, const char* what, bool must_exist = true) const {
    if (rel.empty() && !must_exist) return files.root();
    const fs::path p = files.require(rel, files.root(), what);
    std::error_code ec;
    if (must_exist && !fs::exists(p, ec)) throw HttpError(404, fmt::format("{} = \"{}\": not found", what, rel));
    return p;
  }

  std::shared_ptr<ServerJob> job_of(const httplib::Request& req) const {
    const std::string id = req.matches[1];
    std::shared_ptr<ServerJob> job = jobs.find(id);
    if (!job) throw HttpError(404, fmt::format("job {}: no such job", id));
    return job;
  }

  std::string file_url(const fs::path& p) const {
    if (!files.contains(p)) return "";
    std::string rel = files.relative(p);
    return "/api/file?path=" + httplib::detail::encode_query_param(rel);
  }

  // Before any route: the request guard (request_guard.h), then the token.
  void pre_routing() {
    http.set_pre_routing_handler([this](const httplib::Request& req, httplib::Response& res) {
      deadlines.headers_received();
      RequestHead head{req.method, req.path, req.get_header_value("Host"), req.get_header_value("Origin"),
                       req.get_header_value("Content-Type"), req.get_header_value("Content-Encoding"),
                       req.has_header(kClientHeader)};
      if (const std::optional<Refusal> r = guard.check(head)) {
        res.set_header("Connection", "close");  // the body, if any, is never read
        send_error(res, r->status, r->message);
        return httplib::Server::HandlerResponse::Handled;
      }
      return check_token(req, res);
    });
  }

  // --token-file: every /api/ request carries the token, as a bearer header or as the page's
  // cookie; the page's own files stay public (they are the same in every copy of the binary).
  // `/?token=T` trades a right token for the cookie (named after the port: cookies are per host,
  // not per port; HttpOnly: no script reads it; SameSite=Strict: no other site's page sends it)
  // and redirects to the same path on this server, so the token leaves the address bar.
  httplib::Server::HandlerResponse check_token(const httplib::Request& req, httplib::Response& res) {
    if (options.token.empty()) return httplib::Server::HandlerResponse::Unhandled;
    const std::string cookie = token_cookie_name(options.port);
    if (req.path.rfind("/api/", 0) != 0) {
      if (!req.has_param("token")) return httplib::Server::HandlerResponse::Unhandled;
      if (!token_matches(req.get_param_value("token"), options.token)) {
        send_error(res, 401, "wrong token in the address: open the URL dragd3d serve printed");
        return httplib::Server::HandlerResponse::Handled;
      }
      res.set_header("Set-Cookie", fmt::format("{}={}; Path=/; HttpOnly; SameSite=Strict", cookie, options.token));
      res.set_redirect(same_server_path(req.path), 303);
      return httplib::Server::HandlerResponse::Handled;
    }
    if (bearer_token_matches(req.get_header_value("Authorization"), options.token) ||
        token_matches(token_cookie(req.get_header_value("Cookie"), cookie), options.token))
      return httplib::Server::HandlerResponse::Unhandled;
    res.set_header("WWW-Authenticate", "Bearer");
    send_error(res, 401,
               req.has_header("Authorization")
                   ? "wrong token: send the server's token (dragd3d serve --token-file) as Authorization: Bearer <token>"
                   : "this server needs a token: send Authorization: Bearer <token> (dragd3d serve --token-file)");
    return httplib::Server::HandlerResponse::Handled;
  }

  // POST /api/meshes?name=N, the mesh file's bytes as the body (uploads.h).
  void upload_route() {
    post("/api/meshes", [this](const httplib::Request& req, const std::string& body, httplib::Response& res) {
      const StoredUpload u = store_upload(files, req.get_param_value("name"), body);
      send_json(res, json{{"path", u.path}, {"vertex_count", u.vertex_count}, {"face_count", u.face_count}}, 201);
    });
  }

  void routes() {
    http.Get("/api/files", guarded([this](const httplib::Request&, httplib::Response& res) {
      const FileAccess::Listing l = files.list();
      send_json(res, json{{"root", files.root().filename().string()},  // its name: never where it is
                          {"meshes", l.meshes},
                          {"specs", l.specs},
                          {"truncated", l.truncated},
                          {"open", options.open.empty() ? json(nullptr) : json(options.open)}});
    }));

    http.Get("/api/mesh", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const fs::path p = under_root(req.get_param_value("path"), "path");
      const Mesh mesh = read_mesh(p, files.reference_check());
      send_json(res, mesh_payload(mesh, files.relative(p), [this](const fs::path& t) { return file_url(t); }));
    }));

    http.Get("/api/file", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const fs::path p = under_root(req.get_param_value("path"), "path");
      std::error_code ec;
      if (!fs::is_regular_file(p, ec)) throw HttpError(404, fmt::format("path = \"{}\": not a file", req.get_param_value("path")));
      std::ifstream in(p, std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      res.set_content(ss.str(), content_type_for(p).c_str());
    }));

    http.Get("/api/spec", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const fs::path p = under_root(req.get_param_value("path"), "path");
      std::ifstream in(p, std::ios::binary);
      std::stringstream text;
      text << in.rdbuf();
      const std::string name = p.filename().string();
      const json original = parse_json_bounded(text.str(), name);
      json checked = original, no_overrides = json::object();
      confine_spec_paths(files, p.parent_path(), checked, no_overrides);
      const EditSpec spec = load_edit_spec_json(checked, p.parent_path(), name);
      const Mesh mesh = read_mesh(spec.mesh, files.reference_check());
      const ResolvedEdit r = resolve_edit_spec(spec, mesh);
      send_json(res, json{{"path", files.relative(p)},
                          {"spec", original},
                          {"mesh", files.relative(spec.mesh)},
                          {"resolved", resolved_edit_json(spec, r)}});
    }));

    // A specification checked and resolved by the parser `dragd3d edit` uses, without running
    // it: the page's import shows the parser's own one-line message (issue 29, point 10).
    post("/api/spec/resolve", [this](const httplib::Request&, const std::string& text, httplib::Response& res) {
      json body = parse_body(text);
      const fs::path base = spec_base(body);
      json no_overrides = json::object();
      confine_spec_paths(files, base, body["spec"], no_overrides);
      const std::string name = string_field(body, "name", "spec");
      const EditSpec spec = load_edit_spec_json(body["spec"], base, name, json::object());
      const Mesh mesh = read_mesh(spec.mesh, files.reference_check());
      const ResolvedEdit r = resolve_edit_spec(spec, mesh);
      send_json(res, json{{"mesh", files.relative(spec.mesh)}, {"resolved", resolved_edit_json(spec, r)}});
    });

    http.Get(R"(/api/jobs/(\d+)/metrics)", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const bool si = !(req.has_param("self_intersections") && req.get_param_value("self_intersections") == "0");
      send_json(res, job_metrics_json(*job_of(req), si));
    }));

    post("/api/jobs", [this](const httplib::Request&, const std::string& body, httplib::Response& res) { start_job(body, res); });

    http.Get("/api/jobs", guarded([this](const httplib::Request&, httplib::Response& res) {
      json list = json::array();
      for (const auto& j : jobs.all()) list.push_back(status_json(*j));
      send_json(res, json{{"jobs", list}});
    }));

    http.Get(R"(/api/jobs/(\d+))", guarded([this](const httplib::Request& req, httplib::Response& res) {
      send_json(res, status_json(*job_of(req)));
    }));

    http.Get(R"(/api/jobs/(\d+)/vertices)", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const auto job = job_of(req);
      job->wait_started(std::chrono::seconds(10));
      const std::string format = req.has_param("format") ? req.get_param_value("format") : "f32";
      if (format != "f32" && format != "f64") throw HttpError(400, "format = \"" + format + "\": expected f32 or f64");
      const Eigen::MatrixXd V = job->vertices();
      std::string bytes;
      if (format == "f64") {
        for (Eigen::Index i = 0; i < V.rows(); ++i)
          for (int c = 0; c < 3; ++c) {
            const double d = V(i, c);
            bytes.append(reinterpret_cast<const char*>(&d), sizeof d);
          }
      } else {
        for (Eigen::Index i = 0; i < V.rows(); ++i)
          for (int c = 0; c < 3; ++c) {
            const float f = static_cast<float>(V(i, c));
            bytes.append(reinterpret_cast<const char*>(&f), sizeof f);
          }
      }
      res.set_content(bytes, "application/octet-stream");
    }));

    post(R"(/api/jobs/(\d+)/targets)", [this](const httplib::Request& req, const std::string& text, httplib::Response& res) {
      const auto job = job_of(req);
      const json body = parse_body(text);
      if (!body.contains("targets") || !body["targets"].is_array())
        throw HttpError(400, "targets: expected [[x, y, z], ...], one per handle");
      std::vector<Eigen::Vector3d> t;
      for (size_t k = 0; k < body["targets"].size(); ++k) {
        const json& v = body["targets"][k];
        if (!v.is_array() || v.size() != 3 || !v[0].is_number() || !v[1].is_number() || !v[2].is_number())
          throw HttpError(400, fmt::format("targets[{}]: expected [x, y, z]", k));
        t.emplace_back(v[0].get<double>(), v[1].get<double>(), v[2].get<double>());
      }
      job->set_targets(t);
      send_json(res, json{{"iteration", job->snapshot().iteration}});
    });

    post(R"(/api/jobs/(\d+)/cancel)", [this](const httplib::Request& req, const std::string&, httplib::Response& res) {
      const auto job = job_of(req);
      job->cancel();
      send_json(res, json{{"id", job->id()}, {"status", job->snapshot().status}});
    });

    post(R"(/api/jobs/(\d+)/save)", [this](const httplib::Request& req, const std::string& body, httplib::Response& res) {
      save(req, body, res);
    });


    http.Get(R"(/api/jobs/(\d+)/events)", [this](const httplib::Request& req, httplib::Response& res) {
      const std::shared_ptr<ServerJob> job = jobs.find(req.matches[1]);
      if (!job) return send_error(res, 404, fmt::format("job {}: no such job", std::string(req.matches[1])));
      if (streams.load() >= kMaxEventStreams)
        return send_error(res, 503, fmt::format("{} event streams are open: close one first", kMaxEventStreams));
      // ?positions=0: frame events carry only their iteration; the page pulls the positions from
      // /frame when it is ready for them, so a slow page never queues a backlog of frames.
      events(job, res, !(req.has_param("positions") && req.get_param_value("positions") == "0"));
    });

    http.Get(R"(/api/jobs/(\d+)/frame)", guarded([this](const httplib::Request& req, httplib::Response& res) {
      const JobSnapshot s = job_of(req)->snapshot();
      if (s.roi_positions.empty()) throw HttpError(404, fmt::format("job {}: no frame yet", std::string(req.matches[1])));
      res.set_header("X-Iteration", std::to_string(s.frame_iteration));
      res.set_header("Access-Control-Expose-Headers", "X-Iteration");
      res.set_header("Cache-Control", "no-store");
      res.set_content(std::string(reinterpret_cast<const char*>(s.roi_positions.data()), s.roi_positions.size() * sizeof(float)),
                      "application/octet-stream");
    }));

    http.Get(".*", guarded([this](const httplib::Request& req, httplib::Response& res) { static_file(req, res); }));
    http.set_error_handler([this](const httplib::Request& req, httplib::Response& res) {
      if (res.body.empty()) {
        const std::string what = res.status == 413 ? too_large_message(req, 0) : std::string("request failed");
        send_error(res, res.status, fmt::format("{} ({})", what, res.status));
      }
    });
  }

  void static_file(const httplib::Request& req, httplib::Response& res) {
    const std::string& path = req.path;
    if (path.rfind("/api/", 0) == 0) return send_error(res, 404, "no such API endpoint: " + path);
    if (web) {
      std::string rel = path == "/" ? "index.html" : path.substr(1);
      if (rel.rfind("vendor/", 0) == 0) rel = "node_modules/" + rel.substr(7);
      const std::optional<fs::path> p = web->resolve(rel);
      std::error_code ec;
      if (!p || !fs::is_regular_file(*p, ec)) return send_error(res, 404, "not found: " + path);
      std::ifstream in(*p, std::ios::binary);
      std::stringstream ss;
      ss << in.rdbuf();
      res.set_header("Cache-Control", "no-store");
      return res.set_content(ss.str(), content_type_for(*p).c_str());
    }
    const WebAsset* a = find_web_asset(path);
    if (!a) return send_error(res, 404, "not found: " + path);
    res.set_content(std::string(a->data), content_type_for(std::string(a->path)).c_str());
  }

  // The `spec` object of a request and its `base` folder (under the root, a folder).
  fs::path spec_base(const json& body) const {
    if (!body.contains("spec") || !body["spec"].is_object())
      throw HttpError(400, "spec: expected the edit specification (a JSON object)");
    const fs::path base = under_root(string_field(body, "base"), "base", false);
    std::error_code ec;
    if (!fs::is_directory(base, ec)) throw HttpError(400, fmt::format("base = \"{}\": not a folder", string_field(body, "base")));
    return base;
  }

  void start_job(const std::string& text, httplib::Response& res) {
    json body = parse_body(text);
    const fs::path base = spec_base(body);
    const std::string method = string_field(body, "method", "edit");
    if (method != "edit" && method != "arap")
      throw HttpError(400, fmt::format("method = \"{}\": expected \"edit\" or \"arap\"", method));
    json overrides = body.contains("overrides") ? body["overrides"] : json::object();
    if (!overrides.is_object()) throw HttpError(400, "overrides: expected a JSON object");
    confine_spec_paths(files, base, body["spec"], overrides);
    const std::string name = string_field(body, "name", "editor spec");
    EditSpec spec = load_edit_spec_json(body["spec"], base, name, overrides);
    const fs::path mesh = files.require(spec.mesh.string(), base, "mesh");
    const std::shared_ptr<ServerJob> job = jobs.start(method, std::move(spec), mesh, string_field(body, "resume"));
    // A geometry-only edit starts in well under a second: answer with its ROI, or its error.
    job->wait_started(std::chrono::seconds(5));
    const JobSnapshot s = job->snapshot();
    if (s.status == "failed") throw HttpError(s.outside_root ? 403 : 400, s.error);
    json out = status_json(*job);
    out["handles"] = job->handle_count();
    out["roi_vertices"] = base64_u32(job->roi_vertices());
    send_json(res, out, 201);
  }

  void save(const httplib::Request& req, const std::string& text, httplib::Response& res) {
    const auto job = job_of(req);
    const JobSnapshot s = job->snapshot();
    if (s.status != "done" && s.status != "stopped")
      throw Conflict(fmt::format("job {} is {}: save a job that is done or stopped", job->id(), s.status));
    const json body = parse_body(text);
    const fs::path input = job->mesh_path();
    const std::string stem = string_field(body, "name", input.stem().string() + "-edit");
    if (!valid_stem(stem))
      throw HttpError(400, fmt::format("name = \"{}\": use letters, digits, '.', '_' and '-' (not starting with '.')", stem));
    const fs::path dir = input.parent_path();
    json spec = job->resolved_spec();
    spec["mesh"] = input.filename().string();
    if (spec.contains("model") && spec["model"].is_string())
      spec["model"] = model_for_saved_spec(files, spec["model"].get<std::string>(), dir);
    spec.erase("output");
    std::string note;
    if (job->method() == "edit") {
      spec["iterations"] = s.iteration;
      const std::vector<TargetChange> schedule = job->target_schedule();
      if (!schedule.empty()) {
        json ts = json::array();
        for (const TargetChange& c : schedule) {
          json t = json::array();
          for (const Eigen::Vector3d& p : c.targets) t.push_back({p[0], p[1], p[2]});
          ts.push_back({{"iteration", c.iteration}, {"targets", t}});
        }
        spec["target_schedule"] = ts;
      }
      note = s.resumed_from.empty()
                 ? "saved by dragd3d serve: `dragd3d edit` on this file reproduces the saved mesh"
                 : "saved by dragd3d serve from a job that resumed job " + s.resumed_from +
                       "'s pose: `dragd3d edit` on this file starts from the rest pose instead";
    } else {
      note = "saved by dragd3d serve from an ARAP run: `dragd3d arap` on this file reproduces the saved mesh";
    }
    spec["description"] = note;
    // The file's mesh (a welded soup's own faces), its normals recomputed.
    const EditJob* edit_job = job->edit_job();
    Mesh out = edit_job ? edit_job->output_mesh(job->vertices()) : with_positions(job->mesh(), job->vertices());
    const SavedFiles saved = save_result(std::move(out), dir, stem, input.extension().string(),
                                         spec.dump(1, ' ', false, json::error_handler_t::replace) + "\n");
    send_json(res, json{{"mesh", files.relative(saved.mesh)}, {"spec", files.relative(saved.spec)}, {"note", note}}, 201);
  }

  void events(const std::shared_ptr<ServerJob>& job, httplib::Response& res, bool with_positions) {
    struct Stream {
      bool started = false;
      uint64_t line = 0, frame = 0, preview = 0;
      Clock::time_point last_progress{};
      bool done = false;
    };
    auto st = std::make_shared<Stream>();
    job->stream_opened();
    ++streams;
    res.set_header("Cache-Control", "no-store");
    res.set_chunked_content_provider(
        "text/event-stream",
        [this, job, st, with_positions](size_t, httplib::DataSink& sink) {
          std::string out;
          if (!st->started) {
            job->wait_started(std::chrono::seconds(1));
            const JobSnapshot s = job->snapshot();
            if (s.status == "loading") return sink.write(": loading\n\n", 11);
            st->started = true;
            out += sse("start", json{{"id", job->id()},
                                     {"method", job->method()},
                                     {"iterations", job->spec().iterations},
                                     {"vertex_count", job->mesh().num_vertices()},
                                     {"roi_vertices", base64_u32(job->roi_vertices())},
                                     {"warnings", s.warnings},
                                     {"history", job->history()}});
          }
          // Progress is throttled: while it is, only frames, previews and the end wake us.
          const auto since = Clock::now() - st->last_progress;
          const bool throttled = since < kProgressInterval;
          JobSnapshot s = job->snapshot();
          if (out.empty()) {
            const auto timeout = throttled ? std::chrono::duration_cast<std::chrono::milliseconds>(kProgressInterval - since)
                                           : std::chrono::milliseconds(1000);
            s = job->wait(throttled ? s.line_seq : st->line, st->frame, st->preview, timeout);
          }
          if (s.frame_seq != st->frame && !s.roi_positions.empty()) {
            st->frame = s.frame_seq;
            if (with_positions) {
              const std::string bytes(reinterpret_cast<const char*>(s.roi_positions.data()), s.roi_positions.size() * sizeof(float));
              out += sse("frame", json{{"iteration", s.frame_iteration}, {"positions", base64_encode(bytes)}});
            } else {
              out += sse("frame", json{{"iteration", s.frame_iteration}});
            }
          }
          if (s.line_seq != st->line && (Clock::now() - st->last_progress >= kProgressInterval || s.finished())) {
            st->line = s.line_seq;
            st->last_progress = Clock::now();
            out += sse("progress", s.last_line);
          }
          if (s.preview_seq != st->preview) {
            st->preview = s.preview_seq;
            out += sse("preview", json{{"iteration", s.preview_iteration}, {"png", base64_encode(s.preview_png)}});
          }
          if (s.finished() && s.line_seq == st->line && s.frame_seq == st->frame) {
            out += sse("done", json{{"status", s.status}, {"error", s.error}, {"summary", s.summary}, {"warnings", s.warnings}});
            if (!sink.write(out.data(), out.size())) return false;
            sink.done();
            return true;
          }
          if (out.empty()) out = ": ping\n\n";
          return sink.write(out.data(), out.size());
        },
        [this, job](bool) {
          --streams;
          job->stream_closed();
        });
  }
};

EditorServer::EditorServer(ServerOptions options) : impl_(std::make_unique<Impl>(std::move(options))) {}

EditorServer::~EditorServer() { stop(); }

int EditorServer::bind() {
  const ServerOptions& o = impl_->options;
  int port = o.port;
  if (port == 0) {
    port = impl_->http.bind_to_any_port(o.host);
    DRAGD3D_CHECK_AS(IoError, port > 0, "--host {}: cannot bind any port", o.host);
  } else {
    DRAGD3D_CHECK_AS(IoError, impl_->http.bind_to_port(o.host, port),
                     "--host {} --port {}: cannot bind (in use, or not an address of this machine?)", o.host, port);
  }
  impl_->options.port = port;
  impl_->port = port;
  return port;
}

void EditorServer::run() { impl_->http.listen_after_bind(); }

void EditorServer::stop() {
  if (impl_ && impl_->http.is_running()) impl_->http.stop();
}

const ServerOptions& EditorServer::options() const { return impl_->options; }

}  // namespace dragd3d::serve
