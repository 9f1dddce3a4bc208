# shellcheck shell=bash
# A private single-node Slurm cluster (munged + slurmctld + slurmd, all as root, no systemd) for
# tests, after shared/recipes/slurm-single-node.md. Everything lives in one folder with its own
# munge key/socket and free TCP ports, so several tests can run clusters side by side.
#
#   source tests/batch/slurm_cluster.sh
#   dir=$(mktemp -d); trap 'slurm_cluster_stop; rm -rf "$dir"' EXIT
#   slurm_cluster_start "$dir" || exit $?     # 77: slurm-wlm/munge not installed (skip)
#   id=$(sbatch --parsable --wrap 'true'); slurm_wait_idle 60; slurm_end_state "$id"
#
# slurm_cluster_start exports SLURM_CONF, so sinfo/sbatch/squeue/scancel reach this cluster only
# (batch jobs inherit it too, as sbatch exports the whole environment). Call it in the test's own
# shell, not in $(...) or a pipeline: the daemons are its children and SLURM_CONF must stay set.
# Meant to be sourced: functions only, no `set -e` of its own; they also work under set -euo
# pipefail. Job output goes where --output says (default: slurm-%j.out in the submit folder).

SLURM_CLUSTER_DIR=""

# Two distinct free ports, below the ephemeral range so outgoing connections do not take them
# between the probe and the daemons' bind. ss is fast; python3 (a bind test) where it is missing.
_slurm_free_ports() {
  if command -v ss >/dev/null; then
    local ports=() p
    while [ ${#ports[@]} -lt 2 ]; do
      p=$((20000 + RANDOM % 12000))
      [[ " ${ports[*]} " == *" $p "* ]] || [ -n "$(ss -Htan "sport = :$p")" ] || ports+=("$p")
    done
    echo "${ports[@]}"
  else
    python3 - <<'EOF'
import random, socket
held = []
while len(held) < 2:
    s = socket.socket()
    try:
        s.bind(("", random.randint(20000, 32000)))
        held.append(s)
    except OSError:
        s.close()
print(*(s.getsockname()[1] for s in held))
EOF
  fi
}

_slurm_tool() { command -v "$1" 2>/dev/null || { [ -x "/usr/sbin/$1" ] && echo "/usr/sbin/$1"; }; }

# Backgrounds "$@" (a daemon run in the foreground) with its output in log/NAME.out and records
# its PID in pid/NAME: stop kills exactly these processes. Returns once the child has exec'd the
# daemon (or died): until then /proc/PID/cmdline is this shell's, and _slurm_alive would call a
# daemon that is only starting dead (on a loaded machine, the CI's batch.slurm_harness failure).
_slurm_spawn() {
  local name=$1 pid t; shift
  "$@" >>"$SLURM_CLUSTER_DIR/log/$name.out" 2>&1 </dev/null &
  pid=$!
  echo "$pid" >"$SLURM_CLUSTER_DIR/pid/$name"
  disown "$pid"   # no "Killed" notice from bash when stop has to KILL it
  for t in $(seq 200); do
    _slurm_alive "$name" && return 0
    kill -0 "$pid" 2>/dev/null || return 0
    sleep 0.01
  done
  return 0
}

_slurm_alive() {
  local f=$SLURM_CLUSTER_DIR/pid/$1 pid
  [ -f "$f" ] && pid=$(<"$f") && [ -n "$pid" ] || return 1
  # A recorded PID counts only while its command line names our folder (PIDs get reused).
  tr '\0' ' ' 2>/dev/null <"/proc/$pid/cmdline" | grep -qF "$SLURM_CLUSTER_DIR/"
}

_slurm_logs() { tail -n 20 "$SLURM_CLUSTER_DIR"/log/* >&2 || true; }

slurm_cluster_start() {
  local dir=$1 t
  local -A bin
  for t in slurmctld slurmd munged mungekey munge sbatch sinfo squeue scancel scontrol; do
    bin[$t]=$(_slurm_tool "$t") || {
      echo "skipped: slurm-wlm and munge are not installed (scripts/setup.sh installs them)" >&2
      return 77
    }
  done
  mkdir -p "$dir" && dir=$(cd "$dir" && pwd) || return 1
  SLURM_CLUSTER_DIR=$dir
  mkdir -p "$dir/log" "$dir/pid" "$dir/spool/ctld" "$dir/spool/d"
  chmod 755 "$dir"   # mktemp makes it 700
  "${bin[mungekey]}" -c -f -k "$dir/munge.key" || return 1
  _slurm_spawn munged "${bin[munged]}" -F --socket="$dir/munge.socket" --key-file="$dir/munge.key" \
    --pid-file="$dir/munged.pid" --seed-file="$dir/munged.seed"
  for t in $(seq 50); do [ -S "$dir/munge.socket" ] && break; sleep 0.1; done
  "${bin[munge]}" -S "$dir/munge.socket" -n >/dev/null || { _slurm_logs; return 1; }

  # One socket of nproc cores, whatever the real layout (SMT, several sockets): config_overrides
  # keeps slurmctld from marking the node INVAL when the hardware it probes is laid out otherwise.
  local cpus; cpus=$(nproc)
  export SLURM_CONF=$dir/slurm.conf
  # A port can still be taken between the probe and the bind (another test's probe): retry then.
  # bf_interval=1: array tasks freed by the %N throttle and jobs whose dependency is met are
  # started by the backfill pass (default every 30 s); each second cuts the self-test 12 s -> 9.6 s.
  local ctld_port d_port
  for _ in 1 2 3; do
    read -r ctld_port d_port <<<"$(_slurm_free_ports)"
    cat >"$SLURM_CONF" <<EOF
ClusterName=ci
SlurmctldHost=localhost
SlurmctldPort=$ctld_port
SlurmdPort=$d_port
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$dir/munge.socket
MpiDefault=none
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
StateSaveLocation=$dir/spool/ctld
SlurmdSpoolDir=$dir/spool/d
SlurmctldPidFile=$dir/slurmctld.pid
SlurmdPidFile=$dir/slurmd.pid
SlurmctldLogFile=$dir/log/slurmctld.log
SlurmdLogFile=$dir/log/slurmd.log
SlurmdParameters=config_overrides
NodeName=localhost CPUs=$cpus Sockets=1 CoresPerSocket=$cpus ThreadsPerCore=1 State=UNKNOWN
PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP
MailProg=/bin/true
JobCompType=jobcomp/filetxt
JobCompLoc=$dir/log/jobcomp.txt
SchedulerParameters=bf_interval=1
EOF
    _slurm_spawn slurmctld "${bin[slurmctld]}" -D -f "$SLURM_CONF"
    # slurmd started before slurmctld listens retries its registration only a second later: wait
    # for the port (slurmctld logs the empty probe as "Zero Bytes were transmitted", harmless).
    for t in $(seq 100); do
      (exec 3<>"/dev/tcp/127.0.0.1/$ctld_port") 2>/dev/null && break
      _slurm_alive slurmctld || break
      sleep 0.05
    done
    # -N: the node is "localhost" whatever the host's name (22.05 here finds it without -N too).
    _slurm_spawn slurmd "${bin[slurmd]}" -D -N localhost -f "$SLURM_CONF"
    local deadline=$((SECONDS + 60)) state=""
    while [ $SECONDS -lt $deadline ] && _slurm_alive slurmctld && _slurm_alive slurmd; do
      # timeout: a client waits out MessageTimeout (10 s) on a port that accepts but never answers.
      state=$(timeout 5 "${bin[sinfo]}" -h -n localhost -o %T 2>/dev/null) || true
      [ "$state" = idle ] && return 0
      sleep 0.1
    done
    if [ $SECONDS -lt $deadline ] && grep -qs "Address already in use" "$dir"/log/slurm*; then
      echo "slurm_cluster_start: port $ctld_port or $d_port taken meanwhile, retrying" >&2
      _slurm_stop_daemons -KILL slurmctld slurmd
      rm -f "$dir"/log/slurm*   # the next try's check must see its own errors only
      continue
    fi
    break
  done
  echo "slurm_cluster_start: node not idle (sinfo: ${state:-no answer})" >&2
  _slurm_logs
  return 1
}

# [-KILL] NAME...: TERM, up to 5 s to exit (slurmctld saves its state), then KILL.
_slurm_stop_daemons() {
  local sig=-TERM name pids=() pid t
  [ "${1:-}" = -KILL ] && { sig=-KILL; shift; }
  for name in "$@"; do
    if _slurm_alive "$name"; then
      pid=$(<"$SLURM_CLUSTER_DIR/pid/$name")
      kill "$sig" "$pid" 2>/dev/null && pids+=("$pid")
    fi
    rm -f "$SLURM_CLUSTER_DIR/pid/$name"
  done
  for t in $(seq 50); do
    for pid in "${pids[@]}"; do kill -0 "$pid" 2>/dev/null && break; pid=""; done
    [ -z "${pid:-}" ] && break
    sleep 0.1
  done
  # Callers may run under set -e: a process already gone is no error here.
  for pid in "${pids[@]}"; do kill -KILL "$pid" 2>/dev/null || true; done
  return 0
}

slurm_cluster_stop() {
  [ -n "$SLURM_CLUSTER_DIR" ] && [ -d "$SLURM_CLUSTER_DIR/pid" ] || return 0
  # Jobs run under slurmstepd, which outlives slurmd: cancel them while slurmctld can still do it.
  if _slurm_alive slurmctld && _slurm_alive slurmd && [ -n "$(squeue -h 2>/dev/null)" ]; then
    scancel -u "$(id -un)" 2>/dev/null && slurm_wait_idle 10 >/dev/null 2>&1
  fi
  _slurm_stop_daemons slurmd slurmctld
  _slurm_stop_daemons munged
}

# [TIMEOUT_S, default 60]: until squeue lists no job (pending, running, completing...).
slurm_wait_idle() {
  local timeout=${1:-60} start=$SECONDS
  while [ $((SECONDS - start)) -lt "$timeout" ]; do
    [ -z "$(squeue -h 2>&1)" ] && return 0
    sleep 0.2
  done
  echo "slurm_wait_idle: jobs left after ${timeout}s:" >&2
  squeue >&2
  return 1
}

# JOBID or ARRAYJOBID_TASK: the end state (COMPLETED, CANCELLED, FAILED, TIMEOUT...), from the
# jobcomp/filetxt lines, where each array task has a JobId of its own plus "ArrayJobId=A
# ArrayTaskId=T". A plain JOBID of an array matches the one task that kept that JobId. Falls back
# to slurmctld's view (PENDING, RUNNING) for jobs not finished yet. Prints nothing and returns 1
# when there is no record: an array task cancelled while pending never got one.
slurm_end_state() {
  local id=$1 pattern state
  pattern="^JobId=$id "
  [[ $id == *_* ]] && pattern=" ArrayJobId=${id%_*} ArrayTaskId=${id#*_} "
  state=$(grep -E "$pattern" "$SLURM_CLUSTER_DIR/log/jobcomp.txt" 2>/dev/null | tail -n 1 \
    | sed -n 's/.* JobState=\([^ ]*\) .*/\1/p' || true)
  [ -n "$state" ] || state=$(timeout 5 scontrol show job "$id" 2>/dev/null \
    | sed -n 's/.* JobState=\([^ ]*\) .*/\1/p' | head -n 1 || true)
  [ -n "$state" ] || return 1
  echo "$state"
}
