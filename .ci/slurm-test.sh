#!/usr/bin/env bash
# A real Slurm test (needs root): installs Debian's slurm-wlm and munge if missing, starts a
# private single-node cluster on loopback (munged, slurmctld, slurmd; its own slurm.conf,
# ports, state and logs in a temporary directory), submits the smoke pipeline with
# `swarmtrace slurm --submit`, waits for the job array and its dependent report job, checks
# that every task succeeded, and compares the experiment manifest byte for byte with a
# local `swarmtrace run`; then the same for pipelines/external/smoke.toml, whose one
# treatment is an external measure in numpy (its python3: SWARMTRACE_PYTHON, else .venv's;
# it must import numpy and pyarrow). Stops the daemons it started (by pid), also on
# failure, and fails loudly with the daemons' and jobs' logs.
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
START=$(date +%s)

if [ "$(id -u)" != 0 ]; then
  echo "slurm-test: must run as root (it installs packages and starts the Slurm daemons)" >&2
  exit 1
fi

# The release binary (.ci/run has just built it; a no-op then). SWARMTRACE_BIN overrides.
if [ -n "${SWARMTRACE_BIN:-}" ]; then
  BIN=$SWARMTRACE_BIN
else
  cargo build --release
  # The user's target directory, where cargo puts it (CARGO_TARGET_DIR, relative to the root).
  TARGET=${CARGO_TARGET_DIR:-target}
  case $TARGET in /*) ;; *) TARGET=$ROOT/$TARGET ;; esac
  BIN=$TARGET/release/swarmtrace
fi

# --- packages --------------------------------------------------------------------------
if ! command -v slurmctld >/dev/null || ! command -v slurmd >/dev/null || ! command -v sbatch >/dev/null \
   || ! command -v munged >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get update
  apt-get install -y slurm-wlm munge
fi

T=$(mktemp -d /tmp/swarmtrace-slurm-test.XXXXXX)
PIDS=()          # daemons this script started, stopped in reverse order
STARTED_NAMES=()
JOBS=()          # the jobs this script submitted
OK=0

dump_logs() {
  echo "======== slurm-test FAILED; logs follow ========" >&2
  for f in "$T"/slurmctld.log "$T"/slurmd.log "$T"/slurmctld.stderr "$T"/slurmd.stderr \
           "$T"/munged.stderr /var/log/munge/munged.log; do
    if [ -s "$f" ]; then
      echo "-------- $f (last 60 lines) --------" >&2
      tail -n 60 "$f" >&2
    fi
  done
  # The jobs that did not complete with exit code 0, and their logs.
  local j line out
  for j in "${JOBS[@]}"; do
    scontrol -o show job "$j" 2>/dev/null | grep -v 'JobState=COMPLETED .*ExitCode=0:0' | while read -r line; do
      echo "$(grep -oE '\b(JobId|ArrayTaskId|JobName|JobState|Reason|ExitCode)=[^ ]+' <<<"$line" | tr '\n' ' ')" >&2
      out=$(grep -oE 'StdOut=[^ ]+' <<<"$line" | cut -d= -f2)
      if [ -s "$out" ]; then
        echo "-------- $out (last 30 lines) --------" >&2
        tail -n 30 "$out" >&2
      fi
    done
  done
}

cleanup() {
  local rc=$?
  set +e
  if [ "$OK" != 1 ]; then
    dump_logs
  fi
  # Jobs still queued or running (a failure): cancel them while slurmd can still end them.
  local ids
  ids=$(IFS=,; echo "${JOBS[*]}")
  if [ -n "$ids" ] && [ -n "$(squeue -h -j "$ids" -o %i 2>/dev/null)" ]; then
    scancel "${JOBS[@]}"
    for _ in $(seq 20); do
      [ -z "$(squeue -h -j "$ids" -o %i 2>/dev/null)" ] && break
      sleep 0.5
    done
  fi
  local i
  for ((i = ${#PIDS[@]} - 1; i >= 0; i--)); do
    local pid=${PIDS[$i]}
    if kill -0 "$pid" 2>/dev/null; then
      kill "$pid" 2>/dev/null || true
      for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
      kill -0 "$pid" 2>/dev/null && kill -9 "$pid" 2>/dev/null || true
      echo "slurm-test: stopped ${STARTED_NAMES[$i]} (pid $pid)" >&2
    fi
  done
  rm -rf "$T"
  if [ "$OK" = 1 ]; then exit 0; fi
  [ "$rc" = 0 ] && rc=1
  exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

fail() {
  echo "slurm-test: FAIL: $*" >&2
  exit 1
}

# --- munge (the system's socket and key; reused when a munged already answers) ---------
if munge -n 2>/dev/null | unmunge >/dev/null 2>&1; then
  echo "slurm-test: using the running munged" >&2
else
  mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
  test -f /etc/munge/munge.key || mungekey -c
  chown -R munge:munge /etc/munge /var/lib/munge /run/munge /var/log/munge
  chmod 0700 /etc/munge /var/lib/munge /var/log/munge
  chmod 0755 /run/munge
  chmod 0600 /etc/munge/munge.key
  # setpriv execs munged directly, so $! is munged's pid.
  setpriv --reuid=munge --regid=munge --init-groups /usr/sbin/munged -F 2>"$T/munged.stderr" &
  PIDS+=($!); STARTED_NAMES+=(munged)
  for _ in $(seq 50); do
    munge -n 2>/dev/null | unmunge >/dev/null 2>&1 && break
    kill -0 "${PIDS[-1]}" 2>/dev/null || fail "munged exited"
    sleep 0.2
  done
  munge -n | unmunge >/dev/null || fail "munged does not answer"
fi

# --- a private Slurm cluster ----------------------------------------------------------
mkdir -p "$T/ctld" "$T/spool"
NODE_LINE=$(slurmd -C | head -1)
export SLURM_CONF=$T/slurm.conf
cat > "$SLURM_CONF" <<CONF
ClusterName=swarmtrace-ci
SlurmctldHost=$(hostname -s)(127.0.0.1)
SlurmctldPort=6917
SlurmdPort=6918
SlurmUser=root
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SchedulerType=sched/backfill
SchedulerParameters=kill_invalid_depend
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MinJobAge=600
StateSaveLocation=$T/ctld
SlurmdSpoolDir=$T/spool
SlurmctldPidFile=$T/slurmctld.pid
SlurmdPidFile=$T/slurmd.pid
SlurmctldLogFile=$T/slurmctld.log
SlurmdLogFile=$T/slurmd.log
AccountingStorageType=accounting_storage/none
JobAcctGatherType=jobacct_gather/none
JobCompType=jobcomp/none
MpiDefault=none
$NODE_LINE NodeAddr=127.0.0.1
PartitionName=ci Nodes=ALL Default=YES State=UP MaxTime=INFINITE
CONF

/usr/sbin/slurmctld -D -i -f "$SLURM_CONF" 2>"$T/slurmctld.stderr" &
PIDS+=($!); STARTED_NAMES+=(slurmctld)
sleep 2
kill -0 "${PIDS[-1]}" 2>/dev/null || fail "slurmctld exited"
/usr/sbin/slurmd -D -f "$SLURM_CONF" 2>"$T/slurmd.stderr" &
PIDS+=($!); STARTED_NAMES+=(slurmd)

NODE=$(sed -E 's/^NodeName=([^ ]+).*/\1/' <<<"$NODE_LINE")
up=0
for _ in $(seq 60); do
  state=$(sinfo -h -n "$NODE" -o '%T' 2>/dev/null || true)
  if [ "$state" = idle ]; then up=1; break; fi
  for i in "${!PIDS[@]}"; do
    kill -0 "${PIDS[$i]}" 2>/dev/null || fail "${STARTED_NAMES[$i]} exited"
  done
  sleep 1
