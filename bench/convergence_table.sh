#!/usr/bin/env bash
# The optimisers side by side (docs/edit.md "Convergence"): every example and, when ../shared
# exists, the chair case, geometry-only, 2000 iterations, with `optimiser: adan` (the released
# code's dynamics) and `adan_prox` (the default). Per run: the median relative change of L_total
# between consecutive iterations over the last 200, the final max handle error (% of the
# bounding-box diagonal) and the flipped faces, from log.jsonl. Prints a markdown table.
#   bench/convergence_table.sh [BUILD_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
bin=$(realpath "${1:-build}/app/dragd3d")
out=$(mktemp -d)
trap 'rm -rf "$out"' EXIT
specs=(examples/elephant_trunk.json examples/armadillo_arm.json examples/femur_stretch.json)
[ -f ../shared/cases/chair/edit.json ] && specs+=(../shared/cases/chair/edit.json)

# log.jsonl -> "median% handle% flips": one line per iteration ("loss" = L_total), then the summary ("final").
measure() {
  awk '
    /"loss"/ && !/"final"/ { match($0, /"loss":[^,}]*/); t[n++] = substr($0, RSTART + 7, RLENGTH - 7) + 0 }
    { last = $0 }
    END {
      k = 0
      for (i = n - 200; i < n; i++) { d = t[i] - t[i - 1]; if (d < 0) d = -d; r[k++] = 100 * d / (t[i - 1] > 0 ? t[i - 1] : 1) }
      for (i = 0; i < k; i++) for (j = i + 1; j < k; j++) if (r[j] < r[i]) { x = r[i]; r[i] = r[j]; r[j] = x }
      med = (r[int((k - 1) / 2)] + r[int(k / 2)]) / 2
      match(last, /"max_handle_error_pct":[^,}]*/); h = substr(last, RSTART + 23, RLENGTH - 23)
      match(last, /"flipped_faces":[^,}]*/); f = substr(last, RSTART + 16, RLENGTH - 16)
      printf "%.3g %.5f %d\n", med, h, f
    }' "$1"
}
echo "| case | adan: median rel. change (last 200) | adan_prox | adan: max handle error % diag | adan_prox | adan: flipped faces | adan_prox |"
echo "| --- | --- | --- | --- | --- | --- | --- |"
for s in "${specs[@]}"; do
  name=$(basename "$(dirname "$s")")/$(basename "$s" .json)
  declare -A r=()
  for o in adan adan_prox; do
    "$bin" edit "$s" --prior none --iterations 2000 --no-renders --no-report --quiet --out "$out/$o" \
      --optimiser "$o" >/dev/null
    r[$o]=$(measure "$out/$o/log.jsonl")
  done
  read -r ma ha fa <<<"${r[adan]}"
  read -r mp hp fp <<<"${r[adan_prox]}"
  echo "| $name | $ma % | $mp % | $ha | $hp | $fa | $fp |"
done
