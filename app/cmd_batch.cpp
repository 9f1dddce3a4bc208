// `dragd3d batch MANIFEST --out DIR`: many edits at once (batch_manifest.h: cases × methods).
// Each run goes through the library's one edit job (or the ARAP job) in a child process of this
// binary (`batch MANIFEST --index i`, the same command a Slurm array task runs), writes into
// DIR/<case>/<method>/ and its completion marker last (batch_run.h), so the batch resumes where
// it stopped. At the end DIR/summary.{json,csv,html} (batch_summary.h). `--slurm` writes (and
// with --submit submits) the batch as a Slurm job array instead (batch_slurm.h); `--ablations
// SPEC` writes the paper's ablation grid for one spec as a manifest and runs it.
#include <fcntl.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <deque>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "batch_manifest.h"
#include "batch_run.h"
#include "batch_slurm.h"
#include "batch_summary.h"
#include "command.h"
#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"
#include "dragd3d/core/interrupt.h"
#include "dragd3d/deform/edit_spec.h"

namespace dragd3d::app {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

struct BatchArgs {
  std::string manifest, out, ablations, prior, device, devices;
  int iterations = 0, jobs = 1, threads = 0, index = -1;
  bool collect = false, force = false, retry_failed = false, quiet = false, manifest_only = false;
  bool slurm = false, submit = false;
  SlurmOptions slurm_options;
  CLI::Option *o_prior = nullptr, *o_iterations = nullptr, *o_device = nullptr, *o_index = nullptr;
};

fs::path self_binary() {
  std::error_code ec;
  const fs::path p = fs::read_symlink("/proc/self/exe", ec);
  DRAGD3D_CHECK_AS(Error, !ec, "cannot find this program's path (/proc/self/exe: {})", ec.message());
  return p;
}

// The flags every child / array task gets, so that it decides and runs as this call would.
std::vector<std::string> passthrough_flags(const BatchArgs& a) {
  std::vector<std::string> f;
  if (a.o_prior->count()) f.insert(f.end(), {"--prior", a.prior});
  if (a.o_iterations->count()) f.insert(f.end(), {"--iterations", std::to_string(a.iterations)});
  if (a.o_device->count()) f.insert(f.end(), {"--device", a.device});
  if (a.force) f.push_back("--force");
  if (a.retry_failed) f.push_back("--retry-failed");
  return f;
}

std::string one_line(const json& marker) {
  if (marker.is_null()) return "no result";
  if (marker["status"] != "done") return "failed: " + marker.value("error", std::string("?"));
  std::string s = fmt::format("done in {:.1f} s", marker.value("seconds", 0.0));
  const json m = marker.value("metrics", json::object());
  const json::json_pointer err("/handle_error/max_pct"), flips("/flipped_faces/count");
  if (m.is_object() && m.contains(err) && m.at(err).is_number())
    s += fmt::format(", handle error {:.3g} %", m.at(err).get<double>());
  if (m.is_object() && m.contains(flips) && m.at(flips).is_number())
    s += fmt::format(", {} flipped face(s)", m.at(flips).get<int>());
  return s;
}

// A child process running one run; its stdout and stderr go to the run's run.log.
pid_t spawn_run(const fs::path& binary, const BatchManifest& m, const BatchOptions& o, const BatchRun& r,
                std::vector<std::string> flags, int threads, const std::string& device) {
  const fs::path dir = o.out / r.folder();
  fs::create_directories(dir);
  const fs::path log = dir / "run.log";
  std::vector<std::string> args = {binary.string(), "batch", m.path.string(), "--out", o.out.string(),
                                   "--index", std::to_string(r.index), "--quiet"};
  if (!device.empty()) {
    for (size_t i = 0; i + 1 < flags.size(); ++i)
      if (flags[i] == "--device") flags.erase(flags.begin() + static_cast<long>(i), flags.begin() + static_cast<long>(i) + 2);
    flags.insert(flags.end(), {"--device", device});
  }
  args.insert(args.end(), flags.begin(), flags.end());
  std::fflush(stdout);
  std::fflush(stderr);
  const pid_t pid = ::fork();
  DRAGD3D_CHECK_AS(Error, pid >= 0, "cannot start a run: fork failed ({})", std::strerror(errno));
  if (pid == 0) {
    const int fd = ::open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
    if (fd >= 0) {
      ::dup2(fd, 1);
      ::dup2(fd, 2);
      ::close(fd);
    }
    const std::string t = std::to_string(threads);
    ::setenv("DRAGD3D_THREADS", t.c_str(), 1);
    ::setenv("OMP_NUM_THREADS", t.c_str(), 1);
    std::vector<char*> argv;
    for (std::string& s : args) argv.push_back(s.data());
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    std::fprintf(stderr, "cannot run %s: %s\n", argv[0], std::strerror(errno));
    ::_exit(127);
  }
  return pid;
}

int run_local(const BatchArgs& a, const BatchManifest& m, const BatchOptions& o) {
  DRAGD3D_CHECK(a.jobs >= 1, "--jobs = {} must be >= 1", a.jobs);
  const int cores = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  const int threads = a.threads > 0 ? a.threads : std::max(1, cores / a.jobs);
  std::vector<std::string> devices;
  if (!a.devices.empty()) {
    std::string cur;
    for (char c : a.devices + ",") {
      if (c != ',') {
        cur += c;
        continue;
      }
      DRAGD3D_CHECK(!cur.empty() && cur.find_first_not_of("0123456789") == std::string::npos,
                    "--devices = \"{}\": expected GPU numbers separated by commas, e.g. 0,1", a.devices);
      devices.push_back("cuda:" + cur);
      cur.clear();
    }
  }
  const fs::path binary = self_binary();
  const std::vector<std::string> flags = passthrough_flags(a);

  std::deque<BatchRun> geometry, prior;
  int skipped = 0, skipped_failed = 0;
  for (int i = 0; i < m.num_runs(); ++i) {
    const BatchRun r = m.run(i);
    const RunNeed need = run_need(m, r, o);
    if (need == RunNeed::Skip) {
      ++skipped;
    } else if (need == RunNeed::SkipFailed) {
      ++skipped_failed;
      if (!a.quiet)
        std::printf("%s / %s: failed before and its inputs are unchanged; not rerun (--retry-failed reruns it)\n",
                    r.case_->name.c_str(), r.method->name.c_str());
    } else {
      (run_uses_prior(m, r, o) ? prior : geometry).push_back(r);
    }
  }
  const int todo = static_cast<int>(geometry.size() + prior.size());
  if (!a.quiet)
    std::printf("dragd3d batch: %d run(s) (%zu case(s) × %zu method(s)); %d to run (%zu with a prior), %d done before; "
                "%d at a time, %d thread(s) each; output %s\n",
                m.num_runs(), m.cases.size(), m.methods.size(), todo, prior.size(), skipped, a.jobs, threads,
                o.out.string().c_str());
  std::fflush(stdout);

  // Geometry-only runs fill --jobs slots; prior runs take one device each (one at a time without --devices).
  struct Child {
    BatchRun run;
    std::string device;
    std::chrono::steady_clock::time_point start;
  };
  std::map<pid_t, Child> running;
  std::vector<std::string> free_devices = devices.empty() ? std::vector<std::string>{""} : devices;
  int finished = 0, geometry_running = 0;
  // Ctrl-C / SIGTERM (to batch alone or to its process group): start nothing more, pass the signal
  // on to the running children once (they stop after their iteration and keep their partial
  // result), wait for them, then write the summary of what finished.
  InterruptHandledScope handled;
  bool forwarded = false;
  while (!geometry.empty() || !prior.empty() || !running.empty()) {
    if (interrupt_requested() && !forwarded) {
      forwarded = true;
      geometry.clear();
      prior.clear();
      const int sig = interrupt_signal() > 0 ? interrupt_signal() : SIGINT;
      for (const auto& [child, c] : running) ::kill(child, sig);
      if (!a.quiet) {
        std::printf("interrupted: waiting for %zu running run(s) to stop, then writing the summary\n", running.size());
        std::fflush(stdout);
      }
      if (running.empty()) break;
    }
    while (!prior.empty() && !free_devices.empty() && static_cast<int>(running.size()) < a.jobs + static_cast<int>(devices.size())) {
      const std::string dev = free_devices.back();
      free_devices.pop_back();
      const BatchRun r = prior.front();
      prior.pop_front();
      running[spawn_run(binary, m, o, r, flags, threads, dev)] = {r, dev, std::chrono::steady_clock::now()};
    }
    while (!geometry.empty() && geometry_running < a.jobs) {
      const BatchRun r = geometry.front();
      geometry.pop_front();
      running[spawn_run(binary, m, o, r, flags, threads, "")] = {r, "-", std::chrono::steady_clock::now()};
      ++geometry_running;
    }
    int status = 0;
    // Polled, not blocking: the handler restarts a blocking waitpid (SA_RESTART), and the flag
    // must be seen while children run.
    const pid_t pid = ::waitpid(-1, &status, WNOHANG);
    if (pid == 0) {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
      continue;
    }
    if (pid < 0) {
      if (errno == EINTR) continue;
      break;
    }
    auto it = running.find(pid);
    if (it == running.end()) continue;
    const Child c = it->second;
    running.erase(it);
    if (c.device == "-")
      --geometry_running;
    else
      free_devices.push_back(c.device);
    ++finished;
    const json marker = read_run_marker(o, c.run);
    std::string what = one_line(marker);
    if (marker.is_null())
      what = WIFSIGNALED(status) ? fmt::format("killed by signal {} (see {})", WTERMSIG(status),
                                               (o.out / c.run.folder() / "run.log").string())
                                 : fmt::format("exited with {} and no result (see {})", WEXITSTATUS(status),
                                               (o.out / c.run.folder() / "run.log").string());
    if (!a.quiet) {
      std::printf("[%d/%d] %s / %s: %s\n", finished, todo, c.run.case_->name.c_str(), c.run.method->name.c_str(),
                  what.c_str());
      std::fflush(stdout);
    }
  }

  const json s = write_batch_summary(m, o);
  const json& counts = s["counts"];
  const int done = counts.value("done", 0);
  if (!a.quiet) {
    std::printf("summary: %s (%d of %d done", (o.out / "summary.html").string().c_str(), done, m.num_runs());
    for (const auto& [k, v] : counts.items())
      if (k != "done") std::printf(", %d %s", v.get<int>(), k.c_str());
    std::printf("); also summary.json, summary.csv\n");
  }
  if (interrupt_requested()) return 128 + (interrupt_signal() > 0 ? interrupt_signal() : SIGINT);
  return done == m.num_runs() ? 0 : 1;
}

int run_batch(BatchArgs a) {
  DRAGD3D_CHECK(a.manifest.empty() != a.ablations.empty(),
                "batch: give a MANIFEST or --ablations SPEC (one of them; see --help)");
  BatchOptions o;
  o.out = fs::absolute(a.out).lexically_normal();
  o.force = a.force;
  o.retry_failed = a.retry_failed;
  if (a.o_prior->count()) {
    DRAGD3D_CHECK(a.prior == "dds" || a.prior == "sds" || a.prior == "none", "--prior = \"{}\": expected dds, sds or none",
                  a.prior);
    o.forced["prior"] = a.prior;
  }
  if (a.o_iterations->count()) {
    DRAGD3D_CHECK(a.iterations > 0, "--iterations = {} must be > 0", a.iterations);
    o.forced["iterations"] = a.iterations;
  }
  if (a.o_device->count()) o.forced["device"] = a.device;

  if (!a.ablations.empty()) {
    check_output_folder(o.out);
    fs::create_directories(o.out);
    const fs::path path = o.out / "ablations.json";
    write_text_atomic(path, ablation_manifest(a.ablations, o.out).dump(2) + "\n");
    if (!a.quiet) std::printf("wrote %s (the paper's ablation grid for %s)\n", path.string().c_str(), a.ablations.c_str());
    if (a.manifest_only) return 0;
    a.manifest = path.string();
  }
  const BatchManifest m = read_batch_manifest(a.manifest);

  if (a.index >= 0 || a.o_index->count()) {  // one run: a child of a local batch, or a Slurm array task
    const BatchRun r = m.run(a.index);
    if (run_need(m, r, o) != RunNeed::Run) {
      if (!a.quiet) std::printf("%s / %s: nothing to do (%s)\n", r.case_->name.c_str(), r.method->name.c_str(),
                                one_line(read_run_marker(o, r)).c_str());
      return read_run_marker(o, r).value("status", "") == "done" ? 0 : 1;
    }
    const json marker = execute_run(m, r, o);  // an edit stops on a signal, keeping its partial result
    std::printf("%s / %s: %s\n", r.case_->name.c_str(), r.method->name.c_str(), one_line(marker).c_str());
    if (marker["status"] == "interrupted") return 128 + (interrupt_signal() > 0 ? interrupt_signal() : SIGINT);
    return marker["status"] == "done" ? 0 : 1;
  }
  if (a.collect) {
    const json s = write_batch_summary(m, o);
    const int done = s["counts"].value("done", 0);
    if (!a.quiet) std::printf("summary: %s (%d of %d done)\n", (o.out / "summary.html").string().c_str(), done, m.num_runs());
    return done == m.num_runs() ? 0 : 1;
  }
  check_output_folder(o.out);
  if (a.slurm) {
    const SlurmScripts sc = write_slurm_scripts(m, o, a.slurm_options, self_binary(), passthrough_flags(a));
    if (!a.quiet)
      std::printf("wrote %s (%zu array task(s)), %s and %s\n", sc.array_script.string().c_str(), sc.indices.size(),
                  sc.collect_script.string().c_str(), sc.submit_script.string().c_str());
    if (a.submit) {
      const auto [array, collect] = submit_slurm_scripts(sc);
      if (array >= 0)
        std::printf("submitted job array %lld (%zu task(s)) and collect job %lld (after it)\n", array, sc.indices.size(),
                    collect);
      else
        std::printf("every run is done; submitted the collect job %lld\n", collect);
    } else if (!a.quiet) {
      std::printf("submit with: %s   (or rerun with --submit)\n", sc.submit_script.string().c_str());
    }
    return 0;
  }
  return run_local(a, m, o);
}

const Registrar register_batch(35, [](CLI::App& parent) {
  auto a = std::make_shared<BatchArgs>();
  CLI::App* sub = parent.add_subcommand(
      "batch", "Many edits at once: a manifest of cases × methods (dragd3d, ablation variants, ARAP), run locally "
               "and resumably or as a Slurm job array, with summary.{json,csv,html}");
  sub->add_option("manifest", a->manifest,
                  "The manifest (JSON, schema/batch_manifest.schema.json): {\"cases\": [{\"name\", \"spec\", "
                  "\"overrides\"}], \"methods\": [\"dragd3d\", \"arap\", {\"name\", \"overrides\"}]}; paths relative to it");
  sub->add_option("--out", a->out, "The batch's output folder: DIR/<case>/<method>/ per run, DIR/summary.*")->required();
  sub->add_option("--ablations", a->ablations,
                  "Write DIR/ablations.json, the paper's ablation grid for this edit spec (full, w/o Jacobian, fixed "
                  "views, SDS, w/o texture, w/o regulariser, w/o prior, ARAP), and run it");
  sub->add_flag("--manifest-only", a->manifest_only, "With --ablations: only write the manifest");
  a->o_prior = sub->add_option("--prior", a->prior,
                               "dds | sds | none: the prior of every dragd3d run, over the manifest (e.g. none to try "
                               "a grid without a model)");
  a->o_iterations = sub->add_option("--iterations", a->iterations, "Iterations of every dragd3d run, over the manifest");
  a->o_device = sub->add_option("--device", a->device, "cpu | cuda | cuda:N for every dragd3d run, over the manifest");
  sub->add_option("--jobs", a->jobs, "Runs at a time for geometry-only runs, each a process (default 1)");
  sub->add_option("--threads", a->threads, "Threads per run (default: the cores divided by --jobs)");
  sub->add_option("--devices", a->devices,
                  "GPUs for the runs with a prior, e.g. 0,1: each such run gets one (default: one prior run at a "
                  "time on the spec's device)");
  sub->add_flag("--force", a->force, "Redo every run, also those already done");
  sub->add_flag("--retry-failed", a->retry_failed,
                "Redo failed runs even when their inputs are unchanged (a failed run whose spec, overrides or mesh "
                "changed is redone anyway; a killed run always)");
  sub->add_flag("--collect", a->collect, "Only write summary.{json,csv,html} from the runs' results");
  a->o_index = sub->add_option("--index", a->index, "Run only run I (what a Slurm array task does); see summary.json");
  sub->add_flag("--slurm", a->slurm,
                "Write DIR/batch.sbatch (a job array, one task per run that still needs work), DIR/collect.sbatch "
                "(the summary, afterany) and DIR/submit.sh");
  sub->add_flag("--submit", a->submit, "With --slurm: submit both with sbatch and print the job ids");
  sub->add_option("--partition", a->slurm_options.partition, "With --slurm: the partition (default: the cluster's)");
  sub->add_option("--gpus-per-task", a->slurm_options.gpus_per_task, "With --slurm: GPUs per task (default: none)");
  sub->add_option("--cpus-per-task", a->slurm_options.cpus_per_task,
                  "With --slurm: CPUs per task, also its thread count (default: Slurm's, 1)");
  sub->add_option("--time", a->slurm_options.time, "With --slurm: time limit per task, HH:MM:SS");
  sub->add_option("--max-parallel", a->slurm_options.max_parallel,
                  "With --slurm: at most K tasks at once (the array's %K; default: no limit)");
  sub->add_flag("-q,--quiet", a->quiet, "Only errors and the runs' one-line results");
  return std::pair<CLI::App*, Action>{sub, [a] { return run_batch(*a); }};
});

}  // namespace
}  // namespace dragd3d::app
