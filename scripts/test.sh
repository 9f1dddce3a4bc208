#!/usr/bin/env bash
# Runs the whole test suite: builds (Release) and runs every CTest test, then the core, mesh
# (readers, broken-file corpus) and geometry suites again under AddressSanitizer + UBSan.
#   scripts/test.sh             everything
#   scripts/test.sh --no-asan   skip the sanitizer pass
set -euo pipefail
cd "$(dirname "$0")/.."
asan=1
for arg in "$@"; do
  case "$arg" in
    --no-asan) asan=0 ;;
    -h|--help) sed -n '2,5p' "$0"; exit 0 ;;
    *) echo "test.sh: unknown option '$arg' (see --help)" >&2; exit 2 ;;
  esac
done
jobs=$(nproc)

cmake -S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build build
ctest --test-dir build --output-on-failure -j "$jobs"

if [ "$asan" = 1 ]; then
  echo "==> AddressSanitizer + UBSan: core, mesh and geometry suites"
  cmake --preset asan >/dev/null
  cmake --build build-asan --target core_tests mesh_tests geometry_tests
  ASAN_OPTIONS=detect_leaks=0 UBSAN_OPTIONS=print_stacktrace=1 \
    ctest --test-dir build-asan --output-on-failure -j "$jobs" -L 'core|mesh|geometry'
fi
