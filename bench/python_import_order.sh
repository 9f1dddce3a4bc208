#!/usr/bin/env bash
# Edit.step on the 20k-face grid of bench/python_bench.py at DRAGD3D_THREADS=2 for the three ways a
# script can start (BENCHMARKS.md "Python module"): dragd3d imported first (the module applies the
# CLI's GOMP_SPINCOUNT), numpy first (libgomp loaded before it: libgomp's default spinning, and the
# import's DragD3DWarning), numpy first with the warning's fix (GOMP_SPINCOUNT=1000 in the
# environment). Interleaved, REPS rounds; with BUSY=1 a busy loop keeps one core taken meanwhile,
# as another process on a shared machine does.
#   PYTHONPATH=build/python bench/python_import_order.sh [REPS]
set -euo pipefail
cd "$(dirname "$0")/.."
reps=${1:-5}
busy_pid=
if [ "${BUSY:-0}" = 1 ]; then
  /usr/bin/python3 -c "while True: pass" & busy_pid=$!
  trap 'kill $busy_pid' EXIT
fi
numpy_first="import numpy, runpy, sys; sys.argv = ['python_bench.py', '--steps-only', '--reps', '1']; runpy.run_path('bench/python_bench.py', run_name='__main__')"
for ((r = 0; r < reps; ++r)); do
  for order in dragd3d-first numpy-first numpy-first+fix; do
    case $order in
      dragd3d-first) out=$(env -u GOMP_SPINCOUNT DRAGD3D_THREADS=2 /usr/bin/python3 bench/python_bench.py --steps-only --reps 1) ;;
      numpy-first) out=$(env -u GOMP_SPINCOUNT DRAGD3D_THREADS=2 /usr/bin/python3 -W ignore -c "$numpy_first") ;;
      numpy-first+fix) out=$(env GOMP_SPINCOUNT=1000 DRAGD3D_THREADS=2 /usr/bin/python3 -c "$numpy_first") ;;
    esac
    echo "$order: $(grep -o 'median of the runs. medians [0-9.]* ms' <<<"$out" | grep -o '[0-9.]* ms') (load $(cut -d' ' -f1 /proc/loadavg))"
  done
done
