#!/usr/bin/env bash
# GPU benchmark of the SD 2.1-base UNet and VAE encoder and of one full DragD3D iteration (random
# weights), against the CUDA LibTorch inside the Python PyTorch install
# (python3 -c 'import torch; print(torch.utils.cmake_prefix_path)'), in its own build folder:
#  1. bench/diffusion_bench, built from ONLY the diffusion sources (needs no Debian package beyond
#     header-only ones, see --pack-deps), in bfloat16 and float16 on the first CUDA GPU: the
#     networks' table, then the stage table of one iteration's network work (Prior_step/4x512).
#  2. bench/iteration_bench, built by the project's own CMake (needs the Debian packages that
#     scripts/setup.sh installs: Eigen, CHOLMOD, spdlog, ...): one full Edit::step with the prior
#     in bfloat16 (4 views at 512², renderer, VAE encoder forward + backward, one UNet batch of all
#     32 samples, Poisson, Adan) next to the geometry-only iteration, as a per-stage table.
#     Without those packages this stage is skipped with a message and the script exits with 3.
# Unattended; about 3–5 minutes on one GPU (builds included).
#
#   scripts/gpu-bench.sh               build + run on CUDA
#   scripts/gpu-bench.sh --dry-run     build against whatever LibTorch is found (Python's, else
#                                      Debian's) and run a short CPU smoke case: checks the build
#                                      path on a machine without a GPU
#   scripts/gpu-bench.sh --pack-deps DIR
#                                      copy this machine's header-only deps (nlohmann/json, fmt)
#                                      into DIR/include, for a GPU image that lacks them; then
#                                      run with DRAGD3D_GPU_DEPS=DIR (default: .gpu-deps in the
#                                      repository root, e.g. carried as an ignored folder)
# Environment: BUILD_DIR (default build-gpu-bench), JOBS (default nproc), ITERS (default 5),
#              DTYPES (default "bfloat16 float16"), ATTENTION (default auto = fused SDPA on CUDA),
#              ITERATION_DTYPE (default bfloat16), ITERATION_SPEC (default: the chair of
#              ../shared/cases, else examples/elephant_trunk.json),
#              DRAGD3D_GPU_DEPS (extra include folder root), PYTHON (default python3).
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(pwd)

mode=gpu
while [ $# -gt 0 ]; do
  case "$1" in
    --dry-run) mode=dry ;;
    --pack-deps)
      [ $# -ge 2 ] || { echo "gpu-bench.sh: --pack-deps needs a folder" >&2; exit 2; }
      mkdir -p "$2/include"
      for d in nlohmann fmt; do
        if [ -d "/usr/include/$d" ]; then cp -r "/usr/include/$d" "$2/include/"; else echo "gpu-bench.sh: /usr/include/$d not found" >&2; exit 1; fi
      done
      echo "gpu-bench.sh: packed nlohmann and fmt headers into $2/include (run with DRAGD3D_GPU_DEPS=$2, or pack into .gpu-deps)"
      exit 0 ;;
    -h|--help) sed -n '2,27p' "$0"; exit 0 ;;
    *) echo "gpu-bench.sh: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done

PYTHON=${PYTHON:-python3}
JOBS=${JOBS:-$(nproc)}
ITERS=${ITERS:-5}
DTYPES=${DTYPES:-"bfloat16 float16"}
ATTENTION=${ATTENTION:-auto}
build=${BUILD_DIR:-build-gpu-bench}
[ "$mode" = dry ] && build=${BUILD_DIR:-build-gpu-bench-dry}
say() { echo "==> gpu-bench: $*"; }

# 1. LibTorch: Python's (CUDA) install; in a dry run Debian's CPU LibTorch will do.
prefix=$("$PYTHON" -c 'import torch; print(torch.utils.cmake_prefix_path)' 2>/dev/null || true)
torch_inc=""
if [ -n "$prefix" ]; then
  torch_inc=$("$PYTHON" -c 'import torch, os; print(os.path.join(os.path.dirname(torch.__file__), "include"))')
  say "LibTorch from $("$PYTHON" -c 'import torch; print(torch.__version__, "cuda", torch.version.cuda)')"
elif [ "$mode" = dry ] && [ -f /usr/lib/x86_64-linux-gnu/cmake/Torch/TorchConfig.cmake ]; then
  prefix=/usr/lib/x86_64-linux-gnu/cmake
  say "dry run: no Python PyTorch, using Debian's LibTorch ($prefix)"
else
  echo "gpu-bench.sh: no PyTorch found for '$PYTHON' (python3 -c 'import torch' failed)" >&2
  exit 1
fi
if [ "$mode" = gpu ]; then
  "$PYTHON" -c 'import torch, sys; sys.exit(0 if torch.cuda.is_available() else 1)' ||
    { echo "gpu-bench.sh: PyTorch sees no CUDA GPU (use --dry-run to check the build only)" >&2; exit 1; }
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || true
fi

