# Sourced by setup.sh and test.sh: `phase NAME` starts a timed phase (ending the one before),
# `phases_done` ends the last and prints every phase's wall time.
_phase_names=(); _phase_secs=(); _phase_name=""; _phase_start=0; _phases_begin=$(date +%s)
# The wall time since the script began, as M:SS.
phases_elapsed() { local s=$(($(date +%s) - _phases_begin)); printf '%d:%02d' $((s / 60)) $((s % 60)); }
phase() {
  local now; now=$(date +%s)
  if [ -n "$_phase_name" ]; then _phase_names+=("$_phase_name"); _phase_secs+=($((now - _phase_start))); fi
  _phase_name=$1; _phase_start=$now
  [ -n "$1" ] && echo "==> $1"
  return 0
}
phases_done() {
  phase ""
  local total=0 i
  echo "==> $1 phase timings:"
  for i in "${!_phase_names[@]}"; do
    printf '    %-44s %4d:%02d\n' "${_phase_names[$i]}" $((_phase_secs[i] / 60)) $((_phase_secs[i] % 60))
    total=$((total + _phase_secs[i]))
  done
  printf '    %-44s %4d:%02d\n' "total" $((total / 60)) $((total % 60))
}
