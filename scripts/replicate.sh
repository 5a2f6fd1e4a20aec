#!/usr/bin/env bash
# The replication of the paper's experiment (issue 10, docs/replication.md): every run of
# pipelines/paper/resource-sharing.toml, then of pipelines/paper/aggregation.toml, in
# run-index-major order (run 0 of every treatment of a task, then run 1, ...), at low
# priority. A run whose summary data/replication/<task>/<treatment>/run-<i>.parquet exists
# is skipped; any other runs with
#   nice -n 19 target/release/swarmtrace run PIPELINE --out out/replication/<task> \
#       --only task=<task>,treatment=<treatment>,run=<i>
# (which resumes an interrupted run), then `swarmtrace summarise` writes its summary, and
# the run directory's bulk is pruned (below): the summary is the result kept, and any run
# can be recomputed bit for bit with the same `run --only`.
# Before each run it prints how many runs have summaries and an estimate of the compute
# left: per task, the mean wall time of the runs of that task this invocation completed,
# or until one has, a rate it measures at the start (measure_rates, below), or if the
# measurement fails, the default below.
#
#   scripts/replicate.sh             run what is missing (stop with Ctrl-C; rerun resumes)
#   scripts/replicate.sh --dry-run   print the order (run or skip) and the estimate only
#   scripts/replicate.sh --status    print the table of summaries per task and treatment
#   scripts/replicate.sh --prune     prune the run directories of every run with a summary
#
# Environment (for tests and other machines): SWARMTRACE_BIN (default
# target/release/swarmtrace), REPLICATION_PIPELINES (space-separated pipeline files),
# REPLICATION_DATA (default data/replication), REPLICATION_OUT (default out/replication),
# REPLICATION_REPORT (default docs/replication; `none`: no report). After each summary the
# script refreshes the report from the summaries (`swarmtrace report DATA --out REPORT`,
# which also fills the tables of REPORT.md) when DATA holds replication.toml.
# REPLICATION_PRUNE: `traces` (default) deletes, once a run's summary is written, its
# per-generation post-evaluation traces and distance matrices (1.58 GB of a paper-scale
# resource-sharing SC run's 1.62 GB; genomes, populations, champions and the run's state
# are kept), `none` keeps everything. REPLICATION_MIN_FREE_MB (default 4000): before each run,
# the free space of OUT's file system must be at least this, or the script stops (exit 3)
# before starting the run, rather than let a run fail half-way on a full disk.
#
# The pipelines are read with sed: `runs = N`, `[tasks.NAME]` and `[treatments.NAME]`
# headers with bare (unquoted) names, as every pipeline of this repository writes them.
set -euo pipefail
cd "$(dirname "$0")/.."

B=${SWARMTRACE_BIN:-target/release/swarmtrace}
read -r -a PIPELINES <<< "${REPLICATION_PIPELINES:-pipelines/paper/resource-sharing.toml pipelines/paper/aggregation.toml}"
DATA=${REPLICATION_DATA:-data/replication}
OUT=${REPLICATION_OUT:-out/replication}
REPORT=${REPLICATION_REPORT:-docs/replication}
PRUNE=${REPLICATION_PRUNE:-traces}
MIN_FREE_MB=${REPLICATION_MIN_FREE_MB:-4000}
case "$PRUNE" in traces|none) ;; *) echo "error: REPLICATION_PRUNE=$PRUNE: expected traces or none" >&2; exit 2 ;; esac
case "$MIN_FREE_MB" in ''|*[!0-9]*) echo "error: REPLICATION_MIN_FREE_MB=$MIN_FREE_MB: expected a whole number of MB" >&2; exit 2 ;; esac

