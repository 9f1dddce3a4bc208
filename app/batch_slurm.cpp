#include "batch_slurm.h"

#include <sys/stat.h>

#include <cstdio>
#include <regex>

#include "dragd3d/core/atomic_file.h"
#include "dragd3d/core/check.h"

namespace dragd3d::app {

namespace fs = std::filesystem;

namespace {

std::string quote(const std::string& s) {
  std::string q = "'";
  for (char c : s) q += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return q + "'";
}

void write_script(const fs::path& path, const std::string& text) {
  write_text_atomic(path, text);
  ::chmod(path.c_str(), 0755);
}

// Runs `command`, returns its stdout; \throw Error with its output when it fails.
std::string run_command(const std::string& command) {
  FILE* p = ::popen((command + " 2>&1").c_str(), "r");
  DRAGD3D_CHECK_AS(Error, p, "cannot run {}", command);
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int rc = ::pclose(p);
  while (!out.empty() && (out.back() == '\n' || out.back() == '\r')) out.pop_back();
  DRAGD3D_CHECK_AS(Error, rc == 0, "{} failed: {}", command, out.empty() ? "no output" : out);
  return out;
}

long long job_id(const std::string& parsable, const std::string& what) {
  try {
    return std::stoll(parsable.substr(0, parsable.find(';')));
  } catch (const std::exception&) {
    throw Error(fmt::format("sbatch {}: expected a job id, got \"{}\"", what, parsable));
  }
}

}  // namespace

std::string slurm_index_list(const std::vector<int>& v) {
  std::string out;
  for (size_t i = 0; i < v.size();) {
    size_t j = i;
    while (j + 1 < v.size() && v[j + 1] == v[j] + 1) ++j;
    if (!out.empty()) out += ',';
    out += j == i ? std::to_string(v[i]) : fmt::format("{}-{}", v[i], v[j]);
    i = j + 1;
  }
  return out;
}

SlurmScripts write_slurm_scripts(const BatchManifest& m, const BatchOptions& o, const SlurmOptions& s,
                                 const fs::path& binary, const std::vector<std::string>& flags) {
  DRAGD3D_CHECK(s.time.empty() || std::regex_match(s.time, std::regex(R"((\d+-)?(\d+:)?\d+:\d+)")),
                "--time = \"{}\": expected HH:MM:SS (or D-HH:MM:SS, MM:SS)", s.time);
  DRAGD3D_CHECK(s.gpus_per_task >= 0 && s.cpus_per_task >= 0 && s.max_parallel >= 0,
                "--gpus-per-task, --cpus-per-task and --max-parallel must be >= 0");
  SlurmScripts out;
  for (int i = 0; i < m.num_runs(); ++i)
    if (run_need(m, m.run(i), o) == RunNeed::Run) out.indices.push_back(i);
  const fs::path logs = o.out / "slurm";
  std::error_code ec;
  fs::create_directories(logs, ec);
  DRAGD3D_CHECK_AS(IoError, !ec, "{}: cannot create the folder ({})", logs.string(), ec.message());

  std::string common;
  if (!s.partition.empty()) common += "#SBATCH --partition=" + s.partition + "\n";
  std::string tail;
  for (const std::string& f : flags) {
    tail += ' ';  // (not " " + quote(f): GCC 12's -Wrestrict false positive)
    tail += quote(f);
  }
  const std::string call = quote(binary.string()) + " batch " + quote(m.path.string()) + " --out " + quote(o.out.string());

  std::string a = "#!/bin/bash\n# dragd3d batch --slurm: task i runs run i of the manifest (summary.json lists them).\n";
  a += "#SBATCH --job-name=dragd3d-batch\n";
  a += "#SBATCH --array=" + (out.indices.empty() ? std::string("0") : slurm_index_list(out.indices)) +
       (s.max_parallel > 0 ? "%" + std::to_string(s.max_parallel) : "") + "\n";
  a += "#SBATCH --output=" + (logs / "%A_%a.out").string() + "\n" + common;
  if (!s.time.empty()) a += "#SBATCH --time=" + s.time + "\n";
  if (s.gpus_per_task > 0) a += "#SBATCH --gpus-per-task=" + std::to_string(s.gpus_per_task) + "\n";
  if (s.cpus_per_task > 0) a += "#SBATCH --cpus-per-task=" + std::to_string(s.cpus_per_task) + "\n";
  a += "#SBATCH --requeue\n";
  a += "# One thread per allocated CPU.\n";
  a += "export DRAGD3D_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\" OMP_NUM_THREADS=\"${SLURM_CPUS_PER_TASK:-1}\"\n";
  a += "exec " + call + " --index \"$SLURM_ARRAY_TASK_ID\" --quiet" + tail + "\n";
  out.array_script = o.out / "batch.sbatch";
  write_script(out.array_script, a);

  std::string c = "#!/bin/bash\n# dragd3d batch --slurm: the summary, once every array task has ended (afterany).\n";
  c += "#SBATCH --job-name=dragd3d-collect\n#SBATCH --output=" + (logs / "collect_%j.out").string() + "\n" + common;
  c += "#SBATCH --time=00:10:00\n";
  c += "exec " + call + " --collect\n";
  out.collect_script = o.out / "collect.sbatch";
  write_script(out.collect_script, c);

  std::string sub = "#!/bin/bash\n# Submits the array, then the collect job after it (what `dragd3d batch --slurm --submit` does).\n"
                    "set -euo pipefail\n";
  if (out.indices.empty()) {
    sub += "sbatch " + quote(out.collect_script.string()) + "\n";
  } else {
    sub += "array=$(sbatch --parsable " + quote(out.array_script.string()) + ")\n";
    sub += "sbatch --dependency=afterany:\"${array%%;*}\" " + quote(out.collect_script.string()) + "\n";
  }
  out.submit_script = o.out / "submit.sh";
  write_script(out.submit_script, sub);
  return out;
}

std::pair<long long, long long> submit_slurm_scripts(const SlurmScripts& s) {
  long long array = -1;
  std::string dep;
  if (!s.indices.empty()) {
    array = job_id(run_command("sbatch --parsable " + quote(s.array_script.string())), "of the array");
    dep = " --dependency=afterany:" + std::to_string(array);
  }
  const long long collect =
      job_id(run_command("sbatch --parsable" + dep + " " + quote(s.collect_script.string())), "of the collect job");
  return {array, collect};
}

}  // namespace dragd3d::app