done
[ "$up" = 1 ] || fail "node $NODE not idle after 60 s (sinfo: '${state:-}')"
echo "slurm-test: cluster up ($(sinfo -h -o '%P %D %T %c CPUs'))" >&2

# --- submit a pipeline and check it against a local run -----------------------------
# submit_and_check NAME PIPELINE: `swarmtrace slurm PIPELINE --submit` (from the
# repository root, where an external measure's relative paths resolve), the local
# reference run meanwhile, the wait, how every task ended, and the manifest byte for byte.
submit_and_check() {
  local name=$1 pipe=$2 started
  started=$(date +%s)
  local exp=$T/exp-$name local_dir=$T/local-$name out last n states count ndone k log hash
  out=$("$BIN" slurm "$pipe" --out "$exp" --submit --cpus 1)
  echo "$out"
  JOB=$(sed -nE 's/^array job ([0-9]+)$/\1/p' <<<"$out")
  RJOB=$(sed -nE 's/^report job ([0-9]+)$/\1/p' <<<"$out")
  [ -n "$JOB" ] && [ -n "$RJOB" ] || fail "$name: swarmtrace slurm --submit printed no job ids"
  JOBS+=("$JOB" "$RJOB")
  last=$(sed -nE 's/^#SBATCH --array=0-([0-9]+)$/\1/p' "$exp/slurm/array.sbatch")
  n=$((last + 1))
  grep -q "afterok:$JOB" <(scontrol -o show job "$RJOB") || fail "$name: report job $RJOB does not depend on afterok:$JOB"

  # Meanwhile, the local reference run.
  "$BIN" run "$pipe" --out "$local_dir" 2>"$T/local-$name.log" || { cat "$T/local-$name.log" >&2; fail "$name: local run failed"; }

  local deadline=$(( $(date +%s) + 300 ))
  while [ -n "$(squeue -h -j "$JOB,$RJOB" -o '%i' 2>/dev/null)" ]; do
    [ "$(date +%s)" -lt "$deadline" ] || fail "$name: jobs still queued after 300 s: $(squeue -h -j "$JOB,$RJOB")"
    sleep 2
  done

  # How every task ended.
  states=$(scontrol -o show job "$JOB")
  count=$(grep -c 'ArrayTaskId=' <<<"$states" || true)
  ndone=$(grep 'ArrayTaskId=' <<<"$states" | grep -c 'JobState=COMPLETED .*ExitCode=0:0' || true)
  [ "$count" = "$n" ] || fail "$name: scontrol shows $count array tasks, expected $n"
  [ "$ndone" = "$n" ] || fail "$name: only $ndone of $n array tasks COMPLETED with exit code 0"
  scontrol -o show job "$RJOB" | grep -q 'JobState=COMPLETED .*ExitCode=0:0' || fail "$name: report job $RJOB did not complete"
  for ((k = 0; k < n; k++)); do
    log=$exp/slurm/logs/${JOB}_$k.out
    [ -s "$log" ] || fail "$name: no log $log"
    grep -q "swarmtrace array task $k on" "$log" || fail "$name: $log does not show task $k"
  done
  [ -s "$exp/slurm/logs/report_$RJOB.out" ] || fail "$name: no report job log"

  # Byte-identical results.
  cmp "$exp/manifest.json" "$local_dir/manifest.json" || fail "$name: manifest.json differs from the local run's"
  "$BIN" verify "$exp" >/dev/null || fail "$name: swarmtrace verify of the Slurm experiment failed"
  hash=$(sha256sum "$exp/manifest.json" | cut -d" " -f1)
  echo "slurm-test: $name: $n array tasks and the report job completed; manifest.json identical to the local run's (sha256 $hash); $(( $(date +%s) - started )) s" >&2
}