# Default wall time of one run (seconds, 2 cores, this machine to itself), used until a
# run of the task completes in this invocation. Resource sharing: measured over the
# replication's runs on this machine (docs/replication.md): 9-14 min a run with the
# machine otherwise idle, about 12 min typical (grown genomes, the archive of 500 and the
# novelty passes make a run about 1.9x `bench evolve`'s initial-population figure of
# 1.5 s a generation). Aggregation: measured likewise, 12.5-19 min a run over the 13 of
# its first 17 runs computed with the machine otherwise idle, 16 min their mean: 2.6x
# `bench evolve`'s 2.5 s a generation x 150; the 7 idle runs of runs 3-5 on a later
# machine state took 9.6-16 min (mean 12.2), so the default errs on the long side.
declare -A DEFAULT_S=([resource-sharing]=720 [aggregation]=960)
FALLBACK_S=1000   # a task without a default
# Measured at the start (measure_rates): seconds per run, and how, per task.
declare -A MEASURED_S MEASURED_HOW

mode=run
case "${1:-}" in
  "") ;;
  --dry-run) mode=dry ;;
  --status) mode=status ;;
  --prune) mode=prune ;;
  -h|--help) sed -n '2,36p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
  *) echo "usage: $0 [--dry-run | --status | --prune]" >&2; exit 2 ;;
esac

