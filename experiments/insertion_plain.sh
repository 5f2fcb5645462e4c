#!/usr/bin/env bash
# The paper's plain recipe on insertion (docs/results.md, "State (17 Dec, 21:30)", point 1):
# asymmetric PPO from scratch (cpu preset: 128 environments x 64 steps per iteration, full
# Table 7 randomization, noise and delays, no teacher, no curriculum) on the lead-in hole, then
# the paper protocol (10 trials per shape; nominal / OOD init / 40 % masked / round trip) at
# every 20th checkpoint and the last (model_ITERATIONS), under the 3 mm goal test and the in-bore one (goal_in_bore=true):
#
#   experiments/insertion_plain.sh OUT SEED ITERATIONS OBS [OBS ...]
#
# Results: OUT/eval/insertion/<obs>-gru-s<seed>-m<k>/eval/results.json and OUT/eval-bore/...
# (the layout of experiments/summarize_insertion.py: `--seeds SEED --suffix m<k>`).
# SET="key=value ..." adds task overrides to the training (e.g. SET=goal_in_bore=true: train on
# the in-bore test). Reruns resume the training from its newest checkpoint and skip evaluations
# that exist. NTHREAD (default 1): MuJoCo threads; two invocations at a time on 2 cores.
set -euo pipefail
OUT=${1:?OUT}; SEED=${2:?SEED}; IT=${3:?ITERATIONS}; shift 3
PY=${PY:-python}
NTHREAD=${NTHREAD:-1}
EXTRA=(--set lead_in=0.008); for kv in ${SET:-}; do EXTRA+=(--set "$kv"); done
for OBS in "$@"; do
  RUN="$OUT/insertion/$OBS-gru-s$SEED"
  last() { ls "$RUN"/model_*.pt 2>/dev/null | sed 's/.*model_//;s/\.pt//' | sort -n | tail -1; }
  if [ -e "$RUN/run.yaml" ]; then
    k=$(last); [ "$k" -lt "$IT" ] && $PY -m copskin train --resume "$RUN" --iterations $((IT - k))
  else
    $PY -m copskin train --task insertion --obs "$OBS" --seed "$SEED" --out "$OUT" --nthread "$NTHREAD" \
        --iterations $((IT + 1)) --save-interval 20 "${EXTRA[@]}"
  fi
  for ck in "$RUN"/model_*.pt; do
    k=$(basename "$ck" .pt); k=${k#model_}
    { [ $((k % 20)) -eq 0 ] || [ "$k" -eq "$IT" ]; } && [ "$k" -gt 0 ] || continue
    for test in eval eval-bore; do
      dest="$OUT/$test/insertion/$OBS-gru-s$SEED-m$k/eval/results.json"
      [ -e "$dest" ] && continue
      flag=(); [ $test = eval-bore ] && flag=(--set goal_in_bore=true)
      $PY -m copskin eval "$RUN" --trials 10 --checkpoint "$ck" ${flag[@]+"${flag[@]}"} --out "$OUT/.tmp"
      mkdir -p "$(dirname "$dest")"; mv "$OUT/.tmp/insertion/$OBS-gru-s$SEED/results.json" "$dest"
    done
  done
done
