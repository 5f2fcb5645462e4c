#!/usr/bin/env bash
# What the hole's lead-in buys policies trained without it (docs/results.md, issue 15): stage 4's
# teacher and the shipped cop student, 20 trials per shape of the protocol's nominal condition
# (evaluation seeds, 30 s cap, deterministic), with the plain hole and with the 8 mm lead-in.
#
#   experiments/insertion_lead_in.sh TEACHER_RUN OUTDIR     (TEACHER_RUN: OUT0/4/insertion/teacher-mlp1-s0)
set -euo pipefail
T=${1:?TEACHER_RUN}; OUT=${2:?OUTDIR}
PY=${PY:-python}
mkdir -p "$OUT"
for LI in 0.0 0.008; do
  $PY experiments/insertion_failures.py "$T" --checkpoint "$T/model_100.pt" --trials 20 --set lead_in=$LI \
      --json "$OUT/teacher-stage4-lead_in-$LI.json"
  $PY experiments/insertion_failures.py policies/insertion/cop --trials 20 --set lead_in=$LI \
      --json "$OUT/cop-shipped-lead_in-$LI.json"
done
