#!/usr/bin/env bash
# The OpenMP wait policy, A/B in one run: deform_bench, prior_bench and diffusion_bench with
# libgomp's default spinning (GOMP_SPINCOUNT=300000, what an unset environment gave before
# DRAGD3D_OPENMP_PASSIVE_WAIT) and with the programs' own default (passive), interleaved
# (spin, passive, spin, passive, ...) so that both see the same machine load; then the same with
# a competing process busy on one core (`yes > /dev/null`). Prints one line per run and, last,
# the median per benchmark, policy and load as a markdown table (BENCHMARKS.md, "OpenMP wait
# policy").
#   bench/wait_policy_ab.sh [BUILD_DIR] [REPETITIONS]     # defaults: build 3
set -euo pipefail
build=${1:-build}
reps=${2:-3}
out=$(mktemp -d)
trap 'rm -rf "$out"; [[ -n ${busy:-} ]] && kill "$busy" 2>/dev/null || true' EXIT

# name|binary|arguments (short cases: the chair edit step, the prior iteration at 64², the GEMM
# and the VAE encoder at 256²; the UNet cases are too long for several repetitions).
cases=(
  "deform_chair|$build/bench/deform_bench|--benchmark_filter=BM_EditStep_Chair --benchmark_format=json"
  "prior_64|$build/bench/prior_bench|--benchmark_filter=BM_PriorIteration/res:64/ckpt:0 --benchmark_format=json"
  "diffusion|$build/bench/diffusion_bench|--threads=2 --iters=1 --benchmark_filter=GEMM/|VAE_encoder_forward/256 --benchmark_format=json"
)

run_one() {  # load policy rep
  local load=$1 policy=$2 rep=$3 env
  if [[ $policy == spin ]]; then env="GOMP_SPINCOUNT=300000"; else env="DRAGD3D_WAIT_AB=passive"; fi
  for c in "${cases[@]}"; do
    IFS='|' read -r name bin args <<<"$c"
    local f="$out/$load.$policy.$name.$rep.json"
    # shellcheck disable=SC2086
    env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT $env "$bin" $args >"$f" 2>/dev/null
    python3 - "$f" "$load" "$policy" "$name" "$rep" <<'EOF'
import json, sys
f, load, policy, name, rep = sys.argv[1:]
for b in json.load(open(f))["benchmarks"]:
    print(f"{load} {policy} rep{rep} {b['name']} {b['real_time']:.2f} {b['time_unit']}", flush=True)
EOF
  done
}

for load in quiet busy; do
  if [[ $load == busy ]]; then
    yes >/dev/null &
    busy=$!
  fi
  for rep in $(seq "$reps"); do
    run_one "$load" spin "$rep"
    run_one "$load" passive "$rep"
  done
  if [[ $load == busy ]]; then kill "$busy"; busy=; fi
done | tee "$out/lines.txt"

python3 - "$out/lines.txt" <<'EOF'
import collections, statistics, sys
t = collections.defaultdict(list)
for line in open(sys.argv[1]):
    load, policy, rep, name, value, unit = line.split()
    t[(name, unit, load, policy)].append(float(value))
names = sorted({(k[0], k[1]) for k in t})
print("\n| benchmark | quiet, spin | quiet, passive | passive/spin | busy core, spin | busy core, passive | passive/spin |")
print("|---|---:|---:|---:|---:|---:|---:|")
for name, unit in names:
    m = {(l, p): statistics.median(t[(name, unit, l, p)]) for l in ("quiet", "busy") for p in ("spin", "passive") if t[(name, unit, l, p)]}
    cells = []
    for l in ("quiet", "busy"):
        s, p = m.get((l, "spin")), m.get((l, "passive"))
        cells += [f"{s:.1f} {unit}" if s else "-", f"{p:.1f} {unit}" if p else "-", f"{p / s:.2f}" if s and p else "-"]
    print(f"| {name} | " + " | ".join(cells) + " |")
EOF
