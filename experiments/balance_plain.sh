#!/usr/bin/env bash
# The paper's plain recipe on balance at the teacher -> student recipe's per-representation
# budget (docs/results.md, issue 14): recurrent asymmetric PPO from scratch (cpu preset: 128
# environments x 16 steps = 2048 env steps per iteration, full Table 7 randomization, noise and
# delays from the first step, no teacher, no curriculum) for ITERATIONS iterations (1000 =
# 2.05 M env steps = the student's distillation 1.23 M + fine-tuning 0.82 M), on the current
# physics, evaluated on the paper protocol (10 trials per evaluation ball, 20 s cap,
# deterministic) at every 200th checkpoint and the last, with the training-ball check (32 seeded
# episodes) at the last:
#
#   experiments/balance_plain.sh OUT SEED ITERATIONS OBS [OBS ...]
#
# Results: OUT/eval/balance/<obs>-gru-s<seed>-m<k>/eval/results.json (+ train_check.json at the
# last), the layout of `experiments/summarize_balance.py --seeds SEED --suffix m<k>` reads
# (OUT/eval as its OUT). Reruns resume the training from its newest checkpoint and skip
# evaluations that exist. Two invocations at a time on 2 cores, each its own OUT.
set -euo pipefail
OUT=${1:?OUT}; SEED=${2:?SEED}; IT=${3:?ITERATIONS}; shift 3
PY=${PY:-python}
for OBS in "$@"; do
  RUN="$OUT/balance/$OBS-gru-s$SEED"
  last() { ls "$RUN"/model_*.pt 2>/dev/null | sed 's/.*model_//;s/\.pt//' | sort -n | tail -1; }
  if [ -n "$(last)" ]; then
    k=$(last); [ "$k" -lt "$IT" ] && $PY -m copskin train --resume "$RUN" --iterations $((IT - k))
  else
    rm -rf "$RUN"
    $PY -m copskin train --task balance --obs "$OBS" --seed "$SEED" --out "$OUT" --nthread 1 \
        --iterations $((IT + 1)) --save-interval 50
  fi
  for ck in "$RUN"/model_*.pt; do
    k=$(basename "$ck" .pt); k=${k#model_}
    { [ $((k % 200)) -eq 0 ] || [ "$k" -eq "$IT" ]; } && [ "$k" -gt 0 ] || continue
    dest="$OUT/eval/balance/$OBS-gru-s$SEED-m$k/eval"
    if [ ! -e "$dest/results.json" ]; then
      $PY -m copskin eval "$RUN" --trials 10 --checkpoint "$ck" --out "$OUT/.tmp-$OBS"
      mkdir -p "$dest"; mv "$OUT/.tmp-$OBS/balance/$OBS-gru-s$SEED/results.json" "$dest/results.json"
    fi
    if [ "$k" -eq "$IT" ] && [ ! -e "$dest/train_check.json" ]; then
      $PY -c "import json, sys; from copskin.rl.checks import compare; \
r = compare(sys.argv[1], trials=32, checkpoint=sys.argv[2]); print(json.dumps(r)); \
open(sys.argv[3] + '.tmp', 'w').write(json.dumps(r, indent=1))" "$RUN" "$ck" "$dest/train_check.json"
      mv "$dest/train_check.json.tmp" "$dest/train_check.json"
    fi
  done
done
