#!/usr/bin/env bash
# `dragd3d batch` against the hand-started way, in one run on the same machine: the six runs of
# examples/batch.json (3 geometry-only examples × dragd3d and ARAP) as a shell loop of `dragd3d
# edit` and `dragd3d arap` (the baseline: what a user does without batch), then `dragd3d batch`
# with --jobs 1 and --jobs N (N = the cores), each into a fresh folder; then a rerun of the
# finished batch (everything skipped: the cost of resuming). Prints the wall times and the
# ratios to the baseline as a markdown table (BENCHMARKS.md, "Many edits").
#   bench/batch_bench.sh [BUILD_DIR] [REPETITIONS]     # defaults: build 3
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-build}/app/dragd3d")
reps=${2:-3}
cores=$(nproc)
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
[ -f data/cgal/meshes/elephant.off ] || { echo "batch_bench: the CGAL demo meshes are missing (scripts/setup.sh)"; exit 1; }

seconds() {  # command... -> wall seconds
  local t0 t1
  t0=$(date +%s.%N)
  "$@" >/dev/null
  t1=$(date +%s.%N)
  awk -v a="$t0" -v b="$t1" 'BEGIN { printf "%.2f", b - a }'
}
loop() {
  for s in elephant_trunk armadillo_arm femur_stretch; do
    "$bin" edit "examples/$s.json" --out "$1/$s/dragd3d" --quiet
    "$bin" arap "examples/$s.json" --out "$1/$s/arap" --quiet
  done
}
median() { sort -n | awk '{ v[NR] = $1 } END { print v[int((NR + 1) / 2)] }'; }

declare -A t
for r in $(seq "$reps"); do
  t[loop]+="$(seconds loop "$out/loop$r") "
  t[jobs1]+="$(seconds "$bin" batch examples/batch.json --out "$out/b1_$r" --jobs 1 --quiet) "
  t[jobsN]+="$(seconds "$bin" batch examples/batch.json --out "$out/bN_$r" --jobs "$cores" --quiet) "
  t[resume]+="$(seconds "$bin" batch examples/batch.json --out "$out/bN_$r" --jobs "$cores" --quiet) "
  echo "batch_bench: repetition $r of $reps: loop ${t[loop]}| jobs 1 ${t[jobs1]}| jobs $cores ${t[jobsN]}| rerun ${t[resume]}" >&2
done
base=$(tr ' ' '\n' <<<"${t[loop]}" | grep . | median)
echo "| how (6 runs of examples/batch.json, $cores cores, median of $reps) | wall s | vs the loop |"
echo "| --- | --- | --- |"
for k in loop jobs1 jobsN resume; do
  m=$(tr ' ' '\n' <<<"${t[$k]}" | grep . | median)
  case $k in
    loop) name="shell loop of \`dragd3d edit\` + \`dragd3d arap\` (baseline)" ;;
    jobs1) name="\`dragd3d batch --jobs 1\` (+ metrics, thumbnails, summary)" ;;
    jobsN) name="\`dragd3d batch --jobs $cores\`" ;;
    resume) name="the same \`dragd3d batch\` again (all 6 done: skipped)" ;;
  esac
  echo "| $name | $m | $(awk -v a="$m" -v b="$base" 'BEGIN { printf "%.2f", a / b }') |"
done
