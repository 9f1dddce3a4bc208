#!/usr/bin/env bash
# Compiles every CUDA source of the project (src/**/*.cu) for sm_90 with nvcc, and every C++ file
# with a CUDA-only path (DRAGD3D_HAVE_CUDA; the benches' DRAGD3D_BENCH_CUDA) with that path on,
# against the LibTorch headers: every syntax, type and template error is found before a GPU is
# seen. Objects are not linked.
#   scripts/cuda-compile-check.sh              check the sources
#   scripts/cuda-compile-check.sh --self-test  also check that a type error planted in a copy of
#                                              each .cu file makes the check fail
# Environment: CUDA_HOME (default /usr/local/cuda), TORCH_INCLUDE (default: Debian's libtorch-dev,
# /usr/include and /usr/include/torch/csrc/api/include), EIGEN_INCLUDE (default /usr/include/eigen3),
# CUDA_ARCH (default sm_90).
set -euo pipefail
cd "$(dirname "$0")/.."
self_test=0
for arg in "$@"; do
  case "$arg" in
    --self-test) self_test=1 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "cuda-compile-check.sh: unknown option '$arg' (see --help)" >&2; exit 2 ;;
  esac
done
cuda=${CUDA_HOME:-/usr/local/cuda}
arch=${CUDA_ARCH:-sm_90}
nvcc="$cuda/bin/nvcc"
if [ ! -x "$nvcc" ]; then
  echo "cuda-compile-check.sh: no nvcc at $nvcc (set CUDA_HOME). Without NVIDIA's CUDA 13 toolkit," >&2
  echo "  Debian's non-free nvidia-cuda-toolkit (CUDA 11.8, ~1.6 GB) works as a fallback:" >&2
  echo "  CUDA_HOME=/usr with host compiler g++-11 or clang-14 (NVCC_CCBIN=clang++-14)." >&2
  exit 3
fi
read -r -a torch_inc <<<"${TORCH_INCLUDE:-/usr/include /usr/include/torch/csrc/api/include} ${EIGEN_INCLUDE:-/usr/include/eigen3}"
inc=(-Isrc)
# /usr/include is searched anyway; naming it with -isystem breaks libstdc++'s #include_next.
for d in "${torch_inc[@]}"; do [ "$d" = /usr/include ] || inc+=(-isystem "$d"); done
# Debian's libtorch-dev lacks the generated c10/cuda/impl/cuda_cmake_macros.h; this define makes
# c10 skip it, which is safe on Linux (it only carries the Windows DLL-export switch).
defs=(-DC10_CUDA_NO_CMAKE_CONFIGURE_FILE -DDRAGD3D_HAVE_CUDA=1 -DDRAGD3D_BENCH_CUDA=1 -D_GLIBCXX_USE_CXX11_ABI=1
  '-DDRAGD3D_SHARED_DIR="../shared"' '-DDRAGD3D_DATA_DIR="data"')  # the data paths the benches' CMake defines
ccbin=()
[ -n "${NVCC_CCBIN:-}" ] && ccbin=(-ccbin "$NVCC_CCBIN")
out=$(mktemp -d /tmp/dragd3d-cuda-check-XXXXXX)
trap 'rm -rf "$out"' EXIT

compile_cu() {  # FILE LOG
  "$nvcc" "${ccbin[@]}" -std=c++17 -arch="$arch" -c "$1" -o "$out/$(basename "$1").o" \
    "${inc[@]}" "${defs[@]}" --expt-relaxed-constexpr -Xcompiler -fPIC >"$2" 2>&1
}
compile_cpp() {  # FILE LOG [EXTRA FLAGS...]
  local f=$1 log=$2; shift 2
  "${CXX:-g++}" -std=c++20 -fsyntax-only -fopenmp "$f" "${inc[@]}" -isystem "$cuda/include" \
    -Iapp -Itests "$@" "${defs[@]}" >"$log" 2>&1
}

mapfile -t cu_files < <(find src -name '*.cu' | sort)
mapfile -t cpp_files < <(grep -rlE --include='*.cpp' 'DRAGD3D_(HAVE|BENCH)_CUDA' src app bench | sort)
fail=0
echo "nvcc: $("$nvcc" --version | tail -1); arch $arch"
for f in "${cu_files[@]}"; do
  log="$out/$(basename "$f").log"
  if compile_cu "$f" "$log"; then echo "  ok    $f ($arch object)"; else echo "  FAIL  $f"; cat "$log"; fail=1; fi
done
for f in "${cpp_files[@]}"; do
  log="$out/$(basename "$f").log"
  # app/version.cpp reads the header cmake/BuildInfo.cmake generates; a stand-in will do here.
  printf '#define DRAGD3D_VERSION_STRING "0"\n#define DRAGD3D_GIT_COMMIT "0"\n' >"$out/dragd3d_build_info.h"
  if compile_cpp "$f" "$log" -I"$out"; then
    echo "  ok    $f (C++ with its CUDA path on)"
  else
    echo "  FAIL  $f"; cat "$log"; fail=1
  fi
done
if [ "$self_test" = 1 ]; then
  for f in "${cu_files[@]}"; do
    planted="$out/planted_$(basename "$f")"
    { cat "$f"; echo 'namespace { __device__ int dragd3d_planted_error() { int* p = 1.5f; return *p; } }'; } >"$planted"
    # The planted copy includes project headers by the same -Isrc paths.
    if compile_cu "$planted" "$out/planted.log"; then
      echo "  FAIL  self-test: a planted type error in $f compiled"; fail=1
    else
      echo "  ok    self-test: a planted type error in $f fails: $(grep -m1 -o 'error.*' "$out/planted.log")"
    fi
  done
fi
[ "$fail" = 0 ] && echo "cuda-compile-check: ${#cu_files[@]} CUDA and ${#cpp_files[@]} C++ files compile for $arch"
exit "$fail"
