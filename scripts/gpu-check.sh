#!/usr/bin/env bash
# The one prepared GPU check (docs/gpu.md): on a bare GPU machine with the carried dependency folder
# (scripts/gpu-pack.sh), builds dragd3d with -DDRAGD3D_CUDA=ON against the Python PyTorch's CUDA
# LibTorch on every core, then runs each stage, unattended, writing one log per stage and
# OUT/summary.md (a table: stage, status, key figures). A stage that fails is reported and the next
# one still runs. About 8 minutes on one H100, the build included.
#   scripts/gpu-check.sh --out DIR             the check on a CUDA GPU
#   scripts/gpu-check.sh --out DIR --dry-run   every stage that can run on this machine (CPU
#                                              LibTorch, small sizes); GPU-only rows say "not run"
# Stages: environment; build; CUDA-vs-CPU rasteriser (forward + gradients); the networks in
# bfloat16 and float16 (diffusion_bench); one full iteration at 4 x 512² on SD 2.1-base random
# weights with its stage table (iteration_bench); a 200-iteration guided edit (DDS, random weights,
# the chair case of ../shared if present, else examples/elephant_trunk.json where setup.sh has
# extracted its mesh, else a horned sphere the check writes itself: scripts/make_edit_case.py):
# iterations per second, peak GPU memory, the projected time of a 2000-iteration edit.
# Environment: DEPS (carried folder, default .dev/gpu-deps; unused when absent), BUILD_DIR
# (default build-gpu, build-gpu-dry for --dry-run), JOBS (default nproc), PYTHON (default python3),
# EDIT_ITERS (default 200).
set -uo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

out=""; mode=gpu
while [ $# -gt 0 ]; do
  case "$1" in
    --out) [ $# -ge 2 ] || { echo "gpu-check.sh: --out needs a folder" >&2; exit 2; }; out=$2; shift ;;
    --dry-run) mode=dry ;;
    -h|--help) sed -n '2,20p' "$0"; exit 0 ;;
    *) echo "gpu-check.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done
[ -n "$out" ] || { echo "gpu-check.sh: --out DIR is required (see --help)" >&2; exit 2; }
mkdir -p "$out" || exit 2
out=$(cd "$out" && pwd)
PYTHON=${PYTHON:-python3}
JOBS=${JOBS:-$(nproc)}
EDIT_ITERS=${EDIT_ITERS:-200}
deps=${DEPS:-$root/.dev/gpu-deps}
build=${BUILD_DIR:-build-gpu}
[ "$mode" = dry ] && build=${BUILD_DIR:-build-gpu-dry}
start=$(date +%s)
rows=()
say() { echo "==> gpu-check [$(( $(date +%s) - start ))s]: $*"; }
row() {  # STAGE STATUS FIGURES [LOG]
  local log=""; [ -n "${4:-}" ] && log="\`$4\`"
  rows+=("| $1 | $2 | $3 | $log |")
}

# Runs "$@" with its output in $out/$log; prints the status word (ok / FAILED (rc N)).
run_stage() {
  local log=$1; shift
  "$@" >"$out/$log" 2>&1
  local rc=$?
  if [ $rc -eq 0 ]; then echo ok; else echo "FAILED (rc $rc)"; fi
}

# 0. Environment.
say "environment"
{
  echo "date: $(date -u '+%Y-%m-%d %H:%M UTC')"
  echo "commit: $(git -C "$root" rev-parse --short=12 HEAD 2>/dev/null || echo unknown)"
  nvidia-smi --query-gpu=name,memory.total,driver_version,compute_cap --format=csv,noheader 2>&1 || echo "nvidia-smi: none"
  "$PYTHON" -c 'import torch; print("torch", torch.__version__, "cuda", torch.version.cuda, "cxx11abi", torch._C._GLIBCXX_USE_CXX11_ABI)' 2>&1
  command -v nvcc >/dev/null && nvcc --version | tail -1
  g++ --version | head -1; cmake --version | head -1; echo "cores: $(nproc)"
  echo "carried deps: $deps $( [ -d "$deps" ] && du -sh "$deps" | cut -f1 || echo '(absent)')"
} >"$out/environment.log" 2>&1
gpu_name=$(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1)
row environment ok "${gpu_name:-no GPU}; $(grep -m1 '^torch ' "$out/environment.log" || echo 'no PyTorch')" environment.log

