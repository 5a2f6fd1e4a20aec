#!/usr/bin/env bash
# A real Slurm test (needs root): installs Debian's slurm-wlm and munge if missing, starts a
# private single-node cluster on loopback (munged, slurmctld, slurmd; its own slurm.conf,
# ports, state and logs in a temporary directory), submits the smoke pipeline with
# `swarmtrace slurm --submit`, waits for the job array and its dependent report job, checks
# that every task succeeded, and compares the experiment manifest byte for byte with a
# local `swarmtrace run`. Stops the daemons it started (by pid), also on failure, and
# fails loudly with the daemons' and jobs' logs.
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
PIPE=$ROOT/pipelines/smoke.toml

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
  for j in ${JOB:-} ${RJOB:-}; do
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
  if [ -n "${JOB:-}" ] && [ -n "$(squeue -h -j "$JOB,${RJOB:-$JOB}" -o %i 2>/dev/null)" ]; then
    scancel "$JOB" ${RJOB:+"$RJOB"}
    for _ in $(seq 20); do
      [ -z "$(squeue -h -j "$JOB,${RJOB:-$JOB}" -o %i 2>/dev/null)" ] && break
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

# --- submit the smoke pipeline ---------------------------------------------------------
EXP=$T/exp
OUT=$("$BIN" slurm "$PIPE" --out "$EXP" --submit --cpus 1)
echo "$OUT"
JOB=$(sed -nE 's/^array job ([0-9]+)$/\1/p' <<<"$OUT")
RJOB=$(sed -nE 's/^report job ([0-9]+)$/\1/p' <<<"$OUT")
[ -n "$JOB" ] && [ -n "$RJOB" ] || fail "swarmtrace slurm --submit printed no job ids"
LAST=$(sed -nE 's/^#SBATCH --array=0-([0-9]+)$/\1/p' "$EXP/slurm/array.sbatch")
N=$((LAST + 1))
grep -q "afterok:$JOB" <(scontrol -o show job "$RJOB") || fail "report job $RJOB does not depend on afterok:$JOB"

# Meanwhile, the local reference run.
"$BIN" run "$PIPE" --out "$T/local" 2>"$T/local.log" || { cat "$T/local.log" >&2; fail "local run failed"; }

deadline=$(( $(date +%s) + 300 ))
while [ -n "$(squeue -h -j "$JOB,$RJOB" -o '%i' 2>/dev/null)" ]; do
  [ "$(date +%s)" -lt "$deadline" ] || fail "jobs still queued after 300 s: $(squeue -h -j "$JOB,$RJOB")"
  sleep 2
done

# --- check how every task ended --------------------------------------------------------
STATES=$(scontrol -o show job "$JOB")
COUNT=$(grep -c 'ArrayTaskId=' <<<"$STATES" || true)
DONE=$(grep 'ArrayTaskId=' <<<"$STATES" | grep -c 'JobState=COMPLETED .*ExitCode=0:0' || true)
[ "$COUNT" = "$N" ] || fail "scontrol shows $COUNT array tasks, expected $N"
[ "$DONE" = "$N" ] || fail "only $DONE of $N array tasks COMPLETED with exit code 0"
scontrol -o show job "$RJOB" | grep -q 'JobState=COMPLETED .*ExitCode=0:0' || fail "report job $RJOB did not complete"
for ((k = 0; k < N; k++)); do
  log=$EXP/slurm/logs/${JOB}_$k.out
  [ -s "$log" ] || fail "no log $log"
  grep -q "swarmtrace array task $k on" "$log" || fail "$log does not show task $k"
done
[ -s "$EXP/slurm/logs/report_$RJOB.out" ] || fail "no report job log"

# --- byte-identical results ------------------------------------------------------------
cmp "$EXP/manifest.json" "$T/local/manifest.json" || fail "manifest.json differs from the local run's"
"$BIN" verify "$EXP" >/dev/null || fail "swarmtrace verify of the Slurm experiment failed"
HASH=$(sha256sum "$EXP/manifest.json" | cut -d" " -f1)
OK=1
echo "slurm-test: OK: $N array tasks and the report job completed; manifest.json identical to the local run's (sha256 $HASH); $(( $(date +%s) - START )) s" >&2
