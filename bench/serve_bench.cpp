// The editor's interactivity (issue "browser editor", point 4), measured through the real server
// and its event stream on loopback, beside the CLI's geometry-only iteration rate on the same mesh
// in the same run:
//  - the geometry-only iteration rate of the edit job alone (what `dragd3d edit --prior none` runs);
//  - from Run (POST /api/jobs) to the first progress event with the handle error < 1 % of the
//    bounding-box diagonal;
//  - frames per second of the stream while the job runs;
//  - from a target change (POST /api/jobs/ID/targets) to the first frame that reflects it (a
//    frame of a later iteration), over 20 changes, median and maximum.
//
//   serve_bench [--mesh=FILE] [--threads=N] [--changes=20]
//
// Default mesh: data/cgal/meshes/ChineseDragon-10kv.off (19,994 faces; scripts/setup.sh extracts
// it). The handle is the vertex with the largest z, the region a sphere of 0.35 × the diagonal
// around it, the target 5 % of the diagonal away. A markdown table is printed last.
#include <ATen/Parallel.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>
#include <vector>

#include "dragd3d/core/threads.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/mesh/mesh_io.h"
#include "dragd3d/serve/server.h"

// Last: it includes <resolv.h>, whose `_res` macro breaks Eigen's headers.
#include <httplib.h>

namespace fs = std::filesystem;
using nlohmann::json;
using Clock = std::chrono::steady_clock;
using namespace dragd3d;

namespace {

double ms_between(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

struct Stream {
  std::mutex m;
  std::condition_variable cv;
  std::vector<std::pair<Clock::time_point, int64_t>> frames;  // arrival, iteration
  std::vector<std::pair<Clock::time_point, double>> progress;  // arrival, handle error %
  std::atomic<bool> stop{false};
};

}  // namespace

int main(int argc, char** argv) {
  fs::path mesh_path = fs::path(DRAGD3D_DATA_DIR) / "cgal" / "meshes" / "ChineseDragon-10kv.off";
  int threads = 0, changes = 20;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--mesh=", 0) == 0) mesh_path = a.substr(7);
    else if (a.rfind("--threads=", 0) == 0) threads = std::stoi(a.substr(10));
    else if (a.rfind("--changes=", 0) == 0) changes = std::max(1, std::stoi(a.substr(10)));
    else {
      std::fprintf(stderr, "serve_bench: unknown argument %s (see the comment at the top of bench/serve_bench.cpp)\n", argv[i]);
      return 2;
    }
  }
  if (!fs::exists(mesh_path)) {
    std::fprintf(stderr, "serve_bench: %s not found (run scripts/setup.sh, or pass --mesh=FILE)\n", mesh_path.c_str());
    return 2;
  }
  configure_allocator();
  at::set_num_threads(threads > 0 ? threads : thread_count());
  const fs::path root = fs::temp_directory_path() / ("dragd3d_serve_bench_" + std::to_string(::getpid()));
  fs::create_directories(root);
  const Mesh mesh = read_mesh(mesh_path);
  const fs::path local = root / ("mesh" + mesh_path.extension().string());
  write_mesh(mesh, local);
  Eigen::Index top = 0;
  mesh.V.col(2).maxCoeff(&top);
  const double diag = bounding_box_diagonal(mesh.V);
  const Eigen::Vector3d p = mesh.V.row(top).transpose();
  json spec{{"mesh", local.filename().string()},
            {"prior", "none"},
            {"iterations", 100000},
            {"region", {{"sphere", {{"center", {p[0], p[1], p[2]}}, {"radius", 0.35 * diag}}}}},
            {"handles", {{{"vertex", top}, {"offset", {0.03 * diag, 0.0, 0.04 * diag}}}}}};
  std::printf("serve_bench: %s, %d vertices, %d faces, %d threads\n", mesh_path.filename().c_str(), mesh.num_vertices(),
              mesh.num_faces(), at::get_num_threads());

  // 1. The edit job alone (the CLI's loop, no outputs).
  double cli_rate = 0;
  {
    json s = spec;
    s["iterations"] = 300;
    EditJobOptions o;
    o.write_outputs = false;
    EditJob job(load_edit_spec_json(s, root, "bench.json"), o);
    const auto t0 = Clock::now();
    const EditJobResult r = job.run();
    cli_rate = r.iterations_done / std::chrono::duration<double>(Clock::now() - t0).count();
    std::printf("edit job alone: %.0f it/s (ROI %lld faces)\n", cli_rate, static_cast<long long>(job.edit().roi().F.rows()));
  }

