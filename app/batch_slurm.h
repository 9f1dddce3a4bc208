// `dragd3d batch --slurm`: the batch as a Slurm job array plus a collect job. OUT/batch.sbatch is
// the array (task i runs `dragd3d batch MANIFEST --index i --out OUT`; only the runs that still
// need work are listed, so a resubmission reruns what was killed or failed), OUT/collect.sbatch
// writes the summary once the array has ended (afterany), and OUT/submit.sh submits both by hand.
// Array tasks write only into their own run folders; the summary is the collect job's alone.
#pragma once

#include <filesystem>
#include <string>
#include <vector>

#include "batch_manifest.h"
#include "batch_run.h"

namespace dragd3d::app {

struct SlurmOptions {
  std::string partition;   ///< --partition (empty: the cluster's default)
  std::string time;        ///< --time HH:MM:SS per task (empty: the partition's default)
  int gpus_per_task = 0;   ///< --gpus-per-task (0: none requested)
  int cpus_per_task = 0;   ///< --cpus-per-task (0: Slurm's default); also each task's thread count
  int max_parallel = 0;    ///< the array's %K throttle (0: none)
};

struct SlurmScripts {
  std::filesystem::path array_script, collect_script, submit_script;
  std::vector<int> indices;  ///< the runs in the array (empty: nothing to run, only the collect job)
};

/// "0-3,5,7-8": Slurm's --array list of sorted, distinct indices.
std::string slurm_index_list(const std::vector<int>& indices);

/// Writes the scripts (each atomically). `binary` is the dragd3d executable the tasks run;
/// `flags` are passed to every task as they are (--prior, --iterations, --retry-failed, ...).
/// \throw InvalidInput on a --time that is not [D-]HH:MM:SS or MM:SS, or a negative count.
SlurmScripts write_slurm_scripts(const BatchManifest& manifest, const BatchOptions& options, const SlurmOptions& slurm,
                                 const std::filesystem::path& binary, const std::vector<std::string>& flags);

/// Submits the array (when it has tasks) and the collect job after it with `sbatch --parsable`;
/// returns the job ids (array first; -1 where none). \throw Error naming sbatch's message.
std::pair<long long, long long> submit_slurm_scripts(const SlurmScripts& scripts);

}  // namespace dragd3d::app
