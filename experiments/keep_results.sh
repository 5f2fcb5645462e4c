#!/usr/bin/env bash
# Copy the evaluation JSONs of an experiment's runs into the repository, in the layout the
# summarize scripts read (so `python experiments/summarize_balance.py experiments/results` prints
# the committed tables without any training):
#
#   experiments/keep_results.sh OUT TASK [RUN_GLOB]     e.g.  experiments/keep_results.sh /tmp/ts balance
#
# copies OUT/TASK/<run>/eval/{results.json,train_check.json} to experiments/results/TASK/<run>/eval/
# (run names of different OUTs must differ: seeds and suffixes keep them apart; a variant of the
# same runs, e.g. the round-trip students, goes to its own root: KEEP=results/roundtrip).
set -euo pipefail
OUT=${1:?OUT}; TASK=${2:?TASK}; GLOB=${3:-*}
DEST="$(cd "$(dirname "$0")" && pwd)/${KEEP:-results}/$TASK"
for f in "$OUT/$TASK"/$GLOB/eval/results.json; do
  [ -e "$f" ] || continue
  run=$(basename "$(dirname "$(dirname "$f")")")
  mkdir -p "$DEST/$run/eval"
  cp "$f" "$DEST/$run/eval/results.json"
  [ -e "$(dirname "$f")/train_check.json" ] && cp "$(dirname "$f")/train_check.json" "$DEST/$run/eval/"
  echo "kept $run"
done
