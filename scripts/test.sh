#!/usr/bin/env bash
# Runs the whole test suite: builds (Release) the tests and benchmarks and runs every CTest test
# (the install-tree consumer and the .deb among them), then the core, mesh (readers, broken-file
# corpus) and geometry suites again under AddressSanitizer + UBSan. Prints each phase's wall time.
# A failing phase does not stop the later ones (the sanitizer pass runs after a CTest failure):
# every test phase runs, then the script exits non-zero naming the ones that failed.
# Last, every CUDA source is compiled for sm_90 (scripts/cuda-compile-check.sh) where CUDA's nvcc is
# installed; without it that phase says so and is skipped.
#   scripts/test.sh                  everything
#   scripts/test.sh --no-asan        skip the sanitizer pass
#   scripts/test.sh --no-cuda-check  skip the CUDA compile check
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/phases.sh
asan=1; cuda=1
for arg in "$@"; do
  case "$arg" in
    --no-asan) asan=0 ;;
    --no-cuda-check) cuda=0 ;;
    -h|--help) sed -n '2,9p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$arg' (see --help)" >&2; exit 2 ;;
  esac
done
jobs=$(nproc)
failed=()
# Runs a test phase's command; a failure is recorded, not fatal (set -e would stop here).
run_tests() {
  local name=$1; shift
  if ! "$@"; then failed+=("$name"); fi
}

phase "configure (Release, build/)"
cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
phase "build everything (binary, tests, benchmarks)"
cmake --build build
phase "CTest (Release)"
run_tests "CTest (Release)" ctest --test-dir build --output-on-failure -j "$jobs"

if [ "$asan" = 1 ]; then
  phase "build ASan + UBSan suites (build-asan/)"
  cmake --preset asan >/dev/null
  cmake --build build-asan --target core_tests mesh_tests geometry_tests
  phase "CTest: core, mesh, geometry (ASan + UBSan)"
  run_tests "CTest (ASan + UBSan)" env ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --test-dir build-asan --output-on-failure -j "$jobs" -L 'core|mesh|geometry'
fi
if [ "$cuda" = 1 ]; then
  phase "CUDA compile check (sm_90)"
  if [ -x "${CUDA_HOME:-/usr/local/cuda}/bin/nvcc" ]; then
    run_tests "CUDA compile check" scripts/cuda-compile-check.sh
  else
    echo "    skipped: no nvcc in ${CUDA_HOME:-/usr/local/cuda} (scripts/cuda-compile-check.sh --help)"
  fi
fi
phases_done test.sh
if [ ${#failed[@]} -gt 0 ]; then
  echo "test.sh: failed: $(printf '%s; ' "${failed[@]}")" >&2
  exit 1
fi
