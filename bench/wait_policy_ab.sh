#!/usr/bin/env bash
# The OpenMP wait policy and adaptive threads, A/B/C/D in one run: deform_bench, prior_bench and
# diffusion_bench at a fixed thread count with libgomp's default spinning (GOMP_SPINCOUNT=300000,
# what the programs ran with before issue 19.5), at a fixed count with the bounded spin
# (DRAGD3D_ADAPTIVE_THREADS=0: GOMP_SPINCOUNT=1000, core/threads.h), with the programs' default
# now (adaptive threads and libgomp's spinning) and with passive waiting (OMP_WAIT_POLICY=passive,
# fixed count), interleaved (spin, bounded, default, passive, spin, ...) so that all see the same
# machine load; then the same with a competing process busy on one core (`yes > /dev/null`).
# Prints one line per run and, last, the median per benchmark, policy and load as a markdown
# table (BENCHMARKS.md, "OpenMP wait policy").
#   [POLICIES="spin bounded default passive"] bench/wait_policy_ab.sh [BUILD_DIR] [REPETITIONS]   # defaults: build 3
set -euo pipefail
build=${1:-build}
reps=${2:-3}
policies=${POLICIES:-spin bounded default passive}  # POLICIES="spin bounded default" to skip one
# ONLY=deform_chair|prior_64|diffusion|diffusion_all runs one case (diffusion_all: only when named)
out=$(mktemp -d)
trap 'rm -rf "$out"; [[ -n ${busy:-} ]] && kill "$busy" 2>/dev/null || true' EXIT

# name|binary|arguments (short cases: the chair edit step, the prior iteration at 64², the GEMM
# and the VAE encoder at 256²; the UNet cases are too long for several repetitions).
cases=(
  "deform_chair|$build/bench/deform_bench|--benchmark_filter=BM_EditStep_Chair --benchmark_format=json"
  "prior_64|$build/bench/prior_bench|--benchmark_filter=BM_PriorIteration/res:64/ckpt:0 --benchmark_format=json"
  "diffusion|$build/bench/diffusion_bench|--threads=2 --iters=1 --benchmark_filter=GEMM/|VAE_encoder_forward/256 --benchmark_format=json"
  # ONLY=diffusion_all: every diffusion_bench workload but the UNet at batch 2 (issue 30's table).
  "diffusion_all|$build/bench/diffusion_bench|--threads=2 --iters=1 --benchmark_filter=GEMM/|UNet_forward/64x64/batch:1|VAE_|Prior_step --benchmark_format=json"
)

run_one() {  # load policy rep
  local load=$1 policy=$2 rep=$3 env
  case $policy in
    spin) env="GOMP_SPINCOUNT=300000 DRAGD3D_ADAPTIVE_THREADS=0" ;;
    bounded) env="DRAGD3D_ADAPTIVE_THREADS=0" ;;
    passive) env="OMP_WAIT_POLICY=passive DRAGD3D_ADAPTIVE_THREADS=0" ;;
    *) env="DRAGD3D_WAIT_AB=default" ;;
  esac
  for c in "${cases[@]}"; do
    IFS='|' read -r name bin args <<<"$c"
    [[ -n ${ONLY:-} && $name != "$ONLY" ]] && continue
    [[ -z ${ONLY:-} && $name == diffusion_all ]] && continue
    local f="$out/$load.$policy.$name.$rep.json"
    # shellcheck disable=SC2086
    env -u OMP_WAIT_POLICY -u GOMP_SPINCOUNT -u DRAGD3D_THREADS -u DRAGD3D_ADAPTIVE_THREADS $env "$bin" $args >"$f" 2>/dev/null
    python3 - "$f" "$load" "$policy" "$name" "$rep" <<'EOF'
import json, sys
f, load, policy, name, rep = sys.argv[1:]
text = open(f).read()  # a program may print lines of its own after the JSON
for b in json.JSONDecoder().raw_decode(text[text.index("{"):])[0]["benchmarks"]:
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
    for policy in $policies; do run_one "$load" "$policy" "$rep"; done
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
cols = [p for p in ("spin", "bounded", "default", "passive") if any(k[3] == p for k in t)]
head = {"spin": "fixed, spin 300000", "bounded": "fixed, spin 1000", "default": "adaptive (default)", "passive": "fixed, passive"}
print("\n| benchmark | load | " + " | ".join(head[p] + (" | /spin" if p != "spin" else "") for p in cols) + " |")
print("|---|---|" + "---:|" * (2 * len(cols) - 1))
for name, unit in names:
    for l in ("quiet", "busy"):
        m = {p: statistics.median(t[(name, unit, l, p)]) for p in cols if t[(name, unit, l, p)]}
        s = m.get("spin")
        cells = []
        for p in cols:
            x = m.get(p)
            cells.append(f"{x:.2f} {unit}" if x else "-")
            if p != "spin":
                cells.append(f"{x / s:.2f}" if x and s else "-")
        print(f"| {name} | {'quiet' if l == 'quiet' else 'one core busy'} | " + " | ".join(cells) + " |")
EOF
