#!/usr/bin/env bash
# The balance experiment of docs/results.md (issue 14): the teacher -> student recipe for each
# representation, evaluated after the distillation and after the PPO fine-tuning (paper
# protocol: 10 trials per evaluation ball, 20 s cap, full Table 7 randomization, noise and
# delays) with the training-ball check (32 episodes against the untrained student and zero
# action).
#
#   experiments/balance_teacher_student.sh OUT SEED FINETUNE_ITERATIONS OBS [OBS ...]
#
# Every line resumes: rerun the same command after an interruption. The teacher stage is shared
# by all representations of a seed: run the first representation alone (it trains the teacher),
# then two invocations at a time on a 2-core machine. SET="key=value ..." passes task overrides
# (`--set`) to the student stages, e.g. SET=observation.round_trip=true trains the students on the
# deploy estimator's CoP (cop_to_taxels -> taxels_to_cop); use its own OUT (the teacher, which
# does not see the touch, can be linked in from another OUT).
set -euo pipefail
OUT=${1:?OUT}; SEED=${2:?SEED}; FT=${3:?FINETUNE_ITERATIONS}; shift 3
PY=${PY:-python}
EXTRA=(); for kv in ${SET:-}; do EXTRA+=(--set "$kv"); done
check() {  # the training-ball check of a run, into RUN/eval/train_check.json
  [ -e "$1/eval/train_check.json" ] || $PY -c "import json, sys; from copskin.rl.checks import compare; \
r = compare(sys.argv[1], trials=32); print(json.dumps(r)); \
open(sys.argv[1] + '/eval/train_check.json', 'w').write(json.dumps(r, indent=1))" "$1"
}
for OBS in "$@"; do
  $PY -m copskin train --task balance --obs "$OBS" --seed "$SEED" --recipe teacher-student --out "$OUT" \
      --recipe-set finetune_iterations=0 ${EXTRA[@]+"${EXTRA[@]}"}
  RUN="$OUT/balance/$OBS-gru-s$SEED-distill"
  [ -e "$RUN/eval/results.json" ] || $PY -m copskin eval "$RUN" --trials 10
  check "$RUN"
  if [ "$FT" -gt 0 ]; then
    $PY -m copskin train --task balance --obs "$OBS" --seed "$SEED" --recipe teacher-student --out "$OUT" \
        --recipe-set finetune_iterations="$FT" ${EXTRA[@]+"${EXTRA[@]}"}
    RUN="$OUT/balance/$OBS-gru-s$SEED-ts"
    CK="$RUN/model_$((FT - 1)).pt"; [ -e "$CK" ] || CK=$(ls "$RUN"/model_*.pt | sort -t_ -k2 -n | tail -1)
    [ -e "$RUN/eval/results.json" ] || $PY -m copskin eval "$RUN" --trials 10 --checkpoint "$CK"
    check "$RUN"
  fi
done
TEACHER="$OUT/balance/teacher-mlp1-s$SEED"
[ -e "$TEACHER/eval/results.json" ] || $PY -m copskin eval "$TEACHER" --trials 10
