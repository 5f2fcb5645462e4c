#!/usr/bin/env bash
# The insertion experiment of docs/results.md (issue 15): the teacher -> student recipe for each
# representation, evaluated after the distillation and after the PPO fine-tuning (paper
# protocol: 10 trials per shape, nominal / OOD init / 40 % masked / unmasked round trip, 30 s
# evaluation cap, full Table 7 randomization, noise and delays), and the teacher itself.
#
#   experiments/insertion_teacher_student.sh OUT SEED FINETUNE_ITERATIONS OBS [OBS ...]
#
# OUT holds the teacher (experiments/insertion_teacher.sh OUT0; then OUT = OUT0/4): its stage
# is done at iteration 100. Budgets (RECIPE_SET): the distillation 60 iterations x 256
# environments x 32 steps; the fine-tuning FINETUNE_ITERATIONS x 128 x 64 (recipe defaults:
# critic warm-up 10, learning rate 1e-4, student std 0.1).
# Every line resumes: rerun the same command after an interruption. Two invocations at a time
# on a 2-core machine (NTHREAD=1 each). SET="key=value ..." passes task overrides (`--set`) to
# the student stages (e.g. SET=observation.round_trip=true: the deploy estimator's CoP); give it
# its own OUT with the teacher linked in. RECIPE="key=value ..." appends recipe overrides
# (`--recipe-set`, after the budgets above: e.g. RECIPE=distill_iterations=150).
# TRAIN_ARGS="--backend warp --device cuda" trains on a GPU (MuJoCo Warp physics, the learner
# on CUDA; docs/gpu.md); evaluation stays on the CPU reference physics.
set -euo pipefail
OUT=${1:?OUT}; SEED=${2:?SEED}; FT=${3:?FINETUNE_ITERATIONS}; shift 3
PY=${PY:-python}
NTHREAD=${NTHREAD:-2}
EXTRA=(); for kv in ${SET:-}; do EXTRA+=(--set "$kv"); done
read -r -a TRAIN_EXTRA <<< "${TRAIN_ARGS:-}"; EXTRA+=(${TRAIN_EXTRA[@]+"${TRAIN_EXTRA[@]}"})
RECIPE_SET=(--recipe-set teacher_iterations=101 --recipe-set distill_iterations=60 --recipe-set finetune_warmup=10)
for kv in ${RECIPE:-}; do RECIPE_SET+=(--recipe-set "$kv"); done
for OBS in "$@"; do
  $PY -m copskin train --task insertion --obs "$OBS" --seed "$SEED" --recipe teacher-student --out "$OUT" \
      --nthread "$NTHREAD" "${RECIPE_SET[@]}" --recipe-set finetune_iterations=0 ${EXTRA[@]+"${EXTRA[@]}"}
  RUN="$OUT/insertion/$OBS-gru-s$SEED-distill"
  [ -e "$RUN/eval/results.json" ] || $PY -m copskin eval "$RUN" --trials 10
  if [ "$FT" -gt 0 ]; then
    $PY -m copskin train --task insertion --obs "$OBS" --seed "$SEED" --recipe teacher-student --out "$OUT" \
        --nthread "$NTHREAD" "${RECIPE_SET[@]}" --recipe-set finetune_iterations="$FT" ${EXTRA[@]+"${EXTRA[@]}"}
    RUN="$OUT/insertion/$OBS-gru-s$SEED-ts"
    CK="$RUN/model_$((FT - 1)).pt"; [ -e "$CK" ] || CK=$(ls "$RUN"/model_*.pt | sort -t_ -k2 -n | tail -1)
    [ -e "$RUN/eval/results.json" ] || $PY -m copskin eval "$RUN" --trials 10 --checkpoint "$CK"
  fi
done
TEACHER="$OUT/insertion/teacher-mlp1-s$SEED"
[ -e "$TEACHER/eval/results.json" ] || $PY -m copskin eval "$TEACHER" --trials 10
