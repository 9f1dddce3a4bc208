#!/usr/bin/env bash
# The fold set (issue 35, BENCHMARKS.md "Folds"): every case of bench/folds/manifest.json by the
# default edit, by the released code's model (fold_guard false) and by the ARAP baseline, through
# `dragd3d batch`, then the table of flips, self-intersections created, handle error and
# distortion percentiles. Exit 1 when the default edit is worse than ARAP anywhere.
#   bench/fold_table.sh [BINARY]     (default build/app/dragd3d; writes out/folds/)
set -euo pipefail
cd "$(dirname "$0")/.."
bin=${1:-build/app/dragd3d}
python3 bench/folds/textured_mesh.py data/cgal/meshes/cow.off out/folds/data cow_textured
"$bin" batch bench/folds/manifest.json --out out/folds --jobs "$(nproc)" --force
python3 bench/folds/table.py out/folds/summary.json
