#!/usr/bin/env bash
# `dragd3d batch --slurm --submit` on a real single-node Slurm (issue 16, "Done when", first
# bullet): 6 geometry-only cases on CGAL's demo meshes × 2 methods (dragd3d, arap). The collect
# job (afterany) writes summary.json; its 12 runs must be done with meshes byte-equal to a local
# `dragd3d batch` of the same manifest. One array task is cancelled mid-run (scancel of that task);
# a second `--slurm --submit` must submit only that run, leave the other 11 results untouched and
# end with a complete summary.
#   tests/batch/slurm_batch_test.sh DRAGD3D_BINARY DATA_DIR
# Exit 0 pass, 1 fail (the reason on stderr), 77 skipped (slurm-wlm/munge or the meshes missing).
set -euo pipefail
bin=$(realpath "$1") data=$(realpath "$2")
start=$SECONDS
# shellcheck source=slurm_cluster.sh
source "$(dirname "$0")/slurm_cluster.sh"
meshes=$data/cgal/meshes
for m in elephant cow camel bull femur armadillo; do
  [ -f "$meshes/$m.off" ] || { echo "skipped: $meshes/$m.off is missing (scripts/setup.sh extracts it)"; exit 77; }
done
dir=$(mktemp -d /tmp/dragd3d-slurm-batch-XXXXXX)
chmod 755 "$dir"   # munged wants every folder above its socket open to all
trap 'slurm_cluster_stop; [ -n "${KEEP:-}" ] || rm -rf "$dir"' EXIT
rc=0; slurm_cluster_start "$dir/cluster" || rc=$?
[ "$rc" -eq 0 ] || exit "$rc"
fail() {
  echo "slurm_batch_test: FAIL: $*" >&2
  for f in "$dir"/slurm/slurm/*.out; do [ -f "$f" ] && { echo "--- $f" >&2; tail -5 "$f" >&2; }; done
  exit 1
}
say() { echo "slurm_batch_test: [$((SECONDS - start)) s] $*"; }

# The cases: a vertex handle dragged by 4 % of the diagonal, the region a sphere around it. The
# vertex's position and the diagonal come from the OFF file itself.
vertex_and_diagonal() {  # OFF file, vertex index -> "x y z diagonal"
  awk -v k="$2" '
    /^[ \t]*(#|$)/ { next }
    state == 0 { state = 1; if ($1 ~ /^OFF/ && NF > 1) { nv = $2; state = 2 } ; next }
    state == 1 { nv = $1; state = 2; next }
    state == 2 { if (i == k) { x = $1; y = $2; z = $3 }
                 for (c = 1; c <= 3; c++) { if (i == 0 || $c < lo[c]) lo[c] = $c; if (i == 0 || $c > hi[c]) hi[c] = $c }
                 if (++i == nv) { d = sqrt((hi[1]-lo[1])^2 + (hi[2]-lo[2])^2 + (hi[3]-lo[3])^2); print x, y, z, d; exit } }
  ' "$1"
}
mkdir -p "$dir/cases"
cases=""
for spec in elephant:691 cow:100 camel:200 bull:300 femur:50 armadillo:400; do  # run 0: elephant × dragd3d
  name=${spec%%:*} v=${spec##*:}
  read -r x y z d < <(vertex_and_diagonal "$meshes/$name.off" "$v")
  iterations=150
  [ "$name" = elephant ] && iterations=6000   # the run that gets cancelled mid-way
  cat >"$dir/cases/$name.json" <<EOF
{"mesh": "$meshes/$name.off", "handles": [{"vertex": $v, "offset": [0, $(awk -v d="$d" 'BEGIN{print 0.04*d}'), 0]}],
 "region": {"sphere": {"center": [$x, $y, $z], "radius": $(awk -v d="$d" 'BEGIN{print 0.15*d}')}},
 "prior": "none", "iterations": $iterations, "preview_every": 0}
EOF
  cases+="${cases:+,}{\"name\": \"$name\", \"spec\": \"cases/$name.json\"}"
done
echo "{\"cases\": [$cases], \"methods\": [\"dragd3d\", \"arap\"]}" >"$dir/manifest.json"

"$bin" batch "$dir/manifest.json" --out "$dir/local" --jobs 2 --threads 1 --quiet || fail "the local batch failed"
say "local batch done"

submit() {
  "$bin" batch "$dir/manifest.json" --out "$dir/slurm" --slurm --submit --max-parallel 2 --cpus-per-task 1 | tee "$dir/submit.log"
  array=$(sed -n 's/^submitted job array \([0-9]*\) (\([0-9]*\) task.*/\1/p' "$dir/submit.log")
  tasks=$(sed -n 's/^submitted job array \([0-9]*\) (\([0-9]*\) task.*/\2/p' "$dir/submit.log")
  [ -n "$array" ] || fail "no job array id in: $(cat "$dir/submit.log")"
}
submit
[ "$tasks" = 12 ] || fail "the first submission has $tasks tasks, expected 12"
for _ in $(seq 300); do
  [ "$(squeue -h -j "${array}_0" -o %T 2>/dev/null)" = RUNNING ] && break
  sleep 0.1
done
[ "$(squeue -h -j "${array}_0" -o %T)" = RUNNING ] || fail "task 0 did not start"
sleep 1
scancel "${array}_0"
say "cancelled task ${array}_0 while it ran"
slurm_wait_idle 300 || fail "the jobs did not finish"
state=$(slurm_end_state "${array}_0") || true
[ "$state" = CANCELLED ] || fail "task 0 ended $state, expected CANCELLED"
summary=$dir/slurm/summary.json
[ -f "$summary" ] || fail "the collect job wrote no summary.json"
n_done=$(grep -c '"status": "done"' "$summary" || true)
[ "$n_done" = 11 ] || fail "after the cancel, summary.json has $n_done runs done, expected 11"
# scancel sends SIGTERM: the run stops after its iteration and keeps its partial result
# (interrupted); a task killed before it could (incomplete) is redone the same way.
grep -qE '"status": "(interrupted|incomplete)"' "$summary" || fail "the cancelled run is not listed as interrupted or incomplete"
md5sum "$dir"/slurm/*/*/run.json | grep -v '/elephant/dragd3d/' >"$dir/markers.md5"
say "first pass: 11 done, run 0 $(grep -oE '"status": "(interrupted|incomplete)"' "$summary" | head -1 | cut -d'"' -f4)"

submit
[ "$tasks" = 1 ] || fail "the resubmission has $tasks tasks, expected 1 (only the cancelled run)"
grep -q '^#SBATCH --array=0%2$' "$dir/slurm/batch.sbatch" || fail "the resubmitted array is not run 0: $(grep array "$dir/slurm/batch.sbatch")"
slurm_wait_idle 300 || fail "the resubmitted jobs did not finish"
md5sum --quiet -c "$dir/markers.md5" || fail "a run that was done was redone"
n_done=$(grep -c '"status": "done"' "$summary" || true)
[ "$n_done" = 12 ] || fail "after the resubmission, summary.json has $n_done runs done, expected 12"

# The meshes, byte for byte against the local batch.
compared=0
for f in "$dir"/local/*/*/*.off; do
  rel=${f#"$dir/local/"}
  cmp -s "$f" "$dir/slurm/$rel" || fail "$rel differs between the local and the Slurm batch"
  compared=$((compared + 1))
done
[ "$compared" = 12 ] || fail "compared $compared meshes, expected 12"
say "pass: 12 runs done, meshes byte-equal to the local batch, only the cancelled run reran"
