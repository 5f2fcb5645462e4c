#!/usr/bin/env bash
# What the hole's lead-in buys policies trained without it (docs/results.md, issue 15): stage 4's
# teacher and the plain-hole cop student, 20 trials per shape of the protocol's nominal
# condition (evaluation seeds, 30 s cap, deterministic), with the plain hole and with the 8 mm
# lead-in.
#
#   experiments/insertion_lead_in.sh TEACHER_RUN STUDENT_RUN OUTDIR
#
# TEACHER_RUN: OUT0/4/insertion/teacher-mlp1-s0 (experiments/insertion_teacher.sh); STUDENT_RUN:
# OUT0/4/insertion/cop-gru-s0-ts, the cop shipped until the lead-in (`git archive 4aca33a
# policies/insertion/cop | tar -x -C DIR` restores it: DIR/policies/insertion/cop).
set -euo pipefail
T=${1:?TEACHER_RUN}; C=${2:?STUDENT_RUN}; OUT=${3:?OUTDIR}
PY=${PY:-python}
mkdir -p "$OUT"
for LI in 0.0 0.008; do
  $PY experiments/insertion_failures.py "$T" --checkpoint "$T/model_100.pt" --trials 20 --set lead_in=$LI \
      --json "$OUT/teacher-stage4-lead_in-$LI.json"
  $PY experiments/insertion_failures.py "$C" --trials 20 --set lead_in=$LI --json "$OUT/cop-shipped-lead_in-$LI.json"
done