# 2. Header-only dependencies: the system's, else PyTorch's bundled ones, else DRAGD3D_GPU_DEPS.
mkdir -p "$build/shim/spdlog/fmt"
deps=${DRAGD3D_GPU_DEPS:-$root/.gpu-deps}
find_header() {  # prints the first include root (of $2...) holding $1, or nothing
  local h=$1; shift
  for d in "$@"; do
    if [ -n "$d" ] && [ -f "$d/$h" ]; then echo "$d"; return; fi
  done
}
json_root=$(find_header nlohmann/json.hpp /usr/include /usr/local/include "$deps/include" "$torch_inc")
# fmt: PyTorch's bundled copy first, so that one fmt version is seen by torch's headers and ours.
fmt_root=$(find_header fmt/format.h "$torch_inc" /usr/include /usr/local/include "$deps/include")
[ -n "$json_root" ] || { echo "gpu-bench.sh: nlohmann/json.hpp not found; run 'scripts/gpu-bench.sh --pack-deps DIR' on a machine that has it and set DRAGD3D_GPU_DEPS=DIR" >&2; exit 1; }
[ -n "$fmt_root" ] || { echo "gpu-bench.sh: fmt/format.h not found; see --pack-deps" >&2; exit 1; }
# core/check.h includes <spdlog/fmt/fmt.h>; spdlog itself is not needed, so a shim maps it onto
# header-only fmt.
cat > "$build/shim/spdlog/fmt/fmt.h" <<'SHIM'
// Generated by scripts/gpu-bench.sh: spdlog's fmt wrapper mapped onto header-only fmt.
#pragma once
#include <fmt/format.h>
#include <fmt/ranges.h>
SHIM
say "nlohmann from $json_root, fmt from $fmt_root"

