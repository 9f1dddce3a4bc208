#include "batch_run.h"

#include <unistd.h>

#include <chrono>
#include <ctime>
#include <fstream>
#include <optional>
#include <sstream>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/job/arap_job.h"
#include "dragd3d/job/edit_job.h"
#include "dragd3d/job/thumbnail.h"
#include "dragd3d/metrics/edit_metrics.h"
#include "dragd3d/mesh/mesh_io.h"
#include "spec_metrics.h"

namespace dragd3d::app {

namespace fs = std::filesystem;
using nlohmann::json;

namespace {

constexpr const char* kMarker = "run.json";
constexpr const char* kRunning = "run.started";
constexpr const char* kRunLog = "run.log";  // the child's output (cmd_batch.cpp); kept across reruns
constexpr int kThumbnailSize = 160;

std::string read_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) return "<missing>";
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

// FNV-1a, 64 bits: stable across builds and machines (std::hash is not), enough to notice a change.
std::string fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ull;
  return fmt::format("{:016x}", h);
}

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

std::string host_name() {
  char buf[256] = {0};
  return gethostname(buf, sizeof buf - 1) == 0 ? std::string(buf) : std::string("?");
}

// Every override of a run, in the order they merge: the manifest's, the case's, the method's,
// the command line's (forced), then the run's own output folder.
json run_overrides(const BatchManifest& m, const BatchRun& r, const BatchOptions& o) {
  json x = merge_overrides(m.overrides, r.case_->overrides);
  x = merge_overrides(x, r.method->overrides);
  if (!r.method->arap) x = merge_overrides(x, o.forced);
  x["output"] = (o.out / r.folder()).string();
  return x;
}

// Leaves only the run's log: a rerun starts from an empty folder (stale previews of a killed run,
// an old marker).
void clear_run_folder(const fs::path& dir) {
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec))
    if (e.path().filename() != kRunLog) fs::remove_all(e.path(), ec);
}

std::string relative_to(const fs::path& p, const fs::path& base) {
  return fs::relative(p, base).generic_string();
}

}  // namespace

json read_run_marker(const BatchOptions& o, const BatchRun& r) {
  const fs::path p = o.out / r.folder() / kMarker;
  std::ifstream in(p);
  if (!in) return nullptr;
  try {
    json j = json::parse(in);
    return j.is_object() && j.contains("status") ? j : json(nullptr);
  } catch (const json::exception&) {
    return nullptr;
  }
}

std::string run_fingerprint(const BatchManifest& m, const BatchRun& r, const BatchOptions& o) {
  std::string s = read_file(r.case_->spec);
  s += '\n' + run_overrides(m, r, o).dump();
  s += '\n' + std::string(r.method->arap ? "arap " : "dragd3d ") + r.method->arap_options.method + ' ' +
       std::to_string(r.method->arap_options.iterations) + ' ' + fmt::format("{}", r.method->arap_options.tolerance);
  try {  // the mesh file too: fixing a spec may mean fixing its mesh
    const EditSpec spec = load_edit_spec(r.case_->spec, run_overrides(m, r, o));
    std::error_code ec;
    const auto size = fs::file_size(spec.mesh, ec);
    const auto time = fs::last_write_time(spec.mesh, ec).time_since_epoch().count();
    s += fmt::format("\n{} {} {}", spec.mesh.string(), ec ? 0 : size, ec ? 0 : time);
  } catch (const std::exception&) {
    s += "\n<spec does not load>";
  }
  return fnv1a(s);
}

RunNeed run_need(const BatchManifest& m, const BatchRun& r, const BatchOptions& o) {
  if (o.force) return RunNeed::Run;
  const json marker = read_run_marker(o, r);
  if (marker.is_null()) return RunNeed::Run;
  if (marker["status"] == "done") return RunNeed::Skip;
  if (marker["status"] == "interrupted") return RunNeed::Run;
  if (o.retry_failed) return RunNeed::Run;
  return marker.value("fingerprint", "") == run_fingerprint(m, r, o) ? RunNeed::SkipFailed : RunNeed::Run;
}

bool run_uses_prior(const BatchManifest& m, const BatchRun& r, const BatchOptions& o) {
  if (r.method->arap) return false;
  try {
    return load_edit_spec(r.case_->spec, run_overrides(m, r, o)).prior != "none";
  } catch (const std::exception&) {
    return false;
  }
}

