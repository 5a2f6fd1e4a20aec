#!/usr/bin/env bash
# The fidelity study of docs/fidelity.md (issue 9): the runs of the pipelines in
# pipelines/fidelity/, at low priority, into out/fidelity/NAME/run-I (treatment Fit unless
# the pipeline is named NAME+TREATMENT, e.g. rs-paper-novelty+DD). Runs 0-2 of the
# reference pipelines (rs-paper, rs-present, ag-*, NAME+TREATMENT) go to their last
# generation (3 runs; 2 for the aggregation ablations); the other
# stop once the champion's post-evaluated fitness reaches 0.1 (all the study asks of them:
# did the run escape the never-moving maximum by generation 50?). Done runs are skipped; a
# killed run resumes.
#
# The studies of issue 31 (the station-sensing sweep rs-range-*, rs-charge-0.02,
# rs-station-sep-*, and the evaluation-conditions study ag-conditions-*) are run by name;
# ag-conditions-* runs go to their last generation (10 runs each).
#
#   scripts/fidelity.sh [NAME...]        default: every pipeline of issue 9, paper setting first
#   scripts/fidelity.sh --report [NAME...]  the tables of docs/fidelity.md
#
# SWARMTRACE_BIN names the binary (default target/release/swarmtrace): a copy lets a study
# run on while the tree is rebuilt.
set -euo pipefail
cd "$(dirname "$0")/.."
B=${SWARMTRACE_BIN:-target/release/swarmtrace}
PY=${SWARMTRACE_PYTHON:-.venv/bin/python}
report=0
if [ "${1:-}" = --report ]; then report=1; shift; fi
names=("$@")
if [ ${#names[@]} = 0 ]; then
  names=(rs-paper rs-present rs-no-neat4j rs-no-encoding rs-no-5hz rs-no-rays
         rs-no-station-rule rs-no-placement rs-walls-only rs-charge-0.04 rs-charge-0.06
         rs-charge-0.15 rs-delay-5 rs-delay-20 rs-sensors-2hz rs-placement-wide
         rs-paper-novelty+DD rs-paper-novelty+AS-50
         ag-paper ag-present ag-authors-code ag-walls-only ag-near-all-or-none
         ag-no-neat4j ag-no-encoding ag-no-5hz ag-no-rays ag-no-placement)
fi
for name in "${names[@]}"; do
  treatment=Fit
  case $name in *+*) treatment=${name##*+} ;; esac
  p=pipelines/fidelity/${name%%+*}.toml
  task=$(sed -n 's/^\[tasks\.\(.*\)\]/\1/p' "$p" | head -1)
  if [ $report = 1 ]; then
    dirs=()
    for r in out/fidelity/$name/run-*; do [ -e "$r/done" ] && dirs+=("$r"); done
    [ ${#dirs[@]} = 0 ] && continue
    echo "## $name"
    "$PY" scripts/fidelity.py curve "${dirs[@]}"
    continue
  fi
  for run in 0 1 2 3 4 5 6 7 8 9; do
    d=out/fidelity/$name/run-$run
    [ -e "$d/done" ] && continue
    stop=(--stop-at-post 0.1)
    case $name in rs-paper|rs-present|ag-*|*+*) [ "$run" -lt 3 ] && stop=() ;; esac
    case $name in ag-conditions-*) stop=() ;; esac
    case $name in
      ag-conditions-*) ;;
      ag-paper|ag-present|*+*) [ "$run" -ge 3 ] && continue ;;
      ag-*) [ "$run" -ge 2 ] && continue ;;  # the aggregation ablations: 2 runs each
    esac
    resume=()
    [ -e "$d/run.json" ] && resume=(--resume)
    mkdir -p "$(dirname "$d")"
    nice -n 19 "$B" evolve --pipeline "$p" --task "$task" --treatment "$treatment" --run "$run" \
      --out "$d" "${stop[@]}" "${resume[@]}" 2> "$d.log"
    touch "$d/done"
    tail -1 "$d.log"
  done
done