# The plan: one line per run, "pipeline task treatment run", in replication order.
plan=()
for p in "${PIPELINES[@]}"; do
  [ -f "$p" ] || { echo "error: $p: no such pipeline" >&2; exit 2; }
  runs=$(sed -n 's/^runs *= *\([0-9][0-9]*\).*/\1/p' "$p" | head -1)
  mapfile -t tasks < <(sed -n 's/^\[tasks\.\([A-Za-z0-9_-]*\)\].*/\1/p' "$p")
  mapfile -t treatments < <(sed -n 's/^\[treatments\.\([A-Za-z0-9_-]*\)\].*/\1/p' "$p")
  if [ -z "$runs" ] || [ ${#tasks[@]} = 0 ] || [ ${#treatments[@]} = 0 ]; then
    echo "error: $p: cannot read runs, [tasks.*] and [treatments.*]" >&2; exit 2
  fi
  for task in "${tasks[@]}"; do
    for ((r = 0; r < runs; r++)); do
      for t in "${treatments[@]}"; do plan+=("$p $task $t $r"); done
    done
  done
done

summary() { echo "$DATA/$1/$2/run-$3.parquet"; }   # task treatment run
rundir() { echo "$OUT/$1/$1/$2/run-$3"; }           # task treatment run

# Deletes the bulk of a summarised run's directory (REPLICATION_PRUNE=traces): its
# generations' post-evaluation traces and distance matrices. Prints the MB freed.
prune_run() {
  local d kb
  d=$(rundir "$1" "$2" "$3")
  [ "$PRUNE" = traces ] && [ -d "$d" ] || { echo 0; return 0; }
  kb=$(find "$d" -path "$d/gen-*" \( -name post-evaluation-traces.parquet -o -name distances.parquet \) \
         -printf '%k\n' | awk '{s += $1} END {print s + 0}')
  find "$d" -path "$d/gen-*" \( -name post-evaluation-traces.parquet -o -name distances.parquet \) -delete
  echo $(( kb / 1024 ))
}

free_mb() {   # free MB of the file system holding OUT (or the nearest existing parent)
  local d=$OUT
  while [ ! -d "$d" ]; do d=$(dirname "$d"); done
  df -Pm "$d" | awk 'NR == 2 {print $4}'
}

if [ $mode = status ]; then
  # Columns: the treatments in first-appearance order; rows: the tasks.
  declare -A have want
  cols=() rows=()
  for line in "${plan[@]}"; do
    read -r p task t r <<< "$line"
    [[ " ${cols[*]} " == *" $t "* ]] || cols+=("$t")
    [[ " ${rows[*]} " == *" $task "* ]] || rows+=("$task")
    want[$task/$t]=$(( ${want[$task/$t]:-0} + 1 ))
    if [ -f "$(summary "$task" "$t" "$r")" ]; then have[$task/$t]=$(( ${have[$task/$t]:-0} + 1 )); fi
  done
  printf '| task |'; printf ' %s |' "${cols[@]}"; printf ' total |\n'
  printf '|---|'; printf -- '---|%.0s' "${cols[@]}"; printf -- '---|\n'
  total_h=0 total_w=0
  for task in "${rows[@]}"; do
    th=0 tw=0
    printf '| %s |' "$task"
    for t in "${cols[@]}"; do
      if [ -n "${want[$task/$t]:-}" ]; then
        printf ' %s/%s |' "${have[$task/$t]:-0}" "${want[$task/$t]}"
        th=$(( th + ${have[$task/$t]:-0} )); tw=$(( tw + ${want[$task/$t]} ))
      else
        printf ' – |'
      fi
    done
    printf ' %s/%s |\n' "$th" "$tw"
    total_h=$(( total_h + th )); total_w=$(( total_w + tw ))
  done
  echo
  echo "$total_h of $total_w runs summarised in $DATA/"
  exit 0
fi

if [ $mode = prune ]; then
  freed=0 n=0
  for line in "${plan[@]}"; do
    read -r p task t r <<< "$line"
    [ -f "$(summary "$task" "$t" "$r")" ] || continue
    mb=$(prune_run "$task" "$t" "$r")
    freed=$(( freed + mb )); n=$(( n + 1 ))
  done
  echo "pruned the directories of $n summarised run(s) under $OUT/ (REPLICATION_PRUNE=$PRUNE): $freed MB freed"
  exit 0
fi

if [ $mode = run ] && [ ! -x "$B" ]; then
  echo "error: $B not found: run \`cargo build --release\` first" >&2; exit 2
fi

# After each summary: the figures and tables from the summaries (docs/replication.md),
# when the data directory is a replication directory (it holds replication.toml).
refresh_report() {
  [ "$REPORT" = none ] || [ ! -f "$DATA/replication.toml" ] && return 0
  "$B" report "$DATA" --out "$REPORT" > /dev/null \
    || echo "warning: \`swarmtrace report $DATA --out $REPORT\` failed; the summaries are kept" >&2
}

hms() { printf '%dh%02dm' $(( $1 / 3600 )) $(( $1 % 3600 / 60 )); }

declare -A done_s done_n   # per task: wall seconds and count of runs completed here
estimate() {               # seconds of compute for the missing runs from plan index $1 on
  local s=0 i task t r
  for ((i = $1; i < ${#plan[@]}; i++)); do
    read -r _ task t r <<< "${plan[$i]}"
    [ -f "$(summary "$task" "$t" "$r")" ] && continue
    if [ -n "${done_n[$task]:-}" ]; then
      s=$(( s + done_s[$task] / done_n[$task] ))
    elif [ -n "${MEASURED_S[$task]:-}" ]; then
      s=$(( s + MEASURED_S[$task] ))
    else
      s=$(( s + ${DEFAULT_S[$task]:-$FALLBACK_S} ))
    fi
  done
  echo $s
}
basis() {                  # how the estimate of task $1 is made
  if [ -n "${done_n[$1]:-}" ]; then
    echo "$1: mean of ${done_n[$1]} run(s) completed now, $(hms $(( done_s[$1] / done_n[$1] ))) each"
  elif [ -n "${MEASURED_S[$1]:-}" ]; then
    echo "$1: measured now, $(hms "${MEASURED_S[$1]}") per run (${MEASURED_HOW[$1]})"
  else
    echo "$1: default $(hms "${DEFAULT_S[$1]:-$FALLBACK_S}") per run"
  fi
}
existing() { local n=0 line p task t r
  for line in "${plan[@]}"; do read -r p task t r <<< "$line"
    [ -f "$(summary "$task" "$t" "$r")" ] && n=$(( n + 1 )); done; echo $n; }

# The rate of a run of each task with missing runs, measured on this machine now:
# `bench evolve --pipeline` times the first generation of the task's first missing run as
# `evolve` runs it, and, when a run directory of the task with a checkpoint exists under
# OUT (an interrupted or finished run), `bench evolve --from` times its next generation
# (grown genomes, a full archive). A run is its generations x the mean of the two (the
# cost grows about linearly over a run: docs/performance.md), or x the first alone, which
# underestimates (the first generation is the cheapest).
gen_wall() { sed -n 's/^ *generation wall \([0-9.]*\) s.*/\1/p' | head -1; }
measure_rates() {
  local line p task t r g0 late gens d seen=" "
  for line in "${plan[@]}"; do
    read -r p task t r <<< "$line"
    [[ "$seen" == *" $task "* ]] && continue
    [ -f "$(summary "$task" "$t" "$r")" ] && continue
    seen="$seen$task "
    local out
    out=$("$B" bench evolve --pipeline "$p" --task "$task" --treatment "$t" 2> /dev/null) || continue
    g0=$(gen_wall <<< "$out")
    gens=$(sed -n 's/.* generation 0 of \([0-9]*\) .*/\1/p' <<< "$out" | head -1)
    [ -n "$g0" ] && [ -n "$gens" ] || continue
    late=""
    d=$(find "$OUT/$task/$task" -mindepth 3 -maxdepth 3 -name state.json -printf '%h\n' 2> /dev/null | sort | tail -1 || true)
    if [ -n "$d" ]; then
      late=$("$B" bench evolve --from "$d" 2> /dev/null | gen_wall) || late=""
    fi
    if [ -n "$late" ]; then
      MEASURED_S[$task]=$(awk -v n="$gens" -v a="$g0" -v b="$late" 'BEGIN {printf "%d", n * (a + b) / 2}')
      MEASURED_HOW[$task]="$gens generations x the mean of generation 0, ${g0} s, and a late one, ${late} s, of ${d#"$OUT"/}"
    else
      MEASURED_S[$task]=$(awk -v n="$gens" -v a="$g0" 'BEGIN {printf "%d", n * a}')
      MEASURED_HOW[$task]="$gens generations x generation 0, ${g0} s; no run directory to time a late generation, so an underestimate"
    fi
  done
}

total=${#plan[@]}
if [ -x "$B" ] && [ $mode != status ] && [ $mode != prune ]; then measure_rates; fi
if [ $mode = dry ]; then
  echo "$(existing) of $total runs summarised; estimated compute left $(hms "$(estimate 0)")" \
       "($(for line in "${plan[@]}"; do read -r _ task _ _ <<< "$line"; echo "$task"; done | sort -u | while read -r task; do basis "$task"; done | paste -sd';' | sed 's/;/; /g'))"
  i=0
  for line in "${plan[@]}"; do
    read -r p task t r <<< "$line"
    i=$(( i + 1 ))
    if [ -f "$(summary "$task" "$t" "$r")" ]; then what=skip; else what=run; fi
    printf '%4d  %-4s  %s  task=%s,treatment=%s,run=%s\n' "$i" "$what" "$p" "$task" "$t" "$r"
  done
  exit 0
fi

i=0
for line in "${plan[@]}"; do
  read -r p task t r <<< "$line"
  s=$(summary "$task" "$t" "$r")
  if [ -f "$s" ]; then i=$(( i + 1 )); continue; fi
  echo "== $(existing) of $total runs summarised; estimated compute left $(hms "$(estimate $i)")" \
       "($(basis "$task")); next: $task $t run $r"
  free=$(free_mb)
  if [ "$free" -lt "$MIN_FREE_MB" ]; then
    echo "error: $OUT: $free MB free, under REPLICATION_MIN_FREE_MB=$MIN_FREE_MB;" \
         "free space (\`$0 --prune\` prunes summarised runs) and run the script again" >&2
    exit 3
  fi
  start=$SECONDS
  nice -n 19 "$B" run "$p" --out "$OUT/$task" --only "task=$task,treatment=$t,run=$r"
  "$B" summarise "$(rundir "$task" "$t" "$r")" --out "$s"
  refresh_report
  prune_run "$task" "$t" "$r" > /dev/null
  done_s[$task]=$(( ${done_s[$task]:-0} + SECONDS - start ))
  done_n[$task]=$(( ${done_n[$task]:-0} + 1 ))
  i=$(( i + 1 ))
done
echo "== all $total runs summarised in $DATA/ ($(existing) present)"