  // 2. Through the server.
  serve::ServerOptions so;
  so.root = root;
  so.port = 0;
  serve::EditorServer server(so);
  const int port = server.bind();
  std::thread serving([&] { server.run(); });
  httplib::Client client("127.0.0.1", port);
  client.set_read_timeout(30, 0);
  const auto run_at = Clock::now();
  auto r = client.Post("/api/jobs", json{{"spec", spec}}.dump(), "application/json");
  if (!r || r->status != 201) {
    std::fprintf(stderr, "serve_bench: starting the job failed: %s\n", r ? r->body.c_str() : "no answer");
    server.stop();
    serving.join();
    return 1;
  }
  const std::string id = json::parse(r->body)["id"];
  Stream st;
  std::thread listener([&] {
    httplib::Client c("127.0.0.1", port);
    c.set_read_timeout(60, 0);
    std::string buf;
    c.Get(("/api/jobs/" + id + "/events").c_str(), [&](const char* data, size_t n) {
      buf.append(data, n);
      for (size_t end; (end = buf.find("\n\n")) != std::string::npos; buf.erase(0, end + 2)) {
        const std::string ev = buf.substr(0, end);
        const auto now = Clock::now();
        const auto data_at = ev.find("data: ");
        if (data_at == std::string::npos) continue;
        if (ev.rfind("event: frame", 0) == 0) {
          const json f = json::parse(ev.substr(data_at + 6));
          std::lock_guard<std::mutex> lock(st.m);
          st.frames.emplace_back(now, f["iteration"].get<int64_t>());
        } else if (ev.rfind("event: progress", 0) == 0) {
          const json f = json::parse(ev.substr(data_at + 6));
          std::lock_guard<std::mutex> lock(st.m);
          st.progress.emplace_back(now, f["max_handle_error_pct"].get<double>());
        }
        st.cv.notify_all();
      }
      return !st.stop.load();
    });
  });
  // Time to < 1 % of the diagonal.
  double to_one_percent = -1;
  {
    std::unique_lock<std::mutex> lock(st.m);
    st.cv.wait_for(lock, std::chrono::seconds(60), [&] {
      for (const auto& [t, e] : st.progress)
        if (e < 1.0) return to_one_percent = ms_between(run_at, t), true;
      return false;
    });
  }
  // Frames per second over 3 s.
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  size_t f0;
  {
    std::lock_guard<std::mutex> lock(st.m);
    f0 = st.frames.size();
  }
  const auto w0 = Clock::now();
  std::this_thread::sleep_for(std::chrono::seconds(3));
  double fps;
  {
    std::lock_guard<std::mutex> lock(st.m);
    fps = (st.frames.size() - f0) / std::chrono::duration<double>(Clock::now() - w0).count();
  }
  // Target changes, 5 a second.
  std::vector<double> latency;
  for (int k = 0; k < changes; ++k) {
    const double a = 0.04 * diag * std::cos(0.7 * k), b = 0.04 * diag * std::sin(0.7 * k);
    const Eigen::Vector3d t = p + Eigen::Vector3d(a, b, 0.04 * diag);
    const auto sent = Clock::now();
    auto tr = client.Post(("/api/jobs/" + id + "/targets").c_str(), json{{"targets", {{t[0], t[1], t[2]}}}}.dump(),
                          "application/json");
    if (!tr || tr->status != 200) break;
    const int64_t at = json::parse(tr->body)["iteration"];
    std::unique_lock<std::mutex> lock(st.m);
    double got = -1;
    st.cv.wait_for(lock, std::chrono::seconds(5), [&] {
      for (auto it = st.frames.rbegin(); it != st.frames.rend() && it->first >= sent; ++it)
        if (it->second > at) got = ms_between(sent, it->first);
      return got >= 0;
    });
    latency.push_back(got);
    lock.unlock();
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
  st.stop = true;
  client.Post(("/api/jobs/" + id + "/cancel").c_str(), "", "application/json");
  listener.join();
  server.stop();
  serving.join();
  fs::remove_all(root);

  std::sort(latency.begin(), latency.end());
  const double median = latency.empty() ? -1 : latency[latency.size() / 2];
  const double worst = latency.empty() ? -1 : latency.back();
  std::printf("\n| measure (%s, %d faces, %d threads) | value | target |\n|---|---:|---|\n",
              mesh_path.filename().c_str(), mesh.num_faces(), at::get_num_threads());
  std::printf("| edit job alone (the CLI's geometry-only loop) | %.0f it/s | |\n", cli_rate);
  std::printf("| Run -> handle error < 1 %% of the diagonal | %.0f ms | < 3000 ms |\n", to_one_percent);
  std::printf("| stream frames per second while running | %.1f | >= 20 |\n", fps);
  std::printf("| target change -> first frame reflecting it, median of %zu | %.0f ms | < 100 ms |\n", latency.size(), median);
  std::printf("| target change -> first frame reflecting it, worst | %.0f ms | < 100 ms |\n", worst);
  return 0;
}