# The smoke pipeline: 24 runs of the six built-in treatments.
submit_and_check smoke "$ROOT/pipelines/smoke.toml"

# A pipeline with an external measure (issue 36): the occupancy grid in numpy, whose
# `python3` must import numpy and pyarrow: SWARMTRACE_PYTHON's (.ci/run sets it to the
# venv's), else .venv's, else the one on PATH, put first on PATH as `python3`. The jobs run
# in the directory `swarmtrace slurm` ran in, with that directory first on their PATH.
PY=${SWARMTRACE_PYTHON:-}
[ -z "$PY" ] && [ -x "$ROOT/.venv/bin/python" ] && PY=$ROOT/.venv/bin/python
if [ -n "$PY" ]; then
  mkdir -p "$T/bin"
  printf '#!/bin/sh\nexec %q "$@"\n' "$PY" >"$T/bin/python3"
  chmod +x "$T/bin/python3"
  export PATH=$T/bin:$PATH
fi
python3 -c 'import numpy, pyarrow' 2>"$T/python.log" \
  || { cat "$T/python.log" >&2; fail "python3 ($(command -v python3)) cannot import numpy and pyarrow: set SWARMTRACE_PYTHON to a Python that can (bash .ci/run makes .venv)"; }
submit_and_check external "$ROOT/pipelines/external/smoke.toml"

OK=1
echo "slurm-test: OK: both pipelines' array tasks and report jobs completed, manifests identical to local runs'; $(( $(date +%s) - START )) s" >&2
