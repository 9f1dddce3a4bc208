#!/usr/bin/env bash
# Self-test of slurm_cluster.sh: on a private cluster, a job array throttled to 2 at a time with
# one task cancelled, and an afterany job behind it; checks outputs and end states.
# Exit 77 (CTest: skipped) when slurm-wlm/munge are not installed.
set -euo pipefail
start=$SECONDS
# shellcheck source=slurm_cluster.sh
source "$(dirname "$0")/slurm_cluster.sh"
dir=$(mktemp -d /tmp/dragd3d-slurm-XXXXXX)
trap 'slurm_cluster_stop; rm -rf "$dir"' EXIT
rc=0; slurm_cluster_start "$dir" || rc=$?
[ "$rc" -eq 0 ] || exit "$rc"
fail() {
  echo "slurm_harness_test: $*" >&2
  ls "$dir" >&2; cat "$dir/log/jobcomp.txt" >&2 || true
  exit 1
}

job=$(sbatch --parsable --array=0-3%2 --chdir="$dir" --output="$dir/%A_%a.log" \
  --wrap "sleep 3; echo \$SLURM_ARRAY_TASK_ID > $dir/out_\$SLURM_ARRAY_TASK_ID")
after=$(sbatch --parsable --dependency=afterany:"$job" --chdir="$dir" --output="$dir/%j.log" \
  --wrap "touch $dir/marker")
for _ in $(seq 100); do
  [ "$(squeue -h -j "${job}_0" -o %T)" = RUNNING ] && break
  sleep 0.1
done
[ "$(squeue -h -j "${job}_0" -o %T)" = RUNNING ] || fail "task 0 did not start"
# Task 1 is pending or in its sleep: it must not write out_1.
scancel "${job}_1"
slurm_wait_idle 60

for t in 0 2 3; do [ "$(cat "$dir/out_$t" 2>/dev/null)" = "$t" ] || fail "no out_$t"; done
state1=$(slurm_end_state "${job}_1") || state1="no record (cancelled while pending)"
[ ! -e "$dir/out_1" ] || [ "$state1" = CANCELLED ] || fail "task 1 ran to the end: $state1"
[ -e "$dir/marker" ] || fail "the afterany job $after did not run"
state0=$(slurm_end_state "${job}_0") || true
[ "$state0" = COMPLETED ] || fail "task 0: $state0"
echo "slurm_harness_test: OK (task 1: $state1) in $((SECONDS - start)) s"