# 1. Build. LibTorch: Python's CUDA one; in a dry run Debian's CPU LibTorch will do.
prefix=$("$PYTHON" -c 'import torch; print(torch.utils.cmake_prefix_path)' 2>/dev/null || true)
cuda=ON
if [ "$mode" = dry ]; then
  cuda=OFF
  if [ -z "$prefix" ] || ! "$PYTHON" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' 2>/dev/null; then
    prefix=/usr/lib/x86_64-linux-gnu/cmake
  fi
fi
cfg=(-DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" -DDRAGD3D_CUDA=$cuda -DCMAKE_CUDA_ARCHITECTURES=90)
[ -d "$deps" ] && cfg+=(-DDRAGD3D_DEPS_PREFIX="$deps")
command -v ninja >/dev/null && cfg+=(-G Ninja)
targets=(dragd3d render_tests diffusion_bench iteration_bench)
say "building ${targets[*]} in $build ($JOBS jobs, CUDA $cuda)"
build_sh() {
  cmake -S "$root" -B "$build" "${cfg[@]}" "$@" || return
  cmake --build "$build" -j "$JOBS" --target "${targets[@]}"
}
status=$(run_stage build.log build_sh)
if [ "$status" != ok ] && grep -q "nvToolsExt\|NVTX" "$out/build.log"; then
  # Older CUDA LibTorch builds look for nvToolsExt, which CUDA 12+ ships only as NVTX3 headers.
  status=$(run_stage build.log build_sh -DUSE_SYSTEM_NVTX=ON)
fi
row build "$status" "$(( $(date +%s) - start ))s since start; targets ${targets[*]}" build.log
built=0; [ "$status" = ok ] && built=1
if [ -f "$deps/env.sh" ]; then source "$deps/env.sh"; fi

# The edit to time: ITERATION_SPEC, else the chair case of ../shared, else the CGAL elephant of
# scripts/setup.sh, else (a bare machine or a fresh clone: neither travels) a horned sphere that
# scripts/make_edit_case.py writes into OUT.
spec=${ITERATION_SPEC:-}
if [ -z "$spec" ]; then
  if [ -f "$root/../shared/cases/chair/edit.json" ]; then
    spec=$root/../shared/cases/chair/edit.json
  elif [ -f "$root/data/cgal/meshes/elephant.off" ]; then
    spec=$root/examples/elephant_trunk.json
  elif "$PYTHON" "$root/scripts/make_edit_case.py" "$out/case" >"$out/case.log" 2>&1; then
    spec=$out/case/horned_sphere.json
  else
    row "edit case (scripts/make_edit_case.py)" "FAILED" "$(tail -1 "$out/case.log")" case.log
  fi
fi

# 2. The rasteriser (and, as they gain CUDA paths, the render stages): CUDA against the CPU kernels.
if [ "$built" = 1 ] && [ "$mode" = gpu ]; then
  say "rasteriser: CUDA vs CPU"
  status=$(run_stage render.log "$build/tests/render_tests" --gtest_filter='RasterizeCuda.*:*Cuda*' --gtest_brief=0)
  figures=$(grep -cE '^\[       OK \]' "$out/render.log") ; figures="$figures tests passed; $(grep -c 'SKIPPED' "$out/render.log") skipped"
  row "rasteriser CUDA vs CPU (forward + gradients)" "$status" "$figures" render.log
elif [ "$built" = 1 ]; then
  say "dry run: the CPU render tests (the CUDA comparison needs a GPU)"
  status=$(run_stage render.log "$build/tests/render_tests" --gtest_brief=1)
  row "render tests (CPU)" "$status" "$(grep -m1 -E 'PASSED|FAILED' "$out/render.log")" render.log
  row "rasteriser CUDA vs CPU (forward + gradients)" "not run (GPU only)" "" ""
else
  row "rasteriser CUDA vs CPU (forward + gradients)" "not run (build failed)" "" ""
fi

# "name ms; name ms; ..." from the first markdown table of a diffusion_bench log.
network_figures() {
  sed -n '/^| benchmark/,/^$/p' "$out/$1" | tail -n +3 | awk -F'|' 'NF > 3 {gsub(/ /, "", $2); gsub(/ /, "", $3); printf "%s%s %s ms", sep, $2, $3; sep="; "}'
}

# 3. The networks.
if [ "$built" = 1 ] && [ "$mode" = gpu ]; then
  for dt in bfloat16 float16; do
    say "networks in $dt"
    status=$(run_stage "networks-$dt.log" "$build/bench/diffusion_bench" --device=cuda --dtype=$dt --iters=5)
    row "networks $dt (diffusion_bench)" "$status" "$(network_figures "networks-$dt.log")" "networks-$dt.log"
  done
elif [ "$built" = 1 ]; then
  say "dry run: one network case on the CPU"
  status=$(run_stage networks-cpu.log "$build/bench/diffusion_bench" --device=cpu --dtype=float32 --iters=1 \
    --benchmark_filter='VAE_encoder_forward/256')
  row "networks float32 CPU smoke case (diffusion_bench)" "$status" "$(network_figures networks-cpu.log)" networks-cpu.log
  row "networks bfloat16 / float16" "not run (GPU only)" "" ""
else
  row "networks (diffusion_bench)" "not run (build failed)" "" ""
fi

# 4. One full iteration with its stage table, and 5. a guided edit of EDIT_ITERS iterations.
iteration() {  # LOG ARGS...
  local log=$1; shift
  run_stage "$log" "$build/bench/iteration_bench" --spec="$spec" "$@"
}
figures_of() {  # LOG: the iteration time, iterations per second, peak memory
  local f=$out/$1
  echo "$(grep -m1 -o '^| \*\*iteration\*\* | \*\*[0-9.]*' "$f" | grep -o '[0-9.]*$') ms/iteration; $(grep -m1 -o '^[0-9.]* iterations per second; a 2000-iteration edit would take [0-9.]* min' "$f"); $(grep -m1 -o 'peak GPU memory [0-9.]* GiB' "$f" || grep -m1 -o 'peak RSS [0-9.]* GiB' "$f")"
}
if [ "$built" = 1 ] && [ "$mode" = gpu ]; then
  say "one full iteration, 4 x 512², bfloat16"
  status=$(iteration iteration.log --device=cuda --dtype=bfloat16 --views=4 --res=512 --iters=5)
  row "full iteration 4 x 512² bf16 (iteration_bench)" "$status" "$(figures_of iteration.log)" iteration.log
  say "guided edit: $EDIT_ITERS iterations, DDS, random weights"
  status=$(iteration edit.log --device=cuda --dtype=bfloat16 --views=4 --res=512 --iters="$EDIT_ITERS")
  row "guided edit, $EDIT_ITERS iterations, $(basename "$(dirname "$spec")")" "$status" "$(figures_of edit.log)" edit.log
elif [ "$built" = 1 ]; then
  say "dry run: the iteration at 1 x 64² on the CPU"
  status=$(iteration iteration.log --device=cpu --dtype=float32 --views=1 --res=64 --iters=1 --threads=2)
  row "full iteration 1 x 64² float32 CPU (iteration_bench)" "$status" "$(figures_of iteration.log)" iteration.log
  status=$(iteration edit.log --device=cpu --dtype=float32 --views=1 --res=64 --iters=3 --threads=2)
  row "guided edit, 3 iterations at 1 x 64², CPU" "$status" "$(figures_of edit.log)" edit.log
  row "full iteration 4 x 512² bf16 and the $EDIT_ITERS-iteration edit" "not run (GPU only)" "" ""
else
  row "full iteration and guided edit" "not run (build failed)" "" ""
fi

{
  echo "# dragd3d GPU check ($mode run), $(date -u '+%Y-%m-%d %H:%M UTC'), ${gpu_name:-no GPU}"
  echo
  echo "| stage | status | figures | log |"
  echo "|---|---|---|---|"
  printf '%s\n' "${rows[@]}"
  echo
  echo "Total wall time: $(( $(date +%s) - start )) s. Each stage's log is beside this file."
  for log in networks-bfloat16.log networks-float16.log networks-cpu.log; do
    [ -f "$out/$log" ] || continue
    printf '\n## %s\n\n' "$log"
    sed -n '/^| benchmark/,$p' "$out/$log"
  done
  for log in iteration.log edit.log; do
    [ -f "$out/$log" ] || continue
    printf '\n## %s\n' "$log"
    sed -n '/^## One DragD3D iteration/,$p' "$out/$log" | tail -n +2
  done
} >"$out/summary.md"
cat "$out/summary.md"
grep -q "FAILED" "$out/summary.md" && exit 1
exit 0