json execute_run(const BatchManifest& m, const BatchRun& r, const BatchOptions& o) {
  const fs::path dir = o.out / r.folder();
  std::error_code ec;
  fs::create_directories(dir, ec);
  DRAGD3D_CHECK_AS(IoError, !ec, "{}: cannot create the run's folder ({})", dir.string(), ec.message());
  clear_run_folder(dir);
  write_text_atomic(dir / kRunning, json{{"host", host_name()}, {"pid", ::getpid()}, {"started", utc_now()}}.dump() + "\n");

  json marker{{"case", r.case_->name}, {"method", r.method->name}, {"index", r.index},
              {"fingerprint", run_fingerprint(m, r, o)}, {"host", host_name()}, {"started", utc_now()}};
  const auto t0 = std::chrono::steady_clock::now();
  bool interrupted = false;
  // An edit stops on a signal after its iteration and keeps its partial result (marked
  // "interrupted"); an ARAP run does not poll, so a signal ends it at once (it is "incomplete").
  std::optional<InterruptHandledScope> handled;
  if (!r.method->arap) handled.emplace();
  try {
    const EditSpec spec = load_edit_spec(r.case_->spec, run_overrides(m, r, o));
    Mesh input;
    ResolvedEdit resolved;
    Eigen::MatrixXd result;
    fs::path mesh_path;
    if (r.method->arap) {
      input = read_mesh(spec.mesh);
      resolved = resolve_edit_spec(spec, input);
      const ArapJobResult a = run_arap_job(input, resolved, spec.name, r.method->arap_options);
      mesh_path = write_arap_outputs(spec.output, input, spec, resolved, a);
      result = a.vertices;
    } else {
      EditJobOptions eo;
      eo.quiet = true;
      EditJob job(spec, eo);
      EditJobHooks hooks;  // a signal (forwarded by the local batch) stops it, partial result kept
      hooks.cancelled = [] { return interrupt_requested(); };
      const EditJobResult e = job.run(hooks);
      interrupted = e.partial;
      input = job.mesh();
      resolved = job.resolved();
      result = e.vertices;
      mesh_path = spec.output / input.source_path.filename();
      marker["iterations"] = e.iterations_done;
      marker["loop_seconds"] = e.seconds;
    }
    marker["status"] = interrupted ? "interrupted" : "done";
    marker["error"] = interrupted ? json("interrupted (Ctrl-C or SIGTERM): the outputs are the partial result; "
                                         "the next batch call redoes it")
                                  : json(nullptr);
    marker["output"] = relative_to(mesh_path, o.out);
    if (fs::exists(dir / "report.html")) marker["report"] = relative_to(dir / "report.html", o.out);
    try {  // a measurement or a picture that fails is noted, the run is still done
      const EditMetrics em = compute_edit_metrics(input.V, input.F, result, input.F, metrics_options(resolved, input));
      marker["metrics"] = em.to_json();
      write_text_atomic(dir / "metrics.json", marker["metrics"].dump(1) + "\n");
    } catch (const std::exception& e) {
      marker["metrics"] = json{{"error", e.what()}};
    }
    try {
      Eigen::Vector3d motion = Eigen::Vector3d::Zero();
      for (size_t k = 0; k < resolved.settings.handles.size(); ++k)
        motion += resolved.settings.handles[k].target - resolved.handle_points[k];
      write_png(dir / "thumbnail.png", before_after_thumbnail(input, result, resolved.settings.normalisation,
                                                              thumbnail_view(motion), kThumbnailSize));
      marker["thumbnail"] = relative_to(dir / "thumbnail.png", o.out);
    } catch (const std::exception& e) {
      marker["thumbnail_error"] = e.what();
    }
  } catch (const std::exception& e) {
    clear_run_folder(dir);
    marker["status"] = "failed";
    std::string msg = e.what();
    for (char& c : msg)
      if (c == '\n' || c == '\r') c = ' ';
    marker["error"] = msg;
  }
  marker["seconds"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  marker["finished"] = utc_now();
  write_text_atomic(dir / kMarker, marker.dump(1) + "\n");  // last: the run is complete
  fs::remove(dir / kRunning, ec);
  return marker;
}

}  // namespace dragd3d::app