# 3. A CMake project with only the diffusion sources the benchmark needs.
cat > "$build/CMakeLists.txt" <<CMAKE
# Generated by scripts/gpu-bench.sh
cmake_minimum_required(VERSION 3.18)
project(dragd3d_gpu_bench CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(Torch REQUIRED)
set(src "$root/src/dragd3d")
add_executable(diffusion_bench
  "$root/bench/diffusion_bench.cpp"
  \${src}/core/atomic_file.cpp \${src}/core/threads.cpp
  \${src}/diffusion/attention.cpp \${src}/diffusion/autoencoder_kl.cpp \${src}/diffusion/embeddings.cpp \${src}/diffusion/linear.cpp
  \${src}/diffusion/modeling_utils.cpp \${src}/diffusion/resnet.cpp \${src}/diffusion/unet_2d_blocks.cpp
  \${src}/diffusion/unet_2d_condition.cpp \${src}/diffusion/safetensors.cpp \${src}/diffusion/state_dict.cpp
  \${src}/diffusion/guidance.cpp \${src}/diffusion/perp_neg.cpp \${src}/diffusion/noise_schedule.cpp
  \${src}/diffusion/clip_tokenizer.cpp \${src}/diffusion/clip_text_model.cpp)
target_include_directories(diffusion_bench PRIVATE "$root/src" "$build/shim")
target_include_directories(diffusion_bench SYSTEM PRIVATE "$json_root" "$fmt_root")
target_compile_definitions(diffusion_bench PRIVATE FMT_HEADER_ONLY=1 DRAGD3D_HAVE_GBENCH=0)
separate_arguments(torch_flags UNIX_COMMAND "\${TORCH_CXX_FLAGS}")
target_compile_options(diffusion_bench PRIVATE \${torch_flags})
target_link_libraries(diffusion_bench PRIVATE \${TORCH_LIBRARIES})
if(BENCH_CUDA)
  # GPU memory statistics come from c10_cuda's caching allocator.
  find_library(C10_CUDA_LIB c10_cuda PATHS "\${TORCH_INSTALL_PREFIX}/lib" NO_DEFAULT_PATH)
  if(NOT C10_CUDA_LIB)
    message(FATAL_ERROR "libc10_cuda not found under \${TORCH_INSTALL_PREFIX}/lib: is this a CUDA LibTorch?")
  endif()
  target_compile_definitions(diffusion_bench PRIVATE DRAGD3D_BENCH_CUDA=1)
  target_link_libraries(diffusion_bench PRIVATE "\${C10_CUDA_LIB}")
endif()
CMAKE

generator=()
command -v ninja >/dev/null && generator=(-G Ninja)
bench_cuda=ON
[ "$mode" = dry ] && bench_cuda=OFF
configure() {
  cmake -S "$build" -B "$build/out" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$prefix" -DBENCH_CUDA=$bench_cuda "$@"
}
say "configuring $build/out"
if ! configure > "$build/configure.log" 2>&1; then
  # Older CUDA LibTorch builds look for nvToolsExt, which CUDA 12+ ships only as the NVTX3 headers.
  say "configure failed; retrying with USE_SYSTEM_NVTX=ON (log: $build/configure.log)"
  configure -DUSE_SYSTEM_NVTX=ON > "$build/configure.log" 2>&1 || { tail -30 "$build/configure.log"; exit 1; }
fi
say "building ($JOBS jobs)"
cmake --build "$build/out" -j "$JOBS" > "$build/build.log" 2>&1 || { tail -40 "$build/build.log"; exit 1; }
bench="$build/out/diffusion_bench"

# 4. The full iteration (bench/iteration_bench): the project's own CMake against the same LibTorch,
#    building only that target, without the CUDA rasteriser (the prior renders on the CPU).
iteration_bench=""
skipped=""
full="$build/full"
abi=$("$PYTHON" -c 'import torch; print(int(torch._C._GLIBCXX_USE_CXX11_ABI))' 2>/dev/null || echo 1)
if [ "$abi" = 0 ]; then
  skipped="this PyTorch is built with the pre-C++11 string ABI, which cannot link Debian's spdlog and tinyobjloader; use a PyTorch >= 2.7 wheel or a cxx11-abi LibTorch"
else
  configure_full() {
    cmake -S "$root" -B "$full" "${generator[@]}" -DCMAKE_BUILD_TYPE=Release -DCMAKE_PREFIX_PATH="$prefix" \
      -DDRAGD3D_BUILD_TESTS=OFF -DDRAGD3D_CUDA=OFF "$@"
  }
  say "configuring $full (the project, for bench/iteration_bench)"
  if configure_full > "$build/full-configure.log" 2>&1 ||
     configure_full -DUSE_SYSTEM_NVTX=ON > "$build/full-configure.log" 2>&1; then
    say "building iteration_bench ($JOBS jobs)"
    cmake --build "$full" -j "$JOBS" --target iteration_bench > "$build/full-build.log" 2>&1 ||
      { tail -40 "$build/full-build.log"; exit 1; }
    iteration_bench="$full/bench/iteration_bench"
  else
    grep -E "Could NOT find|Could not find|not found|REQUIRED" "$build/full-configure.log" | head -5 || true
    skipped="the project did not configure against this LibTorch (log: $build/full-configure.log); install what scripts/setup.sh installs (Eigen, CHOLMOD, spdlog, tinyobjloader, stb, CLI11, cpp-httplib, CGAL, Google Benchmark) and rerun"
  fi
fi
[ -z "$skipped" ] || say "SKIPPING the full iteration: $skipped"
spec_flag=()
[ -n "${ITERATION_SPEC:-}" ] && spec_flag=(--spec="$ITERATION_SPEC")

# 5. Run.
if [ "$mode" = dry ]; then
  say "dry run: CPU smoke case"
  "$bench" --device=cpu --dtype=float32 --iters=1 --filter=VAE_encoder_forward/256 --threads="${THREADS:-2}" | tee "$build/dry-run.txt"
  tail -4 "$build/dry-run.txt" | grep -q "VAE_encoder_forward/256" || { echo "gpu-bench.sh: dry run printed no result" >&2; exit 1; }
  "$bench" --device=cpu --dtype=float32 --iters=1 --filter=Prior_step/1x64 --threads="${THREADS:-2}" | tee -a "$build/dry-run.txt"
  grep -q "stage of Prior_step/1x64" "$build/dry-run.txt" || { echo "gpu-bench.sh: the prior-step case printed no stage table" >&2; exit 1; }
  if [ -n "$iteration_bench" ]; then
    "$iteration_bench" --device=cpu --dtype=float32 --views=1 --res=64 --iters=1 --threads="${THREADS:-2}" "${spec_flag[@]}" |
      tee -a "$build/dry-run.txt"
    grep -q "^| \*\*iteration\*\*" "$build/dry-run.txt" || { echo "gpu-bench.sh: the full iteration printed no stage table" >&2; exit 1; }
  fi
  [ -z "$skipped" ] || { say "dry run OK except the full iteration (skipped)"; exit 3; }
  say "dry run OK"
  exit 0
fi
tables=()
for dt in $DTYPES; do
  say "running $dt (attention $ATTENTION, $ITERS timed calls per case)"
  out="$build/result-$dt.txt"
  "$bench" --device=cuda --dtype="$dt" --iters="$ITERS" --attention="$ATTENTION" | tee "$out"
  tables+=("$out")
done
if [ -n "$iteration_bench" ]; then
  say "running one full iteration (${ITERATION_DTYPE:-bfloat16}, 4 views at 512², $ITERS timed steps)"
  "$iteration_bench" --device=cuda --dtype="${ITERATION_DTYPE:-bfloat16}" --views=4 --res=512 --iters="$ITERS" \
    "${spec_flag[@]}" | tee "$build/result-iteration.txt"
fi
echo
echo "## diffusion_bench on $(nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null | head -1 || echo CUDA)"
for t in "${tables[@]}"; do
  echo
  sed -n '/^| benchmark/,$p' "$t"  # the summary table, then the prior step's stage table
done
if [ -n "$iteration_bench" ]; then
  echo
  sed -n '/^## One DragD3D iteration/,$p' "$build/result-iteration.txt"
else
  echo
  echo "(the full iteration was skipped: $skipped)"
  exit 3
fi
