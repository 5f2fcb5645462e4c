#!/usr/bin/env bash
# The insertion teacher of docs/results.md (issue 15), exactly as it was trained: a chain of
# teacher-stage runs, each started from the previous one's actor (RecipeConfig
# teacher_init; its critic warmed up 10 iterations), found step by step in one session:
#
#   1. OUT/1: Table 6 rewards (goal bonus only while held), straight heads (chamfer=0),
#      yaw range ramped over iterations 20-200; stopped at iteration 160 (it learned to let
#      the peg slide in, ~0.5 s, and never to turn it)
#   2. OUT/2: + the teacher-only yaw_alignment term (weight 1, scale 0.2 rad), 40 iterations
#   3. OUT/3: yaw_alignment weight 2, scale 0.5 rad, 60 iterations
#   4. OUT/4: chamfered heads (the default since), 100 iterations, ramp 10-110 (0.63 under the
#      protocol: its action std had grown to 0.7-2.0, beyond the action clip at 1, so training
#      acted far from the deterministic mean the evaluation runs)
#   (stages 1-4 ran before the hole's lead-in existed: they pin lead_in=0, the plain hole)
#   5. OUT/5: the hole's 8 mm lead-in (lead_in=0.008, the default since; measured on stage 4's
#      teacher without retraining: 0.69 -> 0.78 success), the full randomization from the start, action std
#      reset to 0.5 and no entropy bonus (RecipeConfig teacher_rl), the teacher-only lost_grasp
#      penalty -100 (19 of stage 4's 22 failed trials released the peg), 100 iterations
#      -> the teacher the students are distilled from
#   6. OUT/6: stage 5 continued 60 iterations in a copy (resumed: its critic and optimizer
#      state kept; OUT/5 keeps the iteration-100 teacher of the students)
#
#   experiments/insertion_teacher.sh OUT [SEED]
#
# Every stage resumes (rerun after an interruption). Then the students:
#   experiments/insertion_teacher_student.sh OUT/5 SEED FINETUNE_ITERATIONS OBS ...
# TRAIN_ARGS="--backend warp --device cuda" trains every stage on a GPU (MuJoCo Warp physics,
# the learner on CUDA; docs/gpu.md), with the same environments and iterations.
set -euo pipefail
OUT=${1:?OUT}; SEED=${2:-0}
PY=${PY:-python}
NTHREAD=${NTHREAD:-2}
read -r -a TRAIN_EXTRA <<< "${TRAIN_ARGS:-}"
T=insertion/teacher-mlp1-s$SEED
stage() {  # stage DIR ITERATIONS RAMP INIT OVERRIDES [--set ...]
  local dir=$1 it=$2 ramp=$3 init=$4 over=$5; shift 5
  local initset=(); [ -n "$init" ] && initset=(--recipe-set "teacher_init=$init")
  $PY -m copskin train --task insertion --obs cop --seed "$SEED" --recipe teacher-student --out "$dir" \
      --nthread "$NTHREAD" --recipe-set teacher_iterations="$it" --recipe-set teacher_envs=256 \
      --recipe-set "teacher_ramp=$ramp" --recipe-set "teacher_overrides=$over" "${initset[@]}" \
      --recipe-set distill_iterations=1 ${TRAIN_EXTRA[@]+"${TRAIN_EXTRA[@]}"} "$@" 2>&1 | tail -3
}
# (distill_iterations=1: each call also makes a 1-iteration cop distillation; ignored)
stage "$OUT/1" 161 "[20,200]" "" "{}" --set chamfer=0 --set lead_in=0
stage "$OUT/2" 41 "[10,110]" "$OUT/1/$T/model_160.pt" "{rewards.yaw_alignment.weight: 1.0}" --set chamfer=0 \
      --set lead_in=0
stage "$OUT/3" 61 "[10,160]" "$OUT/2/$T/model_40.pt" \
      "{rewards.yaw_alignment.weight: 2.0, rewards.yaw_alignment.scale: 0.5}" --set chamfer=0 --set lead_in=0
stage "$OUT/4" 101 "[10,110]" "$OUT/3/$T/model_60.pt" \
      "{rewards.yaw_alignment.weight: 2.0, rewards.yaw_alignment.scale: 0.5}" --set lead_in=0
stage "$OUT/5" 101 "[0,1]" "$OUT/4/$T/model_100.pt" \
      "{rewards.yaw_alignment.weight: 2.0, rewards.yaw_alignment.scale: 0.5, rewards.lost_grasp.weight: -100.0}" \
      --recipe-set "teacher_rl={ppo.entropy_coef: 0.0, init_from_std: 0.5}" --set lead_in=0.008
if [ ! -e "$OUT/6/$T/model_160.pt" ]; then
  [ -d "$OUT/6/$T" ] || { mkdir -p "$OUT/6/insertion"; cp -r "$OUT/5/$T" "$OUT/6/$T"; }
  LAST=$(ls "$OUT/6/$T"/model_*.pt | sed 's/.*model_//; s/\.pt//' | sort -n | tail -1)
  $PY -m copskin train --resume "$OUT/6/$T" --iterations $((160 - LAST)) ${TRAIN_EXTRA[@]+"${TRAIN_EXTRA[@]}"} 2>&1 | tail -3
fi
